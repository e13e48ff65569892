"""
Measurements of the estimator on simulated streams: update time and aggregation.

:func:`bench` times one full :meth:`OnlineEstimator.update` with the package's forest
evaluator and with scikit-learn's ``predict`` on forests rebuilt exactly from the
bundle's arrays (:func:`offline.sklearn_forest.to_sklearn`), and reports their
agreement, the load time and the resident memory; :func:`aggregation_study` measures
each aggregation's error and step delay. ``lateral-line bench`` prints both;
:func:`simulated_frames` is the estimator's input made from a simulator recording.
"""

import math
import statistics
import time

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.estimator import (OnlineEstimator, PredictionAggregator,
                                                         SensorFrame)
from lateral_line_estimator.layout import NOMINAL, STATE_SPECS, STATES
from lateral_line_estimator.offline.sklearn_forest import to_sklearn
from lateral_line_estimator.sim import FlumeSimulator
from lateral_line_estimator.sim.schedule import Schedule, Segment
import numpy as np

#: The six figures of ``--json``, in order.
JSON_KEYS = ('sklearn_update_ms', 'update_ms', 'speedup', 'max_abs_diff', 'load_s', 'rss_mb')
#: Aggregation windows (samples) the study compares.
STUDY_WINDOWS = (10, 25, 50, 100)
SKLEARN_NOTE = ('scikit-learn forests rebuilt exactly from the bundle arrays with '
                'sklearn_forest.to_sklearn(); its path calls predict per state for the mean only '
                '(no tree spread), which favours it')


def simulated_frames(recording, rate_hz):
    """Return a simulator Recording's rows as estimator frames (stamps in ns from 0)."""
    period_ns = int(round(1e9 / rate_hz))
    return [SensorFrame(i * period_ns, recording.pressure_pa[i], recording.accel_mps2[i],
                        recording.gyro_radps[i]) for i in range(len(recording))]


def simulated_stream(bundle, seconds, state=NOMINAL, seed=0, rate_hz=None):
    """
    Return frames: the tare's still water, then ``seconds`` s of ``state`` with flow.

    ``rate_hz`` the board's frame rate (None: the bundle's).
    """
    settings = bundle.pretreatment
    rate_hz = rate_hz or settings.rate_hz
    lead_in_s = settings.tare_samples / settings.rate_hz
    schedule = Schedule.steady(state, seconds, lead_in_s=lead_in_s)
    recording = FlumeSimulator(rate_hz=rate_hz, seed=seed).run(schedule)
    return simulated_frames(recording, rate_hz), recording


def warmup_frames(bundle):
    """Return the frames, at the bundle's rate, before it estimates every state (tare, windows)."""
    settings = bundle.pretreatment
    return settings.tare_samples + max(model.warmup_samples(settings.rate_hz)
                                       for model in bundle.models.values())


class SklearnPredictor:
    """The estimator's predictor through scikit-learn: ``predict`` per head, mean only."""

    def __init__(self, heads, feature_slices):
        self.slices = dict(feature_slices)
        self.forests = {name: to_sklearn(heads[name].forest) for name in self.slices}

    def __call__(self, inputs, needed=None):
        """
        Return (means, stds) per head: the forest's mean for finite features, else NaN.

        ``needed`` (heads,) bool limits the heads evaluated (None: all), as the
        estimator's own predictor does for a mixture's experts.
        """
        means = []
        for row, (name, columns) in enumerate(self.slices.items()):
            vector = inputs[columns]
            wanted = needed is None or needed[row]
            means.append(float(self.forests[name].predict(vector[None])[0])
                         if wanted and np.isfinite(vector).all() else math.nan)
        return np.array(means), np.full(len(means), math.nan)


class _Recorder:
    """Wraps a predictor and keeps the means it returned, for the difference."""

    def __init__(self, predict):
        self.predict, self.means = predict, []

    def __call__(self, inputs, needed=None):
        means, stds = self.predict(inputs, needed)
        self.means.append(np.array(means))
        return means, stds


def _time_updates(estimator, warmup, timed):
    for frame in warmup:
        estimator.update(frame)
    seconds = []
    for frame in timed:
        start = time.perf_counter()
        estimator.update(frame)
        seconds.append(time.perf_counter() - start)
    return 1e3 * statistics.median(seconds)


def bench(models_dir, updates=200, seed=0):
    """Return the bench figures (dict with :data:`JSON_KEYS`) and a description of the bundle."""
    import psutil
    start = time.perf_counter()
    bundle = load_bundle(models_dir)
    load_s = time.perf_counter() - start
    settings = bundle.pretreatment
    warmup_count = warmup_frames(bundle)
    frames, _ = simulated_stream(bundle, (warmup_count + updates) / settings.rate_hz + 1.0,
                                 seed=seed)
    warmup, timed = frames[:warmup_count], frames[warmup_count:warmup_count + updates]
    package = OnlineEstimator(bundle)
    package.predict = package_recorder = _Recorder(package.predict)
    update_ms = _time_updates(package, warmup, timed)
    rss_mb = psutil.Process().memory_info().rss / 2 ** 20
    reference = OnlineEstimator(bundle)
    reference.predict = _Recorder(SklearnPredictor(reference.heads, reference.feature_slices))
    sklearn_update_ms = _time_updates(reference, warmup, timed)
    ours, theirs = np.array(package_recorder.means), np.array(reference.predict.means)
    both = np.isfinite(ours) & np.isfinite(theirs)
    if not both.any() or not np.array_equal(np.isfinite(ours), np.isfinite(theirs)):
        raise ValueError('the two evaluators disagree on which predictions exist')
    figures = {
        'sklearn_update_ms': sklearn_update_ms,
        'update_ms': update_ms,
        'speedup': sklearn_update_ms / update_ms,
        'max_abs_diff': float(np.max(np.abs(ours[both] - theirs[both]))),
        'load_s': load_s,
        'rss_mb': rss_mb,
    }
    forests = [model.forest for model in package.heads.values()]
    description = (f'bundle {bundle.path}: {len(bundle.models)} states '
                   f'({" ".join(bundle.models)}), {len(forests)} forests, '
                   f'{sum(f.n_trees for f in forests)} trees, '
                   f'{sum(f.n_nodes for f in forests)} nodes'
                   f'{", trained on simulated data" if bundle.simulated else ""}; '
                   f'{updates} timed updates after {warmup_count} warm-up frames')
    return figures, description


def _state_values(state):
    """Return three values of the state's grid (quartiles), SI units."""
    grid = STATE_SPECS[state].grid
    return [grid[len(grid) // 4], grid[len(grid) // 2], grid[(3 * len(grid)) // 4]]


def aggregation_study(models_dir, seed=0, seconds=20.0):
    """
    Return rows {state, aggregation, samples, mae, delay_s} on simulated recordings.

    ``mae`` (state unit) over held values at the grid's quartiles, after the warm-up;
    ``delay_s`` how long after a step from the first to the third quartile the estimate
    takes to cross, for good, the middle between the per-sample estimates' levels before
    and after the step (so it measures the lag, also for a state estimated with a bias);
    inf if it never does, None if there is no valid estimate before or after the step.
    Seeds start at ``seed + 1000``, away from the dataset recordings'.
    """
    bundle = load_bundle(models_dir)
    rate_hz = bundle.pretreatment.rate_hz
    seed += 1000
    variants = [('none', 1)] + [(method, k) for method in ('median', 'mean')
                                for k in STUDY_WINDOWS]
    errors = {(state, *variant): [] for state in bundle.models for variant in variants}
    delays = {}
    skip = warmup_frames(bundle)
    for state in bundle.models:
        low, middle, high = _state_values(state)
        for index, value in enumerate((low, middle, high)):
            frames, recording = simulated_stream(
                bundle, seconds, NOMINAL.replace(**{state: value}), seed=seed + index)
            per_sample = _per_sample_predictions(bundle, state, frames)
            truth = recording.state[skip:, STATES.index(state)]
            for variant in variants:
                estimates = _aggregate(per_sample, *variant)[skip:]
                ok = np.isfinite(estimates)
                errors[(state, *variant)].append(np.abs(estimates[ok] - truth[ok]))
        lead_s = bundle.pretreatment.tare_samples / rate_hz
        schedule = Schedule((Segment(lead_s, NOMINAL.replace(**{state: low}), flow_on=False),
                             Segment(seconds / 2, NOMINAL.replace(**{state: low})),
                             Segment(seconds / 2, NOMINAL.replace(**{state: high}))))
        recording = FlumeSimulator(rate_hz=rate_hz, seed=seed + 10).run(schedule)
        per_sample = _per_sample_predictions(bundle, state,
                                             simulated_frames(recording, rate_hz))
        step = int(round((lead_s + seconds / 2) * rate_hz))
        settle = int(round(min(2.0, seconds / 4) * rate_hz))
        before, after = per_sample[step - settle:step, 0], per_sample[-settle:, 0]
        if not (np.isfinite(before).any() and np.isfinite(after).any()):
            # No valid estimate on one side of the step (e.g. flagged out of range).
            delays.update({(state, *variant): None for variant in variants})
            continue
        level_before, level_after = np.nanmedian(before), np.nanmedian(after)
        middle_level = (level_before + level_after) / 2
        rising = level_after > level_before
        for variant in variants:
            after = _aggregate(per_sample, *variant)[step:]
            crossed = after > middle_level if rising else after < middle_level
            stays = np.flatnonzero(~crossed)
            settled = 0 if stays.size == 0 else stays[-1] + 1
            delays[(state, *variant)] = settled / rate_hz if settled < len(after) else math.inf
    return [{'state': state, 'aggregation': method, 'samples': k,
             'mae': float(np.concatenate(errors[(state, method, k)]).mean()),
             'delay_s': delays[(state, method, k)]}
            for state in bundle.models for method, k in variants]


def _per_sample_predictions(bundle, state, frames):
    """Return (T, 2) per-sample (mean, std) of one state, NaN where none was valid."""
    estimator = OnlineEstimator(bundle, states=(state,), aggregation='none')
    rows = []
    for frame in frames:
        estimate = estimator.update(frame).estimates[state]
        rows.append((estimate.value, estimate.std) if estimate.valid else (math.nan, math.nan))
    return np.array(rows)


def _aggregate(per_sample, method, samples):
    """Return the aggregated values (T,) the estimator would publish."""
    aggregator = PredictionAggregator(method, samples)
    values = np.full(len(per_sample), math.nan)
    for t, (mean, std) in enumerate(per_sample):
        if math.isnan(mean):
            aggregator.clear()
        else:
            values[t] = aggregator.push(mean, std)[0]
    return values
