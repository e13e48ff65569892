"""
launch/lateral_line.launch.py agrees with the executables, their parameters and the YAML.

The launch package is not installed here, so the file is read with ``ast``: its Node
actions must name installed console scripts, run in the launch argument ``namespace``
and take the ``params_file`` argument, whose default is config/params.yaml, with
``use_sim_time`` and ``log_level`` passed to both, ``driver`` as the driver's
condition and ``input_topics`` to the estimator (``sensors`` without the driver); the
estimator started with what those arguments put on its command line
(``driver:=false use_sim_time:=true log_level:=debug``) runs on sim time. The declared
parameters come from the running nodes themselves: both are started as processes with
config/params.yaml, and their ``list_parameters`` and ``get_parameters`` services are
called from a real graph; the YAML must hold exactly those parameters, and the nodes
must have taken its values.
"""

import ast
import importlib.metadata
import os
from pathlib import Path
import uuid

from lateral_line_estimator.nodes.service_call import call
from lateral_line_estimator.offline.stack import (ChildProcess, console_script,
                                                  default_params_file, FollowerStack,
                                                  node_command, ros_environment)
import pytest
from rcl_interfaces.srv import GetParameters, ListParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import parameter_value_to_python
import yaml

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / 'launch' / 'lateral_line.launch.py'


def _keyword_text(call, keyword):
    """Return a keyword argument of a call as a constant, or the source of the expression."""
    for item in call.keywords:
        if item.arg == keyword:
            if isinstance(item.value, ast.Constant):
                return item.value.value
            return ast.unparse(item.value)
    return None


def launch_nodes():
    """Return [{package, executable, name, namespace, parameters}] of the launch file's Nodes."""
    tree = ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))
    return [{key: _keyword_text(call, key)
             for key in ('package', 'executable', 'name', 'namespace', 'parameters',
                         'ros_arguments', 'condition')}
            for call in ast.walk(tree)
            if isinstance(call, ast.Call) and getattr(call.func, 'id', None) == 'Node']


def launch_arguments():
    """Return {name: default source} of the launch file's DeclareLaunchArgument calls."""
    tree = ast.parse(LAUNCH_FILE.read_text())
    return {call.args[0].value: _keyword_text(call, 'default_value')
            for call in ast.walk(tree)
            if isinstance(call, ast.Call)
            and getattr(call.func, 'id', None) == 'DeclareLaunchArgument'}


def yaml_parameters():
    """Return {node name: {parameter: value}} of config/params.yaml."""
    data = yaml.safe_load(default_params_file().read_text())
    return {key.split('/')[-1]: section['ros__parameters'] for key, section in data.items()}


def test_launch_file_starts_installed_executables_in_the_namespace_with_the_yaml():
    nodes = launch_nodes()
    assert [node['executable'] for node in nodes] == ['serial_driver', 'estimator']
    scripts = {entry.name for entry in importlib.metadata.entry_points(group='console_scripts')
               if entry.value.startswith('lateral_line_estimator.')}
    for node in nodes:
        assert node['package'] == 'lateral_line_estimator'
        assert node['executable'] in scripts and console_script(node['executable']).exists()
        # The node names in the launch file are the ones params.yaml configures.
        assert node['name'] == node['executable'] and node['name'] in yaml_parameters()
        assert node['namespace'] == 'namespace'
        assert node['ros_arguments'] == "['--log-level', log_level]"
    assert [node['parameters'] for node in nodes] == [
        "[params, {'use_sim_time': use_sim_time}]",
        "[params, {'use_sim_time': use_sim_time, 'input_topics': input_topics}]"]
    # driver:=false leaves the serial driver out (bag replay into the estimator).
    assert [node['condition'] for node in nodes] == ['IfCondition(driver)', None]
    arguments = launch_arguments()
    assert set(arguments) == {'namespace', 'params_file', 'use_sim_time', 'log_level',
                              'driver', 'input_topics'}
    # The estimator's input follows the driver: without it, the bag's per-sensor topics.
    assert arguments['input_topics'] == (
        "PythonExpression([\"'frame' if '\", driver, \"'.lower() == 'true' else 'sensors'\"])")
    assert "'config', 'params.yaml'" in arguments['params_file']
    assert (arguments['use_sim_time'], arguments['log_level'], arguments['driver']) == (
        'false', 'info', 'true')
    source = LAUNCH_FILE.read_text()
    for name in ('namespace', 'use_sim_time', 'log_level', 'driver', 'input_topics'):
        assert f"{name} = LaunchConfiguration('{name}')" in source
    assert "params = LaunchConfiguration('params_file')" in source


def test_the_estimator_runs_as_launched_for_bag_replay(tmp_path, small_bundle):
    """driver:=false use_sim_time:=true log_level:=debug: the estimator alone, on sim time."""
    namespace = f'/t{uuid.uuid4().hex[:12]}'
    # What launch_ros puts on the command line for those arguments.
    command = node_command('estimator', namespace, default_params_file(),
                           {'models_dir': str(small_bundle), 'use_sim_time': True,
                            'input_topics': 'sensors'})
    command += ['--log-level', 'debug']
    estimator = ChildProcess('estimator', command, ros_environment(os.environ['ROS_DOMAIN_ID']),
                             tmp_path / 'estimator.log')
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        node = rclpy.create_node('parameter_probe', namespace=namespace, context=context)
        executor.add_node(node)
        getter = node.create_client(GetParameters, f'{namespace}/estimator/get_parameters')
        values = _call(executor, getter, GetParameters.Request(
            names=['use_sim_time', 'input_topics']), estimator).values
        assert [parameter_value_to_python(value) for value in values] == [True, 'sensors']
        assert estimator.running(), estimator.log_text()[-2000:]
    finally:
        executor.shutdown()
        context.try_shutdown()
        code = estimator.stop()
    assert code == 0, estimator.log_text()[-2000:]
    assert '[DEBUG]' in estimator.log_text()


def _call(executor, client, request, server):
    """Return the answer to ``request`` (sent again while none comes: service_call)."""
    response = call(executor, client, request)
    assert response is not None, (
        f'{client.srv_name}: no answer in 30 s; {server.name} '
        f'{"running" if server.running() else "exited"}, its log: {server.log_text()[-2000:]}')
    return response


@pytest.fixture
def running_nodes(tmp_path, small_bundle):
    """Start serial_driver and estimator as processes with config/params.yaml."""
    namespace = f'/t{uuid.uuid4().hex[:12]}'
    # Overridden so the nodes can start here: a port that does not exist yet (the
    # driver keeps retrying it) and a small bundle (params.yaml: the installed models/).
    stack = FollowerStack(namespace, tmp_path, int(os.environ['ROS_DOMAIN_ID']),
                          small_bundle)
    stack.start_nodes()
    yield namespace, stack
    stack.stop()


def test_nodes_declare_exactly_the_yaml_parameters_and_take_its_values(running_nodes):
    namespace, stack = running_nodes
    overridden = {'serial_driver': stack.driver_parameters,
                  'estimator': stack.estimator_parameters}
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        node = rclpy.create_node('parameter_probe', namespace=namespace, context=context)
        executor.add_node(node)
        # What rclpy declares in every node (use_sim_time, ...) is not the package's.
        automatic = set(node.get_parameters_by_prefix(''))
        assert 'use_sim_time' in automatic
        expected_by_node = yaml_parameters()
        for name in ('serial_driver', 'estimator'):
            lister = node.create_client(ListParameters, f'{namespace}/{name}/list_parameters')
            listed = _call(executor, lister, ListParameters.Request(),
                           stack.children[name]).result.names
            declared = set(listed) - automatic
            expected = expected_by_node[name]
            assert declared == set(expected), (name, declared ^ set(expected))
            getter = node.create_client(GetParameters, f'{namespace}/{name}/get_parameters')
            names = sorted(declared)
            values = _call(executor, getter, GetParameters.Request(names=names),
                           stack.children[name]).values
            for parameter, value in zip(names, values):
                want = overridden[name].get(parameter, expected[parameter])
                got = parameter_value_to_python(value)
                got = list(got) if isinstance(got, (list, tuple)) else got
                assert got == want, (name, parameter, got, want)
        assert not stack.failed(), stack.failed()
    finally:
        executor.shutdown()
        context.try_shutdown()
