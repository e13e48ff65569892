"""A board at a whole multiple of the bundle's rate: its frames averaged to the bundle's."""

import dataclasses
import math

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.decimation import FrameDecimator, whole_multiple
from lateral_line_estimator.estimation.estimator import OnlineEstimator
from lateral_line_estimator.estimation.frame_sync import SensorFrame
from lateral_line_estimator.layout import NOMINAL
from lateral_line_estimator.offline.estimator_bench import simulated_frames
from lateral_line_estimator.sim import FlumeSimulator
from lateral_line_estimator.sim.schedule import Schedule
import numpy as np
import pytest
from support.estimator_data import frames_of, RATE_HZ, simulate

PERIOD_NS = round(1e9 / RATE_HZ)
GRAVITY = (0.0, 0.0, 9.81)


def frame(stamp_ns, pressure=101325.0, accel=GRAVITY, gyro=(0.0, 0.0, 0.0)):
    return SensorFrame(stamp_ns, np.full(9, pressure), np.array(accel), np.array(gyro))


def closing_stamps(decimator, stamps_ns):
    """Return the stamps of the frames that closed a block, in order."""
    return [out.stamp_ns for out in (decimator.push(frame(stamp)) for stamp in stamps_ns)
            if out is not None]


def primed(quarter_ns, max_gap_s=math.inf):
    """Return a decimator fed a stream at four times the rate, its last block closed at 0."""
    decimator = FrameDecimator(RATE_HZ, max_gap_s)
    assert closing_stamps(decimator, [k * quarter_ns for k in range(-12, 1)]) == \
        [-12 * quarter_ns, -8 * quarter_ns, -4 * quarter_ns, 0]
    return decimator


@pytest.mark.parametrize('ratio, multiple', [(1.0, 1), (1.04, 1), (2.0, 2), (1.97, 2), (4.0, 4),
                                             (1.2, 0), (1.5, 0), (2.4, 0), (0.8, 0), (0.4, 0)])
def test_whole_multiples_are_told_within_the_rate_tolerance(ratio, multiple):
    assert whole_multiple(ratio) == multiple


@pytest.mark.parametrize('multiple', [2, 3, 4, 5])
def test_a_whole_multiple_of_the_rate_closes_a_block_every_that_many_frames(multiple):
    decimator = FrameDecimator(RATE_HZ)
    interval = PERIOD_NS // multiple
    stamps = [k * interval for k in range(40 * multiple + 1)]
    closed = closing_stamps(decimator, stamps)
    assert np.diff(closed).tolist() == [multiple * interval] * 40
    assert decimator.merged_frames == 40 * (multiple - 1)


def test_the_bundles_rate_passes_frame_by_frame_with_jitter_and_unchanged():
    decimator = FrameDecimator(RATE_HZ)
    jitter = np.random.default_rng(3).uniform(-4e6, 4e6, 200).astype(np.int64)
    stamps = (np.arange(200) * PERIOD_NS + jitter).tolist()
    frames = [frame(stamp, 101325.0 + k) for k, stamp in enumerate(stamps)]
    assert all(decimator.push(one) is one for one in frames)
    assert decimator.merged_frames == 0


def test_frames_stamped_on_receipt_in_pairs_pass_frame_by_frame():
    # Raw receive stamps of a 50 Hz board whose frames are read two at a time.
    decimator = FrameDecimator(RATE_HZ)
    stamps = [pair * 2 * PERIOD_NS + second * 300_000 for pair in range(50)
              for second in (0, 1)]
    assert closing_stamps(decimator, stamps) == stamps


@pytest.mark.parametrize('rate_hz', [60.0, 75.0, 90.0, 120.0, 175.0])
def test_a_rate_that_is_no_whole_multiple_is_not_brought_to_the_bundles(rate_hz):
    decimator = FrameDecimator(RATE_HZ)
    closed = closing_stamps(decimator, [round(k * 1e9 / rate_hz) for k in range(600)])
    measured_hz = (len(closed) - 1) / ((closed[-1] - closed[0]) * 1e-9)
    assert abs(measured_hz / RATE_HZ - 1.0) > 0.05


def test_a_block_is_the_mean_of_its_frames_and_of_their_usable_imus():
    quarter = PERIOD_NS // 4
    decimator = primed(quarter)
    pressures = [101300.0, 101310.0, 101320.0, 101330.0]
    imus = [(GRAVITY, (0.1, 0.0, 0.0)), ((0.0, 0.0, 0.0), (9.0, 9.0, 9.0)),  # free fall
            (GRAVITY, (0.3, 0.0, 0.0)), ((math.nan,) * 3, (math.nan,) * 3)]
    outs = [decimator.push(frame(k * quarter, p, *imu))
            for k, (p, imu) in enumerate(zip(pressures, imus), 1)]
    assert outs[:3] == [None] * 3
    merged = outs[3]
    assert merged.stamp_ns == PERIOD_NS
    assert merged.pressure_pa.tolist() == [101315.0] * 9
    assert merged.gyro_radps.tolist() == pytest.approx([0.2, 0.0, 0.0])
    assert merged.accel_mps2.tolist() == list(GRAVITY)
    # A sensor missing in one frame of a block is missing in the block.
    missing = frame(PERIOD_NS + quarter, 101325.0)
    missing.pressure_pa[4] = math.nan
    decimator.push(missing)
    for k in range(2, 4):
        decimator.push(frame(PERIOD_NS + k * quarter))
    merged = decimator.push(frame(2 * PERIOD_NS))
    assert np.isnan(merged.pressure_pa[4]) and np.isfinite(np.delete(merged.pressure_pa, 4)).all()


def test_a_lost_frame_shortens_its_block_and_a_new_stream_drops_the_open_one():
    quarter = PERIOD_NS // 4
    decimator = primed(quarter, max_gap_s=0.5)
    stamps = [k * quarter for k in range(1, 14) if k != 8]  # the frame closing a block
    assert closing_stamps(decimator, stamps) == [4 * quarter, 9 * quarter, 13 * quarter]
    # Two frames of a block open, then the stamps jump back: the next frame stands alone.
    for stamp in (14 * quarter, 15 * quarter):
        assert decimator.push(frame(stamp, 90000.0)) is None
    restart = frame(0, 101325.0)
    assert decimator.push(restart) is restart
    # And forward by more than max_gap_s.
    decimator.push(frame(quarter, 90000.0))
    later = frame(quarter + 10**9)
    assert decimator.push(later) is later


def test_the_same_frames_at_twice_the_rate_give_the_same_estimates(small_bundle):
    bundle = load_bundle(small_bundle)
    frames = frames_of(simulate(NOMINAL.replace(f=0.7), 400, seed=11))
    # Each frame after the first sent twice, 10 ms apart: each block's mean is the frame
    # itself, exactly.
    half = PERIOD_NS // 2
    fast = frames[:1] + [copy for one in frames[1:] for copy in
                         (dataclasses.replace(one, stamp_ns=one.stamp_ns - half), one)]
    at_rate, estimator = OnlineEstimator(bundle), OnlineEstimator(bundle)
    expected = [at_rate.update(one) for one in frames]
    results = [estimator.update(one) for one in fast]
    assert results[1::2] == [None] * (len(frames) - 1)
    estimated = [result for result in results if result is not None]
    assert estimated == expected
    assert estimator.sample_rate.measured_hz == pytest.approx(RATE_HZ)
    assert estimator.decimator.merged_frames == len(frames) - 1
    assert at_rate.decimator.merged_frames == 0


def test_a_board_at_four_times_the_rate_estimates_what_one_at_the_rate_does(small_bundle):
    bundle = load_bundle(small_bundle)
    settings = bundle.pretreatment
    state = NOMINAL.replace(f=0.7)
    values = {}
    for rate_hz in (RATE_HZ, 4 * RATE_HZ):
        schedule = Schedule.steady(state, 12.0, lead_in_s=settings.tare_samples / RATE_HZ)
        recording = FlumeSimulator(rate_hz=rate_hz, seed=4).run(schedule)
        estimator = OnlineEstimator(bundle)
        results = [result for result in (estimator.update(one) for one in
                                         simulated_frames(recording, rate_hz))
                   if result is not None]
        multiple = round(rate_hz / RATE_HZ)
        assert len(results) == round(recording.time_s[-1] * rate_hz) // multiple + 1
        last = results[-100:]
        assert not any(estimate.flags for result in last
                       for estimate in result.estimates.values())
        values[rate_hz] = {name: np.median([result.estimates[name].value for result in last])
                           for name in estimator.states}
    assert values[4 * RATE_HZ]['f'] == pytest.approx(state.f, abs=0.05)
    assert values[4 * RATE_HZ]['alpha'] == pytest.approx(values[RATE_HZ]['alpha'], abs=0.05)
