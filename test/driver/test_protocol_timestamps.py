"""Receive-time smoothing with the MCU clock: jitter removed, drift followed, wrap handled."""

from hypothesis import given, settings, strategies as st
from lateral_line_estimator.driver.timestamps import ReceiveStamps, StampSmoother
import numpy as np


def simulate(smoother, count, period_us=20000, drift_ppm=0.0, start_us=0, seed=0,
             host_start_ns=1_700_000_000_000_000_000):
    """Return (true send times, stamps) of frames with 2-12 ms random latency."""
    rng = np.random.default_rng(seed)
    sends, stamps = [], []
    for k in range(count):
        true_ns = host_start_ns + int(k * period_us * 1000 * (1 + drift_ppm * 1e-6))
        latency = 2_000_000 + int(rng.exponential(3_000_000)) % 10_000_000
        mcu_us = (start_us + k * period_us) % (1 << 32)
        sends.append(true_ns)
        stamps.append(smoother.stamp(true_ns + latency, mcu_us))
    return np.array(sends), np.array(stamps)


def test_jitter_is_removed():
    sends, stamps = simulate(StampSmoother(), 500)
    error = stamps - sends
    # Raw receive times wander over 10 ms; smoothed stamps settle on the latency floor.
    assert np.ptp(error[50:]) < 0.5e6
    assert np.all(np.diff(stamps) > 0)


def test_follows_a_slower_mcu_clock_within_the_drift_bound():
    sends, stamps = simulate(StampSmoother(max_drift_ppm=100.0), 3000, drift_ppm=50.0)
    error = stamps - sends
    assert np.ptp(error[200:]) < 1e6


def test_unwraps_the_u32_microsecond_counter():
    start = (1 << 32) - 100 * 20000
    sends, stamps = simulate(StampSmoother(), 300, start_us=start)
    steps = np.diff(stamps)
    assert steps.min() > 0 and steps.max() < 40e6
    smoother = StampSmoother()
    simulate(smoother, 300, start_us=start)
    assert smoother.restarts == 0


def test_board_reset_and_host_clock_step_restart_the_estimate():
    smoother = StampSmoother(max_lag_s=0.5)
    first = smoother.stamp(10_000_000_000, 5_000_000)
    assert first == 10_000_000_000
    # MCU clock jumps back: board restarted.
    assert smoother.stamp(10_020_000_000, 100) == 10_020_000_000
    # Host clock steps forward by 2 s.
    smoother.stamp(10_040_000_000, 20100)
    assert smoother.stamp(12_060_000_000, 40100) == 12_060_000_000
    assert smoother.restarts == 2


def test_a_host_clock_stepped_back_is_followed_not_outrun():
    # NTP steps the host clock back by an hour. Kept increasing, the stamps would run
    # an hour ahead of it, 1 ns a frame apart.
    hour_ns = 3600 * 1_000_000_000
    for stamps in (StampSmoother(), ReceiveStamps()):
        receive_ns, mcu_us = 10 * hour_ns, 0
        for _ in range(100):
            receive_ns, mcu_us = receive_ns + 20_000_000, mcu_us + 20_000
            before = stamps.stamp(receive_ns, mcu_us)
        receive_ns -= hour_ns
        after = []
        for _ in range(100):
            receive_ns, mcu_us = receive_ns + 20_000_000, mcu_us + 20_000
            after.append(stamps.stamp(receive_ns, mcu_us))
        assert stamps.restarts == 1
        assert before - after[0] > hour_ns - 100_000_000
        assert all(stamp <= receive_ns for stamp in after)
        np.testing.assert_allclose(np.diff(after), 20_000_000, atol=1)
        # Frames of one read, sharing a receive time, still get distinct stamps.
        assert stamps.stamp(receive_ns, mcu_us) > after[-1]


def test_stamps_never_run_ahead_of_receive_time():
    smoother = StampSmoother()
    rng = np.random.default_rng(3)
    receive = 0
    for k in range(1000):
        receive = k * 20_000_000 + int(rng.integers(0, 8_000_000))
        assert smoother.stamp(receive, k * 20000) <= receive


@settings(max_examples=50, deadline=None, derandomize=True)
@given(latencies_ms=st.lists(st.floats(0.0, 50.0), min_size=2, max_size=200),
       start_us=st.integers(0, (1 << 32) - 1))
def test_stamps_increase_and_trail_their_receive_time(latencies_ms, start_us):
    smoother = StampSmoother()
    stamps = []
    receive = 0
    for k, latency_ms in enumerate(latencies_ms):
        # Frames arrive in order: a receive time never precedes the previous one.
        receive = max(receive, 5_000_000_000 + k * 20_000_000 + int(latency_ms * 1e6))
        stamps.append(smoother.stamp(receive, (start_us + 20000 * k) % (1 << 32)))
        assert stamps[-1] <= receive + k
    assert all(later > earlier for earlier, later in zip(stamps, stamps[1:]))
