"""The sample rate from the stamps: a board at another rate than the bundle's is flagged."""

import dataclasses
import math

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.estimator import EstimateFlag, OnlineEstimator
from lateral_line_estimator.estimation.sample_rate import SampleRateCheck
from lateral_line_estimator.layout import NOMINAL
import pytest
from support.estimator_data import frames_of, simulate

PERIOD_NS = 20_000_000


def push_frames(check, period_ns, count, start_ns=0, skip=()):
    """Push ``count`` frames ``period_ns`` apart, leaving out the indices in ``skip``."""
    last = None
    for index in range(count):
        if index in skip:
            continue
        stamp = start_ns + index * period_ns
        check.push(stamp, 1 if last is None else max(1, round((stamp - last) / PERIOD_NS)))
        last = stamp


@pytest.mark.parametrize('rate_hz, wrong', [(50.0, False), (49.0, False), (51.0, False),
                                            (47.0, True), (100.0, True), (200.0, True),
                                            (40.0, True), (60.0, True)])
def test_a_rate_more_than_five_percent_off_is_wrong(rate_hz, wrong):
    check = SampleRateCheck(50.0)
    push_frames(check, round(1e9 / rate_hz), 200)
    assert check.wrong == wrong
    assert check.measured_hz == pytest.approx(rate_hz, rel=1e-3)


def test_lost_frames_do_not_make_a_50_hz_stream_look_slow():
    check = SampleRateCheck(50.0)
    push_frames(check, PERIOD_NS, 300, skip={i for i in range(300) if i % 4 == 1})
    assert check.measured_hz == pytest.approx(50.0) and not check.wrong


def test_no_verdict_before_enough_samples_and_none_after_a_reset():
    check = SampleRateCheck(50.0, min_samples=25)
    push_frames(check, 10_000_000, 25)
    assert math.isnan(check.measured_hz) and not check.wrong
    push_frames(check, 10_000_000, 5, start_ns=250_000_000)
    assert check.wrong
    check.reset()
    assert math.isnan(check.measured_hz) and not check.wrong
    with pytest.raises(ValueError, match='rate_hz'):
        SampleRateCheck(0.0)


def test_the_estimator_flags_every_state_while_the_frames_come_at_another_rate(small_bundle):
    bundle = load_bundle(small_bundle)
    frames = frames_of(simulate(NOMINAL.replace(f=0.7), 400, seed=11))
    # 60 Hz: no whole multiple of the bundle's 50 Hz, which would be averaged to it.
    fast = [dataclasses.replace(frame, stamp_ns=frame.stamp_ns * 5 // 6) for frame in frames]
    estimator = OnlineEstimator(bundle)
    results = [estimator.update(frame) for frame in fast]
    assert estimator.sample_rate.measured_hz == pytest.approx(60.0)
    last = results[-1].estimates
    assert all(estimate.flags & EstimateFlag.WRONG_RATE and math.isnan(estimate.value)
               for estimate in last.values())
    # The same frames at the bundle's rate: never flagged.
    estimator = OnlineEstimator(bundle)
    assert not any(estimate.flags & EstimateFlag.WRONG_RATE
                   for frame in frames for estimate in estimator.update(frame).estimates.values())
