"""
bag_replay on a real ROS graph: recorded messages, QoS and names; replay -> estimator node.

The equivalence test replays a recorded yaw sweep at its recorded timing into the
estimator node (started with the package's params.yaml, as the launch file does, on the
per-sensor input the bag holds) and compares every estimate it publishes with
``lateral-line evaluate``'s on the same bag; a second one publishes the bag's frames
whole, as the driver's ``lateral_line/frame``, into the estimator on its default input
and compares the same way.
"""

import dataclasses
import math
from pathlib import Path
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped
from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.settings import read_params_file
from lateral_line_estimator.frame_record import FRAME_TOPIC
from lateral_line_estimator.layout import NOMINAL, SENSORS
from lateral_line_estimator.nodes.bag_replay import BagReplayNode, PARAMETERS
from lateral_line_estimator.nodes.diagnostics import DIAGNOSTICS_TOPIC
from lateral_line_estimator.nodes.estimate_messages import decode_relative_states
from lateral_line_estimator.nodes.estimator_node import EstimatorNode
from lateral_line_estimator.nodes.frame_message import FrameMessage
from lateral_line_estimator.offline.bag_evaluation import estimate_bag
from lateral_line_estimator.offline.bag_recording import record_bag, RecordSettings
from lateral_line_estimator.offline.bagio import BagReader, IMU_TOPIC, PRESSURE_TOPICS
from lateral_line_estimator.paths import default_params_file
from lateral_line_estimator.sim.schedule import Schedule
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, Imu, PointCloud2
from std_msgs.msg import Bool, Float64MultiArray
from support.bag_data import SWEEP, SWEEP_FRAMES, SWEEP_SEED
from support.ros_graph import outputs_matched, RosGraph, wait_for
import yaml

BEST_EFFORT = QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT)
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
#: The estimator's outputs that the parity tests compare with evaluate.
ESTIMATE_OUTPUTS = [(Float64MultiArray, 'relative_states', RELIABLE),
                    (PoseWithCovarianceStamped, 'relative_pose', RELIABLE)]
ESTIMATE_LEAVES = [topic for _, topic, _ in ESTIMATE_OUTPUTS]
SENSOR_TOPICS = [*PRESSURE_TOPICS.values(), IMU_TOPIC]
SHORT_FRAMES = 150


@pytest.fixture
def graph():
    ros = RosGraph()
    yield ros
    ros.close()


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    """Record 3 s (1 s of still water) under the robot namespace /fish2."""
    path = tmp_path_factory.mktemp('replay') / 'short'
    record_bag(path, Schedule.steady(NOMINAL.replace(A=0.3), 2.0, lead_in_s=1.0),
               RecordSettings(seed=5, namespace='/fish2'))
    return path


def bag_messages(path, kind):
    with BagReader(path) as bag:
        return [message for message in bag.lateral_line_messages() if message[0] == kind]


class Listener:
    """Keep every message of the given (type, topic, QoS) subscriptions."""

    def __init__(self, graph, subscriptions):
        node = graph.add(rclpy.create_node('listener', namespace=graph.namespace,
                                           context=graph.context))
        self.received = {topic: [] for _, topic, _ in subscriptions}
        self.subscriptions = [node.create_subscription(msgtype, topic, self.received[topic]
                                                       .append, qos)
                              for msgtype, topic, qos in subscriptions]

    def matched(self):
        return all(sub.get_publisher_count() > 0 for sub in self.subscriptions)


def replay_node(graph, bag, **parameters):
    overrides = [Parameter('bag', value=str(bag))]
    overrides += [Parameter(name, value=value) for name, value in parameters.items()]
    return graph.add(BagReplayNode(namespace=graph.namespace, context=graph.context,
                                   parameter_overrides=overrides))


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def test_replay_publishes_the_recorded_messages_with_their_qos_and_timing(graph, short_bag):
    listener = Listener(graph, [(FluidPressure, 'pressure/p0', BEST_EFFORT),
                                (Imu, 'imu/data_raw', BEST_EFFORT),
                                (Float64MultiArray, 'ground_truth/relative_states', RELIABLE),
                                (Bool, 'ground_truth/flow_on', RELIABLE)])
    replay = replay_node(graph, short_bag, rate=2.0, start_delay_s=0.5)
    assert replay.recorded_namespace == '/fish2'
    publishers = replay.publishers_by_topic
    assert len(publishers) == 12
    # The recorded namespace is replaced by the node's own.
    assert publishers['/fish2/pressure/p0'].topic_name == f'{graph.namespace}/pressure/p0'
    assert publishers['/fish2/pressure/p0'].qos_profile.reliability == \
        ReliabilityPolicy.BEST_EFFORT
    assert publishers['/fish2/ground_truth/flow_on'].qos_profile.reliability == \
        ReliabilityPolicy.RELIABLE
    assert wait_for(listener.matched)
    start = time.monotonic()
    replay.start()
    assert replay.finished.wait(30)
    elapsed = time.monotonic() - start
    # 3 s of recorded time at twice the speed, after the 0.5 s delay.
    assert 0.5 + 0.95 * 1.49 < elapsed < 0.5 + 1.49 + 2.0
    truth = listener.received['ground_truth/relative_states']
    flow_on = listener.received['ground_truth/flow_on']
    assert wait_for(lambda: len(truth) == len(flow_on) == SHORT_FRAMES)
    expected = {m[3]: m[4] for m in bag_messages(short_bag, 'pressure') if m[2] == 'P0'}
    pressures = listener.received['pressure/p0']
    assert len(pressures) >= 0.98 * SHORT_FRAMES  # best effort: a rare loss is allowed
    assert all(message.fluid_pressure == expected[stamp_ns(message.header)]
               for message in pressures)
    assert [message.data for message in flow_on] == [m[2] for m in
                                                     bag_messages(short_bag, 'flow_on')]
    assert replay.published['/fish2/imu/data_raw'] == SHORT_FRAMES


def test_topics_parameter_and_rate_zero(graph, short_bag):
    listener = Listener(graph, [(FluidPressure, 'pressure/p0', BEST_EFFORT)])
    replay = replay_node(graph, short_bag, rate=0.0, start_delay_s=0.0,
                         topics=['pressure/p0', '/fish2/imu/data_raw'])
    assert set(replay.publishers_by_topic) == {'/fish2/pressure/p0', '/fish2/imu/data_raw'}
    assert wait_for(listener.matched)
    start = time.monotonic()
    replay.start()
    assert replay.finished.wait(30)
    assert time.monotonic() - start < 1.5  # 3 s of recording, as fast as possible
    assert replay.published == {'/fish2/pressure/p0': SHORT_FRAMES,
                                '/fish2/imu/data_raw': SHORT_FRAMES}
    with pytest.raises(ValueError, match='no topic to replay'):
        replay_node(graph, short_bag, topics=['pressure/nothing'])


def test_node_process_replays_then_exits_and_rejects_a_bad_bag(graph, short_bag, tmp_path):
    listener = Listener(graph, [(Bool, 'ground_truth/flow_on', RELIABLE)])
    command = [sys.executable, '-m', 'lateral_line_estimator.nodes.bag_replay', '--ros-args',
               '-r', f'__ns:={graph.namespace}', '-p', 'rate:=0.0', '-p', 'start_delay_s:=5.0']
    process = subprocess.run([*command, '-p', f'bag:={short_bag}'], timeout=60)
    assert process.returncode == 0
    received = listener.received['ground_truth/flow_on']
    assert wait_for(lambda: len(received) == SHORT_FRAMES, 5) or received
    # A new process is discovered within about 3.5 s here (the start delay covers it); on
    # a host loaded even more the start may be missed, but what arrives is the bag's end,
    # in order (reliable), and the end arrives before the node exits.
    expected = [m[2] for m in bag_messages(short_bag, 'flow_on')]
    assert [message.data for message in received] == expected[len(expected) - len(received):]
    failed = subprocess.run([*command, '-p', f'bag:={tmp_path / "missing"}'], timeout=60,
                            capture_output=True, text=True)
    assert failed.returncode == 1 and 'missing' in failed.stderr


def estimator_as_launched(graph, bundle, input_topics):
    """Start the estimator with params.yaml's values (as the launch file passes them)."""
    settings = read_params_file(default_params_file())
    overrides = [Parameter(name, value=value)
                 for name, value in dataclasses.asdict(settings).items()
                 if name not in ('models_dir', 'states', 'input_topics')]
    overrides.append(Parameter('models_dir', value=str(bundle)))
    overrides.append(Parameter('input_topics', value=input_topics))
    estimator = graph.add(EstimatorNode(namespace=graph.namespace, context=graph.context,
                                        parameter_overrides=overrides))
    return estimator, settings


def check_equals_evaluate(estimator, listener, bundle, bag, settings):
    """Every estimate equals ``evaluate``'s at its stamp, but around damaged frames."""
    counts = estimator.sync.counts
    received_states = listener.received['relative_states']
    received_poses = listener.received['relative_pose']
    # Once the estimator has found the stream lost, every frame's estimate is out, and the
    # lost-stream estimates follow them in order (reliable): the first ones are the frames'.
    assert wait_for(lambda: estimator.stream_lost, 10)
    frames = counts.complete + counts.partial
    assert wait_for(lambda: min(len(received_states), len(received_poses)) > frames, 5)
    states, poses = received_states[:frames], received_poses[:frames]

    expected = estimate_bag(load_bundle(bundle), bag, settings=settings)
    row_of = {int(stamp): row for row, stamp in enumerate(expected.stamp_ns)}
    # Messages the best-effort transport dropped: frames missing any of their ten.
    damaged_frames = SWEEP_FRAMES - counts.complete
    mismatched = 0
    for pose, message in zip(poses, states):
        row = row_of[stamp_ns(pose.header)]
        values, stds = decode_relative_states(message)
        for state in expected.values:
            valid = expected.flags[state][row] == 0
            want = (expected.values[state][row], expected.stds[state][row]) if valid \
                else (math.nan, math.nan)
            if not np.array_equal(want, (values[state], stds[state]), equal_nan=True):
                mismatched += 1
                break
    print(f'{len(poses)} estimates compared, {damaged_frames} frames with dropped '
          f'messages, {counts.late_messages} late messages, {mismatched} mismatches')
    assert damaged_frames <= 0.02 * SWEEP_FRAMES
    # Once the bag is over the estimator says the stream stopped: every state NaN.
    for message in received_states[frames:]:
        values, stds = decode_relative_states(message)
        assert all(math.isnan(value) for value in values.values())
    # A held pressure reaches the smoothing, feature and aggregation windows; a held IMU
    # reading also the attitude low-pass, whose memory of it is below 1 % after 5 time
    # constants (it decays, never exactly: so the bound, not equality, after a drop).
    pretreatment = load_bundle(bundle).pretreatment
    attitude_frames = round(5 * pretreatment.attitude_tau_s * pretreatment.rate_hz)
    assert mismatched <= damaged_frames * (max(expected.settle_frames.values())
                                           + attitude_frames)
    if damaged_frames == 0:
        assert mismatched == 0 and len(poses) == SWEEP_FRAMES


def replayed_into_the_estimator(graph, bundle, bag, input_topics, topics):
    """Replay ``topics`` of ``bag`` at its timing into an estimator as launched."""
    estimator, settings = estimator_as_launched(graph, bundle, input_topics)
    listener = Listener(graph, ESTIMATE_OUTPUTS)
    replay = replay_node(graph, bag, rate=1.0, start_delay_s=1.0, topics=topics)
    assert wait_for(lambda: listener.matched() and outputs_matched(estimator, *ESTIMATE_LEAVES)
                    and all(publisher.get_subscription_count() > 0
                            for publisher in replay.publishers_by_topic.values()))
    replay.start()
    assert replay.finished.wait(60)
    return estimator, settings, listener


def test_replay_into_the_estimator_node_equals_evaluate(graph, bag_bundle, sweep_bag):
    """Estimates at every stamp equal, except around frames with dropped messages."""
    # The bag has the per-sensor topics only (recorded before the whole-frame one).
    estimator, settings, listener = replayed_into_the_estimator(
        graph, bag_bundle, sweep_bag, 'sensors', SENSOR_TOPICS)
    check_equals_evaluate(estimator, listener, bag_bundle, sweep_bag, settings)


def test_a_bag_of_whole_frames_replayed_into_the_estimator_node_equals_evaluate(
        graph, bag_bundle, sweep_bag, tmp_path):
    """A bag of the driver's lateral_line/frame, as the robot records it, replays too."""
    frames_bag = tmp_path / 'frames'
    record_bag(frames_bag, SWEEP, RecordSettings(seed=SWEEP_SEED, input_topics=('frame',)))
    estimator, settings, listener = replayed_into_the_estimator(
        graph, bag_bundle, frames_bag, 'frame', [FRAME_TOPIC])
    # evaluate on the per-sensor recording of the same session: the same frames.
    check_equals_evaluate(estimator, listener, bag_bundle, sweep_bag, settings)
    assert estimator.bad_frame_messages == 0


def bag_frames(path):
    """Return the bag's frames whole: [(stamp ns, nine pressures Pa or NaN, accel, gyro)]."""
    frames = {}

    def frame(stamp):
        return frames.setdefault(stamp, [np.full(len(SENSORS), math.nan), None, None])

    with BagReader(path) as bag:
        for kind, _, *fields in bag.lateral_line_messages():
            if kind == 'pressure':
                sensor, stamp, value = fields
                frame(stamp)[0][SENSORS.index(sensor)] = value
            elif kind == 'imu':
                stamp, accel, gyro = fields
                frame(stamp)[1:] = [accel.tolist(), gyro.tolist()]
    return [(stamp, *frames[stamp]) for stamp in sorted(frames)]


def test_the_bag_as_whole_frames_into_the_estimator_node_equals_evaluate(graph, bag_bundle,
                                                                         sweep_bag):
    """The frame input gives evaluate's estimates too: the bag's frames, published whole."""
    estimator, settings = estimator_as_launched(graph, bag_bundle, 'frame')
    listener = Listener(graph, ESTIMATE_OUTPUTS)
    board = graph.add(rclpy.create_node('board', namespace=graph.namespace,
                                        context=graph.context))
    publisher = board.create_publisher(PointCloud2, FRAME_TOPIC, RELIABLE)
    assert wait_for(lambda: listener.matched() and outputs_matched(estimator, *ESTIMATE_LEAVES)
                    and publisher.get_subscription_count() > 0)
    frames = bag_frames(sweep_bag)
    assert len(frames) == SWEEP_FRAMES
    message = FrameMessage('lateral_line/array')
    start = time.monotonic()
    for index, (stamp, pressure, accel, gyro) in enumerate(frames):
        imu_valid = accel is not None
        publisher.publish(message.fill(
            Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
            np.nan_to_num(pressure).tolist(), np.isfinite(pressure).tolist(),
            accel if imu_valid else (0.0,) * 3, gyro if imu_valid else (0.0,) * 3,
            imu_valid))
        time.sleep(max(0.0, start + (index + 1) * 0.01 - time.monotonic()))  # 100 Hz
    check_equals_evaluate(estimator, listener, bag_bundle, sweep_bag, settings)


def test_a_looped_bag_is_estimated_on_every_pass(graph, bag_bundle, short_bag):
    """Each pass starts at the bag's first stamp again: a new stream, not late messages."""
    estimator, _ = estimator_as_launched(graph, bag_bundle, 'sensors')
    listener = Listener(graph, [(PoseWithCovarianceStamped, 'relative_pose', RELIABLE),
                                (DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE)])
    replay = replay_node(graph, short_bag, rate=2.0, start_delay_s=0.5, loop=True,
                         topics=SENSOR_TOPICS)
    assert wait_for(lambda: listener.matched() and outputs_matched(estimator, 'relative_pose')
                    and all(publisher.get_subscription_count() > 0
                            for publisher in replay.publishers_by_topic.values()))
    replay.start()
    assert wait_for(lambda: replay.loops >= 2, 30)
    graph.remove(replay)
    # Every frame it sent has been estimated once the estimator finds the stream lost.
    assert wait_for(lambda: estimator.stream_lost)
    first_stamp, last_stamp = (stamp for stamp, *_ in bag_frames(short_bag)[::SHORT_FRAMES - 1])
    in_bag = [stamp_ns(pose.header) for pose in listener.received['relative_pose']
              if first_stamp <= stamp_ns(pose.header) <= last_stamp]
    passes = 1 + sum(later < earlier for earlier, later in zip(in_bag, in_bag[1:]))
    counts = estimator.sync.counts
    assert passes >= 2 and counts.stream_restarts == estimator.estimator.gaps == passes - 1
    # Every pass estimated, the last perhaps in part, but for frames whose messages the
    # best-effort transport dropped.
    assert len(in_bag) >= 0.98 * 2 * SHORT_FRAMES
    assert counts.late_messages <= 0.02 * len(in_bag) * len(SENSOR_TOPICS)
    # The diagnostics say so, once a report follows a restart.
    assert wait_for(lambda: any(
        status.level == DiagnosticStatus.WARN and 'restarted' in status.message
        for array in listener.received[DIAGNOSTICS_TOPIC] for status in array.status), 3)


def test_params_yaml_holds_every_parameter_with_its_default(graph, short_bag):
    params = yaml.safe_load((Path(__file__).parents[2] / 'config' / 'params.yaml').read_text())
    assert params['/**/bag_replay']['ros__parameters'] == {
        item.name: item.default for item in PARAMETERS}
    replay = replay_node(graph, short_bag)
    for name, default, *_ in PARAMETERS:
        descriptor = replay.describe_parameter(name)
        assert descriptor.description and descriptor.read_only
        if name not in ('bag', 'topics'):  # topics: declared by type, with no value
            assert replay.get_parameter(name).value == default
    with pytest.raises(ValueError, match='bag'):
        graph.add(BagReplayNode(namespace=graph.namespace, context=graph.context))
    with pytest.raises(ValueError, match='rate'):
        replay_node(graph, short_bag, rate=-1.0)


def test_loop_starts_again_until_stopped(graph, short_bag):
    replay = replay_node(graph, short_bag, rate=0.0, start_delay_s=0.0, loop=True,
                         topics=['ground_truth/flow_on'])
    replay.start()
    assert wait_for(lambda: replay.loops >= 2)
    assert not replay.finished.is_set()
    assert replay.published['/fish2/ground_truth/flow_on'] >= 2 * SHORT_FRAMES
    graph.remove(replay)
    assert replay.finished.is_set()
