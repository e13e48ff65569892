"""MatchedPublisher on a real graph: its count follows subscriptions as they come and go."""

import os
import time

from lateral_line_estimator.driver.protocol import encode_binary
from lateral_line_estimator.layout import NOMINAL
from lateral_line_estimator.nodes.matched_publisher import MatchedPublisher
from lateral_line_estimator.sim.board import board_frames
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Int32
from support.driver_io import open_pty
from support.estimator_data import simulate
from support.ros_graph import side_node, SUBSCRIBER_QOS, wait_for


def test_the_count_follows_matching_subscriptions_only(graph):
    publisher = MatchedPublisher(side_node(graph, 'talker'), Int32, 'counted',
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    assert publisher.subscriptions == 0
    listener = side_node(graph, 'listener')
    first = listener.create_subscription(Int32, 'counted', lambda message: None,
                                         SUBSCRIBER_QOS)
    # A reliable subscription (depth 10 alone) cannot match a best-effort publisher.
    listener.create_subscription(Int32, 'counted', lambda message: None, 10)
    assert wait_for(lambda: publisher.subscriptions == 1)
    listener.create_subscription(Int32, 'counted', lambda message: None, SUBSCRIBER_QOS)
    assert wait_for(lambda: publisher.subscriptions == 2)
    listener.destroy_subscription(first)
    assert wait_for(lambda: publisher.subscriptions == 1)
    assert publisher.publisher.get_subscription_count() == 1


def test_the_driver_publishes_a_topic_while_someone_listens(graph):
    master, path = open_pty()
    driver = graph.driver(port=path, diagnostics_period_s=0.2)
    frames = iter(board_frames(simulate(NOMINAL, 400, seed=5), 50.0))

    def stream(seconds):
        for _ in range(round(seconds * 50)):
            os.write(master, encode_binary(next(frames)))
            time.sleep(0.02)

    assert wait_for(lambda: driver.link.status()['port_state'] == 'open')
    received = []
    listener = side_node(graph, 'late_listener')
    stream(0.5)
    subscription = listener.create_subscription(FluidPressure, 'pressure/p0', received.append,
                                                SUBSCRIBER_QOS)
    assert wait_for(lambda: driver._pressure_publishers[0].subscriptions == 1)
    stream(1.0)
    assert wait_for(lambda: len(received) >= 45)
    listener.destroy_subscription(subscription)
    assert wait_for(lambda: driver._pressure_publishers[0].subscriptions == 0)
    # Nobody listens any more: the driver stops filling p0's messages.
    driver._messages.pressure = None
    stream(0.5)
    assert driver.link.status()['callback_errors'] == 0
    os.close(master)
