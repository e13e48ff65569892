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
"""

import math
import struct
from typing import NamedTuple, Optional, Tuple

from lateral_line_estimator.layout import SENSORS
import numpy as np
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


class FrameMessage:
    """
    One pre-built ``lateral_line/frame`` message, refilled for every frame.

    The message and its fields are made once and only the stamp and the bytes change:
    publish it before the next :meth:`fill`.
    """

    def __init__(self, frame_id):
        self.message = PointCloud2(height=1, width=1, fields=FRAME_FIELDS, is_bigendian=False,
                                   point_step=_RECORD.size, row_step=_RECORD.size,
                                   is_dense=True)
        self.message.header.frame_id = frame_id

    def fill(self, stamp, pressure_pa, pressure_valid, accel_mps2, gyro_radps, imu_valid):
        """
        Refill the message with one frame and return it.

        ``stamp`` a builtin_interfaces/Time; ``pressure_pa`` (9 values, Pa) and
        ``pressure_valid`` (9 bools); ``accel_mps2`` and ``gyro_radps`` (3 values each,
        m/s^2 and rad/s); ``imu_valid`` a bool. Invalid readings are written as 0.
        """
        valid = [bool(flag) for flag in pressure_valid]
        pressures = [float(value) if flag else 0.0 for value, flag in zip(pressure_pa, valid)]
        imu = ([float(value) for value in accel_mps2] + [float(value) for value in gyro_radps]
               if imu_valid else [0.0] * 6)
        self.message.header.stamp = stamp
        self.message.data = _RECORD.pack(*pressures, *imu, *valid, bool(imu_valid))
        return self.message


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
    values = _RECORD.unpack(message.data)
    pressures, imu = values[:_SENSORS], values[_SENSORS:_SENSORS + 6]
    flags = values[_SENSORS + 6:]
    if not all(math.isfinite(value) for value, flag in zip(pressures, flags) if flag) or (
            flags[-1] and not all(math.isfinite(value) for value in imu)):
        raise FrameError('lateral_line/frame record with a non-finite valid reading')
    pressure_pa = np.array([value if flag else math.nan
                            for value, flag in zip(pressures, flags)])
    stamp = message.header.stamp
    stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    if flags[-1]:
        return DecodedFrame(stamp_ns, pressure_pa, imu[:3], imu[3:])
    return DecodedFrame(stamp_ns, pressure_pa, None, None)
