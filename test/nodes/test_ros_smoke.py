"""The ROS 2 stack from the wheels works here: one real node publishes and receives."""

import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String


def test_publish_and_receive_one_message():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('smoke_test', context=context)
        received = []
        node.create_subscription(String, 'smoke', lambda msg: received.append(msg.data), 10)
        publisher = node.create_publisher(String, 'smoke', 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while not received and time.monotonic() < deadline:
            publisher.publish(String(data='hello lateral line'))
            executor.spin_once(timeout_sec=0.1)
        assert received and received[0] == 'hello lateral line'
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
