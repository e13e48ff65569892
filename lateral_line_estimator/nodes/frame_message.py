"""
The whole-frame message ``lateral_line/frame`` as a ROS message and as bytes.

The record's layout and its decoding live in ``lateral_line_estimator.frame_record``
(no ROS: the bag tools read it too); this module builds the sensor_msgs/PointCloud2
around it. The serial driver publishes it next to the per-sensor topics, and the
estimator subscribes to it by default: one message (one callback, one deserialisation)
per frame instead of ten.

Both ends skip rclpy's conversion between Python and C messages, which cost more per
frame than the rest of a publication or a take (issue 16): the driver publishes the
frame as bytes from a :class:`~lateral_line_estimator.nodes.serialized_message.SerializedTemplate`,
and the estimator takes it as bytes and reads them with :func:`decode_serialized_frame`.
"""

import struct

from lateral_line_estimator.frame_record import (decode_frame, decoded_point, encode_point,
                                                 FIELDS, FrameError, RECORD)
from lateral_line_estimator.nodes.serialized_message import (
    CDR_LITTLE_ENDIAN, POINT_CLOUD_DENSE, SerializedTemplate)
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2, PointField

#: The PointField list of ``lateral_line/frame``, in data order.
FRAME_FIELDS = [PointField(name=field.name, offset=field.offset, datatype=field.datatype,
                           count=field.count) for field in FIELDS]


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
                  field.datatype, field.count)), False, RECORD.size, RECORD.size, RECORD.size)
#: Encapsulation header (kind, options), stamp sec and nanosec, the frame id's length.
_CDR_HEAD = struct.Struct('<4xiII')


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
                                   point_step=RECORD.size, row_step=RECORD.size,
                                   is_dense=True)
        self.message.header.frame_id = frame_id
        empty = bytes(RECORD.size)
        self.message.data = empty
        self._template = SerializedTemplate(self.message, empty + POINT_CLOUD_DENSE)

    def fill(self, stamp, pressure_pa, pressure_valid, accel_mps2, gyro_radps, imu_valid):
        """
        Refill the message with one frame and return it; publish it before the next call.

        ``stamp`` is a builtin_interfaces/Time.
        """
        self.message.header.stamp = stamp
        self.message.data = encode_point(pressure_pa, pressure_valid, accel_mps2, gyro_radps,
                                         imu_valid)
        return self.message

    def serialized(self, stamp_ns, pressure_pa, pressure_valid, accel_mps2, gyro_radps,
                   imu_valid):
        """Return the serialized message of one frame stamped ``stamp_ns`` (ns)."""
        return self._template.serialized(stamp_ns, encode_point(
            pressure_pa, pressure_valid, accel_mps2, gyro_radps, imu_valid) + POINT_CLOUD_DENSE)


def decode_serialized_frame(data):
    """
    Return the ``frame_record.DecodedFrame`` of a serialized ``lateral_line/frame`` message.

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
        dense = record + RECORD.size
        if 0 <= len(data) - (dense + 1) < 4 and data[dense] <= 1 \
                and _CDR_BODY.unpack_from(data, body) == _CDR_BODY_VALUES:
            return decoded_point(RECORD.unpack_from(data, record), sec * 1_000_000_000 + nanosec)
    try:
        message = deserialize_message(data, PointCloud2)
    except RuntimeError as error:
        raise FrameError(f'undecodable lateral_line/frame message of {len(data)} bytes: '
                         f'{str(error).splitlines()[0]}') from None
    return decode_frame(message)
