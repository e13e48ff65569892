"""``lateral-line record``: simulated sessions written through the robot's byte path."""

import json
import math
import os
from pathlib import Path
import signal

from lateral_line_estimator import cli
from lateral_line_estimator.driver.protocol import BinaryFrameParser, encode_binary
from lateral_line_estimator.driver.readings import readings_from_frame
from lateral_line_estimator.frame_record import FRAME_TOPIC
from lateral_line_estimator.layout import NOMINAL, SENSORS, STATE_SPECS, STATES
from lateral_line_estimator.nodes.driver_messages import DriverMessages
from lateral_line_estimator.nodes.estimate_messages import decode_relative_states
from lateral_line_estimator.nodes.serial_driver import PARAMETERS
from lateral_line_estimator.offline.bag_recording import (board_frames, DEFAULT_START_TIME_NS,
                                                          FRAME_ID_PREFIX, IMU_FRAME_ID,
                                                          record_bag, truncated)
from lateral_line_estimator.offline.bagio import (BagReader, RECORDED_TOPICS, recorded_topics,
                                                  SENSOR_DATA_QOS)
from lateral_line_estimator.sim import FlumeSimulator
from lateral_line_estimator.sim.schedule import Schedule
import numpy as np
import pytest
import rclpy.serialization
import rclpy.time
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64MultiArray

PERIOD_NS = 20_000_000

#: The bags are checked against the driver's own rclpy messages.
pytestmark = pytest.mark.ros


def record(capsys, path, *options):
    """Run ``lateral-line record --json``; return the summary it prints."""
    assert cli.main(['record', '--out', str(path), '--json', *options]) == 0
    return json.loads(capsys.readouterr().out)


def read_all(path, namespace=None):
    """Return (topics, [(relative topic, msgtype, log ns, bytes)]) of a bag."""
    with BagReader(path, namespace) as bag:
        messages = [(bag.relative(name), msgtype, log_ns, bytes(data))
                    for name, msgtype, log_ns, data in bag.raw_messages()]
        return bag.topics, messages


def decoded(path, kind):
    with BagReader(path) as bag:
        return [message for message in bag.lateral_line_messages() if message[0] == kind]


@pytest.fixture(scope='module')
def steady(tmp_path_factory):
    """Record a 6 s session, both inputs: 2 s of still water, then yaw 0.35 rad, f 0.6 Hz."""
    path = tmp_path_factory.mktemp('record') / 'steady'
    code = cli.main(['record', '--out', str(path), '--state', 'alpha=0.35', '--state', 'f=0.6',
                     '--lead-in-s', '2', '--duration', '6', '--seed', '4', '--json',
                     '--input-topics', 'sensors', 'frame'])
    assert code == 0
    return path


def test_state_session_holds_the_simulated_samples_truth_and_stamps(steady):
    state = NOMINAL.replace(alpha=0.35, f=0.6)
    recording = FlumeSimulator(rate_hz=50.0, seed=4).run(
        Schedule.steady(state, 4.0, lead_in_s=2.0))
    assert len(recording) == 300
    topics, messages = read_all(steady)
    assert {name: (topic.msgtype, topic.qos[0]) for name, topic in topics.items()} == {
        f'/{topic}': recorded for topic, recorded in RECORDED_TOPICS.items()}
    assert all(topic.count == 300 for topic in topics.values())
    pressures = decoded(steady, 'pressure')
    by_sensor = {sensor: [m for m in pressures if m[2] == sensor] for sensor in SENSORS}
    for index, sensor in enumerate(SENSORS):
        values = [m[4] for m in by_sensor[sensor]]
        np.testing.assert_array_equal(values, recording.pressure_pa[:, index])
        # The header stamp is the log time: ground truth aligns with it.
        assert all(m[1] == m[3] for m in by_sensor[sensor])
    stamps = np.array([m[3] for m in by_sensor['P0']])
    assert set(np.diff(stamps)) == {PERIOD_NS}
    assert DEFAULT_START_TIME_NS < stamps[0] < DEFAULT_START_TIME_NS + 1_000_000
    imu = decoded(steady, 'imu')
    np.testing.assert_array_equal([m[3] for m in imu],
                                  np.round(recording.accel_mps2 * 1000) / 1000)
    np.testing.assert_array_equal([m[4] for m in imu],
                                  np.round(recording.gyro_radps * 1000) / 1000)
    truth = decoded(steady, 'truth')
    np.testing.assert_array_equal([m[2] for m in truth], recording.state)
    assert [m[1] for m in truth] == list(stamps)
    assert all((m[3] == 0).all() for m in truth)
    flow = [m[2] for m in decoded(steady, 'flow_on')]
    assert flow == [False] * 100 + [True] * 200


def test_messages_equal_the_serial_drivers(steady):
    defaults = {item.name: item.default for item in PARAMETERS}
    assert (FRAME_ID_PREFIX, IMU_FRAME_ID) == (defaults['frame_id_prefix'],
                                               defaults['imu_frame_id'])
    _, messages = read_all(steady)
    recording = FlumeSimulator(rate_hz=50.0, seed=4).run(
        Schedule.steady(NOMINAL.replace(alpha=0.35, f=0.6), 4.0, lead_in_s=2.0))
    driver = DriverMessages(defaults['frame_id_prefix'], defaults['imu_frame_id'])
    parser = BinaryFrameParser()
    stamps = sorted({log_ns for _, _, log_ns, _ in messages})
    for row in (0, 1, 150, 299):
        (frame,) = parser.feed(encode_binary(board_frames(recording[row:row + 1], 50.0)[0]))
        readings = readings_from_frame(frame)
        stamp = rclpy.time.Time(nanoseconds=stamps[row]).to_msg()
        recorded = {topic: data for topic, _, log_ns, data in messages if log_ns == stamps[row]}
        published = [(f'pressure/{sensor.lower()}', driver.pressure(readings, stamp, index))
                     for index, sensor in enumerate(SENSORS)]
        published.append(('imu/data_raw', driver.imu(readings, stamp)))
        published.append((FRAME_TOPIC, rclpy.serialization.deserialize_message(
            driver.frame(readings, stamps[row]), PointCloud2)))
        assert len(published) == 11
        for topic, message in published:
            # CDR padding bytes are unspecified (rclpy leaves old buffer bytes in them):
            # compare the messages, and the encoded sizes.
            data = recorded[topic]
            assert rclpy.serialization.deserialize_message(data, type(message)) == message
            assert len(rclpy.serialization.serialize_message(message)) == len(data)
        truth = rclpy.serialization.deserialize_message(
            recorded['ground_truth/relative_states'], Float64MultiArray)
        values, stds = decode_relative_states(truth)
        assert [values[state] for state in STATES] == list(recording.state[row])
        assert set(stds.values()) == {0.0}


def test_schedule_file_is_cut_to_the_duration_in_sqlite3_under_a_namespace(tmp_path, capsys):
    schedule = tmp_path / 'session.yaml'
    schedule.write_text('lead_in_s: 1.0\nbase: {A: 0.2}\nsteps:\n'
                        '  - {duration_s: 2.0, alpha: 0.2}\n'
                        '  - {duration_s: 2.0, alpha: -0.1, d: 0.015, f: 0.9}\n')
    summary = record(capsys, tmp_path / 'bag', '--schedule', str(schedule), '--duration', '4',
                     '--storage', 'sqlite3', '--namespace', '/fish3', '--seed', '2')
    assert summary['frames'] == 200 and summary['lead_in_s'] == 1.0
    assert (tmp_path / 'bag' / 'bag.db3').exists()
    topics, _ = read_all(tmp_path / 'bag')
    assert set(topics) == {f'/fish3/{topic}' for topic in recorded_topics(('sensors',))}
    assert topics['/fish3/pressure/pl2'].qos == (SENSOR_DATA_QOS,)
    truth = np.array([m[2] for m in decoded(tmp_path / 'bag', 'truth')])
    alpha, d, f, amplitude = (truth[:, STATES.index(name)] for name in ('alpha', 'd', 'f', 'A'))
    assert set(alpha[:150]) == {0.2} and set(alpha[150:]) == {-0.1}
    assert set(d[150:]) == {0.015} and set(f[150:]) == {0.9} and set(amplitude) == {0.2}
    flow = [m[2] for m in decoded(tmp_path / 'bag', 'flow_on')]
    assert flow == [False] * 50 + [True] * 150


def test_sweep_steps_a_state_through_its_grid_with_the_others_held(tmp_path, capsys):
    summary = record(capsys, tmp_path / 'sweep', '--sweep', 'f', '--step-s', '1',
                     '--lead-in-s', '1', '--state', 'alpha=0.1')
    assert summary['frames'] == 50 * (1 + len(STATE_SPECS['f'].grid))
    truth = np.array([m[2] for m in decoded(tmp_path / 'sweep', 'truth')])
    f = truth[50:, STATES.index('f')].reshape(-1, 50)
    assert list(f[:, 0]) == list(STATE_SPECS['f'].grid) and (f == f[:, :1]).all()
    assert set(truth[:, STATES.index('alpha')]) == {0.1}
    assert cli.main(['record', '--out', str(tmp_path / 'x'), '--schedule', 'any.yaml',
                     '--state', 'A=0.1']) == 1
    assert 'exclude each other' in capsys.readouterr().err


def test_sigint_while_writing_stops_between_frames_and_leaves_a_whole_bag(tmp_path):
    sent = []

    def interrupt_once(written, total):
        if not sent:
            sent.append(written)
            os.kill(os.getpid(), signal.SIGINT)

    handler = signal.getsignal(signal.SIGINT)
    summary = record_bag(tmp_path / 'bag', Schedule.steady(NOMINAL, 20.0, lead_in_s=2.0),
                         progress=interrupt_once)
    # Python's handler is back, and the recording stopped at the next frame.
    assert signal.getsignal(signal.SIGINT) is handler
    assert summary['interrupted'] and summary['frames'] == sent[0]
    with BagReader(tmp_path / 'bag') as bag:
        kinds = [message[0] for message in bag.lateral_line_messages()]
    assert kinds.count('imu') == sent[0]
    assert set(kinds) == {'pressure', 'imu', 'truth', 'flow_on'}


def test_truncated_cuts_or_holds_the_last_step():
    schedule = Schedule.sweep('alpha', [0.1, 0.2], 3.0, lead_in_s=2.0)
    assert truncated(schedule, None) is schedule
    cut = truncated(schedule, 4.0)
    assert [s.duration_s for s in cut.segments] == [2.0, 2.0]
    held = truncated(schedule, 10.0)
    assert [s.duration_s for s in held.segments] == [2.0, 3.0, 5.0]
    assert held.segments[-1].state.alpha == 0.2
    with pytest.raises(ValueError, match='positive'):
        truncated(schedule, 0.0)


def test_a_bag_depends_on_its_command_line_only(tmp_path, capsys):
    options = ('--state', 'A=0.3', '--lead-in-s', '1', '--duration', '2', '--seed', '9')
    record(capsys, tmp_path / 'one', *options)
    record(capsys, tmp_path / 'two', *options)
    record(capsys, tmp_path / 'other', *options[:-1], '10')
    assert read_all(tmp_path / 'one')[1] == read_all(tmp_path / 'two')[1]
    assert read_all(tmp_path / 'one')[1] != read_all(tmp_path / 'other')[1]


def test_bad_requests_fail_with_a_message(tmp_path, capsys, steady):
    assert cli.main(['record', '--out', str(steady)]) == 1
    assert 'exists already' in capsys.readouterr().err
    assert cli.main(['record', '--out', str(tmp_path / 'a'), '--lead-in-s', '2',
                     '--duration', '1.5']) == 1
    assert 'leaves no flow' in capsys.readouterr().err
    assert cli.main(['record', '--out', str(tmp_path / 'b'), '--state', 'yaw=0.1']) == 1
    assert 'NAME=VALUE' in capsys.readouterr().err
    assert not (tmp_path / 'a').exists() and not (tmp_path / 'b').exists()
    assert math.isclose(DEFAULT_START_TIME_NS * 1e-9, 1767225600.0)


SHIPPED_BAGS = {'yaw_sweep': 1, 'amplitude_sweep': 2, 'joint_session': 3}
BAGS = Path(__file__).resolve().parents[2] / 'bags'


@pytest.mark.parametrize('name', SHIPPED_BAGS)
def test_shipped_bags_are_what_their_documented_commands_make(tmp_path, capsys, name):
    seed = SHIPPED_BAGS[name]
    schedule = f'bags/schedules/{name}.yaml'
    assert f'lateral-line record --schedule {schedule} --seed {seed} --out bags/{name}' in \
        (BAGS / 'README.md').read_text()
    # The first 8 s (the 6 s lead-in and 2 s of flow) are recorded again and compared.
    record(capsys, tmp_path / name, '--schedule', str(BAGS.parent / schedule), '--seed',
           str(seed), '--duration', '8')
    _, fresh = read_all(tmp_path / name)
    _, shipped = read_all(BAGS / name)
    last = max(log_ns for _, _, log_ns, _ in fresh)
    key = (lambda message: (message[2], message[0]))
    assert sorted(fresh, key=key) == sorted((m for m in shipped if m[2] <= last), key=key)
    flow = [m[2] for m in decoded(BAGS / name, 'flow_on')]
    assert flow[:300] == [False] * 300 and all(flow[300:])


def test_shipped_bags_stay_small():
    size = sum(path.stat().st_size for path in BAGS.rglob('*') if path.is_file())
    assert size < 20e6
