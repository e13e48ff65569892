"""A private ROS graph for node tests: rclpy context, executor thread, collectors."""

import threading
import time
import uuid

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from lateral_line_estimator.layout import SENSOR_TOPICS
from lateral_line_estimator.nodes.diagnostics import DIAGNOSTICS_TOPIC, values_of
from lateral_line_estimator.nodes.estimator_node import EstimatorNode
from lateral_line_estimator.nodes.serial_driver import SerialDriverNode
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
import rclpy.time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, PointCloud2
from std_msgs.msg import Float64MultiArray


#: Best effort like the driver's sensor QoS, with room for a whole test run.
SUBSCRIBER_QOS = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)


def subscribe_diagnostics(node, received):
    """
    Append to ``received`` each /diagnostics array, keeping only ``node``'s namespace.

    Diagnostics go to the absolute /diagnostics with statuses named by each node's full
    name, so the statuses of other namespaces are dropped here.
    """
    prefix = node.get_namespace().rstrip('/') + '/'

    def keep(array):
        array.status = [status for status in array.status if status.name.startswith(prefix)]
        if array.status:
            received.append(array)

    node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, keep, 10)


class Collector:
    """A subscriber node on the driver's topics that keeps everything it receives."""

    def __init__(self, node):
        self.node = node
        self.pressure = {leaf: [] for leaf in SENSOR_TOPICS}
        self.arrays, self.imu, self.diagnostics = [], [], []
        self.subscriptions = [
            node.create_subscription(FluidPressure, f'pressure/{leaf}',
                                     self.pressure[leaf].append, SUBSCRIBER_QOS)
            for leaf in SENSOR_TOPICS]
        self.subscriptions.append(node.create_subscription(
            Float64MultiArray, 'pressure/array', self.arrays.append, SUBSCRIBER_QOS))
        self.subscriptions.append(node.create_subscription(
            Imu, 'imu/data_raw', self.imu.append, SUBSCRIBER_QOS))
        subscribe_diagnostics(node, self.diagnostics)

    def matched(self):
        """Return True once every data subscription sees a publisher."""
        return all(sub.get_publisher_count() > 0 for sub in self.subscriptions)

    def counts(self):
        """Return how many messages came on each data topic: pressure leaves, imu, array."""
        return {**{leaf: len(messages) for leaf, messages in self.pressure.items()},
                'imu': len(self.imu), 'array': len(self.arrays)}

    def link_values(self):
        """Return the latest 'serial link' diagnostic values, or {}."""
        for array in reversed(self.diagnostics):
            for status in array.status:
                if status.name.endswith('serial link'):
                    return values_of(status)
        return {}

    def sensor_status(self):
        """Return the latest 'pressure sensors' DiagnosticStatus, or None."""
        for array in reversed(self.diagnostics):
            for status in array.status:
                if status.name.endswith('pressure sensors'):
                    return status
        return None


class RosGraph:
    """A private rclpy context with an executor spinning in a thread."""

    def __init__(self):
        self.namespace = f'/t{uuid.uuid4().hex[:12]}'
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self._spinning = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self._spinning and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: B902 - the context went down while spinning
                if self.context.ok():
                    raise

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove(self, node):
        """Take ``node`` out of the graph and destroy it: it publishes nothing more."""
        self.executor.remove_node(node)
        self.nodes.remove(node)
        node.destroy_node()

    def collector(self):
        return Collector(self.add(rclpy.create_node(
            'collector', namespace=self.namespace, context=self.context)))

    def driver(self, **parameters):
        overrides = [Parameter(name, value=value) for name, value in parameters.items()]
        return self.add(SerialDriverNode(namespace=self.namespace, context=self.context,
                                         parameter_overrides=overrides))

    def close(self):
        # Stop spinning first: a callback still running while its node is destroyed would
        # use the node's dead handles.
        self._spinning = False
        self._thread.join(timeout=5)
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        rclpy.shutdown(context=self.context)


class HandBoard:
    """Publishes hand-made frames (nine pressures + IMU) on the per-sensor topics."""

    def __init__(self, node, clock=False):
        # With ``clock``, /clock too, each frame's stamp: a replayed bag's time.
        self.clock = node.create_publisher(Clock, '/clock', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE)) if clock else None
        self.pressure = [node.create_publisher(FluidPressure, f'pressure/{leaf}',
                                               qos_profile_sensor_data)
                         for leaf in SENSOR_TOPICS]
        self.imu = node.create_publisher(Imu, 'imu/data_raw', qos_profile_sensor_data)

    def matched(self):
        return all(p.get_subscription_count() > 0 for p in (*self.pressure, self.imu))

    def tick(self, stamp_ns, frame=True):
        """Publish /clock at ``stamp_ns`` (if asked for) and, with ``frame``, one frame."""
        stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        if self.clock is not None:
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


def wait_for(condition, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return False


def wait_until_quiet(*received, quiet_s=0.3, timeout_s=10.0):
    """
    Wait until the lists ``received`` have equal lengths that stay put for ``quiet_s``.

    For after a publisher was stopped: the messages it sent last may still be on their
    way, the pieces of one estimate on different topics.
    """
    def lengths():
        return [len(messages) for messages in received]

    def quiet():
        before = lengths()
        time.sleep(quiet_s)
        return len(set(before)) == 1 and lengths() == before

    return wait_for(quiet, timeout_s)


def subscribed(driver, collector):
    """Return True once the driver knows the collector listens on each of its topics."""
    # The driver publishes a topic once its matched event has run, which may come after
    # the collector's subscriptions see the publisher.
    return collector.matched() and all(publisher.subscriptions > 0 for publisher in (
        *driver._pressure_publishers, driver._array_publisher, driver._imu_publisher))


def connected(driver, collector):
    """Return True once the port is open and the driver knows the collector listens."""
    return driver.link.status()['port_state'] == 'open' and subscribed(driver, collector)


def outputs_matched(estimator, *leaves):
    """
    Return True once the estimator knows someone listens on each output named.

    ``leaves`` are topic names in the node's namespace (``relative_pose``, ...); none
    names every output. As the driver's, an output is published once its matched event
    has run.
    """
    return all(output.publisher.subscriptions > 0 for output in estimator._outputs
               if not leaves or output.publisher.publisher.topic_name.rsplit('/', 1)[1]
               in leaves)


def driver_on(graph, collector, board_path, port, ready=None, **parameters):
    """
    Start a driver whose port appears only once its topics are matched, then open it.

    A driver on the board's port from the start reads frames while the matched events
    are still on their way, and counts frames that reached no topic, or only some: under
    load the totals then differ by a frame. ``port`` is a symlink made after the driver
    knows the collector listens and ``ready(driver)`` holds, if given.
    """
    driver = graph.driver(port=str(port), reconnect_period_s=0.05, **parameters)
    assert wait_for(lambda: subscribed(driver, collector) and (ready is None or ready(driver)))
    port.symlink_to(board_path)
    assert wait_for(lambda: connected(driver, collector))
    return driver


class EstimateCollector:
    """Subscribes to the estimator's outputs and keeps them with their arrival time."""

    def __init__(self, node):
        self.states, self.poses, self.diagnostics, self.estimates = [], [], [], []
        node.create_subscription(PointCloud2, 'relative_estimates', self.estimates.append, 1000)
        node.create_subscription(Float64MultiArray, 'relative_states',
                                 lambda m: self.states.append((time.monotonic(), m)), 1000)
        node.create_subscription(PoseWithCovarianceStamped, 'relative_pose',
                                 self.poses.append, 1000)
        subscribe_diagnostics(node, self.diagnostics)

    def estimator_status(self):
        """Return the estimator's last diagnostic status, or None before its first."""
        for array in reversed(self.diagnostics):
            for status in array.status:
                if status.name.endswith('estimator'):
                    return status
        return None

    def estimator_values(self):
        status = self.estimator_status()
        return {} if status is None else values_of(status)


def start_estimator(graph, bundle_dir, cli_args=None, **parameters):
    overrides = [Parameter(name, value=value)
                 for name, value in {'models_dir': str(bundle_dir), 'diagnostics_period_s': 0.2,
                                     **parameters}.items()]
    return graph.add(EstimatorNode(namespace=graph.namespace, context=graph.context,
                                   parameter_overrides=overrides, cli_args=cli_args))


def side_node(graph, name):
    return graph.add(rclpy.create_node(name, namespace=graph.namespace, context=graph.context))
