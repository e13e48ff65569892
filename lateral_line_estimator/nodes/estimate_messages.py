"""
Convert the estimator's :class:`EstimateSet` to the ROS messages of DESIGN.md.

``relative_states`` (std_msgs/Float64MultiArray): 14 values, the seven states in the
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

from geometry_msgs.msg import PoseWithCovarianceStamped
from lateral_line_estimator.layout import RELATIVE_STATES_LABELS, STATES
import numpy as np
from scipy.spatial.transform import Rotation
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Variance (m^2 or rad^2) that marks an axis of ``relative_pose`` as unobserved.
UNOBSERVED_VARIANCE = 1e6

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


def relative_states_message(estimate_set):
    """Return the ``relative_states`` Float64MultiArray of an EstimateSet."""
    published = _published(estimate_set)
    values = [published.get(state, (math.nan, math.nan)) for state in STATES]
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


def relative_pose_message(estimate_set, frame_id):
    """Return the ``relative_pose`` PoseWithCovarianceStamped of an EstimateSet."""
    published = _published(estimate_set)
    message = PoseWithCovarianceStamped()
    stamp_to_time(estimate_set.stamp_ns, message.header.stamp)
    message.header.frame_id = frame_id
    message.pose.pose.position.z = float(published.get('d', (0.0, 0.0))[0])
    yaw, pitch, roll = (published.get(state, (0.0, 0.0))[0] for state in ('alpha', 'beta',
                                                                          'gamma'))
    x, y, z, w = Rotation.from_euler('ZYX', (yaw, pitch, roll)).as_quat()
    orientation = message.pose.pose.orientation
    orientation.x, orientation.y, orientation.z, orientation.w = (float(x), float(y),
                                                                  float(z), float(w))
    variances = np.full(6, UNOBSERVED_VARIANCE)
    for state, axis in POSE_AXIS.items():
        if state in published:
            variances[axis] = min(published[state][1] ** 2, UNOBSERVED_VARIANCE)
    message.pose.covariance = np.diag(variances).ravel().tolist()
    return message
