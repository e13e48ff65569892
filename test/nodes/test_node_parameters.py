"""
Node parameters: ranges on the descriptors, read-only where a change cannot take effect.

The real node processes refuse a wrong type or value at start with one line naming the
parameter and exit code 1; a live node refuses read-only and out-of-range changes
through its set_parameters service and applies the runtime ones.
"""

import os
from pathlib import Path
import subprocess
import sys
import time
import uuid

from lateral_line_estimator.nodes.parameters import declare_parameters, NodeParameter
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.parameter import Parameter
from support.ros_graph import (EstimateCollector, HandBoard, side_node, start_estimator,
                               wait_for)

NODE_MODULES = {'estimator': 'lateral_line_estimator.nodes.estimator_node',
                'serial_driver': 'lateral_line_estimator.nodes.serial_driver',
                'bag_replay': 'lateral_line_estimator.nodes.bag_replay',
                'ground_truth': 'lateral_line_estimator.nodes.ground_truth'}

REFUSED_AT_START = [
    ('estimator', 'publish_rate_hz:=abc', 'parameter publish_rate_hz must be a floating-point'),
    ('estimator', 'aggregation_samples:=-7', 'parameter aggregation_samples must be from 1 to'),
    ('estimator', 'diagnostics_period_s:=0.0', 'parameter diagnostics_period_s must be from'),
    ('estimator', 'diagnostics_period_s:=-1.0', 'parameter diagnostics_period_s must be from'),
    ('estimator', 'max_gap_s:=-1.0', 'parameter max_gap_s must be from 0.01 to 60.0'),
    ('estimator', 'aggregation:=mode', 'aggregation must be one of'),
    ('estimator', 'input_topics:=serial', "input_topics must be one of ['frame', 'sensors']"),
    ('serial_driver', 'baud_rate:=fast', 'parameter baud_rate must be an integer'),
    ('serial_driver', 'baud_rate:=4000000000', 'parameter baud_rate must be from 50 to'),
    ('serial_driver', 'diagnostics_period_s:=0.0', 'parameter diagnostics_period_s must be'),
    ('serial_driver', 'stuck_frames:=1', 'parameter stuck_frames must be from 2 to'),
    ('bag_replay', 'rate:=fast', 'parameter rate must be a floating-point'),
    ('bag_replay', 'rate:=-1.0', 'parameter rate must be from 0.0 to 1000.0'),
    ('ground_truth', 'alpha:=4.0', 'parameter alpha must be from -3.2 to 3.2'),
    ('ground_truth', 'flow_on:=1.0', 'parameter flow_on must be true or false'),
]


@pytest.mark.parametrize('node, assignment, expected', REFUSED_AT_START,
                         ids=[f'{node}-{assignment}' for node, assignment, _ in REFUSED_AT_START])
def test_the_node_process_refuses_a_bad_parameter_with_one_line(node, assignment, expected):
    result = subprocess.run(
        [sys.executable, '-m', NODE_MODULES[node], '--ros-args',
         '-r', f'__ns:=/t{uuid.uuid4().hex[:12]}', '-p', assignment,
         '-p', 'port:=/nonexistent/port', '-p', 'bag:=/nonexistent/bag'],
        capture_output=True, text=True, timeout=60, env=dict(os.environ),
        cwd=Path(__file__).parent)
    lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
    assert result.returncode == 1, lines
    assert len(lines) == 1 and expected in lines[0], lines
    assert assignment.split(':=')[0] in lines[0]


def test_declared_parameters_carry_ranges_and_read_only_flags(graph, small_bundle):
    node = start_estimator(graph, small_bundle)
    samples = node.describe_parameter('aggregation_samples')
    assert samples.read_only and (samples.integer_range[0].from_value,
                                  samples.integer_range[0].to_value) == (1, 1000)
    gap = node.describe_parameter('max_gap_s')
    assert gap.read_only and gap.floating_point_range[0].from_value == pytest.approx(0.01)
    assert not node.describe_parameter('frame_id').read_only
    period = node.describe_parameter('diagnostics_period_s')
    assert not period.read_only and period.floating_point_range[0].to_value == 3600.0
    assert node.describe_parameter('models_dir').read_only


def publish_frames(node, count, start_ns):
    """Publish ``count`` hand-made frames (nine pressures + IMU) 20 ms apart."""
    board = HandBoard(node)
    assert wait_for(board.matched)
    time.sleep(0.3)
    for i in range(count):
        board.tick(start_ns + i * 20_000_000)
        time.sleep(0.02)


def test_a_live_node_refuses_what_cannot_change_and_applies_what_can(graph, small_bundle):
    node = start_estimator(graph, small_bundle, diagnostics_period_s=1.0,
                           input_topics='sensors')
    collector = EstimateCollector(side_node(graph, 'collector'))
    operator = side_node(graph, 'operator')
    client = operator.create_client(SetParameters, f'{graph.namespace}/estimator/set_parameters')
    assert client.wait_for_service(timeout_sec=10)

    def set_one(name, value):
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]))
        assert wait_for(future.done)
        return future.result().results[0]

    for name, value in (('aggregation', 'mean'), ('aggregation_samples', 50),
                        ('models_dir', '/elsewhere'), ('max_gap_s', 2.0)):
        result = set_one(name, value)
        assert not result.successful and 'read-only' in result.reason, (name, result)
    assert node.get_parameter('aggregation').value == 'median'
    assert node.estimator.aggregation == 'median'
    for name, value in (('diagnostics_period_s', 0.0), ('diagnostics_period_s', -1.0)):
        result = set_one(name, value)
        assert not result.successful and 'out of range' in result.reason, (name, result)
    # Applied at once: the frame of the next poses and the diagnostics period.
    assert set_one('frame_id', 'follower_body').successful
    assert set_one('diagnostics_period_s', 0.1).successful
    publish_frames(side_node(graph, 'board'), 10, 2_000_000_000)
    assert wait_for(lambda: len(collector.poses) >= 5)
    assert {pose.header.frame_id for pose in collector.poses} == {'follower_body'}
    assert {m.header.frame_id for m in collector.estimates} == {'follower_body'}
    before = len(collector.diagnostics)
    time.sleep(1.5)
    # 1.5 s at 0.1 s: about 15 reports (at the old 1 s period: one or two).
    assert len(collector.diagnostics) - before >= 6, len(collector.diagnostics) - before


def test_every_runtime_parameter_needs_an_applier(graph):
    node = side_node(graph, 'probe')
    with pytest.raises(ValueError, match='need one applier each'):
        declare_parameters(node, [NodeParameter('gain', 1.0, 'a gain', runtime=True)])
    assert rclpy.ok(context=graph.context)
