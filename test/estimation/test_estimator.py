"""The ROS-free online estimator: parity, equality with scikit-learn, flags, accuracy."""

import dataclasses
import math

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.estimator import (EstimateFlag, OnlineEstimator,
                                                         PredictionAggregator, SensorFrame)
from lateral_line_estimator.estimation.pretreatment import SmoothingSettings
from lateral_line_estimator.estimation.settings import EstimatorSettings
from lateral_line_estimator.estimation.uncertainty import StdCalibration
from lateral_line_estimator.layout import NOMINAL, SENSORS
from lateral_line_estimator.offline.sklearn_forest import to_sklearn
import numpy as np
import pytest
from support.estimator_data import (frames_of, RATE_HZ, simulate, SPECS, TARE_SAMPLES,
                                    window_hpv_features)

DEG = math.pi / 180.0
WARMUP = {state: spec.warmup_samples(RATE_HZ) for state, spec in SPECS.items()}


@pytest.fixture(scope='module')
def bundle(small_bundle):
    return load_bundle(small_bundle)


@pytest.fixture(scope='module')
def recording():
    """Raw stream: still water for the tare, then 0.7 Hz tail beats with the flow on."""
    return simulate(NOMINAL.replace(f=0.7), 400, seed=11)


def run(estimator, frames):
    return [estimator.update(frame) for frame in frames]


def test_streamed_features_equal_the_offline_pipeline(bundle, recording):
    estimator = OnlineEstimator(bundle, aggregation='none')
    streamed = {state: [] for state in bundle.models}
    for frame in frames_of(recording):
        estimator.update(frame)
        for state in bundle.models:
            streamed[state].append(estimator.last_features[state])
    for state, spec in SPECS.items():
        offline = window_hpv_features(recording, spec)
        online = np.array(streamed[state])
        # Rows of the tare and of the feature warm-up have no features either way.
        usable = TARE_SAMPLES + WARMUP[state]
        assert np.isnan(online[:usable]).all()
        np.testing.assert_array_equal(online[usable:], offline[usable:])


def test_estimates_equal_scikit_learn_on_recorded_and_random_inputs(bundle, recording):
    rng = np.random.default_rng(5)
    noise = rng.normal(0.0, 15.0, recording.pressure_pa.shape)
    noise[:TARE_SAMPLES] = 0.0
    random_stream = dataclasses.replace(recording, pressure_pa=recording.pressure_pa + noise)
    for stream in (recording, random_stream):
        estimator = OnlineEstimator(bundle, aggregation='none', range_margin=np.inf)
        results = run(estimator, frames_of(stream))
        for state, spec in SPECS.items():
            features = window_hpv_features(stream, spec)
            rows = np.arange(TARE_SAMPLES + WARMUP[state], len(stream))
            forest = to_sklearn(bundle.models[state].forest)
            expected = forest.predict(features[rows])
            per_tree = np.stack([tree.predict(features[rows]) for tree in forest.estimators_])
            values = np.array([results[i].estimates[state].value for i in rows])
            stds = np.array([results[i].estimates[state].std for i in rows])
            assert np.max(np.abs(values - expected)) <= 1e-9
            np.testing.assert_allclose(stds, per_tree.std(axis=0), rtol=1e-9, atol=1e-12)


def test_published_std_is_the_bundles_calibration_of_the_tree_spread(bundle, recording):
    calibration = StdCalibration(scale=3.0, floor=0.02)
    calibrated = dataclasses.replace(bundle, models={
        state: dataclasses.replace(model, uncertainty=calibration)
        for state, model in bundle.models.items()})
    frames = frames_of(recording)
    raw = run(OnlineEstimator(bundle, aggregation='none'), frames)
    published = run(OnlineEstimator(calibrated, aggregation='none'), frames)
    rows = range(TARE_SAMPLES + max(WARMUP.values()), len(frames))
    for state in SPECS:
        tree_std = np.array([raw[i].estimates[state].std for i in rows])
        std = np.array([published[i].estimates[state].std for i in rows])
        assert np.isfinite(std).all()
        np.testing.assert_allclose(std, np.hypot(3.0 * tree_std, 0.02), rtol=1e-12)
        assert [raw[i].estimates[state].value for i in rows] == \
            [published[i].estimates[state].value for i in rows]


def test_tare_then_warm_up_flags(bundle, recording):
    frames = frames_of(recording)
    untared = OnlineEstimator(bundle, tare_at_start=False)
    assert all(e.flags == EstimateFlag.NOT_TARED
               for e in untared.update(frames[0]).estimates.values())
    estimator = OnlineEstimator(bundle)
    results = run(estimator, frames)
    for i in range(TARE_SAMPLES):
        assert all(e.flags == EstimateFlag.TARING and math.isnan(e.value)
                   for e in results[i].estimates.values())
    assert estimator.tared and not estimator.taring
    for state in bundle.models:
        first_valid = TARE_SAMPLES + WARMUP[state]
        flags = [results[i].estimates[state].flags for i in range(TARE_SAMPLES, first_valid)]
        assert flags == [EstimateFlag.WARMING_UP] * WARMUP[state]
        assert results[first_valid].estimates[state].valid
    # A new tare in still water: flagged for tare_samples frames, feature windows refilled.
    estimator.request_tare()
    again = run(estimator, frames[:TARE_SAMPLES] + frames[TARE_SAMPLES:][:WARMUP['f'] + 1])
    assert all(e.flags == EstimateFlag.TARING for s in again[:TARE_SAMPLES]
               for e in s.estimates.values())
    assert again[TARE_SAMPLES].estimates['alpha'].valid
    assert again[TARE_SAMPLES].estimates['f'].flags == EstimateFlag.WARMING_UP
    assert again[TARE_SAMPLES + WARMUP['f']].estimates['f'].valid


def with_pressure(frame, sensor, value=None, offset=0.0):
    pressure = frame.pressure_pa.copy()
    k = SENSORS.index(sensor)
    pressure[k] = pressure[k] + offset if value is None else value
    return dataclasses.replace(frame, pressure_pa=pressure)


def test_a_missing_sensor_flags_only_the_states_that_use_it(bundle, recording):
    frames = frames_of(recording)
    estimator = OnlineEstimator(bundle)
    run(estimator, frames[:300])
    # PL2 feeds alpha, not f.
    for frame in frames[300:320]:
        result = estimator.update(with_pressure(frame, 'PL2', value=np.nan))
        estimate = result.estimates['alpha']
        assert estimate.flags == EstimateFlag.SENSOR_MISSING
        assert math.isnan(estimate.value) and math.isnan(estimate.std)
        assert result.estimates['f'].valid and math.isfinite(result.estimates['f'].value)
    # Back: valid once the smoothing window no longer holds the NaN.
    window = bundle.pretreatment.smoothing.window_samples(RATE_HZ)
    results = run(estimator, frames[320:320 + window])
    assert results[window - 2].estimates['alpha'].flags == EstimateFlag.SENSOR_MISSING
    assert results[window - 1].estimates['alpha'].valid


def test_a_missing_imu_flags_every_state_while_the_attitude_correction_is_on(
        bundle, recording):
    frames = frames_of(recording)
    corrected = OnlineEstimator(bundle)
    # An outage up to attitude_tau_s is bridged by the last usable sample; beyond it
    # there is no attitude, and every state needs one.
    outage = corrected._pretreatment.attitude.outage_samples
    no_imu = [dataclasses.replace(f, accel_mps2=np.full(3, np.nan), gyro_radps=np.full(3, np.nan))
              for f in frames[300:300 + outage + 10]]
    run(corrected, frames[:300])
    results = run(corrected, no_imu)
    assert not any(e.flags & EstimateFlag.SENSOR_MISSING for r in results[:outage]
                   for e in r.estimates.values())
    assert all(e.flags == EstimateFlag.SENSOR_MISSING for r in results[outage:]
               for e in r.estimates.values())
    assert corrected.imu_withheld == len(no_imu)
    uncorrected = OnlineEstimator(bundle, hydrostatic_compensation=False)
    run(uncorrected, frames[:300])
    assert all(r.estimates['alpha'].valid for r in run(uncorrected, no_imu))


def test_features_beyond_the_training_range_are_flagged(bundle, recording):
    frames = frames_of(recording)
    estimator = OnlineEstimator(bundle)
    run(estimator, frames[:300])
    window = bundle.pretreatment.smoothing.window_samples(RATE_HZ)
    results = run(estimator, [with_pressure(f, 'PL2', offset=500.0)
                              for f in frames[300:300 + window]])
    last = results[-1].estimates
    assert last['alpha'].flags == EstimateFlag.OUT_OF_RANGE and not last['alpha'].valid
    assert math.isfinite(last['alpha'].value)  # kept for diagnostics
    assert last['f'].valid
    assert 'alpha' in results[-1].flagged() and 'f' not in results[-1].flagged()


@pytest.mark.parametrize('state, truth, tolerance', [
    ('alpha', 20 * DEG, 6 * DEG), ('alpha', -50 * DEG, 6 * DEG),
    ('f', 0.6, 0.05), ('f', 0.9, 0.05)])
def test_the_estimate_lands_near_the_truth(bundle, state, truth, tolerance):
    held = simulate(NOMINAL.replace(**{state: truth}), 500, seed=23)
    results = run(OnlineEstimator(bundle, aggregation='median', aggregation_samples=50),
                  frames_of(held))
    tail = np.array([r.estimates[state].value for r in results[-200:]])
    assert np.all(np.isfinite(tail))
    assert abs(np.median(tail) - truth) < tolerance
    assert all(r.estimates[state].valid for r in results[-200:])


def test_median_aggregation_smooths_the_wake_ripple(bundle, recording):
    frames = frames_of(recording)
    ripple = {}
    for aggregation in ('none', 'median', 'mean'):
        results = run(OnlineEstimator(bundle, aggregation=aggregation, aggregation_samples=50),
                      frames)
        alpha = np.array([r.estimates['alpha'].value for r in results[-200:]])
        ripple[aggregation] = np.std(alpha)
        spread = np.array([r.estimates['alpha'].std for r in results[-200:]])
        assert np.all(spread > 0)
    assert ripple['median'] < 0.7 * ripple['none']
    assert ripple['mean'] < 0.7 * ripple['none']


def test_settings_that_would_change_the_features_are_refused(bundle):
    with pytest.raises(ValueError, match='conflicts with the bundle'):
        OnlineEstimator(bundle, smoothing=SmoothingSettings(sigma_s=0.1))
    same = OnlineEstimator(bundle, smoothing=bundle.pretreatment.smoothing, tare_samples=20,
                           hydrostatic_compensation=False)
    assert same.settings.tare_samples == 20 and not same.settings.hydrostatic_compensation
    with pytest.raises(ValueError, match='no model for state'):
        OnlineEstimator(bundle, states=('gamma',))
    with pytest.raises(ValueError, match='aggregation must be one of'):
        OnlineEstimator(bundle, aggregation='mode')
    only = OnlineEstimator(bundle, states=('alpha',))
    frame = SensorFrame(1, np.full(9, 1e5), np.array([0, 0, 9.8]), np.zeros(3))
    assert list(only.update(frame).estimates) == ['alpha']


def test_the_aggregate_spread_is_that_of_the_mixture_of_the_last_k_predictions():
    mean = PredictionAggregator('mean', 3)
    median = PredictionAggregator('median', 3)
    for value in (5.0, 1.0, 2.0, 10.0):
        aggregate, spread = mean.push(value, 0.1)
        middle, _ = median.push(value, 0.1)
    assert aggregate == pytest.approx(13.0 / 3) and middle == 2.0
    assert spread == pytest.approx(math.sqrt(0.01 + np.var([1.0, 2.0, 10.0])))
    assert PredictionAggregator('none', 3).push(4.0, 0.5) == (4.0, 0.5)
    mean.clear()
    assert mean.push(7.0, 0.2) == (7.0, pytest.approx(0.2))


def test_a_gap_in_the_stream_restarts_the_feature_windows(bundle, recording):
    frames = frames_of(recording)
    estimator = OnlineEstimator(bundle)
    run(estimator, frames[:300])
    later = [dataclasses.replace(f, stamp_ns=f.stamp_ns + 2_000_000_000) for f in frames[300:]]
    results = run(estimator, later[:WARMUP['f'] + 1])
    assert estimator.gaps == 1
    assert results[0].estimates['f'].flags == EstimateFlag.WARMING_UP
    assert results[0].estimates['alpha'].valid  # sample features need no window
    assert results[WARMUP['f']].estimates['f'].flags != EstimateFlag.WARMING_UP
    lost = estimator.stream_lost(123)
    assert lost.stamp_ns == 123 and set(lost.estimates) == set(estimator.states)
    assert all(e.flags == EstimateFlag.NO_FRAMES and not e.valid and math.isnan(e.value)
               for e in lost.estimates.values())


def test_stamps_that_jump_back_restart_the_windows_and_keep_the_tare(bundle, recording):
    # A looped bag: the recording again, from its first stamp.
    frames = frames_of(recording)
    estimator = OnlineEstimator(bundle)
    first = run(estimator, frames[:300])
    again = run(estimator, frames[:WARMUP['f'] + 1])
    assert estimator.gaps == 1 and estimator.tared and not estimator.taring
    assert first[0].estimates['f'].flags == EstimateFlag.TARING
    assert again[0].estimates['f'].flags == EstimateFlag.WARMING_UP
    assert again[WARMUP['f']].estimates['f'].flags != EstimateFlag.WARMING_UP
    # Stamps a few frames back (less than max_gap_s) are no new stream.
    run(estimator, frames[WARMUP['f'] - 5:WARMUP['f'] + 5])
    assert estimator.gaps == 1


def test_node_parameters_translate_to_estimator_options(bundle):
    defaults = EstimatorSettings.from_parameters({'tare_samples': 0, 'smoothing_sigma_s': 0.0,
                                                  'states': [], 'aggregation': 'mean'})
    assert defaults.estimator_options() == {
        'aggregation': 'mean', 'aggregation_samples': 25, 'hydrostatic_compensation': True,
        'range_margin': 0.5, 'max_gap_s': 0.5}
    settings = EstimatorSettings.from_parameters({
        'tare_samples': 30, 'smoothing_sigma_s': 0.04, 'smoothing_width_sigmas': 3.0,
        'states': ['alpha'], 'max_gap_s': 1.0, 'frame_id': 'ignored'})
    options = settings.estimator_options()
    assert options['tare_samples'] == 30 and options['states'] == ('alpha',)
    assert options['smoothing'] == SmoothingSettings(0.04, 3.0) and options['max_gap_s'] == 1.0
    with pytest.raises(ValueError, match='unknown estimator parameter'):
        EstimatorSettings.from_parameters({'aggregatoin': 'mean'})
    estimator = OnlineEstimator(bundle, **options)
    assert estimator.states == ('alpha',) and estimator.settings.tare_samples == 30


def test_states_with_equal_feature_specs_compute_their_features_once(
        bundle, recording, monkeypatch):
    from lateral_line_estimator.estimation import features
    twin = dataclasses.replace(bundle.models['f'], state='A', unit='rad')
    shared = dataclasses.replace(bundle, models={**bundle.models, 'A': twin})
    calls = []
    original = features.pressure_window_features
    monkeypatch.setattr(features, 'pressure_window_features',
                        lambda *args: calls.append(1) or original(*args))
    estimator = OnlineEstimator(shared)
    results = run(estimator, frames_of(recording))
    # One sinusoid fit per frame for f and A together.
    window_frames = len(recording) - TARE_SAMPLES - WARMUP['f']
    assert len(calls) == window_frames
    last = results[-1].estimates
    assert last['A'].value == last['f'].value and last['A'].valid
