"""
A stamped message serialized once and rewritten in place for each publication.

``Publisher.publish(message)`` converts the whole Python message to its C form on every
call before the middleware serializes it; for ``relative_estimates`` that includes its
21 PointField messages. Paced at 50 Hz on the test host a publication of that message
took 270 us of CPU, and 129 us when handed over already serialized (``publish`` also
takes the serialized bytes); for ``relative_pose`` 195 against 123 us (issue 16). The
estimate messages change in two places only, the header stamp and a fixed-size block
at the end, so :class:`SerializedTemplate` serializes a message once, in the
middleware's own format (``rclpy.serialization``), and rewrites just those bytes.
"""

import struct

from rclpy.serialization import serialize_message

#: The encapsulation kind of little-endian CDR, which the ROS 2 middlewares write.
CDR_LITTLE_ENDIAN = b'\x00\x01'
#: What follows the point bytes of a serialized PointCloud2 record: ``is_dense`` true.
POINT_CLOUD_DENSE = b'\x01'
#: builtin_interfaces/Time (int32 sec, uint32 nanosec) right after the 4-byte
#: encapsulation header: std_msgs/Header's first member, and a stamped message's first.
_STAMP = struct.Struct('<iI')
_STAMP_OFFSET = 4


class SerializedTemplate:
    """
    The serialized bytes of ``message`` with a new stamp and tail per publication.

    ``message`` is a fully formed stamped message (its first member a std_msgs/Header);
    ``tail`` its last serialized bytes, the ones that change between publications
    (fixed-size members after every variable-length one). A message that does not
    serialize as little-endian CDR with its stamp first and ``tail`` last raises
    ``ValueError``, so the template never publishes bytes it has not checked.
    """

    def __init__(self, message, tail):
        serialized = serialize_message(message)
        stamp = message.header.stamp
        if (serialized[:2] != CDR_LITTLE_ENDIAN
                or serialized[_STAMP_OFFSET:_STAMP_OFFSET + _STAMP.size]
                != _STAMP.pack(stamp.sec, stamp.nanosec)
                or not serialized.endswith(tail)):
            raise ValueError(f'{type(message).__name__} does not serialize as little-endian '
                             'CDR with its stamp first and the expected tail last')
        self._buffer = bytearray(serialized)
        self._tail_offset = len(serialized) - len(tail)
        self.tail_size = len(tail)

    def serialized(self, stamp_ns, tail):
        """Return the message's bytes with stamp ``stamp_ns`` (ns) and ``tail`` (bytes)."""
        if len(tail) != self.tail_size:
            raise ValueError(f'tail of {len(tail)} bytes, the template has {self.tail_size}')
        _STAMP.pack_into(self._buffer, _STAMP_OFFSET, *divmod(int(stamp_ns), 1_000_000_000))
        self._buffer[self._tail_offset:] = tail
        return bytes(self._buffer)
