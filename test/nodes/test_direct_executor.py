"""DirectExecutor on a real graph: what it serves, what it refuses, how it stops."""

import threading
import time

from lateral_line_estimator.nodes.executor import DirectExecutor, spin
import pytest
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32
from std_srvs.srv import Trigger
from support.ros_graph import wait_for


class Served:
    """A node spun by a DirectExecutor in a thread, and a caller node on rclpy's executor."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('served', namespace='/direct', context=self.context)
        self.node.declare_parameter('answer', 42)
        self.caller = rclpy.create_node('caller', namespace='/direct', context=self.context)
        self.executor = DirectExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.caller_executor = SingleThreadedExecutor(context=self.context)
        self.caller_executor.add_node(self.caller)
        self.errors = []
        self.threads = [threading.Thread(target=self._spin, args=(executor,), daemon=True)
                        for executor in (self.executor, self.caller_executor)]
        for thread in self.threads:
            thread.start()

    def _spin(self, executor):
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except Exception as error:  # noqa: B902 - reported by the test
            self.errors.append(error)

    def call(self, srv_type, name, request):
        client = self.caller.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(request)
        assert wait_for(future.done), f'{name} not answered'
        return future.result()

    def close(self):
        rclpy.shutdown(context=self.context)
        for thread in self.threads:
            thread.join(timeout=5)
        assert not any(thread.is_alive() for thread in self.threads)
        self.executor.shutdown()
        self.caller_executor.shutdown()
        self.node.destroy_node()
        self.caller.destroy_node()


@pytest.fixture
def served():
    graph = Served()
    yield graph
    graph.close()


def test_serves_subscriptions_timers_services_and_parameters(served):
    received, ticks = [], []
    served.node.create_subscription(Int32, 'numbers', lambda message: received.append(
        message.data), 100)
    served.node.create_timer(0.02, lambda: ticks.append(time.monotonic()))

    def trigger(request, response):
        response.success, response.message = True, f'{len(received)} received'
        return response

    served.node.create_service(Trigger, 'trigger', trigger)
    publisher = served.caller.create_publisher(Int32, 'numbers', 100)
    assert wait_for(lambda: publisher.get_subscription_count() == 1)
    for number in range(50):
        publisher.publish(Int32(data=number))
    assert wait_for(lambda: len(received) == 50)
    assert received == list(range(50))
    assert wait_for(lambda: len(ticks) >= 10)
    # A 50 Hz timer ticks once a period, not on every wake-up; a late tick is caught up
    # on the timer's phase, so the count over the span is the measure, not the gaps.
    span_s = ticks[-1] - ticks[0]
    assert len(ticks) - 1 <= span_s / 0.02 + 1
    assert served.call(Trigger, '/direct/trigger', Trigger.Request()).message == '50 received'
    answer = served.call(GetParameters, '/direct/served/get_parameters',
                         GetParameters.Request(names=['answer']))
    assert answer.values[0].integer_value == 42
    assert served.errors == []


def test_a_parameter_set_through_its_service_changes_a_running_timer(served):
    ticks = []
    timer = served.node.create_timer(0.5, lambda: ticks.append(time.monotonic()))

    def on_set(parameters):
        for parameter in parameters:
            if parameter.name == 'period_s':
                timer.timer_period_ns = int(parameter.value * 1e9)
        return SetParametersResult(successful=True)

    served.node.declare_parameter('period_s', 0.5)
    served.node.add_on_set_parameters_callback(on_set)
    result = served.call(SetParameters, '/direct/served/set_parameters', SetParameters.Request(
        parameters=[Parameter('period_s', value=0.02).to_parameter_msg()]))
    assert result.results[0].successful
    start = len(ticks)
    assert wait_for(lambda: len(ticks) >= start + 20, timeout_s=3)
    assert served.node.get_parameter('period_s').value == 0.02
    assert served.errors == []


def test_serves_entities_created_and_destroyed_while_spinning(served):
    ticks = []
    timer = served.node.create_timer(0.01, lambda: ticks.append(1))
    assert wait_for(lambda: len(ticks) >= 5)
    served.node.destroy_timer(timer)
    time.sleep(0.1)
    stopped_at = len(ticks)
    time.sleep(0.2)
    assert len(ticks) == stopped_at
    received = []
    served.node.create_subscription(Int32, 'late', lambda message: received.append(
        message.data), 10)
    publisher = served.caller.create_publisher(Int32, 'late', 10)
    assert wait_for(lambda: publisher.get_subscription_count() == 1)
    # Matched and reliable: one message is enough, and exactly one arrives.
    publisher.publish(Int32(data=7))
    assert wait_for(lambda: received == [7])
    assert served.errors == []


def test_serves_qos_event_handlers(served):
    events = []
    served.node.create_publisher(
        Int32, 'volatile', QoSProfile(depth=1, durability=DurabilityPolicy.VOLATILE),
        event_callbacks=PublisherEventCallbacks(incompatible_qos=events.append))
    served.caller.create_subscription(
        Int32, 'volatile', lambda message: None,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert wait_for(lambda: events)
    assert events[0].total_count >= 1
    assert served.errors == []


def test_a_callback_error_propagates(served):
    def fail():
        raise RuntimeError('callback failed')

    served.node.create_timer(0.01, fail)
    assert wait_for(lambda: served.errors)
    assert str(served.errors[0]) == 'callback failed'


def test_refuses_what_needs_rclpy_tasks():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('with_client', context=context)
        node.create_client(Trigger, 'somewhere')
        executor = DirectExecutor(context=context)
        executor.add_node(node)
        with pytest.raises(TypeError, match='service clients'):
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        node.destroy_node()

        node = rclpy.create_node('with_coroutine', context=context)

        async def tick():
            pass

        node.create_timer(0.01, tick)
        executor = DirectExecutor(context=context)
        executor.add_node(node)
        with pytest.raises(TypeError, match='coroutine'):
            for _ in range(100):
                executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_spin_ends_on_shutdown_from_another_thread():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('stopped', context=context)
    node.create_timer(1.0, lambda: None)
    outcome = []

    def run():
        try:
            spin(node)
            outcome.append('returned')
        except ExternalShutdownException:
            outcome.append('external shutdown')

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    time.sleep(0.3)
    start = time.monotonic()
    rclpy.shutdown(context=context)
    thread.join(timeout=5)
    assert outcome == ['external shutdown']
    assert time.monotonic() - start < 1.0
    node.destroy_node()


def test_executor_shutdown_ends_spin_quietly():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('quiet', context=context)
        executor = DirectExecutor(context=context)
        executor.add_node(node)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        time.sleep(0.3)
        assert executor.shutdown()
        thread.join(timeout=5)
        assert not thread.is_alive()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
