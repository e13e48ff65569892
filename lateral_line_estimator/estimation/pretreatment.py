"""
Pretreatment of raw pressure streams, shared by datasets, training, evaluation and nodes.

The study smoothed its hydrodynamic pressure variations (HPVs) with a Gaussian window.
On the robot no future samples exist, so the window here is causal: the smoothed value
at sample ``t`` is a Gaussian-weighted mean of samples ``t, t-1, ..., t-n+1``. Offline
(batch) and online (streaming) smoothing run the same arithmetic in the same order, so
they give bit-identical numbers: a model never sees features other than those it was
trained on.
"""

from dataclasses import asdict, dataclass
import math

import numpy as np


def _check_number(name, value, low, high, unit, low_open=True):
    """Raise ``ValueError`` unless ``value`` is a real number (not a bool) in the range."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    inside = number and (low < value if low_open else low <= value) and value <= high
    if not inside:
        bracket = '(' if low_open else '['
        raise ValueError(f'{name} must be a number in {bracket}{low}, {high}] {unit}, '
                         f'got {value!r}')


#: Upper bounds of the settings, so that no file can ask for a pretreatment that
#: exhausts the robot: sample rate (Hz; the board does at most 200), smoothing sigma (s)
#: and width (sigmas), tare length (samples: 20 min at 200 Hz), attitude time constant (s).
MAX_RATE_HZ = 1000.0
MAX_SIGMA_S = 1.0
MAX_WIDTH_SIGMAS = 10.0
MAX_TARE_SAMPLES = 240_000
MAX_ATTITUDE_TAU_S = 60.0
#: Densities of water, kg/m^3: fresh water near freezing to brine.
WATER_DENSITY_RANGE_KGPM3 = (900.0, 1300.0)


@dataclass(frozen=True)
class SmoothingSettings:
    """
    Causal Gaussian smoothing.

    ``sigma_s`` is the Gaussian's standard deviation in seconds; the window reaches
    ``width_sigmas`` standard deviations into the past.
    """

    sigma_s: float = 0.04
    width_sigmas: float = 3.0

    def __post_init__(self):
        _check_number('sigma_s', self.sigma_s, 0, MAX_SIGMA_S, 's')
        _check_number('width_sigmas', self.width_sigmas, 0, MAX_WIDTH_SIGMAS, 'sigmas')

    def weights(self, rate_hz):
        """Return the normalised weights; ``weights[k]`` multiplies sample ``t - k``."""
        if not rate_hz > 0:
            raise ValueError(f'rate_hz must be positive, got {rate_hz}')
        sigma = self.sigma_s * rate_hz
        lags = np.arange(int(math.floor(self.width_sigmas * sigma)) + 1, dtype=float)
        weights = np.exp(-0.5 * (lags / sigma) ** 2)
        return weights / weights.sum()

    def window_samples(self, rate_hz):
        """Return the number of samples the window spans at ``rate_hz``."""
        return len(self.weights(rate_hz))

    def to_dict(self):
        """Plain dict for JSON files (datasets, manifests)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; unknown keys raise ``TypeError``."""
        return cls(**data)


def tare_reference(still_pressures):
    """
    Return the per-sensor tare: the mean of samples taken in still water.

    ``still_pressures`` is (T, 9) absolute pressure in Pa, flow and fin stopped, at the
    posture the recording will hold. Subtracting the result turns absolute pressures
    into hydrodynamic pressure variations (HPVs) relative to still water, which is what
    the study's HPVs and the models are.
    """
    still_pressures = np.asarray(still_pressures, dtype=float)
    if still_pressures.ndim != 2 or len(still_pressures) == 0:
        raise ValueError('tare needs a (T, sensors) array with at least one still-water sample')
    return still_pressures.mean(axis=0)


def _weighted_sum(history, weights):
    """
    Sum ``weights[k] * history[-1 - k]`` in order k = 0, 1, ...; history is time-first.

    Batch and streaming smoothing both end here, which is what makes them identical.
    """
    total = weights[0] * history[-1]
    for k in range(1, len(weights)):
        total = total + weights[k] * history[-1 - k]
    return total


def smooth_causal(samples, rate_hz, settings=SmoothingSettings()):
    """
    Smooth a recording along axis 0 with the causal Gaussian window.

    ``samples`` has time on axis 0 (any trailing shape, e.g. (T, 9) pressures in Pa).
    The first ``n - 1`` outputs, before the window is full, use the available samples
    with renormalised weights; callers that need full windows drop them.
    """
    samples = np.asarray(samples, dtype=float)
    weights = settings.weights(rate_hz)
    n = len(weights)
    out = np.empty_like(samples)
    count = len(samples)
    if count >= n:
        total = weights[0] * samples[n - 1:]
        for k in range(1, n):
            total = total + weights[k] * samples[n - 1 - k:count - k]
        out[n - 1:] = total
    for t in range(min(n - 1, count)):
        partial = weights[:t + 1]
        out[t] = _weighted_sum(samples[:t + 1], partial / partial.sum())
    return out


class StreamingSmoother:
    """Sample-by-sample causal Gaussian smoothing, identical to :func:`smooth_causal`."""

    def __init__(self, rate_hz, settings=SmoothingSettings()):
        self._weights = settings.weights(rate_hz)
        self._history = []

    @property
    def window_samples(self):
        """Return the number of samples the window spans."""
        return len(self._weights)

    @property
    def is_full(self):
        """Return True once the window holds ``window_samples`` samples."""
        return len(self._history) >= len(self._weights)

    def reset(self):
        """Forget the history (after a gap in the stream)."""
        self._history.clear()

    def push(self, sample):
        """Add one sample (array of any shape) and return the smoothed sample."""
        self._history.append(np.asarray(sample, dtype=float))
        n = len(self._weights)
        if len(self._history) > n:
            del self._history[0]
        if len(self._history) == n:
            return _weighted_sum(self._history, self._weights)
        partial = self._weights[:len(self._history)]
        return _weighted_sum(self._history, partial / partial.sum())


#: Standard gravity in m/s^2, the scale of the hydrostatic correction.
STANDARD_GRAVITY_MPS2 = 9.80665
#: Magnitudes of the specific force (m/s^2) an accelerometer sample may have to count as
#: a gravity direction: 0.5 g to 2 g, the serial driver's rule (``driver.readings``) for
#: frames from any source (bags, other drivers). A swimming robot never falls freely and
#: its tail beat accelerates it far less than 1 g; a zero, saturated or non-finite
#: sample says nothing about the attitude and is withheld.
ACCEL_NORM_RANGE_MPS2 = (4.9, 19.6)


def accel_usable(accel_mps2):
    """Return True if ``accel_mps2`` (3,) m/s^2 is finite with a norm in the range above."""
    if accel_mps2 is None:
        return False
    x, y, z = (float(value) for value in accel_mps2)
    norm = math.sqrt(x * x + y * y + z * z)
    return ACCEL_NORM_RANGE_MPS2[0] <= norm <= ACCEL_NORM_RANGE_MPS2[1]


@dataclass(frozen=True)
class PretreatmentSettings:
    """
    The whole pretreatment of one bundle: tare, hydrostatic compensation, smoothing.

    ``rate_hz`` is the sample rate in Hz; ``tare_samples`` the number of still-water
    samples averaged for the tare; ``hydrostatic_compensation`` whether pressure is
    corrected for the sensors' height changes from the accelerometer's gravity
    direction; ``attitude_tau_s`` the time constant in s of the first-order low-pass
    that takes gravity out of the accelerometer's noise and vibration;
    ``water_density_kgpm3`` the density in kg/m^3 that turns height into pressure.
    """

    rate_hz: float = 50.0
    smoothing: SmoothingSettings = SmoothingSettings()
    tare_samples: int = 250
    hydrostatic_compensation: bool = True
    attitude_tau_s: float = 0.5
    water_density_kgpm3: float = 998.0

    def __post_init__(self):
        _check_number('rate_hz', self.rate_hz, 0, MAX_RATE_HZ, 'Hz')
        if not isinstance(self.smoothing, SmoothingSettings):
            raise ValueError(f'smoothing must be SmoothingSettings, got {self.smoothing!r}')
        if isinstance(self.tare_samples, bool) or not isinstance(self.tare_samples, int) \
                or not 1 <= self.tare_samples <= MAX_TARE_SAMPLES:
            raise ValueError(f'tare_samples must be an integer of 1 to {MAX_TARE_SAMPLES}, '
                             f'got {self.tare_samples!r}')
        if not isinstance(self.hydrostatic_compensation, bool):
            raise ValueError('hydrostatic_compensation must be true or false, got '
                             f'{self.hydrostatic_compensation!r}')
        _check_number('attitude_tau_s', self.attitude_tau_s, 0, MAX_ATTITUDE_TAU_S, 's',
                      low_open=False)
        _check_number('water_density_kgpm3', self.water_density_kgpm3,
                      *WATER_DENSITY_RANGE_KGPM3, 'kg/m^3', low_open=False)

    @property
    def attitude_gain(self):
        """Return the low-pass gain per sample (1 = no filtering) of the gravity estimate."""
        return 1.0 - math.exp(-1.0 / (self.attitude_tau_s * self.rate_hz)) \
            if self.attitude_tau_s > 0 else 1.0

    def to_dict(self):
        """Plain dict for JSON files (manifests)."""
        data = asdict(self)
        data['smoothing'] = self.smoothing.to_dict()
        return data

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; unknown keys raise ``TypeError``."""
        data = dict(data)
        if 'smoothing' in data:
            if not isinstance(data['smoothing'], dict):
                raise ValueError(f"smoothing must be an object, got {data['smoothing']!r}")
            data['smoothing'] = SmoothingSettings.from_dict(data['smoothing'])
        return cls(**data)


def _unit_vectors(vectors):
    """Return ``vectors`` (..., 3) scaled to unit length, written out so it is exact."""
    norm = np.sqrt(vectors[..., 0] * vectors[..., 0] + vectors[..., 1] * vectors[..., 1]
                   + vectors[..., 2] * vectors[..., 2])
    return vectors / norm[..., None]


class HydrostaticCompensator:
    """
    Pa correction per sensor for a posture change, from the gravity direction.

    An absolute sensor reads ``-rho g h`` of its own height ``h``; a sensor 7 cm off the
    body axis rolled by 10 deg moves about 12 mm, i.e. about 120 Pa, far above the flow
    signal. With ``up`` the unit vector opposite to gravity in body axes (the
    accelerometer's specific force direction), a sensor at body position ``r`` sits at
    height ``(r - p) . up`` above the pivot ``p`` the body turns about (the geometry's
    ``pivot_x_m``, whose depth a turn leaves alone). Adding ``rho g (r - p) . (up -
    up_tare)`` to the tared pressure gives the pressure the sensor would read at the tare
    posture.
    """

    def __init__(self, geometry=None, water_density_kgpm3=998.0):
        if geometry is None:
            from lateral_line_estimator.geometry import DEFAULT_GEOMETRY
            geometry = DEFAULT_GEOMETRY
        #: Sensor positions (9, 3) from the pivot, body axes, m.
        self.sensor_positions_m = np.asarray(geometry.sensor_positions() - geometry.pivot_m,
                                             dtype=float)
        if self.sensor_positions_m.shape != (9, 3):
            raise ValueError('sensor positions must be (9, 3) in m, got '
                             f'{self.sensor_positions_m.shape}')
        self.water_density_kgpm3 = float(water_density_kgpm3)

    def correction(self, up, up_tare):
        """
        Return the Pa to add to tared pressures, shape ``up.shape[:-1] + (9,)``.

        ``up`` (..., 3) and ``up_tare`` (3,) are unit vectors in body axes.
        """
        change = np.asarray(up, dtype=float) - np.asarray(up_tare, dtype=float)
        positions = self.sensor_positions_m
        # Written out instead of a matrix product: BLAS may sum in another order for
        # one sample than for many, and streaming must equal batch bit for bit.
        height_change = (change[..., 0, None] * positions[:, 0]
                         + change[..., 1, None] * positions[:, 1]
                         + change[..., 2, None] * positions[:, 2])
        return self.water_density_kgpm3 * STANDARD_GRAVITY_MPS2 * height_change


class AttitudeFilter:
    """
    The gravity direction ``up`` (unit vector, body axes) low-passed from the accelerometer.

    ``push(accel_mps2)`` takes one sample (m/s^2, or None when there is none) and
    returns ``up`` or None. A sample that is not :func:`accel_usable` (zero, absurd,
    non-finite) never enters the filter: it is withheld and counted in
    :attr:`withheld`, and the last ``up`` is held in its place, which is right for a
    posture that changes little in a few samples. After more than
    ``outage_samples`` (``attitude_tau_s`` worth, at least 1) samples in a row without
    a usable one, the held value is too old: ``push`` returns None, and the first usable
    sample afterwards restarts the filter at its own direction, so the attitude is
    valid again from that sample on. :meth:`reset` (a new tare) restarts it too.
    """

    def __init__(self, settings):
        self._gain = settings.attitude_gain
        self.outage_samples = max(1, math.ceil(settings.attitude_tau_s * settings.rate_hz))
        self._up = None
        self._missing = 0
        #: Samples withheld as not usable (None does not count: no IMU is no fault).
        self.withheld = 0

    def reset(self):
        """Forget the attitude: the next usable sample starts the filter."""
        self._up = None
        self._missing = 0

    def push(self, accel_mps2):
        """Add one sample (m/s^2 or None); return ``up`` (3,) or None (see the class)."""
        if not accel_usable(accel_mps2):
            self.withheld += accel_mps2 is not None
            self._missing += 1
            if self._missing > self.outage_samples:
                self._up = None
            return self._up
        self._missing = 0
        direction = _unit_vectors(np.asarray(accel_mps2, dtype=float))
        self._up = direction if self._up is None else \
            self._up + self._gain * (direction - self._up)
        return self._up


class StreamPretreatment:
    """
    Raw frames in, smoothed HPVs out, sample by sample: the robot's pretreatment.

    ``push(pressure_pa, accel_mps2)`` takes one frame's nine absolute pressures in Pa
    (NaN for a missing sensor) and the accelerometer's specific force in m/s^2 (or
    None without an IMU). It returns the nine smoothed HPVs in Pa, or None while the
    tare is being taken or before any tare exists. A tare averages the next
    ``settings.tare_samples`` frames, which must be still water; those frames then warm
    up the smoother, so the first HPV after the tare already has a full window. The
    result equals :func:`pretreat_recording` on the same samples.
    """

    def __init__(self, settings=PretreatmentSettings(), geometry=None):
        self.settings = settings
        self._compensator = HydrostaticCompensator(geometry, settings.water_density_kgpm3) \
            if settings.hydrostatic_compensation else None
        self._smoother = StreamingSmoother(settings.rate_hz, settings.smoothing)
        self.attitude = AttitudeFilter(settings)
        self._tare_frames = None
        self._tare_pa = None
        self._up_tare = None
        self._compensating = False

    @property
    def tared(self):
        """Return True once a tare exists and none is being taken."""
        return self._tare_pa is not None and self._tare_frames is None

    @property
    def taring(self):
        """Return True while a tare is being taken."""
        return self._tare_frames is not None

    def start_tare(self):
        """
        Begin a tare over the next ``tare_samples`` frames (the water must be still).

        The attitude filter restarts too: the tare posture is measured afresh.
        """
        self._tare_frames = []
        self.attitude.reset()

    @property
    def compensating(self):
        """Return True if the last HPV was corrected for the posture (an ``up`` existed)."""
        return self._compensating

    def push(self, pressure_pa, accel_mps2=None):
        """Add one frame; return the smoothed HPVs (9,) in Pa or None (see the class)."""
        pressure_pa = np.asarray(pressure_pa, dtype=float)
        up = None
        if self._compensator is not None:
            up = self.attitude.push(accel_mps2)
        self._compensating = up is not None and self._up_tare is not None
        if self._tare_frames is not None:
            self._tare_frames.append((pressure_pa, accel_mps2, up))
            if len(self._tare_frames) == self.settings.tare_samples:
                self._finish_tare()
            return None
        if self._tare_pa is None:
            return None
        return self._smoother.push(self._hpv(pressure_pa, up))

    def _finish_tare(self):
        frames, self._tare_frames = self._tare_frames, None
        self._tare_pa = tare_reference(np.stack([frame[0] for frame in frames]))
        self._up_tare = _tare_up([frame[1] for frame in frames]) \
            if self._compensator is not None else None
        self._smoother.reset()
        for pressure_pa, _, up in frames:
            self._smoother.push(self._hpv(pressure_pa, up))

    def _hpv(self, pressure_pa, up):
        hpv = pressure_pa - self._tare_pa
        if self._up_tare is not None and up is not None:
            hpv = hpv + self._compensator.correction(up, self._up_tare)
        return hpv


def _tare_up(still_accel):
    """
    Return the tare posture's ``up`` from the still-water accelerometer samples, or None.

    The mean of the usable samples (:func:`accel_usable`), None when there is none.
    """
    usable = [np.asarray(accel, dtype=float) for accel in still_accel if accel_usable(accel)]
    return _unit_vectors(np.stack(usable).mean(axis=0)) if usable else None


def pretreat_recording(pressure_pa, accel_mps2, settings=PretreatmentSettings(),
                       tare_samples_slice=None, geometry=None):
    """
    Return the smoothed HPVs (T, 9) in Pa of a raw recording: the batch twin of the stream.

    ``pressure_pa`` is (T, 9) absolute pressure in Pa; ``accel_mps2`` (T, 3) specific
    force in m/s^2 or None. ``tare_samples_slice`` selects the still-water rows of the
    tare (default: the first ``settings.tare_samples`` rows); rows up to its end are NaN,
    exactly as :class:`StreamPretreatment` returns None for them when its tare starts at
    the slice's first row.
    """
    pressure_pa = np.asarray(pressure_pa, dtype=float)
    if pressure_pa.ndim != 2 or pressure_pa.shape[1] != 9:
        raise ValueError(f'pressure_pa must be (T, 9) in Pa, got {pressure_pa.shape}')
    if tare_samples_slice is None:
        tare_samples_slice = slice(0, settings.tare_samples)
    start, stop, step = tare_samples_slice.indices(len(pressure_pa))
    if step != 1 or stop <= start:
        raise ValueError(f'tare slice {tare_samples_slice} selects no contiguous rows')
    hpv = pressure_pa - tare_reference(pressure_pa[start:stop])
    if settings.hydrostatic_compensation and accel_mps2 is not None:
        accel_mps2 = np.asarray(accel_mps2, dtype=float)
        if accel_mps2.shape != (len(pressure_pa), 3):
            raise ValueError(f'accel_mps2 must be ({len(pressure_pa)}, 3), got '
                             f'{accel_mps2.shape}')
        attitude = AttitudeFilter(settings)
        up = np.full_like(accel_mps2, np.nan)
        for t, accel in enumerate(accel_mps2):
            if t == start:
                attitude.reset()  # as StreamPretreatment.start_tare does
            direction = attitude.push(accel)
            if direction is not None:
                up[t] = direction
        up_tare = _tare_up(accel_mps2[start:stop])
        if up_tare is not None:
            compensator = HydrostaticCompensator(geometry, settings.water_density_kgpm3)
            correction = compensator.correction(up, up_tare)
            # Rows without an attitude stay uncorrected, as the stream leaves them.
            hpv = hpv + np.where(np.isfinite(correction), correction, 0.0)
    out = np.full_like(hpv, np.nan)
    out[stop:] = smooth_causal(hpv[start:], settings.rate_hz, settings.smoothing)[stop - start:]
    return out
