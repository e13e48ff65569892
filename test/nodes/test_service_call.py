"""service_call.call on a real graph: the answer, a request sent again, no server at all."""

from lateral_line_estimator.nodes.service_call import call
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger
from support.ros_graph import side_node


@pytest.fixture
def caller(graph):
    """Yield (executor, node) of a client in its own context, spun only by ``call``."""
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = rclpy.create_node('caller', namespace=graph.namespace, context=context)
    executor.add_node(node)
    yield executor, node
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()


def counting_service(node, received):
    def answer(request, response):
        received.append(request)
        response.success, response.message = True, f'request {len(received)}'
        return response
    return node.create_service(Trigger, 'counted', answer)


def test_a_served_request_gets_its_answer(graph, caller):
    received = []
    counting_service(side_node(graph, 'server'), received)
    executor, node = caller
    client = node.create_client(Trigger, 'counted')
    # The first call may be sent again if the server had not matched the client's
    # response reader yet (what call's resend is for); once answered, both sides are.
    assert call(executor, client, Trigger.Request(), timeout_s=10.0).success
    received.clear()
    response = call(executor, client, Trigger.Request(), timeout_s=10.0)
    assert response.success and response.message == 'request 1' and len(received) == 1


def test_an_unanswered_request_is_sent_again_until_the_timeout(graph, caller):
    # A server whose node nobody spins yet: its requests wait, none is answered.
    context = rclpy.Context()
    rclpy.init(context=context)
    server = rclpy.create_node('server', namespace=graph.namespace, context=context)
    received = []
    counting_service(server, received)
    executor, node = caller
    client = node.create_client(Trigger, 'counted')
    try:
        # Discovered first, so that the 1.5 s are all spent sending.
        assert client.wait_for_service(timeout_sec=30.0)
        assert call(executor, client, Trigger.Request(), timeout_s=1.5,
                    resend_after_s=0.5) is None
        # Once the server spins, it finds every request the client sent.
        served = SingleThreadedExecutor(context=context)
        served.add_node(server)
        for _ in range(20):
            served.spin_once(timeout_sec=0.1)
        served.shutdown()
        assert len(received) == 3
    finally:
        server.destroy_node()
        context.try_shutdown()


def test_no_server_gives_none(caller):
    executor, node = caller
    assert call(executor, node.create_client(Trigger, 'nobody_serves_this'), Trigger.Request(),
                timeout_s=0.5) is None
