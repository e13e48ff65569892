"""
The ``lateral_line/frame`` record without ROS: its layout, its point bytes, its decoding.

The serial driver publishes each board frame whole on ``lateral_line/frame``: a
sensor_msgs/PointCloud2 used as one stamped record of named, typed fields
(docs/controllers.md says why no message of our own). Header stamp = the frame's stamp
(the one its per-sensor messages carry), frame id ``<frame_id_prefix>array``; one point
(width 1, height 1, little-endian) with four fields, in data order:

- ``pressure`` (float64, count 9): absolute pressures, Pa, in P0, PL1..PL4, PR1..PR4
  order (``layout.SENSORS``);
- ``accel`` (float64, count 3): specific force x, y, z, m/s^2, body axes;
- ``gyro`` (float64, count 3): angular rate x, y, z, rad/s, body axes;
- ``valid`` (uint8, count 10): the nine sensors in the same order, then the IMU: 1 when
  the reading is valid (what the per-sensor topics publish), 0 when the driver withholds
  it.

Four fields with counts rather than 25 scalar ones: every PointField is converted on
publish and on receive, and 25 of them made a publication cost 90 us instead of 16 us
here. A withheld reading's values read 0, so no NaN or inf reaches the topic; its
``valid`` entry says it is missing. :func:`decode_frame` gives the estimator's view
back: NaN for a missing pressure, None for a missing IMU.

The ROS nodes (``nodes/frame_message.py``) and the bag tools (``offline/bagio.py``,
through ``rosbags``) build and read the message around what is here, so a frame
recorded on the robot decodes the same way live and offline.
"""

import math
import struct
from typing import NamedTuple, Optional, Tuple

from lateral_line_estimator.layout import SENSORS
import numpy as np

#: The topic, relative like the driver's others (one namespace per robot).
FRAME_TOPIC = 'lateral_line/frame'
#: Leaf appended to the driver's ``frame_id_prefix`` for the frame's header frame id.
FRAME_ID_LEAF = 'array'
#: sensor_msgs/PointField datatypes of the record's fields.
FLOAT64 = 8
UINT8 = 2

_SENSORS = len(SENSORS)
#: (name, PointField datatype, struct code, count) of every field, in data order.
_LAYOUT = (('pressure', FLOAT64, 'd', _SENSORS),
           ('accel', FLOAT64, 'd', 3),
           ('gyro', FLOAT64, 'd', 3),
           ('valid', UINT8, 'B', _SENSORS + 1))
#: The point's bytes: every field, packed, little-endian.
RECORD = struct.Struct('<' + ''.join(f'{count}{code}' for _, _, code, count in _LAYOUT))


class FieldSpec(NamedTuple):
    """One PointField of the record: name, byte offset, datatype, count."""

    name: str
    offset: int
    datatype: int
    count: int


def _fields():
    fields, offset = [], 0
    for name, datatype, code, count in _LAYOUT:
        fields.append(FieldSpec(name, offset, datatype, count))
        offset += count * struct.calcsize(code)
    return tuple(fields)


#: The record's fields, in data order: what a PointCloud2 of the topic must carry.
FIELDS = _fields()


class FrameError(ValueError):
    """A message on the frame topic that is not a ``lateral_line/frame`` record."""


class DecodedFrame(NamedTuple):
    """
    One frame as the estimator consumes it (``FrameSynchronizer.add_frame``'s arguments).

    ``pressure_pa`` (9,) in Pa, ``layout.SENSORS`` order, NaN where withheld;
    ``accel_mps2`` and ``gyro_radps`` (3,) in m/s^2 and rad/s, both None when the IMU is
    withheld.
    """

    stamp_ns: int
    pressure_pa: np.ndarray
    accel_mps2: Optional[Tuple[float, float, float]]
    gyro_radps: Optional[Tuple[float, float, float]]


def encode_point(pressure_pa, pressure_valid, accel_mps2, gyro_radps, imu_valid):
    """
    Return a frame's point bytes; invalid readings are written as 0.

    ``pressure_pa`` (9 values, Pa) and ``pressure_valid`` (9 bools); ``accel_mps2`` and
    ``gyro_radps`` (3 values each, m/s^2 and rad/s); ``imu_valid`` a bool.
    """
    valid = [bool(flag) for flag in pressure_valid]
    pressures = [float(value) if flag else 0.0 for value, flag in zip(pressure_pa, valid)]
    imu = ([float(value) for value in accel_mps2] + [float(value) for value in gyro_radps]
           if imu_valid else [0.0] * 6)
    return RECORD.pack(*pressures, *imu, *valid, bool(imu_valid))


def decode_frame(message):
    """
    Return the :class:`DecodedFrame` of a ``lateral_line/frame`` message.

    ``message`` is a PointCloud2 as rclpy or rosbags gives it (the same member names).
    A message with other fields, another size or a non-finite valid reading is a
    :class:`FrameError` whose one-line text says what is wrong.
    """
    if (message.width, message.height) != (1, 1) or message.is_bigendian:
        raise FrameError(f'not a lateral_line/frame record: {message.width}x{message.height}'
                         f'{" big-endian" if message.is_bigendian else ""} points')
    signature = tuple(FieldSpec(field.name, field.offset, field.datatype, field.count)
                      for field in message.fields)
    if signature != FIELDS:
        raise FrameError('not a lateral_line/frame record: fields (name, offset, datatype, '
                         f'count) {[tuple(field) for field in signature]}')
    if len(message.data) != RECORD.size:
        raise FrameError(f'not a lateral_line/frame record: {len(message.data)} bytes of '
                         f'data, expected {RECORD.size}')
    stamp = message.header.stamp
    return decoded_point(RECORD.unpack(message.data),
                         stamp.sec * 1_000_000_000 + stamp.nanosec)


def decoded_point(values, stamp_ns):
    """Return the :class:`DecodedFrame` of a frame's unpacked point and its stamp (ns)."""
    pressures, imu = values[:_SENSORS], values[_SENSORS:_SENSORS + 6]
    flags = values[_SENSORS + 6:]
    if not all(math.isfinite(value) for value, flag in zip(pressures, flags) if flag) or (
            flags[-1] and not all(math.isfinite(value) for value in imu)):
        raise FrameError('lateral_line/frame record with a non-finite valid reading')
    pressure_pa = np.array([value if flag else math.nan
                            for value, flag in zip(pressures, flags)])
    if flags[-1]:
        return DecodedFrame(stamp_ns, pressure_pa, imu[:3], imu[3:])
    return DecodedFrame(stamp_ns, pressure_pa, None, None)
