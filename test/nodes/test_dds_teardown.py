"""detach_discovery: a detached participant hears of no new peer, and is destroyed fine."""

import time
import uuid

from lateral_line_estimator.nodes.dds_teardown import detach_discovery
import rclpy
from std_msgs.msg import Float64MultiArray
from support.ros_graph import wait_for


def private_node(name):
    """Return a node in a context of its own: its own DDS participant."""
    context = rclpy.Context()
    rclpy.init(context=context)
    return rclpy.create_node(f'{name}_{uuid.uuid4().hex[:8]}', context=context)


def close(node):
    context = node.context
    node.destroy_node()
    context.try_shutdown()


def test_a_detached_participant_stops_learning_of_peers_and_its_node_is_destroyed():
    before, after = (f'/detach_{uuid.uuid4().hex[:12]}' for _ in range(2))
    nodes = {name: private_node(name) for name in ('detached', 'listening', 'peer')}
    detached, listening, peer = nodes.values()
    try:
        # Discovery works for both before the detach.
        peer.create_publisher(Float64MultiArray, before, 10)
        assert wait_for(lambda: detached.count_publishers(before) == 1
                        and listening.count_publishers(before) == 1)
        assert detach_discovery(detached) == 'detached'
        peer.create_publisher(Float64MultiArray, after, 10)
        assert wait_for(lambda: listening.count_publishers(after) == 1)
        time.sleep(1.0)  # ample for discovery on this host, as the listening node shows
        assert detached.count_publishers(after) == 0
        start = time.monotonic()
        close(nodes.pop('detached'))
        assert time.monotonic() - start < 1.0
    finally:
        for node in nodes.values():
            close(node)
