"""Every stamp the estimator makes follows the node's clock: sim time from /clock (issue 17)."""

import time

from builtin_interfaces.msg import Time
from lateral_line_estimator.estimation.estimator import EstimateFlag
from lateral_line_estimator.layout import SENSOR_TOPICS
from lateral_line_estimator.nodes.estimate_messages import decode_relative_estimates
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu
from support.ros_graph import EstimateCollector, side_node, start_estimator, wait_for

#: The replayed bag's time: far from the wall clock, so a wall-clock stamp cannot pass.
SIM_START_S = 1_000


class HandBoard:
    """Publishes /clock and hand-made frames (nine pressures + IMU) at given sim times."""

    def __init__(self, node):
        self.clock = node.create_publisher(Clock, '/clock', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.pressure = [node.create_publisher(FluidPressure, f'pressure/{leaf}',
                                               qos_profile_sensor_data)
                         for leaf in SENSOR_TOPICS]
        self.imu = node.create_publisher(Imu, 'imu/data_raw', qos_profile_sensor_data)

    def matched(self):
        return all(p.get_subscription_count() > 0 for p in (*self.pressure, self.imu))

    def tick(self, stamp_ns, frame=True):
        stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        self.clock.publish(Clock(clock=stamp))
        if not frame:
            return
        for k, publisher in enumerate(self.pressure):
            message = FluidPressure(fluid_pressure=101325.0 + k)
            message.header.stamp = stamp
            publisher.publish(message)
        imu = Imu()
        imu.header.stamp = stamp
        imu.linear_acceleration.z = 9.81
        self.imu.publish(imu)


def test_no_frames_estimates_and_diagnostics_are_stamped_in_sim_time(graph, small_bundle):
    # A replayed bag holds the per-sensor topics.
    # The default max_gap_s (0.5 s): a shorter one could find the stream lost while the
    # frames still come, on a host that stalls the publisher for a moment.
    node = start_estimator(graph, small_bundle, use_sim_time=True, input_topics='sensors')
    collector = EstimateCollector(side_node(graph, 'collector'))
    board = HandBoard(side_node(graph, 'board'))
    assert wait_for(board.matched)
    start_ns = SIM_START_S * 1_000_000_000
    for i in range(20):
        board.tick(start_ns + i * 20_000_000)
        time.sleep(0.02)
    # The frames stop while /clock goes on (a paused or gapped replay).
    last_frame_ns = start_ns + 19 * 20_000_000
    for i in range(1, 60):
        board.tick(last_frame_ns + i * 20_000_000, frame=False)
        time.sleep(0.02)
    assert wait_for(lambda: any(decode_relative_estimates(m)['alpha'][2]
                                & EstimateFlag.NO_FRAMES.value for m in collector.estimates))
    lost = [m for m in collector.estimates
            if decode_relative_estimates(m)['alpha'][2] & EstimateFlag.NO_FRAMES.value]
    for message in lost:
        stamp_ns = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        # After the last frame, in the bag's time, not the wall clock's.
        assert last_frame_ns < stamp_ns <= last_frame_ns + 60 * 20_000_000, stamp_ns
    assert node.get_clock().now().nanoseconds < (SIM_START_S + 10) * 1_000_000_000
    # Diagnostics (on /diagnostics, this namespace's): stamped in sim time too, once the
    # first /clock message has arrived (before it the node's sim clock reads 0).
    stamps = [array.header.stamp.sec for array in collector.diagnostics]
    assert any(SIM_START_S <= sec < SIM_START_S + 10 for sec in stamps), stamps
    assert all(sec == 0 or SIM_START_S <= sec < SIM_START_S + 10 for sec in stamps), stamps
