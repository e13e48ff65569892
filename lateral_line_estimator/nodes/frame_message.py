"""
The whole-frame message ``lateral_line/frame``: one board frame as one stamped record.

The serial driver publishes it next to the per-sensor topics, and the estimator
subscribes to it by default: one message (one callback, one deserialisation) per frame
instead of ten. Like ``relative_estimates`` it is a sensor_msgs/PointCloud2 used as one
stamped record of named, typed fields (docs/controllers.md says why no message of our
own): header stamp = the frame's stamp (the one its per-sensor messages carry), frame id
``<frame_id_prefix>array``; one point (width 1, height 1, little-endian) with four
fields, in data order:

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

Both ends skip rclpy's conversion between Python and C messages, which cost more per
frame than the rest of a publication or a take (issue 16): the driver publishes the
frame as bytes from a :class:`~lateral_line_estimator.nodes.serialized_message.SerializedTemplate`,
and the estimator takes it as bytes and reads them with :func:`decode_serialized_frame`.
"""

import math
import struct
from typing import NamedTuple, Optional, Tuple

from lateral_line_estimator.layout import SENSORS
from lateral_line_estimator.nodes.serialized_message import (
    CDR_LITTLE_ENDIAN, POINT_CLOUD_DENSE, SerializedTemplate)
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2, PointField

#: The topic, relative like the driver's others (one namespace per robot).
FRAME_TOPIC = 'lateral_line/frame'
#: Leaf appended to the driver's ``frame_id_prefix`` for the frame's header frame id.
FRAME_ID_LEAF = 'array'

_SENSORS = len(SENSORS)
#: (name, PointField datatype, struct code, count) of every field, in data order.
_LAYOUT = (('pressure', PointField.FLOAT64, 'd', _SENSORS),
           ('accel', PointField.FLOAT64, 'd', 3),
           ('gyro', PointField.FLOAT64, 'd', 3),
           ('valid', PointField.UINT8, 'B', _SENSORS + 1))
_RECORD = struct.Struct('<' + ''.join(f'{count}{code}' for _, _, code, count in _LAYOUT))


def _frame_fields():
    fields, offset = [], 0
    for name, datatype, code, count in _LAYOUT:
        fields.append(PointField(name=name, offset=offset, datatype=datatype, count=count))
        offset += count * struct.calcsize(code)
    return fields


#: The PointField list of ``lateral_line/frame``, in data order.
FRAME_FIELDS = _frame_fields()
#: (name, offset, datatype, count) of each field: what a received message must match.
_SIGNATURE = tuple((field.name, field.offset, field.datatype, field.count)
                   for field in FRAME_FIELDS)


def _cdr_body():
    """
    Return the struct of a frame message's CDR from ``height`` to the data's length.

    Little-endian CDR aligns each 4-byte member to 4 bytes from the stream's start,
    which begins 4-aligned after the frame id string; padding bytes are skipped unread
    (their content is not defined).
    """
    members = ['III']  # height, width, number of fields
    for field in FRAME_FIELDS:
        size = len(field.name) + 1  # a CDR string's length counts its NUL
        members.append(f'I{size}s{-size % 4}xIB3xI')  # name, offset, datatype, count
    members.append('?3xIII')  # is_bigendian, point_step, row_step, data length
    return struct.Struct('<' + ''.join(members))


_CDR_BODY = _cdr_body()
#: The values :data:`_CDR_BODY` reads from every ``lateral_line/frame`` message.
_CDR_BODY_VALUES = (1, 1, len(FRAME_FIELDS), *(
    value for field in FRAME_FIELDS
    for value in (len(field.name) + 1, field.name.encode() + b'\0', field.offset,
                  field.datatype, field.count)), False, _RECORD.size, _RECORD.size, _RECORD.size)
#: Encapsulation header (kind, options), stamp sec and nanosec, the frame id's length.
_CDR_HEAD = struct.Struct('<4xiII')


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


def _record(pressure_pa, pressure_valid, accel_mps2, gyro_radps, imu_valid):
    """Return a frame's point bytes; invalid readings are written as 0."""
    valid = [bool(flag) for flag in pressure_valid]
    pressures = [float(value) if flag else 0.0 for value, flag in zip(pressure_pa, valid)]
    imu = ([float(value) for value in accel_mps2] + [float(value) for value in gyro_radps]
           if imu_valid else [0.0] * 6)
    return _RECORD.pack(*pressures, *imu, *valid, bool(imu_valid))


class FrameMessage:
    """
    One pre-built ``lateral_line/frame`` message, refilled for every frame.

    The frame's readings are ``pressure_pa`` (9 values, Pa) and ``pressure_valid``
    (9 bools); ``accel_mps2`` and ``gyro_radps`` (3 values each, m/s^2 and rad/s);
    ``imu_valid`` a bool. :meth:`fill` gives the message, :meth:`serialized` the same
    message's bytes, which cost the publisher less (the driver publishes those).
    """

    def __init__(self, frame_id):
        self.message = PointCloud2(height=1, width=1, fields=FRAME_FIELDS, is_bigendian=False,
                                   point_step=_RECORD.size, row_step=_RECORD.size,
                                   is_dense=True)
        self.message.header.frame_id = frame_id
        empty = bytes(_RECORD.size)
        self.message.data = empty
        self._template = SerializedTemplate(self.message, empty + POINT_CLOUD_DENSE)

    def fill(self, stamp, pressure_pa, pressure_valid, accel_mps2, gyro_radps, imu_valid):
        """
        Refill the message with one frame and return it; publish it before the next call.

        ``stamp`` is a builtin_interfaces/Time.
        """
        self.message.header.stamp = stamp
        self.message.data = _record(pressure_pa, pressure_valid, accel_mps2, gyro_radps,
                                    imu_valid)
        return self.message

    def serialized(self, stamp_ns, pressure_pa, pressure_valid, accel_mps2, gyro_radps,
                   imu_valid):
        """Return the serialized message of one frame stamped ``stamp_ns`` (ns)."""
        return self._template.serialized(stamp_ns, _record(
            pressure_pa, pressure_valid, accel_mps2, gyro_radps, imu_valid) + POINT_CLOUD_DENSE)


def decode_frame(message):
    """
    Return the :class:`DecodedFrame` of a ``lateral_line/frame`` message.

    A message with other fields, another size or a non-finite valid reading is a
    :class:`FrameError` whose one-line text says what is wrong.
    """
    if (message.width, message.height) != (1, 1) or message.is_bigendian:
        raise FrameError(f'not a lateral_line/frame record: {message.width}x{message.height}'
                         f'{" big-endian" if message.is_bigendian else ""} points')
    signature = tuple((field.name, field.offset, field.datatype, field.count)
                      for field in message.fields)
    if signature != _SIGNATURE:
        raise FrameError('not a lateral_line/frame record: fields (name, offset, datatype, '
                         f'count) {list(signature)}')
    if len(message.data) != _RECORD.size:
        raise FrameError(f'not a lateral_line/frame record: {len(message.data)} bytes of '
                         f'data, expected {_RECORD.size}')
    stamp = message.header.stamp
    return _decoded(_RECORD.unpack(message.data), stamp.sec * 1_000_000_000 + stamp.nanosec)


def decode_serialized_frame(data):
    """
    Return the :class:`DecodedFrame` of a serialized ``lateral_line/frame`` message.

    ``data`` is the message's bytes as a raw subscription takes them. Little-endian CDR
    of the frame's layout, what the ROS 2 middlewares write, is read in place (every
    member but the frame id, which the estimator does not use, and the padding); any
    other bytes are deserialized as a PointCloud2 and go through :func:`decode_frame`.
    Bytes that are no PointCloud2 at all are a :class:`FrameError` too. The two paths
    read and refuse alike: test/nodes/test_frame_message_bytes.py checks it on
    thousands of damaged messages.
    """
    if data[:2] == CDR_LITTLE_ENDIAN and len(data) >= _CDR_HEAD.size:
        sec, nanosec, frame_id_size = _CDR_HEAD.unpack_from(data)
        body = _CDR_HEAD.size + frame_id_size
        body += -body % 4
        record = body + _CDR_BODY.size
        # Up to 3 bytes may follow is_dense: some middlewares pad the stream to 4 bytes.
        dense = record + _RECORD.size
        if 0 <= len(data) - (dense + 1) < 4 and data[dense] <= 1 \
                and _CDR_BODY.unpack_from(data, body) == _CDR_BODY_VALUES:
            return _decoded(_RECORD.unpack_from(data, record), sec * 1_000_000_000 + nanosec)
    try:
        message = deserialize_message(data, PointCloud2)
    except RuntimeError as error:
        raise FrameError(f'undecodable lateral_line/frame message of {len(data)} bytes: '
                         f'{str(error).splitlines()[0]}') from None
    return decode_frame(message)


def _decoded(values, stamp_ns):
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
