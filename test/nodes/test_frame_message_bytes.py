"""
``lateral_line/frame`` as bytes: the driver's serialized frames, the estimator's reading.

The driver publishes :meth:`FrameMessage.serialized`, the estimator reads the taken
bytes with :func:`decode_serialized_frame`; both must agree with the message path
(:meth:`FrameMessage.fill`, rclpy's deserialisation and :func:`decode_frame`) on every
frame, and on every damaged message accept or refuse alike.
"""

import random

from builtin_interfaces.msg import Time
from lateral_line_estimator import frame_record
from lateral_line_estimator.frame_record import decode_frame, FrameError
from lateral_line_estimator.nodes import frame_message
from lateral_line_estimator.nodes.frame_message import decode_serialized_frame, FrameMessage
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField

#: Frame ids of every length modulo 4, and a namespaced one, since CDR aligns after them.
FRAME_IDS = ('', 'a', 'ab', 'abc', 'lateral_line/array', 'follower2/lateral_line/array')


def random_frame(rng):
    """Return the readings of one frame, some withheld, as FrameMessage takes them."""
    return ([rng.uniform(9.0e4, 1.1e5) for _ in range(9)], [rng.random() > 0.15 for _ in range(9)],
            tuple(rng.uniform(-20, 20) for _ in range(3)),
            tuple(rng.uniform(-5, 5) for _ in range(3)), rng.random() > 0.15)


def stamp_of(stamp_ns):
    return Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


def same(first, second):
    return (first.stamp_ns == second.stamp_ns
            and np.array_equal(first.pressure_pa, second.pressure_pa, equal_nan=True)
            and first.accel_mps2 == second.accel_mps2 and first.gyro_radps == second.gyro_radps)


def reference(data):
    """Return the message path's reading of ``data``, or the exception type it raises."""
    try:
        return decode_frame(deserialize_message(data, PointCloud2))
    except (RuntimeError, FrameError) as error:
        return type(error)


def test_the_record_datatypes_are_sensor_msgs_point_field_constants():
    # frame_record needs no ROS, so it writes them as numbers.
    assert (frame_record.FLOAT64, frame_record.UINT8) == (PointField.FLOAT64, PointField.UINT8)


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_serialized_frames_are_the_filled_messages_and_read_in_place(frame_id, monkeypatch):
    rng = random.Random(len(frame_id))
    frame = FrameMessage(frame_id)
    expected = []
    serialized = []
    for _ in range(200):
        stamp_ns = rng.randrange(0, 2**31 * 1_000_000_000)
        readings = random_frame(rng)
        message = frame.fill(stamp_of(stamp_ns), *readings)
        data = frame.serialized(stamp_ns, *readings)
        assert deserialize_message(data, PointCloud2) == message
        expected.append(decode_frame(message))
        serialized.append(data)
    # The middleware's own bytes are read without deserialising them.
    monkeypatch.setattr(frame_message, 'deserialize_message', None)
    for data, decoded in zip(serialized, expected):
        assert same(decode_serialized_frame(data), decoded)
    assert any(np.isnan(decoded.pressure_pa).any() for decoded in expected)
    assert any(decoded.accel_mps2 is None for decoded in expected)


def test_damaged_bytes_are_read_or_refused_as_the_message_path_does():
    rng = random.Random(7)
    outcomes = {'read': 0, 'refused': 0}
    for trial in range(3000):
        frame = FrameMessage(rng.choice(FRAME_IDS))
        data = bytearray(frame.serialized(rng.randrange(0, 10**18), *random_frame(rng)))
        where = rng.randrange(len(data))
        damage = trial % 3
        if damage == 0:
            data[where] = rng.randrange(256)
        elif damage == 1:
            del data[where:]
        else:
            data += bytes(rng.randrange(1, 6))  # padding some middlewares add
        data = bytes(data)
        expected = reference(data)
        if isinstance(expected, type):
            with pytest.raises(FrameError):
                decode_serialized_frame(data)
            outcomes['refused'] += 1
        else:
            assert same(decode_serialized_frame(data), expected), (trial, where)
            outcomes['read'] += 1
    assert outcomes['read'] > 1000 and outcomes['refused'] > 1000, outcomes


def test_other_layouts_and_non_finite_readings_are_refused_with_the_message_paths_reason():
    wrong = PointCloud2(height=1, width=1, point_step=8, row_step=8, data=bytes(8),
                        fields=[PointField(name='pressure', offset=0,
                                           datatype=PointField.FLOAT64, count=1)])
    with pytest.raises(FrameError) as from_message:
        decode_frame(wrong)
    with pytest.raises(FrameError) as from_bytes:
        decode_serialized_frame(serialize_message(wrong))
    assert str(from_bytes.value) == str(from_message.value)
    frame = FrameMessage('lateral_line/array')
    readings = ([101325.0] * 8 + [float('inf')], [True] * 9, (0.0, 0.0, 9.81), (0.0,) * 3, True)
    with pytest.raises(FrameError, match='non-finite valid reading'):
        decode_serialized_frame(frame.serialized(1, *readings))
    # The same value withheld is no error: it is written as 0 and read as NaN.
    decoded = decode_serialized_frame(frame.serialized(1, readings[0], [True] * 8 + [False],
                                                       *readings[2:]))
    assert np.isnan(decoded.pressure_pa[8])
    with pytest.raises(FrameError, match='undecodable lateral_line/frame message of 10 bytes'):
        decode_serialized_frame(bytes(10))
