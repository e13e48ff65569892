"""The estimator node on a real ROS graph, fed by a publisher replaying a simulated stream."""

import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import threading
import time

from lateral_line_estimator.estimation.estimator import EstimateFlag
from lateral_line_estimator.frame_record import FRAME_TOPIC
from lateral_line_estimator.layout import NOMINAL, SENSOR_TOPICS, STATES
from lateral_line_estimator.nodes.estimate_messages import (decode_relative_estimates,
                                                            decode_relative_states, INVALID_STD,
                                                            NOT_ESTIMATED, UNOBSERVED_VARIANCE)
from lateral_line_estimator.nodes.estimator_node import EstimatorNode
from lateral_line_estimator.nodes.frame_message import FrameMessage
from lateral_line_estimator.paths import default_models_dir
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
import rclpy.time
from sensor_msgs.msg import FluidPressure, Imu, PointCloud2
from std_srvs.srv import Trigger
from support.estimator_data import simulate, TARE_SAMPLES
from support.ros_graph import (EstimateCollector, outputs_matched, side_node, start_estimator,
                               wait_for)
import yaml

YAW = 0.35


class StreamPublisher:
    """
    Publishes a simulated recording as the driver would, on one of the estimator's inputs.

    ``input_topics`` 'frame': one ``lateral_line/frame`` per frame; 'sensors': nine
    pressures + IMU per frame.
    """

    def __init__(self, node, recording, rate_hz, input_topics='frame'):
        self.node, self.recording, self.period_s = node, recording, 1.0 / rate_hz
        self.whole_frames = input_topics == 'frame'
        if self.whole_frames:
            self.frame = node.create_publisher(PointCloud2, FRAME_TOPIC, qos_profile_sensor_data)
            self._frame_message = FrameMessage('lateral_line/array')
            self.publishers = [self.frame]
        else:
            self.pressure = [node.create_publisher(FluidPressure, f'pressure/{leaf}',
                                                   qos_profile_sensor_data)
                             for leaf in SENSOR_TOPICS]
            self.imu = node.create_publisher(Imu, 'imu/data_raw', qos_profile_sensor_data)
            self.publishers = [*self.pressure, self.imu]
        self.sent_stamps = []
        self._thread = threading.Thread(target=self._run, daemon=True)

    def matched(self):
        return all(p.get_subscription_count() > 0 for p in self.publishers)

    def start(self):
        # Matching is seen from the publisher's side first; give discovery a moment.
        time.sleep(0.5)
        self._thread.start()

    def join(self):
        self._thread.join()

    def _run(self):
        start = time.monotonic()
        # Stamps a period apart, as the driver's MCU-smoothed stamps are: the estimator
        # reads lost frames from the stamps, so send-time jitter must not look like one.
        first_ns = self.node.get_clock().now().nanoseconds
        period_ns = round(self.period_s * 1e9)
        for i in range(len(self.recording)):
            stamp = rclpy.time.Time(nanoseconds=first_ns + i * period_ns).to_msg()
            if self.whole_frames:
                self.frame.publish(self._frame_message.fill(
                    stamp, self.recording.pressure_pa[i].tolist(), [True] * len(SENSOR_TOPICS),
                    self.recording.accel_mps2[i].tolist(), self.recording.gyro_radps[i].tolist(),
                    True))
                self.sent_stamps.append((stamp.sec, stamp.nanosec))
                time.sleep(max(0.0, start + (i + 1) * self.period_s - time.monotonic()))
                continue
            for k, publisher in enumerate(self.pressure):
                message = FluidPressure(fluid_pressure=float(self.recording.pressure_pa[i, k]))
                message.header.stamp = stamp
                publisher.publish(message)
            imu = Imu()
            imu.header.stamp = stamp
            (imu.linear_acceleration.x, imu.linear_acceleration.y,
             imu.linear_acceleration.z) = self.recording.accel_mps2[i].tolist()
            (imu.angular_velocity.x, imu.angular_velocity.y,
             imu.angular_velocity.z) = self.recording.gyro_radps[i].tolist()
            self.imu.publish(imu)
            self.sent_stamps.append((stamp.sec, stamp.nanosec))
            time.sleep(max(0.0, start + (i + 1) * self.period_s - time.monotonic()))


@pytest.mark.parametrize('input_topics', ['frame', 'sensors'])
def test_estimates_every_frame_near_the_truth_and_retares_on_request(graph, small_bundle,
                                                                     input_topics):
    node = start_estimator(graph, small_bundle, aggregation_samples=25,
                           input_topics=input_topics)
    assert node.input_topics == input_topics
    collector = EstimateCollector(side_node(graph, 'collector'))
    publisher = StreamPublisher(side_node(graph, 'board'),
                                simulate(NOMINAL.replace(alpha=YAW), 200, seed=31), 50.0,
                                input_topics)
    assert wait_for(lambda: publisher.matched() and outputs_matched(node))
    publisher.start()
    publisher.join()
    frames = len(publisher.sent_stamps)
    # Once the estimator finds the stream lost it has estimated every frame it got, and
    # its lost-stream estimates follow in order (reliable): the first ones are the frames'.
    assert wait_for(lambda: node.stream_lost)
    counts = node.sync.counts
    estimated = counts.complete + counts.partial
    # One estimate per frame, stamped like the frame (best effort may lose a few).
    assert estimated >= 0.98 * frames, (estimated, frames, collector.estimator_values())
    assert wait_for(lambda: min(len(collector.estimates), len(collector.poses),
                                len(collector.states)) > estimated)
    estimates, poses = collector.estimates[:estimated], collector.poses[:estimated]
    states = [message for _, message in collector.states[:estimated]]
    assert {(p.header.stamp.sec, p.header.stamp.nanosec) for p in poses} \
        <= set(publisher.sent_stamps)
    assert poses[-1].header.frame_id == 'base_link'
    decoded = [decode_relative_states(message) for message in states]
    assert all(math.isnan(values['alpha']) for values, _ in decoded[:TARE_SAMPLES - 5])
    check_relative_estimates(estimates, states, poses, publisher.sent_stamps)
    yaw = np.array([values['alpha'] for values, _ in decoded[-100:]])
    assert np.isfinite(yaw).all() and abs(np.median(yaw) - YAW) < 0.1
    assert all(math.isnan(values['d']) for values, _ in decoded)  # no model for d
    assert np.isfinite([stds['alpha'] for _, stds in decoded[-100:]]).all()
    for pose in poses:
        covariance = np.array(pose.pose.covariance).reshape(6, 6)
        assert np.isfinite(covariance).all() and covariance[2, 2] == UNOBSERVED_VARIANCE
        q = pose.pose.pose.orientation
        assert np.isfinite([q.x, q.y, q.z, q.w]).all()
    last = poses[-1]
    assert 0.0 < np.array(last.pose.covariance)[35] < 0.1  # yaw observed: forest spread^2

    def frames_seen():
        values = collector.estimator_values()
        return int(values.get('frames_complete', 0)) + int(values.get('frames_partial', 0))

    assert wait_for(lambda: frames_seen() >= 0.98 * frames), collector.estimator_values()
    values = collector.estimator_values()
    assert values['tare'] == 'done' and int(values['frames_dropped']) == 0
    assert values['bundle'] == str(small_bundle) and values['trained_on_simulated_data'] == 'True'
    assert float(values['update_latency_median_ms']) > 0
    # The tare service: estimates invalid again until tare_samples more frames are in.
    client = side_node(graph, 'operator').create_client(Trigger, 'tare')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    assert wait_for(future.done) and future.result().success
    assert 'still' in future.result().message
    before = len(collector.states)
    second = StreamPublisher(side_node(graph, 'board2'),
                             simulate(NOMINAL.replace(alpha=YAW), 30, seed=32), 50.0,
                             input_topics)
    assert wait_for(lambda: second.matched())
    second.start()
    second.join()
    assert wait_for(lambda: len(collector.states) >= before + 60, timeout_s=5.0)
    again = [decode_relative_states(m)[0]['alpha'] for _, m in collector.states[before:]]
    assert all(math.isnan(value) for value in again[:TARE_SAMPLES - 5])
    assert collector.estimator_values().get('tare') in ('taring', 'done')


def check_relative_estimates(estimates, states, poses, sent_stamps):
    """relative_estimates: one per frame, the frame's stamp, relative_states' numbers, flags."""
    stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in estimates]
    assert stamps == [(p.header.stamp.sec, p.header.stamp.nanosec) for p in poses]
    assert set(stamps) <= set(sent_stamps)
    assert {m.header.frame_id for m in estimates} == {'base_link'}
    flags_seen = set()
    for message, array in zip(estimates, states, strict=True):
        record = decode_relative_estimates(message)
        values, stds = decode_relative_states(array)
        assert list(record) == list(STATES)
        for state, (value, std, flags) in record.items():
            assert math.isfinite(value) and math.isfinite(std)  # never NaN on this topic
            if math.isnan(values[state]):
                assert flags != 0 and (value, std) == (0.0, INVALID_STD), (state, record)
            else:
                assert flags == 0 and (value, std) == (values[state], stds[state])
        flags_seen.add(record['alpha'][2])
        assert record['d'][2] == NOT_ESTIMATED  # the small bundle has no model for d
    # The tare, then the window filling, then valid estimates, each with its own flag.
    assert {EstimateFlag.TARING.value, 0} <= flags_seen, flags_seen
    assert estimates[0].fields[1].name == 'd_std'


def test_publishes_at_the_configured_rate(graph, small_bundle):
    start_estimator(graph, small_bundle, publish_rate_hz=10.0)
    collector = EstimateCollector(side_node(graph, 'collector'))
    publisher = StreamPublisher(side_node(graph, 'board'),
                                simulate(NOMINAL, 100, seed=33), 50.0)
    assert wait_for(lambda: publisher.matched())
    publisher.start()
    publisher.join()
    arrivals = np.array([t for t, _ in collector.states])
    # 3 s of frames at 50 Hz, published at 10 Hz: about 30 messages, evenly spaced.
    assert 24 <= len(arrivals) <= 32
    assert np.median(np.diff(arrivals)) == pytest.approx(0.1, abs=0.02)


def test_a_corrupt_bundle_stops_the_node_with_one_clear_message(small_bundle, tmp_path):
    broken = tmp_path / 'bundle'
    shutil.copytree(small_bundle, broken)
    data = bytearray((broken / 'alpha.npz').read_bytes())
    data[100] ^= 0xFF
    (broken / 'alpha.npz').write_bytes(bytes(data))
    result = subprocess.run(
        [sys.executable, '-m', 'lateral_line_estimator.nodes.estimator_node', '--ros-args',
         '-r', '__ns:=/t_corrupt_bundle', '-p', f'models_dir:={broken}'],
        capture_output=True, text=True, timeout=60, env=dict(os.environ),
        cwd=Path(__file__).parent)
    assert result.returncode == 1
    lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert 'alpha.npz' in lines[0] and 'checksum mismatch' in lines[0]


def test_params_yaml_holds_every_parameter_with_its_default(graph, small_bundle):
    params_file = Path(__file__).resolve().parents[2] / 'config' / 'params.yaml'
    defaults = yaml.safe_load(params_file.read_text())['/**/estimator']['ros__parameters']
    node = graph.add(EstimatorNode(
        namespace=graph.namespace, context=graph.context,
        cli_args=['--ros-args', '--params-file', str(params_file)],
        parameter_overrides=[Parameter('models_dir',
                                       value=str(small_bundle))]))
    rclpy_own = {'use_sim_time', 'start_type_description_service'}
    declared = set(node.get_parameters_by_prefix('')) - rclpy_own
    assert declared == set(defaults)
    for name, default in defaults.items():
        if name not in ('models_dir', 'states'):
            assert node.get_parameter(name).value == default, name
    assert node.estimator.states == ('f', 'alpha')
    assert node.estimator.aggregation == defaults['aggregation']


def test_the_default_bundle_is_the_installed_one_else_the_source_tree(tmp_path, monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    source_models = Path(__file__).resolve().parents[2] / 'models'
    assert default_models_dir() == source_models
    index = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'lateral_line_estimator').write_text('')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert default_models_dir() == tmp_path / 'share' / 'lateral_line_estimator' / 'models'


def test_a_negative_publish_rate_is_refused(graph, small_bundle):
    with pytest.raises(ValueError, match='parameter publish_rate_hz must be from 0.0 to 1000.0'):
        start_estimator(graph, small_bundle, publish_rate_hz=-1.0)
