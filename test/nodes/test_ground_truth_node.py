"""The ground_truth node: a rig's set points, set as parameters, published as bag truth."""

from pathlib import Path

from lateral_line_estimator.layout import NOMINAL, STATES
from lateral_line_estimator.nodes.estimate_messages import decode_relative_states
from lateral_line_estimator.nodes.ground_truth import GroundTruthNode, PARAMETERS, TRUTH_QOS
from lateral_line_estimator.offline.bagio import FLOW_ON_TOPIC, GROUND_TRUTH_TOPIC
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_msgs.msg import Bool, Float64MultiArray
from support.ros_graph import side_node, wait_for
import yaml


def test_set_points_go_out_at_once_on_every_change_and_again_every_period(graph):
    truth = graph.add(GroundTruthNode(namespace=graph.namespace, context=graph.context,
                                      parameter_overrides=[Parameter('publish_period_s',
                                                                     value=60.0)]))
    listener = side_node(graph, 'recorder')
    states, flow = [], []
    listener.create_subscription(Float64MultiArray, GROUND_TRUTH_TOPIC,
                                 lambda message: states.append(
                                     decode_relative_states(message)), TRUTH_QOS)
    listener.create_subscription(Bool, FLOW_ON_TOPIC, lambda message: flow.append(message.data),
                                 TRUTH_QOS)
    # The nominal states, standard deviations 0, the flow off: the still-water lead-in,
    # published at start, before the listener was there (transient local).
    assert wait_for(lambda: states and flow)
    values, stds = states[-1]
    assert values == {state: getattr(NOMINAL, state) for state in STATES}
    assert set(stds.values()) == {0.0} and flow[-1] is False
    operator = side_node(graph, 'operator')
    client = operator.create_client(SetParameters, f'{graph.namespace}/ground_truth/'
                                                   'set_parameters')
    assert client.wait_for_service(timeout_sec=10.0)

    def set_parameters(**values):
        future = client.call_async(SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]))
        assert wait_for(future.done)
        return [result.successful for result in future.result().results]

    # The rig turns and the flow starts: out at once (the period is a minute).
    assert set_parameters(alpha=0.35, flow_on=True) == [True, True]
    assert wait_for(lambda: flow[-1] and states[-1][0]['alpha'] == 0.35, timeout_s=2.0), (
        [values['alpha'] for values, _ in states], flow)
    assert states[-1][0]['f'] == NOMINAL.f
    changed = len(states)
    # A shorter period applies at once, and the set points go out again, unchanged.
    assert set_parameters(publish_period_s=0.1) == [True]
    assert wait_for(lambda: len(states) >= changed + 5, timeout_s=2.0)
    assert all(values['alpha'] == 0.35 for values, _ in states[changed:]) and all(
        flow[changed:])
    # A set point out of range is refused: nothing changes, nothing new is said.
    assert set_parameters(alpha=4.0) == [False]
    assert truth.get_parameter('alpha').value == 0.35


def test_params_yaml_holds_every_parameter_with_its_default():
    params = yaml.safe_load((Path(__file__).parents[2] / 'config' / 'params.yaml').read_text())
    assert params['/**/ground_truth']['ros__parameters'] == {
        parameter.name: parameter.default for parameter in PARAMETERS}
