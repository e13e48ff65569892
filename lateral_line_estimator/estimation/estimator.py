"""
The online estimator: one synchronised frame in, the current relative-state estimates out.

ROS-free, so the node, bag replay, offline evaluation and the bench share one code path.
Per frame: the bundle's pretreatment (tare, hydrostatic compensation from the IMU
attitude, causal Gaussian smoothing) -> each state's features from its bundle
:class:`~lateral_line_estimator.estimation.features.FeatureSpec` through ``StreamFeatures`` ->
all states' forests in one :meth:`ForestSet.predict_one` pass -> optional aggregation of
the last K per-sample predictions (median or mean) -> :class:`Estimate` per state with
its flags. Units are SI throughout: Pa in, each state's unit out (m, rad, Hz).
"""

from collections import deque
import dataclasses
from dataclasses import dataclass
import enum
import math
import statistics

from lateral_line_estimator.estimation.features import StreamFeatures
from lateral_line_estimator.estimation.forest import ForestSet
from lateral_line_estimator.estimation.frame_sync import SensorFrame
from lateral_line_estimator.estimation.pretreatment import StreamPretreatment
from lateral_line_estimator.estimation.settings import AGGREGATIONS, DEFAULTS
from lateral_line_estimator.layout import SENSORS, STATES
import numpy as np

__all__ = ['Estimate', 'EstimateFlag', 'EstimateSet', 'OnlineEstimator', 'PredictionAggregator',
           'SensorFrame']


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
    driver) restarts the feature windows and aggregation, counted in :attr:`gaps`.
    """

    def __init__(self, bundle, states=None, aggregation=DEFAULTS.aggregation,
                 aggregation_samples=DEFAULTS.aggregation_samples, tare_samples=None,
                 hydrostatic_compensation=None, smoothing=None,
                 range_margin=DEFAULTS.range_margin, geometry=None, tare_at_start=True,
                 max_gap_s=DEFAULTS.max_gap_s):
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
        self._models = {state: bundle.models[state] for state in self.states}
        self._pretreatment = StreamPretreatment(settings, geometry)
        # One feature stream for all states: equal specs are computed once, and specs
        # that differ only by the IMU share their pressure features, which cost far more
        # than the forests.
        specs = list(dict.fromkeys(model.features for model in self._models.values()))
        self._features = StreamFeatures(specs, settings.rate_hz)
        self._spec_of = [specs.index(model.features) for model in self._models.values()]
        self._aggregators = {state: PredictionAggregator(aggregation, self.aggregation_samples)
                             for state in self.states}
        # The checks run on all states' features at once, laid end to end: one numpy
        # call each per frame instead of several per state.
        sizes = [model.features.n_features for model in self._models.values()]
        self._starts = np.cumsum([0] + sizes[:-1])
        self._slices = [slice(start, start + size) for start, size in zip(self._starts, sizes)]
        #: Where each state's features sit in the vector given to the predictor.
        self.feature_slices = dict(zip(self.states, self._slices))
        self._no_features = [np.full(size, np.nan) for size in sizes]
        low, high = [], []
        for model in self._models.values():
            margin = range_margin * (model.feature_max - model.feature_min)
            low.append(model.feature_min - margin)
            high.append(model.feature_max + margin)
        self._low, self._high = np.concatenate(low), np.concatenate(high)
        self._uses_sensor = np.zeros((len(self.states), len(SENSORS)), dtype=bool)
        for row, model in enumerate(self._models.values()):
            self._uses_sensor[row, list(model.features.sensor_indices)] = True
        # Without the IMU the attitude correction is off, which every state's HPVs
        # need when it is on; otherwise only states with IMU features need it.
        self._needs_imu = np.array([settings.hydrostatic_compensation or model.features.uses_imu
                                    for model in self._models.values()])
        #: The predictor: every state's features laid end to end in :attr:`states` order
        #: (:attr:`feature_slices`; NaN where a state has none, its output then ignored)
        #: -> (means, stds) per state, as :meth:`ForestSet.predict_vector`. The bench
        #: replaces it with scikit-learn's.
        self.predict = ForestSet(
            {state: model.forest for state, model in self._models.items()}).predict_vector
        self.max_gap_ns = int(max_gap_s * 1e9)
        #: Stream gaps longer than ``max_gap_s`` seen so far.
        self.gaps = 0
        self._last_stamp_ns = None
        #: The features (k,) each state was given in the last update (NaN when none).
        self.last_features = dict(zip(self.states, self._no_features))
        if tare_at_start:
            self.request_tare()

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
        self._features.reset()
        for aggregator in self._aggregators.values():
            aggregator.clear()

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
        """Take one :class:`SensorFrame` and return the :class:`EstimateSet` for its stamp."""
        if (self._last_stamp_ns is not None
                and frame.stamp_ns - self._last_stamp_ns > self.max_gap_ns):
            self.gaps += 1
            self._restart_windows()
        self._last_stamp_ns = frame.stamp_ns
        imu_present = np.isfinite(frame.accel_mps2).all() and np.isfinite(frame.gyro_radps).all()
        # The tare's last frame completes it and still returns nothing.
        taring = self.taring
        hpv = self._pretreatment.push(frame.pressure_pa,
                                      frame.accel_mps2 if imu_present else None)
        if hpv is None:
            self.last_features = dict(zip(self.states, self._no_features))
            flag = EstimateFlag.TARING if taring else EstimateFlag.NOT_TARED
            return EstimateSet(frame.stamp_ns, dict.fromkeys(
                self.states, Estimate(math.nan, math.nan, flag)))
        imu = np.concatenate((frame.accel_mps2, frame.gyro_radps))
        computed = self._features.push(hpv, imu)
        vectors = [computed[spec] for spec in self._spec_of]
        joined = np.concatenate([self._no_features[row] if vector is None else vector
                                 for row, vector in enumerate(vectors)])
        missing = (self._uses_sensor & np.isnan(frame.pressure_pa)).any(axis=1)
        if not imu_present:
            missing |= self._needs_imu
        missing |= ~np.logical_and.reduceat(np.isfinite(joined), self._starts)
        with np.errstate(invalid='ignore'):
            inside = np.logical_and.reduceat((joined >= self._low) & (joined <= self._high),
                                             self._starts)
        self.last_features = {state: joined[where]
                              for state, where in zip(self.states, self._slices)}
        # One pass over every state's trees; non-finite features give NaN, unused.
        means, stds = self.predict(joined)
        estimates = {}
        for row, state in enumerate(self.states):
            if vectors[row] is None:
                estimates[state] = Estimate(math.nan, math.nan, EstimateFlag.WARMING_UP)
            elif missing[row]:
                self._aggregators[state].clear()
                estimates[state] = Estimate(math.nan, math.nan, EstimateFlag.SENSOR_MISSING)
            else:
                value, spread = self._aggregators[state].push(float(means[row]),
                                                              float(stds[row]))
                flag = EstimateFlag.NONE if inside[row] else EstimateFlag.OUT_OF_RANGE
                estimates[state] = Estimate(value, spread, flag)
        return EstimateSet(frame.stamp_ns, estimates)
