"""bagio: real rosbag2 files (MCAP and SQLite3) written and read with rosbags."""

from lateral_line_estimator.layout import SENSORS
from lateral_line_estimator.offline.bagio import (absolute_topic, BagReader, BagWriter,
                                                  detect_namespace, FLOW_ON_TOPIC,
                                                  GROUND_TRUTH_TOPIC, IMU_TOPIC, playback_qos,
                                                  PRESSURE_TOPICS, recorded_topics,
                                                  relative_states_message, RELIABLE_QOS,
                                                  SENSOR_DATA_QOS, TYPESTORE)
import numpy as np
import pytest
from rosbags.interfaces import QosDurability, QosReliability

TYPES = TYPESTORE.types
#: The topics of a bag of the per-sensor input, as write_frames writes it.
SENSOR_BAG_TOPICS = recorded_topics(('sensors',))
START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 20_000_000


def header(stamp_ns, frame_id=''):
    seconds, nanoseconds = divmod(stamp_ns, 1_000_000_000)
    return TYPES['std_msgs/msg/Header'](
        stamp=TYPES['builtin_interfaces/msg/Time'](sec=seconds, nanosec=nanoseconds),
        frame_id=frame_id)


def pressure(stamp_ns, value):
    fluid_pressure = TYPES['sensor_msgs/msg/FluidPressure']
    return fluid_pressure(header=header(stamp_ns), fluid_pressure=value, variance=1.44)


def imu(stamp_ns, accel, gyro):
    vector = TYPES['geometry_msgs/msg/Vector3']
    return TYPES['sensor_msgs/msg/Imu'](
        header=header(stamp_ns), orientation=TYPES['geometry_msgs/msg/Quaternion'](0, 0, 0, 1),
        orientation_covariance=np.zeros(9), angular_velocity=vector(*gyro),
        angular_velocity_covariance=np.zeros(9), linear_acceleration=vector(*accel),
        linear_acceleration_covariance=np.zeros(9))


def write_frames(path, frames, storage='mcap', namespace='', truth=True, extra_topics=()):
    """Write ``frames`` frames of all sensors (+ truth) at 50 Hz; return what was written."""
    written = []
    with BagWriter(path, storage, namespace) as bag:
        for topic, (msgtype, qos) in SENSOR_BAG_TOPICS.items():
            if truth or not topic.startswith('ground_truth/'):
                bag.add_topic(topic, msgtype, qos)
        for topic in extra_topics:
            bag.add_topic(topic, 'std_msgs/msg/String', RELIABLE_QOS)
        for index in range(frames):
            stamp = START_NS + index * PERIOD_NS
            values = 101000.0 + index + np.arange(len(SENSORS))
            for sensor, value in zip(SENSORS, values):
                bag.write(PRESSURE_TOPICS[sensor], stamp, pressure(stamp, value))
            accel, gyro = (0.1 * index, 0.0, 9.81), (0.0, 0.01, -0.02 * index)
            bag.write(IMU_TOPIC, stamp, imu(stamp, accel, gyro))
            state = np.arange(7) * 0.1 + index
            if truth:
                bag.write(GROUND_TRUTH_TOPIC, stamp, relative_states_message(state, np.zeros(7)))
                bag.write(FLOW_ON_TOPIC, stamp, TYPES['std_msgs/msg/Bool'](data=index >= 2))
            for topic in extra_topics:
                bag.write(topic, stamp, TYPES['std_msgs/msg/String'](data='other'))
            written.append((stamp, values, accel, gyro, state))
    return written


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_keeps_values_stamps_types_and_qos(tmp_path, storage):
    written = write_frames(tmp_path / 'bag', 5, storage, namespace='fish2')
    with BagReader(tmp_path / 'bag') as bag:
        assert bag.namespace == '/fish2'
        topics = bag.topics
        assert set(topics) == {absolute_topic('/fish2', topic) for topic in SENSOR_BAG_TOPICS}
        for topic, (msgtype, qos) in SENSOR_BAG_TOPICS.items():
            recorded = topics[f'/fish2/{topic}']
            assert recorded.msgtype == msgtype and recorded.count == 5
            assert recorded.qos == (qos,)
        assert topics['/fish2/pressure/p0'].qos[0].reliability == QosReliability.BEST_EFFORT
        assert topics['/fish2/ground_truth/flow_on'].qos[0].reliability == \
            QosReliability.RELIABLE
        messages = list(bag.lateral_line_messages())
    assert len(messages) == 5 * 12
    pressures = [m for m in messages if m[0] == 'pressure']
    for stamp, values, accel, gyro, state in written:
        frame = {m[2]: m for m in pressures if m[3] == stamp}
        assert [frame[sensor][4] for sensor in SENSORS] == list(values)
        assert all(m[1] == stamp for m in frame.values())
        (imu_message,) = [m for m in messages if m[0] == 'imu' and m[2] == stamp]
        np.testing.assert_array_equal(imu_message[3], accel)
        np.testing.assert_array_equal(imu_message[4], gyro)
        (truth,) = [m for m in messages if m[0] == 'truth' and m[1] == stamp]
        np.testing.assert_array_equal(truth[2], state)
        np.testing.assert_array_equal(truth[3], np.zeros(7))
    flow = [m[2] for m in messages if m[0] == 'flow_on']
    assert flow == [False, False, True, True, True]
    assert [m[1] for m in messages] == sorted(m[1] for m in messages)


def test_mcap_chunks_are_zstd_compressed(tmp_path):
    write_frames(tmp_path / 'mcap', 200, 'mcap')
    write_frames(tmp_path / 'sqlite', 200, 'sqlite3')
    mcap = (tmp_path / 'mcap' / 'mcap.mcap').read_bytes()
    sqlite = (tmp_path / 'sqlite' / 'sqlite.db3').stat().st_size
    assert b'zstd' in mcap
    assert len(mcap) < sqlite / 3


def test_robot_bag_without_truth_and_with_other_topics(tmp_path):
    """A bag as ``ros2 bag record`` makes it on the robot: namespaced, other topics, no truth."""
    write_frames(tmp_path / 'robot', 3, namespace='/fish7', truth=False,
                 extra_topics=('diagnostics_text',))
    with BagReader(tmp_path / 'robot') as bag:
        assert bag.namespace == '/fish7'
        kinds = [m[0] for m in bag.lateral_line_messages()]
        assert bag.relative('/fish7/pressure/p0') == 'pressure/p0'
        assert bag.relative('/other/pressure/p0') is None
    assert kinds.count('pressure') == 27 and kinds.count('imu') == 3
    assert 'truth' not in kinds and 'flow_on' not in kinds


def test_namespace_detection():
    assert detect_namespace(['/pressure/p0', '/imu/data_raw', '/rosout']) == ''
    assert detect_namespace(['/a/b/pressure/pl3', '/a/b/relative_states']) == '/a/b'
    with pytest.raises(ValueError, match='several namespaces'):
        detect_namespace(['/fish1/pressure/p0', '/fish2/pressure/p0'])
    with pytest.raises(ValueError, match='no lateral line topics'):
        detect_namespace(['/rosout', '/chatter'])


def test_several_robots_need_a_namespace(tmp_path):
    with BagWriter(tmp_path / 'two', namespace='') as bag:
        for name in ('fish1/pressure/p0', 'fish2/pressure/p0'):
            bag.add_topic(name, 'sensor_msgs/msg/FluidPressure', SENSOR_DATA_QOS)
            bag.write(name, START_NS, pressure(START_NS, 1e5))
    with pytest.raises(ValueError, match='several namespaces'):
        with BagReader(tmp_path / 'two'):
            pass
    with BagReader(tmp_path / 'two', namespace='fish2') as bag:
        assert [m[2] for m in bag.lateral_line_messages()] == ['P0']


def test_playback_qos_follows_the_recorded_offers():
    assert playback_qos((), sensor_topic=True) == SENSOR_DATA_QOS
    assert playback_qos((), sensor_topic=False) == RELIABLE_QOS
    mixed = playback_qos((RELIABLE_QOS, SENSOR_DATA_QOS._replace(depth=3)), sensor_topic=False)
    assert mixed.reliability == QosReliability.BEST_EFFORT and mixed.depth == 10
    latched = RELIABLE_QOS._replace(durability=QosDurability.TRANSIENT_LOCAL, depth=1)
    assert playback_qos((latched,), False).durability == QosDurability.TRANSIENT_LOCAL
    assert playback_qos((latched, RELIABLE_QOS), False).durability == QosDurability.VOLATILE


def test_errors_name_the_bag(tmp_path):
    with pytest.raises(FileNotFoundError, match='missing_bag'):
        BagReader(tmp_path / 'missing_bag')
    write_frames(tmp_path / 'bag', 1)
    with pytest.raises(ValueError, match='exists'):
        BagWriter(tmp_path / 'bag')
    with pytest.raises(ValueError, match='unknown storage'):
        BagWriter(tmp_path / 'other', storage='bag1')
