"""
The driver's QoS (REP-2003) and both nodes' /diagnostics under several namespaces.

A controller subscribing with the default (reliable) QoS and the estimator with the
sensor-data (best effort) one both receive the driver's frames. Two followers in two
namespaces publish to the one absolute /diagnostics with distinct, fully qualified
status names and hardware ids, so diagnostic_aggregator and rqt_robot_monitor can tell
them apart.
"""

import os
import time
import uuid

from diagnostic_msgs.msg import DiagnosticArray
from lateral_line_estimator.driver.protocol import encode
from lateral_line_estimator.nodes.estimator_node import EstimatorNode
from lateral_line_estimator.nodes.serial_driver import SerialDriverNode
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, Imu
from support.driver_io import open_pty, sample_frame
from support.ros_graph import wait_for

FRAMES = 30


def test_default_qos_and_sensor_data_subscribers_both_receive_frames(graph):
    master, path = open_pty()
    node = rclpy.create_node('controller', namespace=graph.namespace, context=graph.context)
    graph.add(node)
    reliable = {'p0': [], 'imu': []}
    best_effort = {'p0': [], 'imu': []}
    default_qos = QoSProfile(depth=10)  # what `create_subscription(..., 10)` gives
    assert default_qos.reliability == ReliabilityPolicy.RELIABLE
    subscriptions = [
        node.create_subscription(FluidPressure, 'pressure/p0', reliable['p0'].append,
                                 default_qos),
        node.create_subscription(Imu, 'imu/data_raw', reliable['imu'].append, default_qos),
        node.create_subscription(FluidPressure, 'pressure/p0', best_effort['p0'].append,
                                 qos_profile_sensor_data),
        node.create_subscription(Imu, 'imu/data_raw', best_effort['imu'].append,
                                 qos_profile_sensor_data)]
    driver = graph.driver(port=path)
    assert wait_for(lambda: driver.link.status()['port_state'] == 'open'
                    and all(s.get_publisher_count() > 0 for s in subscriptions))
    # What the driver offers, as the graph sees it: the system default resolves to reliable.
    offered = node.get_publishers_info_by_topic(f'{graph.namespace}/pressure/p0')
    assert [info.qos_profile.reliability for info in offered] == [ReliabilityPolicy.RELIABLE]
    # The driver publishes a topic once its matched events have run, both subscribers'.
    assert wait_for(lambda: driver._pressure_publishers[0].subscriptions == 2
                    and driver._imu_publisher.subscriptions == 2)
    for seq in range(FRAMES):
        os.write(master, encode(sample_frame(seq)))
        time.sleep(0.02)
    assert wait_for(lambda: all(len(v) == FRAMES for v in (*reliable.values(),
                                                           *best_effort.values()))), \
        ({k: len(v) for k, v in reliable.items()}, {k: len(v) for k, v in best_effort.items()})
    assert [m.fluid_pressure for m in reliable['p0']] == \
        [m.fluid_pressure for m in best_effort['p0']]
    os.close(master)


def test_two_namespaced_followers_report_apart_on_the_absolute_diagnostics(graph, small_bundle):
    namespaces = [f'/f{uuid.uuid4().hex[:8]}', f'/f{uuid.uuid4().hex[:8]}']
    received = []
    listener = graph.add(rclpy.create_node('aggregator', namespace='/',
                                           context=graph.context))
    listener.create_subscription(DiagnosticArray, '/diagnostics', received.append, 50)
    for namespace in namespaces:
        # Both robots name the same device: their boards are /dev/ttyACM0 on each Pi.
        graph.add(SerialDriverNode(namespace=namespace, context=graph.context,
                                   parameter_overrides=[
                                       Parameter('port', value='/nonexistent/ttyACM0'),
                                       Parameter('diagnostics_period_s', value=0.2)]))
        graph.add(EstimatorNode(namespace=namespace, context=graph.context,
                                parameter_overrides=[
                                    Parameter('models_dir', value=str(small_bundle)),
                                    Parameter('diagnostics_period_s', value=0.2)]))
    expected = {f'{ns}/{node}: {part}' for ns in namespaces
                for node, part in (('serial_driver', 'serial link'),
                                   ('serial_driver', 'pressure sensors'),
                                   ('estimator', 'estimator'))}

    def names():
        return {status.name for array in received for status in array.status}

    assert wait_for(lambda: expected <= names()), expected - names()
    hardware = {}
    for array in received:
        for status in array.status:
            if status.name in expected:
                hardware.setdefault(status.name.split(':')[0], set()).add(status.hardware_id)
    driver_ids = [hardware[f'{ns}/serial_driver'] for ns in namespaces]
    assert driver_ids[0] == {f'{namespaces[0]}/serial_driver: /nonexistent/ttyACM0'}
    assert driver_ids[0].isdisjoint(driver_ids[1])
    estimator_ids = [hardware[f'{ns}/estimator'] for ns in namespaces]
    assert estimator_ids[0].isdisjoint(estimator_ids[1])
