"""
The whole-frame topic ``lateral_line/frame`` on a real graph: driver out, estimator in.

The driver on a real pseudo-terminal publishes one frame message per board frame, with
the stamp and the values its per-sensor messages carry and its withheld readings marked;
two estimators, one on each input, give identical estimates for the same frames; a
malformed frame message is counted and ignored, and so is an update that raises.
"""

import math
import os
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from lateral_line_estimator.driver.protocol import encode, encode_binary
from lateral_line_estimator.estimation.estimator import EstimateFlag
from lateral_line_estimator.frame_record import decode_frame, FRAME_TOPIC
from lateral_line_estimator.layout import NOMINAL, SENSOR_TOPICS
from lateral_line_estimator.nodes.estimate_messages import decode_relative_estimates
from lateral_line_estimator.nodes.frame_message import FrameMessage
from lateral_line_estimator.sim.board import board_frames
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2, PointField
from support.driver_io import frames_with_faults, open_pty, published_counts_with_faults
from support.estimator_data import RATE_HZ, simulate, TARE_SAMPLES
from support.ros_graph import (connected, EstimateCollector, outputs_matched, side_node,
                               start_estimator, SUBSCRIBER_QOS, wait_for)

YAW = 0.35


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def test_the_driver_publishes_each_frame_whole_with_the_per_sensor_stamp_and_values(graph):
    master, path = open_pty()
    collector = graph.collector()
    frames_received = []
    side_node(graph, 'frames').create_subscription(
        PointCloud2, FRAME_TOPIC, frames_received.append, SUBSCRIBER_QOS)
    driver = graph.driver(port=path, frame_id_prefix='ll/', diagnostics_period_s=0.2)
    assert wait_for(lambda: connected(driver, collector)
                    and driver._frame_publisher.subscriptions > 0)
    frames = frames_with_faults()  # PL3 flagged at 10, P0 out of range at 20, IMU at 30
    for frame in frames:
        os.write(master, encode(frame))
        time.sleep(0.02)
    # Every frame whole, and every reading the driver publishes on its own topic.
    expected = published_counts_with_faults(collector.pressure)
    assert wait_for(lambda: len(frames_received) == len(frames)
                    and collector.counts() == expected), (len(frames_received),
                                                          collector.counts())
    os.close(master)
    assert frames_received[0].header.frame_id == 'll/array'
    by_stamp = {stamp_ns(message.header): message for message in frames_received}
    assert len(by_stamp) == len(frames_received)  # one message per frame, its own stamp
    pressure_by_stamp = [{stamp_ns(m.header): m.fluid_pressure for m in collector.pressure[leaf]}
                         for leaf in SENSOR_TOPICS]
    imu_by_stamp = {stamp_ns(m.header): m for m in collector.imu}
    compared = 0
    for stamp, message in by_stamp.items():
        decoded = decode_frame(message)
        assert decoded.stamp_ns == stamp
        for k, published in enumerate(pressure_by_stamp):
            if stamp in published:  # its topic carries every valid reading
                assert decoded.pressure_pa[k] == published[stamp]
            else:
                assert math.isnan(decoded.pressure_pa[k])
        if stamp in imu_by_stamp:
            imu = imu_by_stamp[stamp]
            assert decoded.accel_mps2 == (imu.linear_acceleration.x, imu.linear_acceleration.y,
                                          imu.linear_acceleration.z)
            assert decoded.gyro_radps == (imu.angular_velocity.x, imu.angular_velocity.y,
                                          imu.angular_velocity.z)
        else:
            assert decoded.accel_mps2 is None and decoded.gyro_radps is None
        compared += 1
    assert compared >= 39
    # The withheld readings: PL3 of frame 10, P0 of frame 20, the IMU of frame 30; the
    # frame still goes out, its bytes read 0 for them (no NaN on the topic).
    withheld = [decode_frame(m) for m in frames_received
                if not np.isfinite(decode_frame(m).pressure_pa).all()
                or decode_frame(m).accel_mps2 is None]
    assert [(np.flatnonzero(np.isnan(f.pressure_pa)).tolist(), f.accel_mps2 is None)
            for f in withheld] == [([3], False), ([0], False), ([], True)]
    raw = np.frombuffer(bytes(frames_received[-1].data[:72]), dtype='<f8')
    assert np.isfinite(raw).all()


def test_estimates_on_the_frame_input_equal_those_on_the_per_sensor_topics(graph, small_bundle):
    master, path = open_pty()
    collector = graph.collector()
    driver = graph.driver(port=path, diagnostics_period_s=0.2)
    # Two estimators on the same driver, one per input, their outputs apart.
    estimators = {}
    collected = {}
    for input_topics in ('frame', 'sensors'):
        remaps = ['--ros-args', '-r', f'__node:=estimator_{input_topics}']
        for topic in ('relative_estimates', 'relative_pose', 'relative_states'):
            remaps += ['-r', f'{topic}:={input_topics}/{topic}']
        estimators[input_topics] = start_estimator(
            graph, small_bundle, aggregation_samples=25, input_topics=input_topics,
            cli_args=remaps)
        collected[input_topics] = []
        side_node(graph, f'collector_{input_topics}').create_subscription(
            PointCloud2, f'{input_topics}/relative_estimates', collected[input_topics].append,
            1000)
    assert wait_for(lambda: connected(driver, collector) and all(
        publisher.subscriptions > 0 for publisher in (
            driver._frame_publisher, *[estimator._outputs[0].publisher
                                       for estimator in estimators.values()])))
    frames = board_frames(simulate(NOMINAL.replace(alpha=YAW), 200, seed=43), RATE_HZ)
    # The board flags PR2 for 8 frames (held for 5, then withheld) and the IMU for 3.
    flagged = set(range(TARE_SAMPLES + 60, TARE_SAMPLES + 68))
    imu_flagged = {TARE_SAMPLES + 100, TARE_SAMPLES + 101, TARE_SAMPLES + 102}
    for index in flagged:
        frames[index] = frames[index]._replace(status=1 << 6)
    for index in imu_flagged:
        frames[index] = frames[index]._replace(status=1 << 9)
    time.sleep(0.5)
    start = time.monotonic()
    for index, frame in enumerate(frames):
        os.write(master, encode_binary(frame))
        time.sleep(max(0.0, start + (index + 1) / RATE_HZ - time.monotonic()))
    assert wait_for(lambda: all(len(received) >= 0.95 * len(frames)
                                for received in collected.values()), timeout_s=10.0)
    time.sleep(0.3)
    os.close(master)
    decoded = {name: {stamp_ns(m.header): decode_relative_estimates(m) for m in received}
               for name, received in collected.items()}
    common = sorted(set(decoded['frame']) & set(decoded['sensors']))
    assert len(common) >= 0.95 * len(frames)
    mismatched = [stamp for stamp in common
                  if decoded['frame'][stamp] != decoded['sensors'][stamp]]
    counts = {name: node.sync.counts for name, node in estimators.items()}
    # The frame input saw the frames whole: partial where the board flagged a reading
    # (of the frames that arrived: best effort may lose one). The estimate saying the
    # stream stopped, max_gap_s after the last frame, is no frame's.
    states = estimators['frame'].estimator.states
    received = sum(not all(estimate[state][2] & EstimateFlag.NO_FRAMES.value
                           for state in states)
                   for estimate in decoded['frame'].values())
    assert (len(flagged) + len(imu_flagged) - (len(frames) - received)
            <= counts['frame'].partial <= len(flagged) + len(imu_flagged))
    assert counts['frame'].late_messages == 0
    valid = [stamp for stamp in common if decoded['frame'][stamp]['alpha'][2] == 0]
    assert len(valid) > 50
    # The per-sensor input assembles the same frames unless best effort lost a message
    # on the way: then a held value differs for a window's length.
    damaged = max(0, counts['sensors'].partial - counts['frame'].partial)
    print(f'{len(common)} estimates compared, {len(mismatched)} differ; per-sensor frames '
          f'damaged in transport: {damaged}, late messages {counts["sensors"].late_messages}')
    if damaged == 0 and counts['sensors'].late_messages == 0:
        assert mismatched == []
    else:
        assert len(mismatched) <= (damaged + counts['sensors'].late_messages) * 150


def estimator_with_a_frame_publisher(graph, small_bundle):
    """Return an estimator, a collector of its outputs, and a side node publishing frames."""
    node = start_estimator(graph, small_bundle)
    collector = EstimateCollector(side_node(graph, 'collector'))
    board = side_node(graph, 'board')
    publisher = board.create_publisher(PointCloud2, FRAME_TOPIC, qos_profile_sensor_data)
    assert wait_for(lambda: publisher.get_subscription_count() > 0 and outputs_matched(node))
    return node, collector, board, publisher


def frame_estimates(node, collector):
    """Return the relative_estimates received for frames: not the stream-lost ones."""
    def for_a_frame(message):
        record = decode_relative_estimates(message)
        return not all(record[state][2] & EstimateFlag.NO_FRAMES.value
                       for state in node.estimator.states)

    return [message for message in collector.estimates if for_a_frame(message)]


def test_a_malformed_frame_message_is_counted_and_ignored(graph, small_bundle):
    node, collector, board, publisher = estimator_with_a_frame_publisher(graph, small_bundle)
    wrong = PointCloud2(height=1, width=1, point_step=8, row_step=8,
                        fields=[PointField(name='pressure', offset=0,
                                           datatype=PointField.FLOAT64, count=1)])
    wrong.data = bytes(8)
    publisher.publish(wrong)
    frame = FrameMessage('lateral_line/array')
    start_ns = board.get_clock().now().nanoseconds
    for i in range(10):
        stamp_ns_i = start_ns + i * 20_000_000
        stamp = Time(sec=stamp_ns_i // 1_000_000_000, nanosec=stamp_ns_i % 1_000_000_000)
        message = frame.fill(stamp, [101325.0 + k for k in range(9)],
                             [True] * 9, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0), True)
        if i == 5:
            message.data = bytes(len(message.data) - 1)  # truncated
        publisher.publish(message)
        time.sleep(0.02)
    # Nine good frames, one estimate each; the two bad messages changed nothing.
    assert wait_for(lambda: node.bad_frame_messages == 2 and node.sync.counts.complete == 9
                    and len(frame_estimates(node, collector)) == 9)
    assert wait_for(lambda: collector.estimator_values().get('bad_frame_messages') == '2')
    assert collector.estimator_values()['input_topics'] == 'frame'


def test_an_update_that_raises_costs_its_frame_and_is_counted_and_reported(graph, small_bundle):
    node, collector, board, publisher = estimator_with_a_frame_publisher(graph, small_bundle)
    # The core raises once, on the sixth frame: a bug or an input nobody foresaw.
    update, calls = node.estimator.update, []

    def update_failing_once(frame):
        calls.append(frame.stamp_ns)
        if len(calls) == 6:
            raise RuntimeError('injected failure')
        return update(frame)

    node.estimator.update = update_failing_once
    frame = FrameMessage('lateral_line/array')
    start_ns = board.get_clock().now().nanoseconds
    for i in range(12):
        stamp_ns_i = start_ns + i * 20_000_000
        publisher.publish(frame.serialized(stamp_ns_i, [101325.0 + k for k in range(9)],
                                           [True] * 9, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0), True))
        time.sleep(0.02)
    # Eleven estimates: the failed frame published nothing, the ones after it went on.
    assert wait_for(lambda: len(calls) == 12 and len(frame_estimates(node, collector)) == 11)
    estimated = {stamp_ns(message.header) for message in frame_estimates(node, collector)}
    assert calls[5] not in estimated
    assert node.update_errors == 1
    assert wait_for(lambda: collector.estimator_values().get('update_errors') == '1')
    reports = [status for array in collector.diagnostics for status in array.status
               if status.name.endswith('estimator')]
    assert any(status.level == DiagnosticStatus.ERROR and 'update failed on 1 frame'
               in status.message for status in reports)


def publish_still_frames(graph, small_bundle, interval_ns, count=60):
    """Start an estimator; publish ``count`` still-water frames stamped ``interval_ns`` apart."""
    node, collector, board, publisher = estimator_with_a_frame_publisher(graph, small_bundle)
    frame = FrameMessage('lateral_line/array')
    start_ns = board.get_clock().now().nanoseconds
    for i in range(count):
        publisher.publish(frame.serialized(start_ns + i * interval_ns,
                                           [101325.0 + k for k in range(9)], [True] * 9,
                                           (0.0, 0.0, 9.81), (0.0, 0.0, 0.0), True))
        time.sleep(0.02)  # the wall clock's pace does not matter, the stamps' does
    return node, collector


def test_frames_at_another_rate_than_the_bundles_are_flagged_and_reported(graph, small_bundle):
    # A board at 60 Hz, the bundle trained at 50 Hz (a whole multiple of that would be
    # averaged to it: the next test).
    node, collector = publish_still_frames(graph, small_bundle, 16_666_667)
    assert wait_for(lambda: len(frame_estimates(node, collector)) == 60)
    last = decode_relative_estimates(frame_estimates(node, collector)[-1])
    assert all(last[state][2] & EstimateFlag.WRONG_RATE.value for state in node.estimator.states)
    assert wait_for(lambda: float(collector.estimator_values().get('sample_rate_hz', 'nan'))
                    == pytest.approx(60.0, rel=1e-6))
    reports = [status for array in collector.diagnostics for status in array.status
               if status.name.endswith('estimator')]
    assert any(status.level == DiagnosticStatus.ERROR and 'WRONG_RATE' in status.message
               for status in reports)


def test_frames_at_twice_the_bundles_rate_are_averaged_to_it(graph, small_bundle):
    # A board at 100 Hz: each pair of frames is one 50 Hz sample.
    node, collector = publish_still_frames(graph, small_bundle, 10_000_000)
    # The first frame alone, then frames 2, 4, ... 58 closing a pair (59 stays open).
    assert wait_for(lambda: len(frame_estimates(node, collector)) == 30)
    decoded = map(decode_relative_estimates, frame_estimates(node, collector))
    assert not any(flags & EstimateFlag.WRONG_RATE.value
                   for estimate in decoded for _, _, flags in estimate.values())
    assert wait_for(lambda: collector.estimator_values().get('frames_merged') == '29')
    assert float(collector.estimator_values()['sample_rate_hz']) == pytest.approx(50.0)
