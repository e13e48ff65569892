"""Frame assembly by exact stamp: complete, held, withheld, dropped and late messages."""

from lateral_line_estimator.estimation.frame_sync import FrameSynchronizer
from lateral_line_estimator.layout import SENSORS
import numpy as np
import pytest

PERIOD_NS = 20_000_000  # 50 Hz
ACCEL = (0.0, 0.0, 9.81)
GYRO = (0.0, 0.0, 0.1)


def pressures_of(step):
    """Distinct absolute pressures (Pa) for frame ``step``."""
    return 101325.0 + 10.0 * step + np.arange(len(SENSORS))


def feed(sync, step, now_s, skip=(), imu=True):
    """Send one frame's messages (minus the sensors in ``skip``); return the ready frames."""
    stamp = (step + 1) * PERIOD_NS
    ready = []
    for k, name in enumerate(SENSORS):
        if name not in skip:
            ready += sync.add_pressure(name, stamp, pressures_of(step)[k], now_s)
    if imu:
        ready += sync.add_imu(stamp, ACCEL, GYRO, now_s)
    return ready


def test_complete_frame_is_emitted_as_soon_as_its_last_message_arrives():
    sync = FrameSynchronizer(timeout_s=0.1)
    frames = feed(sync, 0, now_s=0.0)
    assert len(frames) == 1
    frame = frames[0]
    assert frame.stamp_ns == PERIOD_NS and frame.stamp_s == pytest.approx(0.02)
    np.testing.assert_array_equal(frame.pressure_pa, pressures_of(0))
    np.testing.assert_array_equal(frame.accel_mps2, ACCEL)
    np.testing.assert_array_equal(frame.gyro_radps, GYRO)
    assert sync.counts.complete == 1 and sync.counts.partial == 0
    assert sync.pending_frames == 0


def test_messages_of_interleaved_stamps_are_grouped_by_exact_stamp():
    sync = FrameSynchronizer()
    stamps = (PERIOD_NS, 2 * PERIOD_NS)
    ready = []
    for k, name in enumerate(SENSORS):
        for step, stamp in enumerate(stamps):
            ready += sync.add_pressure(name, stamp, pressures_of(step)[k], 0.0)
    for stamp in stamps:
        ready += sync.add_imu(stamp, ACCEL, GYRO, 0.0)
    assert [f.stamp_ns for f in ready] == list(stamps)
    for step, frame in enumerate(ready):
        np.testing.assert_array_equal(frame.pressure_pa, pressures_of(step))


def test_one_lost_message_is_held_from_the_last_value_when_superseded():
    sync = FrameSynchronizer(timeout_s=10.0, hold_frames=3)
    feed(sync, 0, 0.0)
    assert feed(sync, 1, 0.02, skip=('PL2',)) == []  # waits: PL2 may still come
    frames = feed(sync, 2, 0.04)  # newer PL2 arrived: the old one is lost
    assert [f.stamp_ns for f in frames] == [2 * PERIOD_NS, 3 * PERIOD_NS]
    held = frames[0].pressure_pa
    k = SENSORS.index('PL2')
    assert held[k] == pressures_of(0)[k]
    assert np.isfinite(held).all()
    assert sync.counts.partial == 1 and sync.counts.complete == 2


def test_timeout_releases_a_frame_whose_message_never_comes():
    sync = FrameSynchronizer(timeout_s=0.1, hold_frames=3)
    feed(sync, 0, 0.0)
    assert feed(sync, 1, 1.0, skip=('PR4',)) == []
    assert sync.poll(1.05) == []
    frames = sync.poll(1.1)
    assert len(frames) == 1 and np.isfinite(frames[0].pressure_pa).all()


def test_a_withheld_sensor_reads_nan_after_the_hold_and_frames_stop_waiting_for_it():
    hold = 3
    sync = FrameSynchronizer(timeout_s=0.1, hold_frames=hold)
    feed(sync, 0, 0.0)
    k = SENSORS.index('P0')
    values = []
    now = 0.0
    for step in range(1, 10):
        now += 0.02
        frames = feed(sync, step, now, skip=('P0',))
        frames += sync.poll(now + 0.2)
        values += [f.pressure_pa[k] for f in frames]
    assert values[:hold] == [pressures_of(0)[k]] * hold
    assert np.isnan(values[hold:]).all() and len(values) == 9
    assert sync.withheld_sensors == ('P0',)
    # Withheld: the frame is out as soon as the other messages are in, no timeout.
    frames = feed(sync, 10, now + 1.0, skip=('P0',))
    assert len(frames) == 1 and np.isnan(frames[0].pressure_pa[k])
    others = np.delete(frames[0].pressure_pa, k)
    np.testing.assert_array_equal(others, np.delete(pressures_of(10), k))
    # It comes back: finite again, no longer withheld.
    frames = feed(sync, 11, now + 1.02)
    assert len(frames) == 1 and np.isfinite(frames[0].pressure_pa).all()
    assert sync.withheld_sensors == ()


def test_lost_imu_is_held_then_reads_nan_and_frames_without_pressure_are_dropped():
    sync = FrameSynchronizer(timeout_s=0.1, hold_frames=2)
    frames = feed(sync, 0, 0.0, imu=False) + sync.poll(0.5)
    assert np.isnan(frames[0].accel_mps2).all()  # no IMU reading to hold yet
    feed(sync, 1, 1.0)
    emitted = []
    for step in range(2, 6):
        emitted += feed(sync, step, 2.0 * step, imu=False) + sync.poll(2.0 * step + 0.5)
    assert len(emitted) == 4
    for frame in emitted[:2]:
        np.testing.assert_array_equal(frame.accel_mps2, ACCEL)
        np.testing.assert_array_equal(frame.gyro_radps, GYRO)
    for frame in emitted[2:]:
        assert np.isnan(frame.accel_mps2).all() and np.isnan(frame.gyro_radps).all()
        np.testing.assert_array_equal(frame.pressure_pa, pressures_of(5 if frame is emitted[3]
                                                                      else 4))
    assert sync.counts.partial == 5 and sync.counts.complete == 1
    # Withheld IMU: frames no longer wait for it.
    assert len(feed(sync, 6, 19.0, imu=False)) == 1
    sync.add_imu(8 * PERIOD_NS, ACCEL, GYRO, 20.0)
    assert sync.poll(21.0) == [] and sync.counts.dropped == 1


def test_late_messages_are_counted_and_ignored():
    sync = FrameSynchronizer(timeout_s=0.1)
    feed(sync, 0, 0.0)
    feed(sync, 1, 0.02)
    assert sync.add_pressure('P0', PERIOD_NS, 1.0, 0.05) == []
    assert sync.counts.late_messages == 1 and sync.pending_frames == 0


def test_invalid_settings_are_refused():
    with pytest.raises(ValueError, match='timeout_s'):
        FrameSynchronizer(timeout_s=0.0)
    with pytest.raises(ValueError, match='hold_frames'):
        FrameSynchronizer(hold_frames=-1)
