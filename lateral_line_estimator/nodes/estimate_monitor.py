"""
Listen to the estimates of one or more followers from outside the robot's processes.

:class:`EstimateMonitor` owns a private rclpy context and a node spinning in a thread;
it subscribes to ``relative_estimates`` and ``relative_pose`` under each namespace and
hands every message, decoded, to plain callbacks together with its receive time (ns of
the system clock, the clock the driver stamps with). The demo, the system benchmark and
the system tests use it; they stay ROS-free themselves.
"""

import math
import threading
import time
import uuid

from geometry_msgs.msg import PoseWithCovarianceStamped
from lateral_line_estimator.nodes.estimate_messages import decode_relative_estimates
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import PointCloud2

#: Queue depth of the subscriptions: room for a burst while the callbacks run.
QUEUE_DEPTH = 200


def _stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def valid_values(message):
    """Return ({state: value}, {state: std}) of relative_estimates, NaN where flagged."""
    values, stds = {}, {}
    for state, (value, std, flags) in decode_relative_estimates(message).items():
        values[state], stds[state] = (math.nan, math.nan) if flags else (value, std)
    return values, stds


class EstimateMonitor:
    """
    Subscribe to the estimator outputs of ``namespaces``.

    ``on_states(namespace, receive_ns, values, stds)`` gets each ``relative_estimates``
    message as {state: value} and {state: std} (SI units, NaN when flagged);
    ``on_pose(namespace, receive_ns, stamp_ns)`` each ``relative_pose`` header stamp.
    Callbacks run on the monitor's spinning thread. The caller's environment must
    already hold ``ROS_AUTOMATIC_DISCOVERY_RANGE`` and ``ROS_DOMAIN_ID``.
    """

    def __init__(self, namespaces, on_states=None, on_pose=None):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f'estimate_monitor_{uuid.uuid4().hex[:8]}',
                                      context=self.context)
        self._subscriptions = {}
        for namespace in namespaces:
            prefix = namespace.rstrip('/')
            subscriptions = []
            if on_states is not None:
                subscriptions.append(self.node.create_subscription(
                    PointCloud2, f'{prefix}/relative_estimates',
                    lambda message, ns=namespace: on_states(ns, time.time_ns(),
                                                            *valid_values(message)),
                    QUEUE_DEPTH))
            if on_pose is not None:
                subscriptions.append(self.node.create_subscription(
                    PoseWithCovarianceStamped, f'{prefix}/relative_pose',
                    lambda message, ns=namespace: on_pose(ns, time.time_ns(),
                                                          _stamp_ns(message.header)),
                    QUEUE_DEPTH))
            self._subscriptions[namespace] = subscriptions
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stopping.is_set():
            self._executor.spin_once(timeout_sec=0.05)

    def connected(self, namespace):
        """Return True once every subscription of ``namespace`` sees its estimator."""
        return all(subscription.get_publisher_count() > 0
                   for subscription in self._subscriptions[namespace])

    def close(self):
        """Stop spinning, shut the private context down and free it."""
        self._stopping.set()
        self._thread.join(timeout=5)
        self._executor.remove_node(self.node)
        self.node.destroy_node()
        self._executor.shutdown()
        self.context.try_shutdown()
        # Freed now, not by the garbage collector while the interpreter exits, when the
        # DDS library's own globals may already be gone.
        self.context.destroy()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()
