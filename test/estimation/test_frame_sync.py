"""Frame assembly by exact stamp: complete, held, withheld, dropped, late messages, restarts."""

from hypothesis import given, settings, strategies as st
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
    with pytest.raises(ValueError, match='max_gap_s'):
        FrameSynchronizer(max_gap_s=0.0)


def test_stamps_that_jump_back_past_max_gap_start_a_new_stream():
    # A looped bag: the same 60 frames twice. Without the restart the second pass would
    # be late from its first message to its last.
    sync = FrameSynchronizer(timeout_s=0.1, hold_frames=2, max_gap_s=0.5)
    first = [frame for step in range(60) for frame in feed(sync, step, 0.02 * step)]
    # The last frame of the first pass is still waiting for its PL1 when the bag restarts.
    feed(sync, 60, 1.25, skip=('PL1',))
    second = [frame for step in range(60) for frame in feed(sync, step, 1.3 + 0.02 * step)]
    assert len(first) == len(second) == 60
    assert [frame.stamp_ns for frame in second] == [frame.stamp_ns for frame in first]
    assert sync.counts.stream_restarts == 1 and sync.counts.late_messages == 0
    assert sync.counts.dropped == 1  # the frame that was waiting
    # A jump back shorter than max_gap_s is a late message, as before.
    assert feed(sync, 40, 2.6) == []
    assert sync.counts.late_messages == 10 and sync.counts.stream_restarts == 1


def test_a_new_stream_holds_nothing_from_the_old_one():
    sync = FrameSynchronizer(timeout_s=0.1, hold_frames=5, max_gap_s=0.5)
    for step in range(100, 110):
        assert len(sync.add_frame(*whole_frame(step), 0.0)) == 1
    frame, = sync.add_frame(*whole_frame(0, skip=('PR2',), imu=False), 0.1)
    # Within a stream PR2 and the IMU would be held from frame 109; across a restart
    # there is nothing of this stream to hold them from.
    assert np.isnan(frame.pressure_pa[SENSORS.index('PR2')])
    assert np.isnan(frame.accel_mps2).all() and sync.counts.stream_restarts == 1


def whole_frame(step, skip=(), imu=True):
    """Return one frame as ``add_frame`` takes it: NaN for the sensors in ``skip``."""
    pressure = pressures_of(step).copy()
    for k, name in enumerate(SENSORS):
        if name in skip:
            pressure[k] = np.nan
    return ((step + 1) * PERIOD_NS, pressure, ACCEL if imu else None, GYRO if imu else None)


#: A stream with every kind of gap: a short one (held), a long one (withheld, then back),
#: a lost IMU (held), a frame without any pressure (dropped). (A withheld IMU is the one
#: case where the two inputs part: see the next test.)
GAPS = {2: {'skip': ('PL2',)}, 5: {'skip': ('PR4',)}, 6: {'skip': ('PR4',)},
        7: {'skip': ('PR4',)}, 8: {'skip': ('PR4',), 'imu': False}, 11: {'skip': SENSORS}}


def test_whole_frames_give_the_same_frames_as_their_per_sensor_messages():
    by_sensor = FrameSynchronizer(timeout_s=0.1, hold_frames=2)
    whole = FrameSynchronizer(timeout_s=0.1, hold_frames=2)
    from_messages, from_frames = [], []
    for step in range(16):
        now_s = 0.02 * step
        gaps = GAPS.get(step, {})
        from_messages += feed(by_sensor, step, now_s, **gaps)
        # Per-sensor frames with a missing message wait for it: a later poll frees them.
        from_messages += by_sensor.poll(now_s + 0.2)
        frame = whole.add_frame(*whole_frame(step, **gaps), now_s)
        # A whole frame waits for nothing.
        assert whole.pending_frames == 0 and len(frame) == (0 if step == 11 else 1)
        from_frames += frame
    assert len(from_frames) == len(from_messages) == 15
    for mine, theirs in zip(from_frames, from_messages):
        assert mine.stamp_ns == theirs.stamp_ns
        for name in ('pressure_pa', 'accel_mps2', 'gyro_radps'):
            np.testing.assert_array_equal(getattr(mine, name), getattr(theirs, name))
    assert whole.counts == by_sensor.counts
    assert whole.counts.dropped == 1
    # What the hold did: PL2 held at step 2, PR4 held twice, then NaN until it is back.
    assert from_frames[2].pressure_pa[2] == pressures_of(1)[2]
    assert np.isnan(from_frames[7].pressure_pa[-1]) and np.isnan(from_frames[8].pressure_pa[-1])
    assert from_frames[9].pressure_pa[-1] == pressures_of(9)[-1]
    np.testing.assert_array_equal(from_frames[8].accel_mps2, ACCEL)  # held


def test_a_withheld_imu_comes_back_with_the_first_whole_frame_that_has_it():
    sync = FrameSynchronizer(hold_frames=2)
    frames = [sync.add_frame(*whole_frame(step, imu=not 1 <= step <= 4), 0.02 * step)[0]
              for step in range(7)]
    assert [bool(np.isnan(frame.accel_mps2).any()) for frame in frames] == [
        False, False, False, True, True, False, False]
    # The per-sensor input cannot always tell: once the IMU is withheld a frame no longer
    # waits for it, and when its message comes after the nine pressures (the driver's
    # order) the frame has gone and the message is late.
    by_sensor = FrameSynchronizer(timeout_s=0.1, hold_frames=2)
    for step in range(5):
        feed(by_sensor, step, 0.02 * step, imu=not 1 <= step <= 4)
        by_sensor.poll(0.02 * step + 0.2)
    late = by_sensor.counts.late_messages
    assert np.isnan(feed(by_sensor, 5, 0.1)[0].accel_mps2).all()
    assert by_sensor.counts.late_messages == late + 1


def test_a_late_or_repeated_whole_frame_is_counted_and_ignored():
    sync = FrameSynchronizer()
    assert len(sync.add_frame(*whole_frame(3), 0.0)) == 1
    assert sync.add_frame(*whole_frame(3), 0.01) == []
    assert sync.add_frame(*whole_frame(1), 0.02) == []
    assert sync.counts.late_messages == 2 and sync.counts.complete == 1


#: One message: (source: a sensor index or 'imu', stamp in frame periods, receive time
#: step in ms). Stamps jump back and forth, within max_gap_s (late) and beyond (restart).
MESSAGES = st.lists(st.tuples(st.sampled_from([*range(len(SENSORS)), 'imu', 'frame']),
                              st.integers(0, 80), st.integers(0, 60)), max_size=120)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(messages=MESSAGES)
def test_any_message_order_gives_frames_in_stamp_order_within_each_stream(messages):
    sync = FrameSynchronizer(timeout_s=0.1, hold_frames=2, max_gap_s=0.5)
    emitted, now_s = [], 0.0
    for source, step, receive_ms in messages:
        now_s += receive_ms * 1e-3
        restarts = sync.counts.stream_restarts
        stamp = step * PERIOD_NS
        if source == 'frame':
            ready = sync.add_frame(*whole_frame(step - 1), now_s)
        elif source == 'imu':
            ready = sync.add_imu(stamp, ACCEL, GYRO, now_s)
        else:
            ready = sync.add_pressure(SENSORS[source], stamp, pressures_of(step)[source], now_s)
        if sync.counts.stream_restarts != restarts:
            emitted.append(None)  # a new stream begins
        emitted += [frame.stamp_ns for frame in ready]
    emitted += [frame.stamp_ns for frame in sync.poll(now_s + 1.0)]
    streams, current = [], []
    for stamp in emitted:
        if stamp is None:
            streams.append(current)
            current = []
        else:
            current.append(stamp)
    streams.append(current)
    for stream in streams:
        assert stream == sorted(set(stream))  # each stamp once, oldest first
    counts = sync.counts
    assert counts.complete + counts.partial == sum(len(stream) for stream in streams)
    assert sync.pending_frames == 0
