"""
EstimateSet -> relative_estimates, relative_states and relative_pose, per DESIGN.md.

The serialized forms the node publishes are checked against the messages.
"""

import math
from pathlib import Path
import re

from geometry_msgs.msg import PoseWithCovarianceStamped
from lateral_line_estimator.estimation.estimator import Estimate, EstimateFlag, EstimateSet
from lateral_line_estimator.layout import STATES
from lateral_line_estimator.nodes.estimate_messages import (decode_relative_estimates,
                                                            decode_relative_states,
                                                            EstimateSerializer,
                                                            euler_quaternion,
                                                            INVALID_STD, NOT_ESTIMATED,
                                                            relative_estimates_message,
                                                            relative_pose_message,
                                                            relative_states_message,
                                                            UNOBSERVED_VARIANCE)
from lateral_line_estimator.nodes.serialized_message import SerializedTemplate
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import PointCloud2, PointField

STAMP_NS = 12 * 1_000_000_000 + 345_678_901


def estimate_set(**estimates):
    return EstimateSet(STAMP_NS, estimates)


def test_relative_states_carries_values_then_stds_in_fixed_order_with_labels():
    message = relative_states_message(estimate_set(
        alpha=Estimate(0.3, 0.02), d=Estimate(-0.01, 0.004), f=Estimate(0.8, 0.05)))
    assert [dim.size for dim in message.layout.dim] == [2, 7]
    assert message.layout.dim[0].label == 'value,std'
    assert message.layout.dim[1].label == 'd[m],A[rad],f[Hz],phi[rad],alpha[rad],beta[rad],' \
                                          'gamma[rad]'
    data = np.array(message.data)
    assert len(data) == 14
    assert data[STATES.index('d')] == -0.01 and data[7 + STATES.index('d')] == 0.004
    assert data[STATES.index('alpha')] == 0.3 and data[7 + STATES.index('alpha')] == 0.02
    assert data[STATES.index('f')] == 0.8
    values, stds = decode_relative_states(message)
    assert values['alpha'] == 0.3 and stds['f'] == 0.05
    # States without a model: NaN value and NaN std, the one marker DESIGN allows.
    for state in ('A', 'phi', 'beta', 'gamma'):
        assert math.isnan(values[state]) and math.isnan(stds[state])


@pytest.mark.parametrize('flag', [EstimateFlag.NOT_TARED, EstimateFlag.TARING,
                                  EstimateFlag.WARMING_UP, EstimateFlag.SENSOR_MISSING,
                                  EstimateFlag.OUT_OF_RANGE])
def test_an_invalid_estimate_is_never_published_as_a_number(flag):
    flagged = estimate_set(beta=Estimate(0.1, 0.01, flag), d=Estimate(0.02, 0.003))
    values, stds = decode_relative_states(relative_states_message(flagged))
    assert math.isnan(values['beta']) and math.isnan(stds['beta'])
    assert values['d'] == 0.02
    pose = relative_pose_message(flagged, 'base_link')
    covariance = np.array(pose.pose.covariance).reshape(6, 6)
    assert covariance[4, 4] == UNOBSERVED_VARIANCE
    assert covariance[2, 2] == pytest.approx(0.003 ** 2)
    assert np.isfinite(covariance).all()


def test_relative_pose_has_d_on_z_and_the_euler_quaternion_and_the_variances():
    alpha, beta, gamma = 0.5, -0.2, 0.3
    pose = relative_pose_message(estimate_set(
        d=Estimate(0.03, 0.005), alpha=Estimate(alpha, 0.04), beta=Estimate(beta, 0.02),
        gamma=Estimate(gamma, 0.03), f=Estimate(0.8, 0.1)), 'follower/base_link')
    assert pose.header.frame_id == 'follower/base_link'
    assert (pose.header.stamp.sec, pose.header.stamp.nanosec) == (12, 345_678_901)
    position = pose.pose.pose.position
    assert (position.x, position.y, position.z) == (0.0, 0.0, 0.03)
    q = pose.pose.pose.orientation
    matrix = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    def ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    np.testing.assert_allclose(matrix, rz(alpha) @ ry(beta) @ rx(gamma), atol=1e-12)
    covariance = np.array(pose.pose.covariance).reshape(6, 6)
    expected = np.diag([UNOBSERVED_VARIANCE, UNOBSERVED_VARIANCE, 0.005 ** 2, 0.03 ** 2,
                        0.02 ** 2, 0.04 ** 2])
    np.testing.assert_allclose(covariance, expected, rtol=1e-12)


def test_euler_quaternion_is_scipys():
    angles = np.random.default_rng(5).uniform(-np.pi, np.pi, (500, 3))
    ours = np.array([euler_quaternion(*row) for row in angles])
    np.testing.assert_allclose(ours, Rotation.from_euler('ZYX', angles).as_quat(), atol=1e-15)


def test_a_pose_without_any_valid_state_is_identity_with_all_axes_unobserved():
    pose = relative_pose_message(estimate_set(
        alpha=Estimate(math.nan, math.nan, EstimateFlag.NOT_TARED)), 'base_link')
    q = pose.pose.pose.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    assert pose.pose.pose.position.z == 0.0
    np.testing.assert_array_equal(np.array(pose.pose.covariance).reshape(6, 6),
                                  UNOBSERVED_VARIANCE * np.eye(6))


def test_decoding_refuses_another_layout():
    message = relative_states_message(estimate_set())
    message.layout.dim[1].label = 'something else'
    with pytest.raises(ValueError, match='not a relative_states message'):
        decode_relative_states(message)


def test_relative_estimates_is_one_stamped_record_of_typed_named_fields():
    message = relative_estimates_message(estimate_set(
        alpha=Estimate(0.3, 0.02), f=Estimate(0.8, 0.05),
        A=Estimate(0.4, 0.1, EstimateFlag.OUT_OF_RANGE),
        phi=Estimate(math.nan, math.nan, EstimateFlag.WARMING_UP | EstimateFlag.SENSOR_MISSING),
        beta=Estimate(math.inf, 0.1)), 'body')
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (12, 345_678_901)
    assert message.header.frame_id == 'body'
    assert (message.width, message.height, message.is_bigendian) == (1, 1, False)
    assert message.point_step == message.row_step == len(message.data) == 7 * 20
    names = [field.name for field in message.fields]
    assert names[:3] == ['d', 'd_std', 'd_flags'] and names[-1] == 'gamma_flags'
    assert {field.datatype for field in message.fields if field.name.endswith('_flags')} == {
        PointField.UINT32}
    record = decode_relative_estimates(message)
    assert record['alpha'] == (0.3, 0.02, 0) and record['f'] == (0.8, 0.05, 0)
    # Not valid: value 0, std 1000, the flags saying why; never NaN or inf on the topic.
    assert record['A'] == (0.0, INVALID_STD, EstimateFlag.OUT_OF_RANGE.value)
    assert record['phi'] == (0.0, INVALID_STD, (EstimateFlag.WARMING_UP
                                                | EstimateFlag.SENSOR_MISSING).value)
    assert record['beta'] == (0.0, INVALID_STD, NOT_ESTIMATED)  # inf without a flag
    for state in ('d', 'gamma'):  # no model
        assert record[state] == (0.0, INVALID_STD, NOT_ESTIMATED)
    assert INVALID_STD ** 2 == UNOBSERVED_VARIANCE


def test_relative_estimates_is_read_by_field_name_not_position():
    message = relative_estimates_message(estimate_set(alpha=Estimate(0.3, 0.02)), 'body')
    message.fields = list(reversed(message.fields))
    assert decode_relative_estimates(message)['alpha'] == (0.3, 0.02, 0)
    message.fields = [field for field in message.fields if field.name != 'f_std']
    with pytest.raises(ValueError, match='f_std'):
        decode_relative_estimates(message)


def test_the_flag_bits_are_the_ones_docs_controllers_md_lists():
    doc = (Path(__file__).resolve().parents[2] / 'docs' / 'controllers.md').read_text()
    rows = re.findall(r'^\| (\d+) \| (\d+) \| `(\w+)` \|', doc, re.M)
    documented = {name: int(value) for _, value, name in rows}
    assert all(int(value) == 1 << int(bit) for bit, value, _ in rows)
    flags = {flag.name: flag.value for flag in EstimateFlag if flag.value}
    assert documented == {**flags, 'NOT_ESTIMATED': NOT_ESTIMATED}
    # NOT_ESTIMATED stays clear of every estimator flag, and the bits fit the uint32 field.
    assert max(flags.values()) < NOT_ESTIMATED < 2 ** 32


def serializer_cases():
    """Estimate sets of every kind: valid, flagged, NaN, absent states, extreme stds."""
    rng = np.random.default_rng(8)
    cases = [estimate_set(), estimate_set(d=Estimate(math.nan, math.nan, EstimateFlag.TARING)),
             estimate_set(**{state: Estimate(0.0, 0.0) for state in STATES}),
             estimate_set(alpha=Estimate(-3.1, 2e3), gamma=Estimate(0.2, math.inf))]
    flags = [EstimateFlag.NONE, EstimateFlag.OUT_OF_RANGE, EstimateFlag.SENSOR_MISSING]
    for index in range(40):
        cases.append(EstimateSet(
            int(rng.integers(0, 2**31 * 1_000_000_000)) if index % 2 else index,
            {state: Estimate(float(rng.normal()), float(abs(rng.normal())),
                             flags[int(rng.integers(len(flags)))])
             for state in STATES if rng.random() < 0.8}))
    return cases


@pytest.mark.parametrize('frame_id', ['base_link', '', 'follower_2/body_with_a_longer_name'])
def test_the_serialized_estimates_are_the_messages_bytes(frame_id):
    serializer = EstimateSerializer(frame_id)
    assert serializer.frame_id == frame_id
    # Compared as messages: CDR's padding bytes are not defined, so two serializations of
    # one message need not be equal byte for byte.
    for case in serializer_cases():
        estimates = serializer.relative_estimates(case)
        assert len(estimates) == len(serialize_message(relative_estimates_message(case,
                                                                                  frame_id)))
        assert deserialize_message(estimates, PointCloud2) == relative_estimates_message(
            case, frame_id)
        pose = serializer.relative_pose(case)
        assert deserialize_message(pose, PoseWithCovarianceStamped) == relative_pose_message(
            case, frame_id)


def test_a_template_refuses_a_message_whose_tail_is_not_the_given_one():
    message = relative_estimates_message(estimate_set(d=Estimate(0.01, 0.001)), 'base_link')
    with pytest.raises(ValueError, match='tail'):
        SerializedTemplate(message, bytes(message.data))  # without is_dense after it
    template = SerializedTemplate(message, bytes(message.data) + b'\x01')
    with pytest.raises(ValueError, match='tail of 3 bytes'):
        template.serialized(STAMP_NS, b'abc')
