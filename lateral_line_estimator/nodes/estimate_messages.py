"""
Convert the estimator's :class:`EstimateSet` to the ROS messages of DESIGN.md.

``relative_estimates`` (sensor_msgs/PointCloud2 used as one stamped record of typed,
named fields; docs/controllers.md says why): header stamp = the frame's stamp,
frame id = the node's ``frame_id``; one point (width 1, height 1, little-endian) with,
for each state of :data:`STATES` in order, the fields ``<state>`` (float64, SI value),
``<state>_std`` (float64, same unit) and ``<state>_flags`` (uint32: the
:class:`EstimateFlag` bits, 0 = valid, :data:`NOT_ESTIMATED` when the bundle has no model
for the state). A state that is not valid reads value 0 and std :data:`INVALID_STD`, so
no NaN or inf reaches the topic; its flags say why.

``relative_states`` (std_msgs/Float64MultiArray, deprecated: kept for one release
next to ``relative_estimates``): 14 values, the seven states in the
fixed order d, A, f, phi, alpha, beta, gamma (SI: m, rad, Hz, rad, rad, rad, rad), then
their seven standard deviations in the same units. NaN is the one marker of "no number":
a state without a model in the bundle, or whose current estimate is not valid (not
tared, taring, warming up, sensor missing, out of training range); its std is NaN too.
Two layout dimensions label the data: ``value,std`` (size 2) and the state names with
units (size 7).

``relative_pose`` (geometry_msgs/PoseWithCovarianceStamped): the leader in the
follower's body frame (REP-103). Position (0, 0, d); orientation the quaternion of
roll gamma, pitch beta, yaw alpha (R = Rz(alpha) Ry(beta) Rx(gamma)). The covariance is
6x6 row-major over (x, y, z, rot x, rot y, rot z): the forest spread squared on observed
axes, :data:`UNOBSERVED_VARIANCE` on x, y and on any axis whose state has no model or no
valid estimate (that axis then reads 0 in the pose). The pose never carries NaN or inf.
"""

import math
import struct

from geometry_msgs.msg import PoseWithCovarianceStamped
from lateral_line_estimator.estimation.estimator import Estimate, EstimateSet
from lateral_line_estimator.layout import RELATIVE_STATES_LABELS, STATES
from lateral_line_estimator.nodes.serialized_message import POINT_CLOUD_DENSE, SerializedTemplate
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Variance (m^2 or rad^2) that marks an axis of ``relative_pose`` as unobserved.
UNOBSERVED_VARIANCE = 1e6
#: Standard deviation a state that is not valid carries in ``relative_estimates``.
INVALID_STD = math.sqrt(UNOBSERVED_VARIANCE)
#: ``<state>_flags`` bit of a state the bundle has no model for (or not selected by the
#: ``states`` parameter); the lower bits are :class:`EstimateFlag`'s.
NOT_ESTIMATED = 1 << 31

#: One state's part of the ``relative_estimates`` point: value, std (float64), flags (uint32).
_STATE_LAYOUT = (('', PointField.FLOAT64, 'd'), ('_std', PointField.FLOAT64, 'd'),
                 ('_flags', PointField.UINT32, 'I'))
_RECORD = struct.Struct('<' + ''.join(code for _, _, code in _STATE_LAYOUT) * len(STATES))


def _estimate_fields():
    fields, offset = [], 0
    for state in STATES:
        for suffix, datatype, code in _STATE_LAYOUT:
            fields.append(PointField(name=state + suffix, offset=offset, datatype=datatype,
                                     count=1))
            offset += struct.calcsize(code)
    return fields


#: The PointField list of ``relative_estimates``, in data order.
ESTIMATE_FIELDS = _estimate_fields()

#: Labels of the two ``relative_states`` layout dimensions.
QUANTITY_LABEL, STATES_LABEL = RELATIVE_STATES_LABELS

#: The pose axis (index into x, y, z, rot x, rot y, rot z) each state observes.
POSE_AXIS = {'d': 2, 'gamma': 3, 'beta': 4, 'alpha': 5}


def stamp_to_time(stamp_ns, time_msg):
    """Fill a builtin_interfaces/Time message from a stamp in ns and return it."""
    time_msg.sec, time_msg.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return time_msg


def _published(estimate_set):
    """Return {state: (value, std)} of the valid estimates, all finite."""
    published = {}
    for state, estimate in estimate_set.estimates.items():
        if estimate.valid and math.isfinite(estimate.value) and math.isfinite(estimate.std):
            published[state] = (estimate.value, estimate.std)
    return published


def relative_states_message(estimate_set, message=None):
    """
    Return the ``relative_states`` Float64MultiArray of an EstimateSet.

    ``message`` (one this function returned before) is refilled instead of a new one
    being built, as the node does for every frame: publish it before the next call.
    """
    published = _published(estimate_set)
    values = [published.get(state, (math.nan, math.nan)) for state in STATES]
    if message is None:
        message = Float64MultiArray()
        message.layout.dim = [
            MultiArrayDimension(label=QUANTITY_LABEL, size=2, stride=2 * len(STATES)),
            MultiArrayDimension(label=STATES_LABEL, size=len(STATES), stride=len(STATES)),
        ]
    message.data = [value for value, _ in values] + [std for _, std in values]
    return message


def decode_relative_states(message):
    """Return ({state: value}, {state: std}) from a ``relative_states`` message."""
    labels = [dim.label for dim in message.layout.dim]
    if labels != [QUANTITY_LABEL, STATES_LABEL] or len(message.data) != 2 * len(STATES):
        raise ValueError(f'not a relative_states message: labels {labels}, '
                         f'{len(message.data)} values')
    data = list(message.data)
    return (dict(zip(STATES, data[:len(STATES)])), dict(zip(STATES, data[len(STATES):])))


def euler_quaternion(yaw, pitch, roll):
    """
    Return (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll), angles in rad.

    The product of the three axis quaternions written out: scipy's
    ``Rotation.from_euler('ZYX', (yaw, pitch, roll)).as_quat()`` to rounding, at a
    tenth of its cost on the per-frame path.
    """
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def _pose_numbers(estimate_set):
    """Return (z, quaternion (x, y, z, w), covariance: 36 floats) of ``relative_pose``."""
    published = _published(estimate_set)
    z = float(published.get('d', (0.0, 0.0))[0])
    yaw, pitch, roll = (published.get(state, (0.0, 0.0))[0] for state in ('alpha', 'beta',
                                                                          'gamma'))
    quaternion = euler_quaternion(float(yaw), float(pitch), float(roll))
    covariance = [0.0] * 36
    # The diagonal of the row-major 6x6 matrix.
    covariance[::7] = [UNOBSERVED_VARIANCE] * 6
    for state, axis in POSE_AXIS.items():
        if state in published:
            covariance[7 * axis] = min(published[state][1] ** 2, UNOBSERVED_VARIANCE)
    return z, quaternion, covariance


def relative_pose_message(estimate_set, frame_id, message=None):
    """
    Return the ``relative_pose`` PoseWithCovarianceStamped of an EstimateSet.

    ``message`` as in :func:`relative_states_message`: refilled when given.
    """
    z, quaternion, covariance = _pose_numbers(estimate_set)
    message = PoseWithCovarianceStamped() if message is None else message
    stamp_to_time(estimate_set.stamp_ns, message.header.stamp)
    message.header.frame_id = frame_id
    message.pose.pose.position.z = z
    orientation = message.pose.pose.orientation
    orientation.x, orientation.y, orientation.z, orientation.w = quaternion
    message.pose.covariance = covariance
    return message


def _estimates_data(estimate_set):
    """Return the ``relative_estimates`` point's bytes (``data``) of an EstimateSet."""
    published = _published(estimate_set)
    record = []
    for state in STATES:
        estimate = estimate_set.estimates.get(state)
        if state in published:
            value, std = published[state]
            flags = 0
        else:
            value, std = 0.0, INVALID_STD
            flags = NOT_ESTIMATED if estimate is None else estimate.flags.value or NOT_ESTIMATED
        record += (float(value), float(std), flags)
    return _RECORD.pack(*record)


def relative_estimates_message(estimate_set, frame_id, message=None):
    """
    Return the ``relative_estimates`` PointCloud2 record of an EstimateSet.

    ``message`` as in :func:`relative_states_message`: refilled when given (its fields
    list is built once).
    """
    if message is None:
        message = PointCloud2(height=1, width=1, fields=ESTIMATE_FIELDS, is_bigendian=False,
                              point_step=_RECORD.size, row_step=_RECORD.size, is_dense=True)
    stamp_to_time(estimate_set.stamp_ns, message.header.stamp)
    message.header.frame_id = frame_id
    message.data = _estimates_data(estimate_set)
    return message


#: The serialized end of a ``relative_pose``: position, orientation, covariance (float64).
_POSE_TAIL = struct.Struct('<3d4d36d')


class EstimateSerializer:
    """
    ``relative_estimates`` and ``relative_pose`` as serialized bytes, for ``publish``.

    The bytes deserialize to the messages :func:`relative_estimates_message` and
    :func:`relative_pose_message` build with ``frame_id``. Each comes from a
    :class:`~lateral_line_estimator.nodes.serialized_message.SerializedTemplate`, and
    publishing them costs the node about half the CPU of publishing the messages.
    """

    def __init__(self, frame_id):
        self.frame_id = frame_id
        # Templates from a frame with every state valid: any frame gives the same layout.
        sample = EstimateSet(1, {state: Estimate(0.1, 0.01) for state in STATES})
        self._estimates = SerializedTemplate(relative_estimates_message(sample, frame_id),
                                             _estimates_data(sample) + POINT_CLOUD_DENSE)
        self._pose = SerializedTemplate(relative_pose_message(sample, frame_id),
                                        self._pose_tail(sample))

    @staticmethod
    def _pose_tail(estimate_set):
        z, quaternion, covariance = _pose_numbers(estimate_set)
        return _POSE_TAIL.pack(0.0, 0.0, z, *quaternion, *covariance)

    def relative_estimates(self, estimate_set):
        """Return the serialized ``relative_estimates`` of an EstimateSet."""
        return self._estimates.serialized(estimate_set.stamp_ns,
                                          _estimates_data(estimate_set) + POINT_CLOUD_DENSE)

    def relative_pose(self, estimate_set):
        """Return the serialized ``relative_pose`` of an EstimateSet."""
        return self._pose.serialized(estimate_set.stamp_ns, self._pose_tail(estimate_set))


def decode_relative_estimates(message):
    """
    Return {state: (value, std, flags)} of a ``relative_estimates`` message.

    Fields are read by name and datatype, so a consumer does not depend on their order;
    a message without them is a ``ValueError``.
    """
    offsets = {field.name: (field.offset, field.datatype) for field in message.fields}
    data = bytes(message.data)
    decoded = {}
    for state in STATES:
        parts = []
        for suffix, datatype, code in _STATE_LAYOUT:
            offset, found = offsets.get(state + suffix, (None, None))
            if found != datatype or message.is_bigendian:
                raise ValueError(f'not a relative_estimates message: field {state + suffix}')
            parts.append(struct.unpack_from('<' + code, data, offset)[0])
        decoded[state] = tuple(parts)
    return decoded
