"""
Features a state's forest sees, computed alike offline and on the robot.

A :class:`FeatureSpec` names a feature set and the state's ranked sensors; it
serialises into the model bundle's manifest. The feature sets:

- ``sample``, the study's: the smoothed HPVs (Pa) of the ranked sensors at one sample.
- ``window``: over the last ``window_s`` seconds, per sensor the mean HPV and the
  oscillation amplitude (Pa), the dominant frequency of the wake signal (Hz), left-right
  differences of the means (Pa) and the phase lag of each sensor behind the first
  ranked one at that frequency (rad). Amplitudes, frequency and phases come from one
  least-squares sinusoid fit of common frequency to all the window's sensors. A single
  sample cannot tell a tail-beat frequency or amplitude; a window can.
- ``window+imu``: ``window`` plus roll and pitch from the accelerometer's gravity
  direction (rad) and the yaw rate (rad/s), window means.
- ``pooled``: the same window, summarised by body region instead of per sensor: the
  nose's mean and RMS HPV and the mean and RMS over the ranked flank sensors (Pa),
  from the window's moments alone (no sinusoid fit). Averaging over the flank divides
  the sensors' independent drift and turbulence down, which is what a weak, body-wide
  signal (the flow speed at the follower's height, hence d) needs.

:class:`StreamFeatures` (one sample at a time, several specs sharing their work) and
:func:`features_from_recording` (a whole recording) compute the same windows the same
way, so training and the live estimator get bit-identical features, with the same
warm-up until a window is full.
"""

from dataclasses import dataclass
import functools
import math

from lateral_line_estimator.layout import SENSORS
import numpy as np

#: Feature sets a spec may name, in the order ``train`` prefers them when their
#: grouped-CV R^2 ties: the study's, then per sensor, with the IMU, and pooled last (it
#: gives up per-sensor detail for less noise, so it must win outright).
FEATURE_SETS = ('sample', 'window', 'window+imu', 'pooled')
#: Window length in s of window feature sets when a spec gives none.
DEFAULT_WINDOW_S = 2.0
#: Longest window, s: 30 tail beats at the slowest 0.5 Hz; a longer one would hold the
#: robot's memory and every update's time hostage (a window of 1e9 s hangs the bench).
MAX_WINDOW_S = 60.0
#: What ``window+imu`` features assume: the IMU measures the follower alone.
IMU_ASSUMPTION = (
    "roll, pitch and yaw rate are the follower's own, from its IMU: they stand for the "
    'relative attitude only while the leader stays level and steady, as in the flume '
    'protocol; where it does not, use a pressure-only model (sample or window features)')
#: Frequencies tried for the wake's dominant frequency, Hz: tail beats are 0.5 to 1 Hz,
#: the grid reaches beyond so that the fit is not pinned to its edges.
FREQUENCY_GRID_HZ = tuple(np.round(np.arange(0.25, 3.0 + 1e-9, 0.05), 6))
_FREQUENCY_STEP_HZ = FREQUENCY_GRID_HZ[1] - FREQUENCY_GRID_HZ[0]


def _flank_pairs(sensors):
    """Return (left, right) sensor names of each flank station with both in ``sensors``."""
    return [(f'PL{k}', f'PR{k}') for k in range(1, 5)
            if f'PL{k}' in sensors and f'PR{k}' in sensors]


@functools.lru_cache(maxsize=64)
def _pooled_regions(sensors):
    """Return the nose's and the flanks' column indices among ``sensors``, nine-sensor order."""
    chosen = set(sensors)
    nose = tuple(i for i, name in enumerate(SENSORS) if name in chosen and name == 'P0')
    flanks = tuple(i for i, name in enumerate(SENSORS) if name in chosen and name != 'P0')
    return nose, flanks


@dataclass(frozen=True)
class FeatureSpec:
    """
    Which features one state's model takes.

    ``feature_set`` is one of :data:`FEATURE_SETS`; ``sensors`` the sensors in rank
    order (the first M_r of a ranking); ``window_s`` the window length in s of window
    feature sets (None for ``sample``; :data:`DEFAULT_WINDOW_S` if not given).
    """

    feature_set: str
    sensors: tuple
    window_s: float = None

    def __post_init__(self):
        if isinstance(self.sensors, str) or not all(isinstance(name, str)
                                                    for name in self.sensors):
            raise ValueError(f'sensors must be a list of sensor names, got {self.sensors!r}')
        object.__setattr__(self, 'sensors', tuple(self.sensors))
        if not isinstance(self.feature_set, str) or self.feature_set not in FEATURE_SETS:
            raise ValueError(f'unknown feature set {self.feature_set!r}; known: '
                             f'{list(FEATURE_SETS)}')
        if not self.sensors:
            raise ValueError('a feature spec needs at least one sensor')
        unknown = [name for name in self.sensors if name not in SENSORS]
        if unknown:
            raise ValueError(f'unknown sensor(s) {unknown}; known: {list(SENSORS)}')
        if len(set(self.sensors)) != len(self.sensors):
            raise ValueError(f'sensors repeat in {list(self.sensors)}')
        if self.feature_set == 'sample':
            if self.window_s is not None:
                raise ValueError("feature set 'sample' takes no window_s")
            return
        if self.window_s is None:
            object.__setattr__(self, 'window_s', DEFAULT_WINDOW_S)
        if isinstance(self.window_s, bool) or not isinstance(self.window_s, (int, float)) \
                or not 0 < self.window_s <= MAX_WINDOW_S:
            raise ValueError(f'window_s must be a number of seconds in (0, {MAX_WINDOW_S}], '
                             f'got {self.window_s!r}')
        object.__setattr__(self, 'window_s', float(self.window_s))

    @property
    def uses_imu(self):
        """Return True if the features need IMU samples."""
        return self.feature_set == 'window+imu'

    @property
    def label(self):
        """Return a short name: the feature set, with the window for window sets."""
        if self.feature_set == 'sample':
            return self.feature_set
        return f'{self.feature_set} {self.window_s:g} s'

    @property
    def assumptions(self):
        """Return what a model on these features takes for granted (manifest text)."""
        if not self.uses_imu:
            return ()
        return (IMU_ASSUMPTION,)

    @property
    def sensor_indices(self):
        """Return the sensors' column indices in the nine-sensor arrays."""
        return tuple(SENSORS.index(name) for name in self.sensors)

    @property
    def names(self):
        """Return the feature names in column order (units in the module docstring)."""
        if self.feature_set == 'sample':
            return tuple(self.sensors)
        if self.feature_set == 'pooled':
            nose, flanks = _pooled_regions(self.sensors)
            return ('P0_mean', 'P0_rms') * bool(nose) + ('flank_mean', 'flank_rms') * bool(flanks)
        names = [f'{name}_mean' for name in self.sensors]
        names += [f'{name}_amp' for name in self.sensors]
        names.append('freq')
        names += [f'{left}-{right}_mean' for left, right in _flank_pairs(self.sensors)]
        names += [f'{name}_phase' for name in self.sensors[1:]]
        if self.uses_imu:
            names += ['roll', 'pitch', 'yaw_rate']
        return tuple(names)

    @property
    def n_features(self):
        """Return the number of features."""
        return len(self.names)

    def window_samples(self, rate_hz):
        """Return the samples in one window at ``rate_hz`` Hz (1 for ``sample``)."""
        if self.feature_set == 'sample':
            return 1
        return max(2, int(round(self.window_s * rate_hz)))

    def warmup_samples(self, rate_hz):
        """Return how many samples precede the first complete feature vector."""
        return self.window_samples(rate_hz) - 1

    def to_dict(self):
        """Plain dict for the manifest."""
        return {'feature_set': self.feature_set, 'sensors': list(self.sensors),
                'm_r': len(self.sensors), 'window_s': self.window_s}

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; checks that ``m_r`` matches the sensors."""
        data = dict(data)
        m_r = data.pop('m_r', None)
        spec = cls(**data)
        if m_r is not None and m_r != len(spec.sensors):
            raise ValueError(f'm_r is {m_r} but {len(spec.sensors)} sensors are listed')
        return spec


def _peak_offset(below, peak, above):
    """Return the vertex offset (-0.5..0.5 steps) of the parabola through three values."""
    curvature = below - 2.0 * peak + above
    return 0.5 * (below - above) / curvature if curvature < 0 else 0.0


@functools.lru_cache(maxsize=8)
def _sinusoid_projection(count, rate_hz):
    """
    Return the orthonormal sinusoid bases (2F, N) and their triangular factors' inverses.

    Per frequency of :data:`FREQUENCY_GRID_HZ`, the centred (cos, sin) pair over
    ``count`` samples at ``rate_hz`` Hz is factored as Q R (QR decomposition). Centring
    fits the window's mean along with the sinusoid, which a windowed FFT cannot do
    properly when the window holds only one or two periods. For a window ``x``,
    ``d = Q' x`` gives the variance the pair explains as ``|d|^2`` and the least-squares
    (cos, sin) coefficients as ``R^-1 d``; the mean-free bases make ``Q' x`` ignore the
    window's mean. Returns ``Q'`` stacked (2F, N) and ``R^-1`` (F, 2, 2).
    """
    time_s = np.arange(count) / rate_hz
    angle = 2.0 * np.pi * np.asarray(FREQUENCY_GRID_HZ)[:, None] * time_s
    bases = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    bases -= bases.mean(axis=1, keepdims=True)
    orthonormal, triangular = np.linalg.qr(bases)
    return (np.ascontiguousarray(orthonormal.transpose(0, 2, 1).reshape(-1, count)),
            np.linalg.inv(triangular))


def window_fit(hpv_window, rate_hz):
    """
    Fit one window of all nine sensors: per sensor its mean and the wake sinusoids.

    ``hpv_window`` is (N, 9) smoothed HPV in Pa, oldest first. Returns ``(mean (9,),
    projections (F, 2, 9), explained (F, 9))``: each sensor's mean (Pa), its signal's
    projection on the orthonormal (cos, sin) pair of each frequency of
    :data:`FREQUENCY_GRID_HZ` (Pa), and the variance each frequency explains in it
    (Pa^2 times N; 0 for a sensor with NaN in the window). Every spec's window features
    derive from this one fit (columns are independent, so a NaN sensor spoils only the
    specs that use it), which is what lets several specs share the work.
    """
    mean = np.add.reduce(hpv_window, axis=0) / len(hpv_window)
    projection, _ = _sinusoid_projection(len(hpv_window), rate_hz)
    projections = (projection @ hpv_window).reshape(-1, 2, hpv_window.shape[1])
    explained = projections[:, 0] * projections[:, 0] + projections[:, 1] * projections[:, 1]
    missing = ~np.isfinite(mean)
    if missing.any():
        # Zeros, not NaN: the specs without the sensor sum these columns with weight 0.
        explained[:, missing] = 0.0
    return mean, projections, explained


def window_moments(hpv_window):
    """Return each sensor's mean (9,) in Pa and variance about it (9,) in Pa^2 over a window."""
    count = len(hpv_window)
    mean = np.add.reduce(hpv_window, axis=0) / count
    variance = np.maximum(np.add.reduce(hpv_window * hpv_window, axis=0) / count - mean * mean,
                          0.0)
    return mean, variance


class _PressureFeatures:
    """One window spec's pressure features from a :func:`window_fit`, laid out once."""

    def __init__(self, spec, rate_hz):
        self.window_samples = spec.window_samples(rate_hz)
        self.columns = np.array(spec.sensor_indices)
        # 1 for the spec's sensors: the variance explained summed over them is one
        # matrix-vector product (exact: the other terms are zeros).
        self.member = np.zeros(len(SENSORS))
        self.member[self.columns] = 1.0
        count = len(self.columns)
        position = {name: j for j, name in enumerate(spec.sensors)}
        pairs = _flank_pairs(spec.sensors)
        self.left = np.array([position[left] for left, _ in pairs], dtype=int)
        self.right = np.array([position[right] for _, right in pairs], dtype=int)
        # Layout of FeatureSpec.names: means, amplitudes, frequency, differences, lags.
        self.amplitudes = slice(count, 2 * count)
        self.frequency = 2 * count
        self.differences = slice(2 * count + 1, 2 * count + 1 + len(pairs))
        self.lags = slice(self.differences.stop, self.differences.stop + count - 1)
        self.size = self.lags.stop

    def __call__(self, fit, rate_hz):
        all_means, projections, all_explained = fit
        out = np.empty(self.size)
        count = len(self.columns)
        mean = out[:count] = all_means.take(self.columns)
        out[self.differences] = mean[self.left] - mean[self.right]
        if not math.isfinite(mean.sum()):
            out[self.amplitudes] = out[self.frequency] = out[self.lags] = math.nan
            return out
        explained = all_explained @ self.member
        best = int(explained.argmax())
        offset = (_peak_offset(*explained[best - 1:best + 2].tolist())
                  if 0 < best < len(explained) - 1 else 0.0)
        out[self.frequency] = FREQUENCY_GRID_HZ[best] + offset * _FREQUENCY_STEP_HZ
        inverse = _sinusoid_projection(self.window_samples, rate_hz)[1][best]
        cosine, sine = inverse @ projections[best].take(self.columns, axis=1)
        out[self.amplitudes] = np.hypot(cosine, sine)
        phase = np.arctan2(sine, cosine)
        # Lag behind the first ranked sensor, wrapped to (-pi, pi].
        out[self.lags] = np.pi - (np.pi - (phase[1:] - phase[0])) % (2.0 * np.pi)
        return out


@functools.lru_cache(maxsize=64)
def _pressure_features(spec, rate_hz):
    return _PressureFeatures(spec, rate_hz)


@functools.lru_cache(maxsize=64)
def _pooling(sensors):
    """Return a spec's sensor columns (k,) and its regions' averaging weights (R, k)."""
    columns = tuple(SENSORS.index(name) for name in sensors)
    regions = [region for region in _pooled_regions(sensors) if region]
    weights = np.array([[1.0 / len(region) if column in region else 0.0 for column in columns]
                        for region in regions])
    return np.array(columns), weights


def pooled_window_features(moments, spec):
    """
    Return a ``pooled`` spec's features (k,) from :func:`window_moments`.

    Per region of the spec's sensors (the nose, the flanks) the mean of the sensors'
    means and the square root of their mean variance (Pa), in the order of
    :attr:`FeatureSpec.names`; all NaN when one of the sensors is NaN in the window.
    """
    mean, variance = moments
    columns, weights = _pooling(spec.sensors)
    out = np.empty(2 * len(weights))
    out[0::2] = weights @ mean.take(columns)
    out[1::2] = np.sqrt(weights @ variance.take(columns))
    if not math.isfinite(out.sum()):
        out[:] = math.nan
    return out


def pressure_window_features(fit, spec, rate_hz):
    """
    Return the pressure part (k,) of a window spec's features from a :func:`window_fit`.

    Per ranked sensor the mean and the oscillation amplitude (Pa), then the wake
    frequency (Hz; the grid frequency explaining the most variance summed over the
    spec's sensors, refined by a parabola), the left-right differences of the means
    (Pa) and the phase lag (rad) of each sensor behind the first at that frequency,
    wrapped to (-pi, pi] (the order of :attr:`FeatureSpec.names`). Amplitudes,
    frequency and lags are NaN when one of the sensors is.
    """
    return _pressure_features(spec, rate_hz)(fit, rate_hz)


def imu_window_features(imu_window):
    """
    Return roll and pitch from gravity (rad) and the yaw rate (rad/s), window means.

    ``imu_window`` is (N, 6) accelerometer m/s^2 and gyro rad/s, or None (all NaN).
    """
    if imu_window is None:
        return np.full(3, math.nan)
    ax, ay, az, _, _, yaw_rate = (np.add.reduce(imu_window, axis=0) / len(imu_window)).tolist()
    return np.array([math.atan2(ay, az), math.atan2(-ax, math.hypot(ay, az)), yaw_rate])


def window_features(hpv_window, imu_window, spec, rate_hz):
    """
    Return the features (k,) of one full window.

    ``hpv_window`` is (N, 9) smoothed HPV in Pa of all nine sensors, oldest first;
    ``imu_window`` (N, 6) accelerometer m/s^2 and gyro rad/s, or None (then the IMU
    features are NaN). ``sample`` specs take N = 1.
    """
    if spec.feature_set == 'sample':
        return hpv_window[-1, list(spec.sensor_indices)]
    if spec.feature_set == 'pooled':
        return pooled_window_features(window_moments(hpv_window), spec)
    pressure = pressure_window_features(window_fit(hpv_window, rate_hz), spec, rate_hz)
    if not spec.uses_imu:
        return pressure
    return np.concatenate((pressure, imu_window_features(imu_window)))


class StreamFeatures:
    """
    The feature vectors of several specs from one stream, one sample at a time.

    All specs read one ring buffer of the nine smoothed HPVs and the IMU. Per sample,
    one :func:`window_fit` per window length serves every spec of that length, specs
    with the same sensors share their pressure features (``window`` and ``window+imu``
    differ only by the IMU part), and the results equal :func:`window_features` on the
    same window bit for bit. Features are computed when asked for (:meth:`features`),
    so a sample nobody asks about (a lost frame's filled sample, a mixture expert that
    does not answer) costs only its place in the buffer.
    """

    def __init__(self, specs, rate_hz):
        self.specs = tuple(specs)
        if not self.specs:
            raise ValueError('StreamFeatures needs at least one feature spec')
        self.rate_hz = float(rate_hz)
        self._sizes = [spec.window_samples(self.rate_hz) for spec in self.specs]
        self._capacity = max(self._sizes)
        # Every sample is written twice, at i and i + capacity, so that the last n
        # samples are always one contiguous slice, oldest first.
        self._hpv = np.zeros((2 * self._capacity, len(SENSORS)))
        self._imu = np.zeros((2 * self._capacity, 6))
        self._imu_present = np.zeros(2 * self._capacity, dtype=bool)
        self._columns = [list(spec.sensor_indices) for spec in self.specs]
        # Specs of one window length and sensors share their pressure features.
        self._pressure_keys = [(spec.sensors, size) for spec, size in zip(self.specs, self._sizes)]
        self._count = 0
        self._end = 0
        self._fits, self._moments, self._pressure, self._imu_parts = {}, {}, {}, {}

    @property
    def warmup_samples(self):
        """Return, per spec, how many samples are pushed before its first feature vector."""
        return tuple(spec.warmup_samples(self.rate_hz) for spec in self.specs)

    def reset(self):
        """Forget the history (after a gap or a new tare)."""
        self._count = 0

    def append(self, hpv_smoothed, imu=None):
        """
        Add one sample; :meth:`features` then gives the windows that end with it.

        ``hpv_smoothed`` is (9,) smoothed HPV in Pa (NaN for a missing sensor, which
        makes the features involving it NaN); ``imu`` (6,) accelerometer m/s^2 and gyro
        rad/s, or None (``window+imu`` features are then NaN while it is in the window).
        """
        slot = self._count % self._capacity
        for row in (slot, slot + self._capacity):
            self._hpv[row] = hpv_smoothed
            self._imu_present[row] = imu is not None
            if imu is not None:
                self._imu[row] = imu
        self._count += 1
        self._end = slot + self._capacity + 1
        # This sample's shared work, filled as the specs that need it are asked for.
        self._fits, self._moments, self._pressure, self._imu_parts = {}, {}, {}, {}

    def features(self, wanted=None):
        """
        Return each spec's feature vector (k,) for the last sample, None while warming up.

        ``wanted`` is a set of spec indices (default: every spec); the others are None
        and cost nothing. Asking again for the same sample reuses the window fits
        already made, so a caller may ask for some specs first and others later.
        """
        end = self._end
        vectors = []
        for index, (spec, size, columns, key) in enumerate(zip(
                self.specs, self._sizes, self._columns, self._pressure_keys)):
            if self._count < size or (wanted is not None and index not in wanted):
                vectors.append(None)
                continue
            if spec.feature_set == 'sample':
                vectors.append(self._hpv[end - 1, columns])
                continue
            if spec.feature_set == 'pooled':
                if size not in self._moments:
                    self._moments[size] = window_moments(self._hpv[end - size:end])
                vectors.append(pooled_window_features(self._moments[size], spec))
                continue
            if size not in self._fits:
                self._fits[size] = window_fit(self._hpv[end - size:end], self.rate_hz)
            if key not in self._pressure:
                self._pressure[key] = pressure_window_features(self._fits[size], spec,
                                                               self.rate_hz)
            if not spec.uses_imu:
                vectors.append(self._pressure[key])
                continue
            if size not in self._imu_parts:
                present = self._imu_present[end - size:end].all()
                self._imu_parts[size] = imu_window_features(self._imu[end - size:end]
                                                            if present else None)
            vectors.append(np.concatenate((self._pressure[key], self._imu_parts[size])))
        return vectors

    def push(self, hpv_smoothed, imu=None):
        """Add one sample (:meth:`append`) and return every spec's :meth:`features`."""
        self.append(hpv_smoothed, imu)
        return self.features()


def features_from_recording(hpv, imu, spec, rate_hz):
    """
    Return the features (T, k) of one recording, NaN rows during the warm-up.

    ``hpv`` is (T, 9) smoothed HPV in Pa of consecutive samples at ``rate_hz`` Hz;
    ``imu`` (T, 6) or None. Equal to :class:`StreamFeatures` pushed row by row.
    """
    # C order, as the stream's windows are: reductions sum in memory order, and equal
    # sums in another order are not bit-identical.
    hpv = np.ascontiguousarray(hpv, dtype=float)
    if hpv.ndim != 2 or hpv.shape[1] != len(SENSORS):
        raise ValueError(f'hpv must be (T, {len(SENSORS)}) in Pa, got {hpv.shape}')
    if spec.feature_set == 'sample':
        return hpv[:, list(spec.sensor_indices)]
    if imu is not None:
        imu = np.asarray(imu, dtype=float)
        if imu.shape != (len(hpv), 6):
            raise ValueError(f'imu must be ({len(hpv)}, 6), got {imu.shape}')
    size = spec.window_samples(rate_hz)
    features = np.full((len(hpv), spec.n_features), np.nan)
    for end in range(size, len(hpv) + 1):
        imu_window = None if imu is None or not spec.uses_imu else imu[end - size:end]
        features[end - 1] = window_features(hpv[end - size:end], imu_window, spec, rate_hz)
    return features
