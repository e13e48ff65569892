"""Feature sets: spec round trip, streamed == batch, and the window features' meaning."""

from lateral_line_estimator.estimation.features import (DEFAULT_WINDOW_S, FEATURE_SETS,
                                                        features_from_recording, FeatureSpec,
                                                        StreamFeatures)
from lateral_line_estimator.layout import SENSORS
import numpy as np
import pytest

RATE_HZ = 50.0


def wake_like(count=220, frequency_hz=0.8, amplitude_pa=6.0, seed=1):
    """Smoothed-HPV-like (count, 9) Pa: offsets, a travelling sine, noise; IMU (count, 6)."""
    rng = np.random.default_rng(seed)
    time_s = np.arange(count) / RATE_HZ
    lag = np.linspace(0.0, 1.2, 9)
    hpv = np.arange(9.0) + amplitude_pa * np.sin(2 * np.pi * frequency_hz * time_s[:, None]
                                                 - lag)
    hpv += rng.normal(0.0, 0.3, hpv.shape)
    roll = 0.3
    imu = np.column_stack([np.zeros(count), np.full(count, 9.81 * np.sin(roll)),
                           np.full(count, 9.81 * np.cos(roll)), np.zeros((count, 2)),
                           np.full(count, 0.05)]) + rng.normal(0.0, 0.02, (count, 6))
    return hpv, imu


def streamed(specs, hpv, imu):
    """Return each spec's streamed features (T, k), NaN rows while it warms up."""
    stream = StreamFeatures(specs, RATE_HZ)
    rows = [stream.push(h, i) for h, i in zip(hpv, imu)]
    results = []
    for index, (spec, warmup) in enumerate(zip(specs, stream.warmup_samples)):
        column = [row[index] for row in rows]
        assert all(vector is None for vector in column[:warmup])
        assert all(vector is not None for vector in column[warmup:])
        results.append(np.array([np.full(spec.n_features, np.nan) if vector is None
                                 else vector for vector in column]))
    return results


@pytest.mark.parametrize('feature_set', FEATURE_SETS)
def test_streamed_features_equal_batch_features(feature_set):
    hpv, imu = wake_like()
    hpv[150:153, 1] = np.nan
    spec = FeatureSpec(feature_set, ('P0', 'PL1', 'PR1', 'PL3'))
    batch = features_from_recording(hpv, imu, spec, RATE_HZ)
    assert batch.shape == (len(hpv), spec.n_features)
    np.testing.assert_array_equal(streamed([spec], hpv, imu)[0], batch)
    warmup = spec.warmup_samples(RATE_HZ)
    assert np.isnan(batch[:warmup]).all()
    assert np.isfinite(batch[warmup:140]).all()


def test_one_stream_of_several_specs_equals_each_spec_in_batch():
    hpv, imu = wake_like()
    hpv[60, 4] = np.nan
    specs = [FeatureSpec('sample', ('PL2', 'P0')), FeatureSpec('window', SENSORS),
             FeatureSpec('window+imu', SENSORS), FeatureSpec('window', ('PR1', 'P0'), 1.0),
             FeatureSpec('window+imu', ('PR1', 'P0'), 1.0),
             FeatureSpec('pooled', ('PR1', 'P0'), 1.0)]
    # The stream is told the IMU is missing; the batch sees NaN readings there.
    missing_imu = range(100, 103)
    stream = StreamFeatures(specs, RATE_HZ)
    rows = [stream.push(h, None if t in missing_imu else i)
            for t, (h, i) in enumerate(zip(hpv, imu))]
    imu_nan = imu.copy()
    imu_nan[list(missing_imu)] = np.nan
    for index, spec in enumerate(specs):
        batch = features_from_recording(hpv, imu_nan, spec, RATE_HZ)
        warmup = stream.warmup_samples[index]
        got = np.array([row[index] for row in rows[warmup:]])
        np.testing.assert_array_equal(got, batch[warmup:])
    assert np.isnan(rows[110][2][-3:]).all() and np.isfinite(rows[205][2]).all()
    # After a reset every window fills again from scratch.
    stream.reset()
    again = [stream.push(h, i) for h, i in zip(hpv[:60], imu[:60])]
    assert again[48][3] is None and again[49][3] is not None and again[59][1] is None
    np.testing.assert_array_equal(
        again[49][3], features_from_recording(hpv[:60], imu[:60], specs[3], RATE_HZ)[49])


def test_features_asked_for_in_parts_or_skipped_equal_the_full_push():
    hpv, imu = wake_like()
    specs = [FeatureSpec('window+imu', SENSORS, 4.0), FeatureSpec('window', SENSORS, 4.0),
             FeatureSpec('window', ('PR1', 'P0'), 1.0), FeatureSpec('pooled', SENSORS, 2.0),
             FeatureSpec('sample', ('PL2',))]
    full, parts = StreamFeatures(specs, RATE_HZ), StreamFeatures(specs, RATE_HZ)
    for t, (h, i) in enumerate(zip(hpv, imu)):
        expected = full.push(h, i)
        parts.append(h, i)
        if t % 3 == 0:
            continue  # a sample nobody asks about, as a lost frame's filled one
        first = parts.features({0, 2})
        second = parts.features({1, 3, 4})
        assert [first[k] is None for k in (1, 3, 4)] == [True] * 3
        assert [second[k] is None for k in (0, 2)] == [True] * 2
        for k, vector in enumerate(expected):
            got = (first if k in (0, 2) else second)[k]
            if vector is None:
                assert got is None
            else:
                np.testing.assert_array_equal(got, vector)
    assert expected[0] is not None, 'the 4 s windows filled'


def test_spec_round_trip_and_validation():
    spec = FeatureSpec('window+imu', ('PL1', 'P0'), window_s=1.5)
    assert FeatureSpec.from_dict(spec.to_dict()) == spec
    assert spec.to_dict()['m_r'] == 2
    assert FeatureSpec('window', ('P0',)).window_s == DEFAULT_WINDOW_S
    assert FeatureSpec('sample', SENSORS).names == SENSORS
    for bad in ({'feature_set': 'spectrogram', 'sensors': ['P0']},
                {'feature_set': 'sample', 'sensors': ['P9']},
                {'feature_set': 'sample', 'sensors': ['P0', 'P0']},
                {'feature_set': 'sample', 'sensors': []},
                {'feature_set': 'sample', 'sensors': ['P0'], 'window_s': 2.0},
                {'feature_set': 'window', 'sensors': ['P0'], 'window_s': -1.0},
                {'feature_set': 'sample', 'sensors': ['P0', 'PL1'], 'm_r': 3}):
        with pytest.raises(ValueError):
            FeatureSpec.from_dict(bad)


def test_window_features_measure_the_wake_and_the_attitude():
    hpv, imu = wake_like(frequency_hz=0.7, amplitude_pa=6.0)
    spec = FeatureSpec('window+imu', ('P0', 'PL1', 'PR1'), window_s=2.0)
    row = dict(zip(spec.names, features_from_recording(hpv, imu, spec, RATE_HZ)[-1]))
    assert spec.names == ('P0_mean', 'PL1_mean', 'PR1_mean', 'P0_amp', 'PL1_amp', 'PR1_amp',
                          'freq', 'PL1-PR1_mean', 'PL1_phase', 'PR1_phase', 'roll', 'pitch',
                          'yaw_rate')
    assert row['freq'] == pytest.approx(0.7, abs=0.05)
    assert row['P0_amp'] == pytest.approx(6.0, rel=0.15)
    # PL1 lags P0 by 0.15 rad of wake phase, PR1 by 0.75 rad.
    assert row['PL1_phase'] == pytest.approx(0.15, abs=0.1)
    assert row['PR1_phase'] == pytest.approx(0.75, abs=0.1)
    assert row['roll'] == pytest.approx(0.3, abs=0.01)
    assert row['pitch'] == pytest.approx(0.0, abs=0.01)
    assert row['yaw_rate'] == pytest.approx(0.05, abs=0.01)
    faster = features_from_recording(*wake_like(frequency_hz=1.0), spec, RATE_HZ)[-1]
    assert faster[spec.names.index('freq')] == pytest.approx(1.0, abs=0.05)


def test_a_missing_sensor_spoils_only_the_specs_that_use_it():
    hpv, imu = wake_like(count=120)
    spoiled = hpv.copy()
    spoiled[100, SENSORS.index('PR4')] = np.nan
    spec = FeatureSpec('window', ('P0', 'PL2'), window_s=1.0)
    np.testing.assert_array_equal(features_from_recording(spoiled, imu, spec, RATE_HZ),
                                  features_from_recording(hpv, imu, spec, RATE_HZ))
    with_pr4 = FeatureSpec('window', ('P0', 'PR4'), window_s=1.0)
    row = features_from_recording(spoiled, imu, with_pr4, RATE_HZ)[-1]
    assert np.isnan(row[with_pr4.names.index('freq')]) and np.isfinite(row[0])


def test_window_features_without_imu_are_nan_only_for_the_imu():
    hpv, _ = wake_like(count=120)
    spec = FeatureSpec('window+imu', ('P0', 'PL2'), window_s=1.0)
    row = features_from_recording(hpv, None, spec, RATE_HZ)[-1]
    assert np.isnan(row[-3:]).all() and np.isfinite(row[:-3]).all()
    with pytest.raises(ValueError, match='hpv'):
        features_from_recording(hpv[:, :8], None, spec, RATE_HZ)


def test_pooled_features_are_region_means_and_rms():
    hpv, imu = wake_like()
    spec = FeatureSpec('pooled', ('PR2', 'P0', 'PL1', 'PR1'), window_s=2.0)
    assert spec.names == ('P0_mean', 'P0_rms', 'flank_mean', 'flank_rms')
    assert spec.label == 'pooled 2 s' and not spec.uses_imu
    features = features_from_recording(hpv, imu, spec, RATE_HZ)
    window = hpv[-100:]
    flanks = [SENSORS.index(name) for name in ('PL1', 'PR1', 'PR2')]
    np.testing.assert_allclose(features[-1], [
        window[:, 0].mean(), window[:, 0].std(), window[:, flanks].mean(),
        np.sqrt(window[:, flanks].var(axis=0).mean())], rtol=1e-9)
    # Without the nose only the flank region remains, and a NaN sensor spoils the vector.
    flank_only = FeatureSpec('pooled', ('PL1', 'PL2'), window_s=1.0)
    assert flank_only.names == ('flank_mean', 'flank_rms')
    hpv[-10, SENSORS.index('PL2')] = np.nan
    spoiled = features_from_recording(hpv, imu, flank_only, RATE_HZ)
    assert np.isnan(spoiled[-1]).all() and np.isfinite(spoiled[-11]).all()
