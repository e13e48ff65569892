"""
The online estimator: one synchronised frame in, the current relative-state estimates out.

ROS-free, so the node, bag replay, offline evaluation and the bench share one code path. Per
frame (per bundle period from a faster board, whose frames are averaged first:
``estimation.decimation``): the bundle's pretreatment (tare, hydrostatic compensation from
the IMU attitude, causal Gaussian smoothing) -> each state's features from its bundle
:class:`~lateral_line_estimator.estimation.features.FeatureSpec` through ``StreamFeatures``
-> all states' forests in one :meth:`ForestSet.predict_vector` level loop -> optional
aggregation of the last K per-sample predictions (median or mean) -> :class:`Estimate` per
state with its flags. Units are SI throughout: Pa in, each state's unit out (m, rad, Hz).
With a mixture bundle (``estimation.mixture``) the gates run in one loop with the experts
that answered the last frame, then any expert they newly pick, and each state's estimate
comes from the expert its gate picks, held for the gate's hold times if its manifest gives
any (``ExpertHold``; restarted with the feature windows).
"""

from collections import deque
import dataclasses
from dataclasses import dataclass
import enum
import math
import statistics

from lateral_line_estimator.estimation.bundle import feature_limits
from lateral_line_estimator.estimation.decimation import FrameDecimator
from lateral_line_estimator.estimation.features import StreamFeatures
from lateral_line_estimator.estimation.forest import ForestSet
from lateral_line_estimator.estimation.frame_sync import SensorFrame
from lateral_line_estimator.estimation.mixture import ExpertHold, GATE_PREFIX
from lateral_line_estimator.estimation.pretreatment import accel_usable, StreamPretreatment
from lateral_line_estimator.estimation.sample_rate import SampleRateCheck
from lateral_line_estimator.estimation.settings import AGGREGATIONS, DEFAULTS
from lateral_line_estimator.layout import SENSORS, STATES
import numpy as np

#: What the window history records per sample: filled in for a lost frame, or measured
#: with the IMU held from an earlier sample (0: measured).
LOST_SAMPLE, IMU_HELD_SAMPLE = 2, 1
#: Default largest fraction of a state's window that may be filled-in samples.
MAX_FILLED_FRACTION = 0.3

__all__ = ['Estimate', 'EstimateFlag', 'EstimateSet', 'FilledCounts', 'IMU_HELD_SAMPLE',
           'LOST_SAMPLE', 'OnlineEstimator', 'PredictionAggregator', 'SensorFrame']


class EstimateFlag(enum.Flag):
    """Why an estimate is not valid; ``NONE`` means valid."""

    NONE = 0
    #: No tare exists yet: HPVs relative to still water cannot be formed.
    NOT_TARED = enum.auto()
    #: A tare is being taken (the water must be still); no estimate meanwhile.
    TARING = enum.auto()
    #: The state's features are not complete yet (feature window filling).
    WARMING_UP = enum.auto()
    #: A sensor the state's model uses reads NaN (missing, stuck or withheld), or the
    #: IMU is missing while the state's features or the hydrostatic compensation need it.
    SENSOR_MISSING = enum.auto()
    #: A feature lies outside the training range (beyond the margin): the forest would
    #: extrapolate flat, so the value is kept for diagnostics but not trusted.
    OUT_OF_RANGE = enum.auto()
    #: No frame arrived for longer than ``max_gap_s``: the stream stopped (a pulled
    #: cable, a stopped driver); see :meth:`OnlineEstimator.stream_lost`.
    NO_FRAMES = enum.auto()
    #: More than ``max_filled_fraction`` of the samples in the state's window were
    #: filled in (frames lost between stamps, or IMU samples withheld): the window no
    #: longer holds enough measured data to trust.
    LOST_FRAMES = enum.auto()
    #: The frames' stamps say another sample rate than the bundle's (the board sends
    #: at another rate): every window would span the wrong time (``sample_rate``).
    WRONG_RATE = enum.auto()


#: Flag values that restart a state's aggregation, and every flag but OUT_OF_RANGE
#: (which keeps the forest's answer): the per-frame path tests plain ints, since each
#: operation on an ``enum.Flag`` builds a new member.
_RESTARTS_AGGREGATION = (EstimateFlag.SENSOR_MISSING | EstimateFlag.LOST_FRAMES).value
_WITHOUT_VALUE = (~EstimateFlag.OUT_OF_RANGE).value
_GATE_WAITS = (EstimateFlag.WARMING_UP | EstimateFlag.LOST_FRAMES).value
_SENSOR_MISSING = EstimateFlag.SENSOR_MISSING.value
_WRONG_RATE = EstimateFlag.WRONG_RATE.value
_FLAGS = {}


def _flag(value):
    """Return the :class:`EstimateFlag` of an int value (each built once)."""
    flag = _FLAGS.get(value)
    if flag is None:
        flag = _FLAGS[value] = EstimateFlag(value)
    return flag


class FilledCounts:
    """
    How many of the last samples were filled in, per window length, kept as they come.

    ``window_samples`` are the window lengths (samples) to count over. Each sample is
    0 (measured), ``IMU_HELD_SAMPLE`` or ``LOST_SAMPLE``; :meth:`counts` gives, per length, the
    lost samples and the filled samples of either kind among the last that many.
    """

    def __init__(self, window_samples):
        self.lengths = sorted({int(length) for length in window_samples})
        self._codes = deque(maxlen=self.lengths[-1])
        self._lost = dict.fromkeys(self.lengths, 0)
        self._any = dict.fromkeys(self.lengths, 0)

    def clear(self):
        """Forget every sample (the windows restart)."""
        self._codes.clear()
        self._lost = dict.fromkeys(self.lengths, 0)
        self._any = dict.fromkeys(self.lengths, 0)

    def append(self, code):
        """Add one sample's code; the oldest leaves each window that is full."""
        codes, held = self._codes, len(self._codes)
        for length in self.lengths:
            if held >= length:
                leaving = codes[-length]
                self._any[length] -= leaving != 0
                self._lost[length] -= leaving == LOST_SAMPLE
            self._any[length] += code != 0
            self._lost[length] += code == LOST_SAMPLE
        codes.append(code)

    def counts(self, length):
        """Return (lost, filled of either kind) among the last ``length`` samples."""
        return self._lost[length], self._any[length]


@dataclass(frozen=True)
class Estimate:
    """
    One state's estimate in its SI unit (m, rad or Hz) with its standard deviation.

    ``value`` and ``std`` are NaN when no prediction could be made; with
    ``OUT_OF_RANGE`` they hold the forest's answer, which is not valid all the same.
    """

    value: float
    std: float
    flags: EstimateFlag = EstimateFlag.NONE

    @property
    def valid(self):
        """Return True when the estimate may be used (no flag raised)."""
        return self.flags == EstimateFlag.NONE


@dataclass(frozen=True)
class EstimateSet:
    """The estimates of one frame: ``stamp_ns`` of the frame, ``estimates`` {state: Estimate}."""

    stamp_ns: int
    estimates: dict

    @property
    def stamp_s(self):
        """Return the stamp in seconds."""
        return self.stamp_ns * 1e-9

    def flagged(self):
        """Return {state: flags} of the states whose estimate is not valid."""
        return {state: estimate.flags for state, estimate in self.estimates.items()
                if not estimate.valid}


class PredictionAggregator:
    """
    Median or mean of the last ``samples`` per-sample predictions of one state.

    ``method`` is one of :data:`AGGREGATIONS` ('none' passes predictions through). The
    std is that of the mixture of the K per-sample tree ensembles: the mean tree
    variance plus the variance of the per-sample means (the wake-phase ripple).
    """

    def __init__(self, method, samples):
        self._method = method
        self._means = deque(maxlen=samples)
        self._squares = deque(maxlen=samples)
        self._variances = deque(maxlen=samples)

    def clear(self):
        """Forget the predictions (a gap, a missing sensor or a new tare)."""
        self._means.clear()
        self._squares.clear()
        self._variances.clear()

    def push(self, mean, std):
        """Add one prediction (mean, std in the state's unit); return the aggregate."""
        if self._method == 'none':
            return mean, std
        self._means.append(mean)
        self._squares.append(mean * mean)
        self._variances.append(std * std)
        count = len(self._means)
        centre = sum(self._means) / count
        # Sums over deques of floats run in C; this is on the per-frame path.
        spread = max(sum(self._squares) / count - centre * centre, 0.0)
        value = statistics.median(self._means) if self._method == 'median' else centre
        return value, math.sqrt(sum(self._variances) / count + spread)


def _heads(bundle, states):
    """
    Return {name: model} of every forest the estimator evaluates, in evaluation order.

    A plain bundle has one per state, named after it; a mixture one per expert and
    state (``<expert>/<state>``) and each distinct gate once (:data:`GATE_PREFIX` + the
    first state it serves).
    """
    if not bundle.is_mixture:
        return {state: bundle.models[state] for state in states}
    heads = {f'{expert}/{state}': model
             for expert, expert_bundle in bundle.experts.items()
             for state, model in expert_bundle.models.items() if state in states}
    gates = {}
    for state in states:
        gates.setdefault(id(bundle.models[state].gate), (state, bundle.models[state].gate))
    heads.update({GATE_PREFIX + state: gate for state, gate in gates.values()})
    return heads


def _usable_imu(accel_mps2, gyro_radps):
    """Return (accel, gyro) as arrays if the IMU sample is usable, else None."""
    if not accel_usable(accel_mps2):
        return None
    gyro = np.asarray(gyro_radps, dtype=float)
    return (np.asarray(accel_mps2, dtype=float), gyro) if np.isfinite(gyro).all() else None


class OnlineEstimator:
    """
    Estimate every state of a model bundle from one frame at a time.

    ``bundle`` is a loaded :class:`~lateral_line_estimator.estimation.bundle.ModelBundle`;
    ``states`` the states to estimate (default: all the bundle has); ``aggregation`` one
    of :data:`AGGREGATIONS` over the last ``aggregation_samples`` predictions.
    ``tare_samples`` and ``hydrostatic_compensation`` override the bundle's pretreatment
    (the tare length and the attitude correction do not change what the features mean);
    ``smoothing`` (a ``SmoothingSettings``) must equal the bundle's, because the forests
    were trained on that smoothing. ``range_margin`` widens each feature's training
    range by that fraction of its span before ``OUT_OF_RANGE`` is raised. With
    ``tare_at_start`` a tare starts with the first frame; otherwise estimates stay
    ``NOT_TARED`` until :meth:`request_tare`. A stamp more than
    ``max_gap_s`` (s) after the previous one (the stream stopped: a cable, a restarted
    driver) or before it (a new stream: a looped bag, a clock stepped back) restarts the
    feature windows and aggregation, counted in :attr:`gaps`; the tare is kept.

    Windows are time, not frame counts: a shorter gap that holds missing sample periods
    (lost or rejected frames: ``round(gap * rate_hz) - 1`` of them) is filled before
    pretreatment and features, each missing sample linearly interpolated between the
    frames on either side (pressures, and the IMU where both are usable). An IMU sample
    that is not usable (non-finite rate, acceleration zero, absurd or non-finite:
    ``pretreatment.accel_usable``) is withheld, counted in :attr:`imu_withheld`, and the
    last usable one is held in its place. Filled samples are counted in
    :attr:`filled_samples`; a state whose window (its features' window, at least the
    smoothing window) holds more than ``max_filled_fraction`` filled samples is flagged
    ``LOST_FRAMES``.

    A stream at a whole multiple of the bundle's rate (a board at 100 or 200 Hz for a
    50 Hz bundle) is averaged to the bundle's rate first, frame by frame as it comes
    (:class:`~lateral_line_estimator.estimation.decimation.FrameDecimator`): only the
    frame that closes each bundle period's block returns an estimate, the others None.
    """

    def __init__(self, bundle, states=None, aggregation=DEFAULTS.aggregation,
                 aggregation_samples=DEFAULTS.aggregation_samples, tare_samples=None,
                 hydrostatic_compensation=None, smoothing=None,
                 range_margin=DEFAULTS.range_margin, geometry=None, tare_at_start=True,
                 max_gap_s=DEFAULTS.max_gap_s, max_filled_fraction=MAX_FILLED_FRACTION):
        states = tuple(bundle.models) if states is None or len(states) == 0 else tuple(states)
        missing = [state for state in states if state not in bundle.models]
        if missing:
            raise ValueError(f'no model for state(s) {missing} in bundle {bundle.path}; it has '
                             f'{list(bundle.models)}')
        if aggregation not in AGGREGATIONS:
            raise ValueError(f'aggregation must be one of {list(AGGREGATIONS)}, '
                             f'got {aggregation!r}')
        if aggregation_samples < 1:
            raise ValueError(f'aggregation_samples must be >= 1, got {aggregation_samples}')
        if not range_margin >= 0:
            raise ValueError(f'range_margin must be >= 0, got {range_margin}')
        if not 0 <= max_filled_fraction <= 1:
            raise ValueError(f'max_filled_fraction must be in [0, 1], got {max_filled_fraction}')
        settings = bundle.pretreatment
        if smoothing is not None and smoothing != settings.smoothing:
            raise ValueError(f"smoothing {smoothing} conflicts with the bundle's "
                             f'{settings.smoothing}: the forests were trained on that one')
        overrides = {'tare_samples': tare_samples,
                     'hydrostatic_compensation': hydrostatic_compensation}
        settings = dataclasses.replace(
            settings, **{key: value for key, value in overrides.items() if value is not None})
        self.bundle = bundle
        self.settings = settings
        self.states = tuple(state for state in STATES if state in states)
        self.aggregation = aggregation
        self.aggregation_samples = int(aggregation_samples)
        #: Every forest evaluated per frame: {head name: model} (:func:`_heads`).
        self.heads = _heads(bundle, self.states)
        names = list(self.heads)
        # Per state, its gate and its head row in each of the gate's experts (a plain
        # bundle: no gate, its one model).
        self._gates = {state: getattr(bundle.models[state], 'gate', None)
                       for state in self.states}
        self._rows_of = {state: [names.index(f'{expert}/{state}') for expert in gate.experts]
                         if gate else [names.index(state)]
                         for state, gate in self._gates.items()}
        gate_rows = {id(self.heads[name]): row for row, name in enumerate(names)
                     if name.startswith(GATE_PREFIX)}
        self._gate_rows = {state: gate_rows[id(gate)]
                           for state, gate in self._gates.items() if gate}
        # Per gate row, its choice over time (the gate's hold times).
        self._holds = {row: ExpertHold(self.heads[names[row]].experts,
                                       self.heads[names[row]].hold_s)
                       for row in set(self._gate_rows.values())}
        #: Per state, the mixture expert whose estimate the last frame published (None: a
        #: plain bundle, or no choice made yet).
        self.experts = dict.fromkeys(self.states)
        heads = list(self.heads.values())
        self._pretreatment = StreamPretreatment(settings, geometry)
        # One feature stream for all heads: equal specs are computed once, and specs
        # that differ only by the IMU share their pressure features, which cost far more
        # than the forests.
        specs = list(dict.fromkeys(model.features for model in heads))
        self._features = StreamFeatures(specs, settings.rate_hz)
        self._spec_of = [specs.index(model.features) for model in heads]
        self._aggregators = {state: PredictionAggregator(aggregation, self.aggregation_samples)
                             for state in self.states}
        # The checks run on all heads' features at once, laid end to end: one numpy
        # call each per frame instead of several per head.
        sizes = [model.features.n_features for model in heads]
        self._starts = np.cumsum([0] + sizes[:-1])
        self._slices = [slice(start, start + size) for start, size in zip(self._starts, sizes)]
        #: Where each head's features sit in the vector given to the predictor.
        self.feature_slices = dict(zip(names, self._slices))
        self._no_features = [np.full(size, np.nan) for size in sizes]
        low, high = zip(*(feature_limits(model, range_margin) for model in heads))
        self._low, self._high = np.concatenate(low), np.concatenate(high)
        self._uses_sensor = np.zeros((len(heads), len(SENSORS)), dtype=bool)
        for row, model in enumerate(heads):
            self._uses_sensor[row, list(model.features.sensor_indices)] = True
        # Without the IMU the attitude correction is off, which every head's HPVs
        # need when it is on; otherwise only heads with IMU features need it.
        self._needs_imu = np.array([settings.hydrostatic_compensation or model.features.uses_imu
                                    for model in heads])
        #: The predictor: ``(inputs, needed=None) -> (means, stds)`` per head, ``inputs``
        #: every head's features laid end to end in :attr:`heads` order
        #: (:attr:`feature_slices`; NaN where a head has none, its output then ignored),
        #: ``needed`` the heads to evaluate, in one level loop (a mixture's gates and the
        #: experts that answered the last frame). The bench replaces it with scikit-learn's.
        self.predict = ForestSet({name: model.forest
                                  for name, model in self.heads.items()}).predict_vector
        self._gate_heads = None if not bundle.is_mixture else np.array(
            [name.startswith(GATE_PREFIX) for name in names])
        self._every_head = np.ones(len(names), dtype=bool)
        # The heads that answered the last frame: a mixture forms their features with the
        # gates', since the gates mostly choose the same experts again.
        self._answered = np.zeros(len(names), dtype=bool)
        # Per head, the calibration from tree spread to published std (bundle's manifest).
        self._std_scale = np.array([model.uncertainty.scale for model in heads])
        self._std_floor = np.array([model.uncertainty.floor for model in heads])
        self.max_gap_ns = int(max_gap_s * 1e9)
        #: Stream gaps (or jumps back) longer than ``max_gap_s`` seen so far.
        self.gaps = 0
        self._last_stamp_ns = None
        self._period_ns = 1e9 / settings.rate_hz
        #: Averages a faster stream's frames to the bundle's rate, before anything else.
        self.decimator = FrameDecimator(settings.rate_hz, max_gap_s)
        #: The stream's sample rate from its stamps, against the bundle's.
        self.sample_rate = SampleRateCheck(settings.rate_hz)
        # Per state: the samples its estimate rests on, and how many may be filled in.
        smoothing_samples = settings.smoothing.window_samples(settings.rate_hz)
        self._window_samples = np.array([
            max(model.features.window_samples(settings.rate_hz), smoothing_samples)
            for model in heads])
        self._allowed_filled = np.floor(max_filled_fraction * self._window_samples).tolist()
        self._filled = FilledCounts(self._window_samples)
        self._head_windows = list(zip(self._window_samples.tolist(), self._needs_imu.tolist(),
                                      self._allowed_filled))
        self._last_raw = None
        self._held_imu = None
        self._imu_outage = 0
        #: Samples filled in so far: lost frames and withheld IMU samples.
        self.filled_samples = 0
        #: IMU samples withheld as not usable (their place held by the last usable one).
        self.imu_withheld = 0
        # Every head's features of the last update end to end (None: none formed).
        self._last_joined = None
        if tare_at_start:
            self.request_tare()

    @property
    def last_features(self):
        """
        Return {head: features (k,)} each head was given in the last update.

        NaN where none were formed: warming up, or a mixture's expert neither chosen nor
        expected.
        """
        if self._last_joined is None:
            return dict(zip(self.heads, self._no_features))
        return {name: self._last_joined[where] for name, where in zip(self.heads, self._slices)}

    @property
    def tared(self):
        """Return True once a tare exists and none is being taken."""
        return self._pretreatment.tared

    @property
    def taring(self):
        """Return True while a tare is being taken."""
        return self._pretreatment.taring

    def request_tare(self):
        """
        Take a new tare over the next ``tare_samples`` frames; the water must be still.

        Estimates are flagged ``TARING`` until it is done; feature windows and
        aggregation restart, since their history refers to the old tare.
        """
        self._pretreatment.start_tare()
        self._restart_windows()

    def _restart_windows(self):
        self.sample_rate.reset()
        self._features.reset()
        self._filled.clear()
        self._last_raw = None
        for aggregator in self._aggregators.values():
            aggregator.clear()
        for hold in self._holds.values():
            hold.clear()

    def stream_lost(self, stamp_ns):
        """
        Return what to publish at ``stamp_ns`` (ns) while no frames arrive.

        Every state is invalid and flagged ``NO_FRAMES``, so a subscriber learns that
        the stream stopped rather than seeing the last estimate go stale silently. The
        next frame restarts the feature windows (it comes after a gap).
        """
        return EstimateSet(stamp_ns, dict.fromkeys(
            self.states, Estimate(math.nan, math.nan, EstimateFlag.NO_FRAMES)))

    def update(self, frame):
        """
        Take one :class:`SensorFrame` and return the :class:`EstimateSet` for its stamp.

        None for a frame of a faster stream that the next one is averaged with.
        """
        frame = self.decimator.push(frame)
        if frame is None:
            return None
        if self._last_stamp_ns is not None:
            gap_ns = frame.stamp_ns - self._last_stamp_ns
            # A jump back as long is a new stream (a looped bag, a stepped clock).
            if abs(gap_ns) > self.max_gap_ns:
                self.gaps += 1
                self._restart_windows()
            elif self._last_raw is not None:
                missing = round(gap_ns / self._period_ns) - 1
                self._fill(self._last_raw, frame, missing)
                self.sample_rate.push(frame.stamp_ns, 1 + max(missing, 0))
        if self._last_raw is None:  # the stream's first frame, or the first after a gap
            self.sample_rate.push(frame.stamp_ns)
        self._last_stamp_ns = frame.stamp_ns
        # The tare's last frame completes it and still returns nothing.
        taring = self.taring
        has_hpv, imu = self._step(frame.pressure_pa, frame.accel_mps2, frame.gyro_radps,
                                  lost=False)
        if not has_hpv:
            self._last_joined = None
            flag = EstimateFlag.TARING if taring else EstimateFlag.NOT_TARED
            return EstimateSet(frame.stamp_ns, dict.fromkeys(
                self.states, Estimate(math.nan, math.nan, flag)))
        return EstimateSet(frame.stamp_ns, self._estimates(frame, imu))

    def _fill(self, previous, frame, missing):
        """
        Push ``missing`` samples between ``previous`` (pressure, accel, gyro) and ``frame``.

        Each is the linear interpolation at its sample period; the IMU is interpolated
        when both ends are usable, else the earlier end is held.
        """
        pressure, accel, gyro = previous
        after = np.asarray(frame.pressure_pa, dtype=float)
        imu_after = _usable_imu(frame.accel_mps2, frame.gyro_radps)
        for k in range(1, missing + 1):
            weight = k / (missing + 1)
            if accel is not None and imu_after is not None:
                imu = (accel + weight * (imu_after[0] - accel),
                       gyro + weight * (imu_after[1] - gyro))
            else:
                imu = (accel, gyro)
            self._step(pressure + weight * (after - pressure), *imu, lost=True)

    def _step(self, pressure_pa, accel_mps2, gyro_radps, lost):
        """
        Push one sample through pretreatment into the feature windows; return (HPV, imu).

        ``HPV`` says whether the sample had one (False before the tare ends: nothing
        entered the windows); ``imu`` (6,) what the features got (None: no IMU).
        ``lost`` says the sample is filled in for a lost frame. A sample whose IMU is not
        usable gets the last usable one held in its place, for at most the attitude
        filter's ``outage_samples`` in a row, and counts as filled for the states that
        need the IMU.
        """
        pressure_pa = np.asarray(pressure_pa, dtype=float)
        own = _usable_imu(accel_mps2, gyro_radps)
        if own is not None:
            self._imu_outage = 0
            self._held_imu = own
        else:
            self.imu_withheld += not lost
            self._imu_outage += 1
            if self._imu_outage > self._pretreatment.attitude.outage_samples:
                self._held_imu = None
        accel, gyro = (None, None) if self._held_imu is None else self._held_imu
        filled = (LOST_SAMPLE if lost else IMU_HELD_SAMPLE if own is None and accel is not None
                  else 0)
        self.filled_samples += bool(filled)
        self._filled.append(filled)
        self._last_raw = (pressure_pa, accel, gyro)
        hpv = self._pretreatment.push(pressure_pa, accel)
        imu = None if accel is None else np.concatenate((accel, gyro))
        if hpv is not None:
            self._features.append(hpv, imu)
        return hpv is not None, imu

    def _too_many_filled(self):
        """Return per head whether its window holds more filled samples than allowed."""
        counts = self._filled.counts
        return np.array([counts(length)[needs_imu] > allowed
                         for length, needs_imu, allowed in self._head_windows])

    def _estimates(self, frame, imu):
        """Return {state: Estimate} of a frame from the feature windows and its IMU."""
        missing = (self._uses_sensor & np.isnan(frame.pressure_pa)).any(axis=1)
        if imu is None or (self.settings.hydrostatic_compensation
                           and not self._pretreatment.compensating):
            # No usable IMU sample, nor a recent one to hold: no attitude either.
            missing |= self._needs_imu
        lost = self._too_many_filled()
        # Non-finite features give NaN, unused. A mixture forms the features of its gates
        # and of the experts that answered the last frame and runs them together; only
        # when the gates chose another expert does it form and run that one too.
        if self._gate_heads is None:
            joined, flags = self._features_and_flags(self._every_head, missing, lost)
            choices = dict.fromkeys(self.states, (0, 0))
            means, tree_stds = self.predict(joined)
        else:
            formed = self._gate_heads | self._answered
            joined, flags = self._features_and_flags(formed, missing, lost)
            means, tree_stds = self.predict(joined, formed)
            decided = {}
            choices = {state: self._choose_expert(state, means, flags, decided,
                                                  frame.stamp_ns)
                       for state in self.states}
            needed = np.zeros(len(self.heads), dtype=bool)
            needed[[self._rows_of[state][expert] for state, (expert, _) in choices.items()]] = True
            turned = needed & ~formed
            if turned.any():
                joined, flags = self._features_and_flags(formed | needed, missing, lost)
                more_means, more_stds = self.predict(joined, turned)
                means = np.where(turned, more_means, means)
                tree_stds = np.where(turned, more_stds, tree_stds)
            self._answered = needed
        stds = np.sqrt(np.square(self._std_scale * tree_stds) + np.square(self._std_floor))
        means, stds, flags = means.tolist(), stds.tolist(), flags.tolist()
        # At a wrong rate the features and forests still run (the node's cost per frame
        # stays what it would be at that rate), but nothing they give is published.
        wrong_rate = _WRONG_RATE if self.sample_rate.wrong else 0
        estimates = {}
        for state in self.states:
            expert, gate_flag = choices[state]
            row = self._rows_of[state][expert]
            flag = (gate_flag or flags[row]) | wrong_rate
            if flag & _RESTARTS_AGGREGATION:
                self._aggregators[state].clear()
            if flag & _WITHOUT_VALUE:
                estimates[state] = Estimate(math.nan, math.nan, _flag(flag))
                continue
            value, spread = self._aggregators[state].push(means[row], stds[row])
            estimates[state] = Estimate(value, spread, _flag(flag))
        return estimates

    def _features_and_flags(self, heads, missing, lost):
        """
        Return (features of every head end to end, flag value per head) for this sample.

        Only the heads selected by the mask ``heads`` get features (the others NaN, and
        flagged ``WARMING_UP``, unused); ``missing`` and ``lost`` (per head) come from the
        frame. The features also become :attr:`last_features`.
        """
        used = heads.tolist()
        wanted = {spec for spec, use in zip(self._spec_of, used) if use}
        computed = self._features.features(wanted)
        vectors = [computed[spec] if use else None for spec, use in zip(self._spec_of, used)]
        joined = np.concatenate([self._no_features[row] if vector is None else vector
                                 for row, vector in enumerate(vectors)])
        missing = missing | ~np.logical_and.reduceat(np.isfinite(joined), self._starts)
        with np.errstate(invalid='ignore'):
            inside = np.logical_and.reduceat((joined >= self._low) & (joined <= self._high),
                                             self._starts)
        self._last_joined = joined
        flags = np.where([vector is None for vector in vectors], EstimateFlag.WARMING_UP.value,
                         np.where(missing, EstimateFlag.SENSOR_MISSING.value,
                                  np.where(lost, EstimateFlag.LOST_FRAMES.value,
                                           np.where(inside, 0, EstimateFlag.OUT_OF_RANGE.value))))
        return joined, flags

    def _choose_expert(self, state, means, flags, decided, stamp_ns):
        """
        Return (expert index, flag value the gate forces on the state or 0) for a frame.

        A mixture's gate picks one expert, through its :class:`ExpertHold`; while the
        gate warms up or its window holds too many filled samples the state waits with
        it, and when a sensor it reads is missing its fallback expert answers.
        ``decided`` keeps this frame's decision per gate row, so a gate shared by every
        state decides once.
        """
        gate, row = self._gates[state], self._gate_rows[state]
        if row not in decided:
            flag = int(flags[row])
            if flag & _GATE_WAITS:
                decided[row] = (0, flag)
            else:
                if flag & _SENSOR_MISSING:
                    chosen = gate.experts.index(gate.fallback)
                else:
                    chosen = self._holds[row].choose(gate.choose_one(means[row]), stamp_ns)
                decided[row] = (chosen, 0)
        chosen, flag = decided[row]
        self.experts[state] = None if flag else gate.experts[chosen]
        return chosen, flag
