"""
The ``bag_replay`` node: publish a bag's topics with their recorded timing (no ros2 bag).

For machines without ``ros2 bag``: it reads a rosbag2 bag (MCAP or SQLite3, written by
``lateral-line record`` or by ``ros2 bag record`` on the robot, with or without ground
truth) through :mod:`lateral_line_estimator.offline.bagio` and publishes every message's
recorded CDR bytes, unchanged, in log order, each topic with its recorded type and the
QoS its publishers offered (``bagio.playback_qos``). Topics recorded under the robot's
namespace are published relative to this node's namespace, so
``--ros-args -r __ns:=/fish2`` replays a robot's bag into ``/fish2``; other topics keep
their absolute names. docs/bags.md describes the parameters:

- ``bag`` (string): the bag directory or file.
- ``rate`` (double, 1.0): playback speed, a factor on the recorded timing (2.0 twice as
  fast); 0.0 publishes as fast as possible, still in log order.
- ``loop`` (bool, false): start again at the end.
- ``topics`` (string array, empty: all): topics to publish, relative to the recorded
  namespace (``pressure/p0``) or absolute as recorded.
- ``namespace`` (string, ''): the namespace the bag's sensor topics were recorded
  under; '' finds it from the topic names, '/' takes the root.
- ``start_delay_s`` (double, 1.0): wait before the first message, so that
  subscribers discovered meanwhile do not miss the start (the estimator's tare).

Without ``loop`` the node exits when the bag is done.
"""

import importlib
import sys
import threading
import time

from lateral_line_estimator.nodes.parameters import declare_parameters, NodeParameter
from lateral_line_estimator.nodes.run import run_node
from lateral_line_estimator.offline.bagio import (BagReader, IMU_TOPIC, normalise_namespace,
                                                  playback_qos, PRESSURE_TOPICS, sensor_namespaces)
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability

SENSOR_TOPICS = frozenset([*PRESSURE_TOPICS.values(), IMU_TOPIC])
#: How long (s) the end of a replay waits for reliable subscribers to acknowledge.
ACK_TIMEOUT_S = 5.0

#: Every parameter (read once, at start, hence read-only); config/params.yaml holds the
#: defaults.
PARAMETERS = (
    NodeParameter('bag', '', 'rosbag2 bag directory or file to replay (required)'),
    NodeParameter('rate', 1.0, 'playback speed factor on the recorded timing; 0: as fast as '
                               'possible', (0.0, 1000.0)),
    NodeParameter('loop', False, 'start again at the end of the bag'),
    NodeParameter('topics', [],
                  'topics to publish (relative to the recorded namespace, or absolute); '
                  'empty: all'),
    NodeParameter('namespace', '', "namespace the bag's sensor topics were recorded under; "
                                   "'': found from the topic names; '/': the root"),
    NodeParameter('start_delay_s', 1.0, 'wait (s) before the first message, for subscribers '
                                        'to match', (0.0, 3600.0)),
)


def message_class(msgtype):
    """Return the ROS message class of a type name like ``sensor_msgs/msg/Imu``, or None."""
    package, _, name = msgtype.rpartition('/')
    try:
        return getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError):
        return None


def rclpy_qos(qos):
    """Return the rclpy QoSProfile of a rosbags Qos (history keep last, its depth)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
        reliability=(ReliabilityPolicy.BEST_EFFORT
                     if qos.reliability == QosReliability.BEST_EFFORT
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL
                    if qos.durability == QosDurability.TRANSIENT_LOCAL
                    else DurabilityPolicy.VOLATILE))


class BagReplayNode(Node):
    """Publish a bag's messages; see the module docstring. Call :meth:`start` to play."""

    def __init__(self, **node_options):
        super().__init__('bag_replay', **node_options)
        value = declare_parameters(self, PARAMETERS)
        value['topics'] = list(value['topics'] or [])
        if not value['bag']:
            raise ValueError('parameter bag (the bag to replay) is required')
        self.bag_path = value['bag']
        self.rate = float(value['rate'])
        self.loop = bool(value['loop'])
        self.start_delay_s = float(value['start_delay_s'])
        #: Messages published per absolute recorded topic name, and the loops completed.
        self.published = {}
        self.loops = 0
        #: Set when the bag has been played (never with ``loop``) or replay stopped.
        self.finished = threading.Event()
        self._stop = threading.Event()
        self._thread = None
        self._replay_publishers = self._create_publishers(value['namespace'], value['topics'])

    def _create_publishers(self, namespace, wanted):
        """Return {absolute recorded name: (publisher)} for the topics to replay."""
        with BagReader(self.bag_path, '/') as bag:
            topics = bag.topics
        if namespace:
            self.recorded_namespace = normalise_namespace(namespace)
        else:
            found = sensor_namespaces(topics)
            if len(found) > 1:
                raise ValueError(f'{self.bag_path}: sensor topics under several namespaces '
                                 f'{sorted(found)}: set the namespace parameter')
            self.recorded_namespace = found.pop() if found else ''
        prefix = self.recorded_namespace + '/'
        publishers = {}
        for name, topic in topics.items():
            relative = name[len(prefix):] if name.startswith(prefix) else None
            if wanted and name not in wanted and relative not in wanted:
                continue
            cls = message_class(topic.msgtype)
            if cls is None:
                self.get_logger().warning(f'{name}: message type {topic.msgtype} is not '
                                          'installed; not replayed')
                continue
            qos = playback_qos(topic.qos, relative in SENSOR_TOPICS)
            publishers[name] = self.create_publisher(cls, relative or name, rclpy_qos(qos))
            self.published[name] = 0
        if not publishers:
            raise ValueError(f'{self.bag_path}: no topic to replay (topics: {sorted(topics)}, '
                             f'selected: {wanted or "all"})')
        return publishers

    @property
    def publishers_by_topic(self):
        """Return {absolute recorded name: rclpy Publisher}."""
        return dict(self._replay_publishers)

    def start(self):
        """Start playing in a thread, after ``start_delay_s``."""
        self._thread = threading.Thread(target=self._play, name='bag_replay', daemon=True)
        self._thread.start()

    def _play(self):
        try:
            if self._stop.wait(self.start_delay_s):
                return
            while not self._stop.is_set():
                self._play_once()
                if self._stop.is_set() or not self.loop:
                    break
                self.loops += 1
            # Reliable subscribers get the end of the bag before the node exits.
            for publisher in self._replay_publishers.values():
                publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
            self.get_logger().info(
                f'{self.bag_path}: published {sum(self.published.values())} messages on '
                f'{len(self._replay_publishers)} topics')
        finally:
            self.finished.set()

    def _play_once(self):
        start_wall = time.monotonic()
        first_log_ns = None
        with BagReader(self.bag_path, '/') as bag:
            for name, _, log_ns, data in bag.raw_messages(set(self._replay_publishers)):
                if first_log_ns is None:
                    first_log_ns = log_ns
                if self.rate > 0:
                    delay = start_wall + (log_ns - first_log_ns) * 1e-9 / self.rate \
                        - time.monotonic()
                    if delay > 0 and self._stop.wait(delay):
                        return
                elif self._stop.is_set():
                    return
                if not self.context.ok():
                    return
                # The recorded CDR bytes go out as they are: no decode, no re-encode.
                self._replay_publishers[name].publish(bytes(data))
                self.published[name] += 1

    def destroy_node(self):
        """Stop playing before the publishers go away."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        super().destroy_node()


def play(node):
    """Start the replay and spin until it is done (a ``run_node`` spin)."""
    node.start()
    while rclpy.ok() and not node.finished.is_set():
        rclpy.spin_once(node, timeout_sec=0.1)


def main(args=None):
    """Replay the bag until it ends (or SIGINT with ``loop``); a bad parameter exits with 1."""
    return run_node('bag_replay', BagReplayNode, args, errors=(OSError, ValueError),
                    spin=play)


if __name__ == '__main__':
    sys.exit(main())
