"""Bad IMU samples and lost frames: withheld, filled in by time, counted, flagged (issue 19)."""

import dataclasses
import math

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.estimator import (EstimateFlag, FilledCounts,
                                                         IMU_HELD_SAMPLE, LOST_SAMPLE,
                                                         OnlineEstimator)
from lateral_line_estimator.estimation.pretreatment import (AttitudeFilter, pretreat_recording,
                                                            StreamPretreatment)
from lateral_line_estimator.layout import NOMINAL
import numpy as np
import pytest
from support.estimator_data import frames_of, SETTINGS, simulate, TARE_SAMPLES

BAD_ACCEL = ((0.0, 0.0, 0.0), (1e308, 0.0, 0.0), (np.nan, 0.0, 9.8), (30.0, 30.0, 30.0))


@pytest.fixture(scope='module')
def bundle(small_bundle):
    return load_bundle(small_bundle)


@pytest.fixture(scope='module')
def recording():
    return simulate(NOMINAL.replace(f=0.7), 600, seed=21)


def run(estimator, frames):
    return [estimator.update(frame) for frame in frames]


def test_attitude_filter_withholds_bad_samples_and_restarts_after_an_outage():
    attitude = AttitudeFilter(SETTINGS)
    level = attitude.push((0.0, 0.0, 9.81))
    for accel in BAD_ACCEL:
        held = attitude.push(accel)
        assert held is not None and np.isfinite(held).all()
        np.testing.assert_array_equal(held, level)
    assert attitude.withheld == len(BAD_ACCEL)
    for _ in range(attitude.outage_samples):
        attitude.push((0.0, 0.0, 0.0))
    assert attitude.push(None) is None  # held too long: no attitude
    tilted = attitude.push((0.0, 9.81, 0.0))
    np.testing.assert_array_equal(tilted, (0.0, 1.0, 0.0))  # restarted, not blended
    attitude.reset()
    np.testing.assert_array_equal(attitude.push((0.0, 0.0, 9.81)), (0.0, 0.0, 1.0))


def test_stream_and_batch_pretreatment_agree_with_bad_imu_samples(recording):
    accel = recording.accel_mps2.copy()
    accel[TARE_SAMPLES + 20] = 0.0
    accel[TARE_SAMPLES + 100:TARE_SAMPLES + 140] = np.nan  # an outage beyond tau
    accel[10] = 0.0                                          # inside the tare
    batch = pretreat_recording(recording.pressure_pa, accel, SETTINGS)
    stream = StreamPretreatment(SETTINGS)
    stream.start_tare()
    streamed = [stream.push(p, a) for p, a in zip(recording.pressure_pa, accel)]
    assert all(row is None for row in streamed[:TARE_SAMPLES])
    np.testing.assert_array_equal(np.array(streamed[TARE_SAMPLES:]), batch[TARE_SAMPLES:])
    assert np.isfinite(batch[TARE_SAMPLES:]).all()


@pytest.mark.parametrize('accel', BAD_ACCEL)
def test_one_bad_imu_frame_costs_at_most_one_frame_of_estimates(bundle, recording, accel):
    frames = frames_of(recording)
    bad = TARE_SAMPLES + 300
    frames[bad] = dataclasses.replace(frames[bad], accel_mps2=np.array(accel))
    estimator = OnlineEstimator(bundle)
    results = run(estimator, frames)
    assert estimator.imu_withheld == 1
    # The attitude is held across the one sample: no state loses its estimate.
    for result in results[bad:]:
        assert all(estimate.valid for estimate in result.estimates.values()), result.flagged()
    assert all(math.isfinite(e.value) for r in results[bad:] for e in r.estimates.values())


def test_a_tare_restarts_the_attitude(bundle, recording):
    frames = frames_of(recording)
    estimator = OnlineEstimator(bundle)
    run(estimator, frames[:TARE_SAMPLES + 100])
    estimator.request_tare()
    assert estimator._pretreatment.attitude.push(None) is None


def test_lost_frames_are_filled_by_their_stamps_and_estimates_stay_close(bundle):
    recording = simulate(NOMINAL.replace(f=0.7), 1000, seed=23)
    frames = frames_of(recording)
    rng = np.random.default_rng(3)
    kept = [frame for index, frame in enumerate(frames)
            if index < TARE_SAMPLES or rng.random() >= 0.2]
    clean, lossy = OnlineEstimator(bundle), OnlineEstimator(bundle)
    clean_f = [r.estimates['f'] for r in run(clean, frames)][-400:]
    lossy_f = [r.estimates['f'] for r in run(lossy, kept)][-300:]
    assert lossy.filled_samples == len(frames) - len(kept)
    valid = [e.value for e in lossy_f if e.valid]
    assert len(valid) > 150  # the small forests flag a third OUT_OF_RANGE, clean or not
    assert abs(np.median(valid) - np.median([e.value for e in clean_f if e.valid])) <= 0.01


def test_a_window_mostly_filled_in_is_flagged_lost_frames(bundle):
    recording = simulate(NOMINAL.replace(f=0.7), 600, seed=24)
    frames = frames_of(recording)
    # After the warm-up, keep one frame in three: two thirds of each window filled in.
    kept = frames[:TARE_SAMPLES + 200] + frames[TARE_SAMPLES + 200::3]
    estimator = OnlineEstimator(bundle)
    results = run(estimator, kept)
    assert results[TARE_SAMPLES + 150].estimates['f'].valid
    last = results[-1].estimates
    assert last['f'].flags == EstimateFlag.LOST_FRAMES and math.isnan(last['f'].value)
    assert last['alpha'].flags == EstimateFlag.LOST_FRAMES


def test_max_filled_fraction_is_checked(bundle):
    with pytest.raises(ValueError, match='max_filled_fraction'):
        OnlineEstimator(bundle, max_filled_fraction=1.5)


def test_filled_counts_equal_a_recount_of_the_last_samples():
    counts = FilledCounts([5, 50, 200, 50])
    assert counts.lengths == [5, 50, 200]
    rng = np.random.default_rng(4)
    codes = []
    sequence = rng.choice([0, 0, 0, IMU_HELD_SAMPLE, LOST_SAMPLE], size=600).tolist()
    for step, code in enumerate(sequence):
        if step == 400:
            counts.clear()
            codes = []
        counts.append(code)
        codes.append(code)
        for length in counts.lengths:
            window = codes[-length:]
            assert counts.counts(length) == (window.count(LOST_SAMPLE),
                                             sum(1 for value in window if value)), (step, length)
