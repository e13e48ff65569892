"""
A single-threaded rclpy executor that calls each ready callback directly.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set in Python on every wake-up
(every entity's handle entered into an ``ExitStack``, lists filtered by callback
group, a new ``WaitSet``), wraps each callback in a ``Task`` coroutine, and after every
callback triggers its own guard condition, so each frame costs a second, empty wake-up.
For the estimator (one frame subscription, two timers, eight services, twelve QoS
event handlers) that was a third of its profile's samples, and this executor takes
15-25 % off its CPU per frame (benchmarks/README.md, issue 16).
:class:`DirectExecutor` does that work once per change instead of once per wake-up:
it enters the nodes' handles and builds one wait set when the set of entities changes
(rclpy calls :meth:`wake` whenever one is created or destroyed), then per wake-up
refills and waits on it and calls what is ready, in rclpy's order (timers,
subscriptions, services, QoS event handlers), with no task and no second wake-up.

It serves what the package's nodes use: subscriptions, timers, services (the
parameter services included) and QoS event handlers, with plain-function callbacks.
A node with service clients or guard conditions of its own, or a callback that
returns a coroutine, is refused with a ``TypeError``: those need rclpy's task
machinery, so use ``SingleThreadedExecutor`` for such nodes. It rests on rclpy's
entity handles and ``WaitSet`` as its own executors use them (rclpy 7.1, Jazzy);
``test/nodes/test_direct_executor.py`` runs it on a real graph.
"""

import contextlib
import inspect
import threading

from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

__all__ = ['DirectExecutor', 'spin']


def _finished(result, what):
    """Run a QoS event handler's coroutine to its end; refuse one that would wait."""
    if not inspect.iscoroutine(result):
        return
    try:
        result.send(None)
    except StopIteration:
        return
    result.close()
    raise TypeError(f'{what} awaited something; DirectExecutor runs plain callbacks only')


def _called(result, what):
    """Return a callback's result; a coroutine (an ``async def`` callback) is refused."""
    if inspect.iscoroutine(result):
        result.close()
        raise TypeError(f'{what} is a coroutine; DirectExecutor runs plain callbacks only')
    return result


class _Plan:
    """The entered handles and the wait set of one set of entities."""

    def __init__(self, executor):
        self.stack = contextlib.ExitStack()
        try:
            self.subscriptions, self.timers, self.services, self.waitables = [], [], [], []
            for node in executor.get_nodes():
                if list(node.clients) or list(node.guards):
                    raise TypeError(f'node {node.get_fully_qualified_name()} has service '
                                    'clients or guard conditions, which DirectExecutor does '
                                    'not serve; spin it with SingleThreadedExecutor')
                for kind, entities in ((self.subscriptions, node.subscriptions),
                                       (self.timers, node.timers),
                                       (self.services, node.services)):
                    for entity in entities:
                        self.stack.enter_context(entity.handle)
                        kind.append((entity.handle.pointer, entity))
                for waitable in node.waitables:
                    self.stack.enter_context(waitable)
                    self.waitables.append(waitable)
            self.guards = [executor._guard, executor._sigint_gc]
            for guard in self.guards:
                self.stack.enter_context(guard.handle)
            context = executor._context.handle
            self.stack.enter_context(context)
            events = sum(waitable.get_num_entities().num_events for waitable in self.waitables)
            self.wait_set = _rclpy.WaitSet(len(self.subscriptions), len(self.guards),
                                           len(self.timers), 0, len(self.services), events,
                                           context)
        except BaseException:
            self.stack.close()
            raise

    def wait(self, timeout_ns):
        """Put every entity in the wait set and wait for one to be ready."""
        wait_set = self.wait_set
        wait_set.clear_entities()
        for _, subscription in self.subscriptions:
            wait_set.add_subscription(subscription.handle)
        for _, timer in self.timers:
            wait_set.add_timer(timer.handle)
        for _, service in self.services:
            wait_set.add_service(service.handle)
        for waitable in self.waitables:
            waitable.add_to_wait_set(wait_set)
        for guard in self.guards:
            wait_set.add_guard_condition(guard.handle)
        wait_set.wait(timeout_ns)

    def run_ready(self):
        """Call every ready entity's callback, in rclpy's order."""
        wait_set = self.wait_set
        ready = wait_set.get_ready_entities('timer')
        for pointer, timer in self.timers:
            # The readiness check is rclpy's too: rcl reports cancelled timers as ready.
            if pointer in ready and timer.handle.is_timer_ready():
                timer.handle.call_timer()
                _called(timer.callback(), 'a timer callback')
        ready = wait_set.get_ready_entities('subscription')
        for pointer, subscription in self.subscriptions:
            if pointer in ready:
                taken = subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)
                if taken is None:
                    continue
                if subscription._callback_type is Subscription.CallbackType.MessageOnly:
                    taken = taken[:1]
                _called(subscription.callback(*taken), 'a subscription callback')
        ready = wait_set.get_ready_entities('service')
        for pointer, service in self.services:
            if pointer in ready:
                request, header = service.handle.service_take_request(
                    service.srv_type.Request)
                if header is not None:
                    response = _called(service.callback(request, service.srv_type.Response()),
                                       'a service callback')
                    service.send_response(response, header)
        for waitable in self.waitables:
            if waitable.is_ready(wait_set):
                _finished(waitable.execute(waitable.take_data()), 'a QoS event handler')


class DirectExecutor(Executor):
    """
    Spin nodes in the calling thread, one wait per wake-up, callbacks called directly.

    ``context`` as rclpy's executors (default: the global context). Not for use from
    several threads at once; :meth:`shutdown` may come from any thread.
    """

    def __init__(self, *, context=None):
        super().__init__(context=context)
        self._plan = None
        self._stale = True
        self._spinning = threading.Event()

    def wake(self):
        """Rebuild the wait set before the next wait (an entity was created or destroyed)."""
        self._stale = True
        super().wake()

    def add_node(self, node):
        """Add a node; its entities join at the next wait."""
        self._stale = True
        return super().add_node(node)

    def remove_node(self, node):
        """Remove a node; its entities leave at the next wait."""
        self._stale = True
        super().remove_node(node)

    def _release(self):
        if self._plan is not None:
            self._plan.stack.close()
            self._plan = None

    def spin_once(self, timeout_sec=None):
        """
        Wait up to ``timeout_sec`` s (None or negative: for ever) and run what is ready.

        As with rclpy's executors, it returns at once after :meth:`shutdown`, raises
        ``ExternalShutdownException`` once the context is shut down (a signal), and a
        callback's exception propagates.
        """
        if self._is_shutdown:
            return
        self._spinning.set()
        try:
            if self._stale:
                self._release()
                self._stale = False
                self._plan = _Plan(self)
            timeout_ns = -1 if timeout_sec is None or timeout_sec < 0 else int(timeout_sec * 1e9)
            self._plan.wait(timeout_ns)
            if self._is_shutdown:
                return
            if not self._context.ok():
                raise ExternalShutdownException()
            if not self._stale:
                self._plan.run_ready()
        finally:
            if self._is_shutdown or not self._context.ok():
                self._release()
            self._spinning.clear()

    def spin_once_until_future_complete(self, future, timeout_sec=None):
        """Spin once; ``future`` is not waited on (no tasks run here)."""
        self.spin_once(getattr(timeout_sec, 'timeout', timeout_sec))

    def shutdown(self, timeout_sec=None):
        """Stop spinning and free the executor's guard conditions and handles."""
        # The spinning thread lets go of the handles itself when it wakes; they keep
        # the guard conditions alive until then.
        if not self._spinning.is_set():
            self._release()
        return super().shutdown(timeout_sec)


def spin(node):
    """Spin ``node`` with a :class:`DirectExecutor` on its context until shutdown."""
    executor = DirectExecutor(context=node.context)
    executor.add_node(node)
    try:
        executor.spin()
    finally:
        executor.shutdown()
