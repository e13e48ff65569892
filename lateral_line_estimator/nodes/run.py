"""
The start-up and shutdown every node's ``main`` shares: init, run, clean exit, exit code.

SIGINT and SIGTERM stop a node the same way, and both exit with code 0. ``rclpy.init``
installs rclpy's handlers for both: they shut the ROS context down from a native thread
of rclpy's own, which wakes the executor, and ``spin`` returns. That shutdown lands at
any point of what the main thread is doing: inside a timer or subscription callback
that is publishing (``RCLError: Failed to publish: publisher's context is invalid``),
while the executor builds its wait set (``failed to initialize wait set``) or takes a
message. Such an error, raised once the context is no longer ok, is that stop and ends
the node cleanly; the same errors while the context is still ok are real and are raised
(a traceback and exit code 1). For SIGINT, Python's own handler would also raise
``KeyboardInterrupt`` at whatever line the main thread runs next, the cleanup below
included; ``run_node`` installs a handler that only lets rclpy's shutdown happen, so
SIGINT is SIGTERM and nothing interrupts the cleanup. An error the node raises while it
is built or run, from ``errors``, exits with code 1 after one message.

The cleanup detaches the node's DDS participant from discovery, destroys the node (its
own ``destroy_node`` first stops whatever thread of its own still uses the publishers)
and shuts rclpy down. Destroying the process's last node deletes its DDS participant,
and Fast DDS 2.14 (the Jazzy wheels') hangs there for good when a discovery callback
is running at that moment, typically for a peer that stops at the same time: the main
thread spins in native code and never returns to Python, so no signal handler of
Python runs again. ``dds_teardown.detach_discovery`` takes that step first the way
that cannot hang (its module docstring and docs/estimator.md, "Stopping", have the
cause and the evidence). As the last resort against any other hang, the cleanup runs
under ``faulthandler.dump_traceback_later(..., exit=True)``, which fires without the
GIL: after ``CLEANUP_TIMEOUT_S`` it writes every thread's stack to standard error and
exits with code 1.

``SIGUSR1`` writes every thread's Python stack to standard error (``faulthandler``): a
node that ignores SIGINT and SIGTERM gets it before SIGKILL
(``system.stop_children``), so its log shows where it hung.

Once the node is built, everything alive (modules, the model bundle, the node) is moved
out of the garbage collector's generations (``gc.freeze``): the collector then no
longer walks those tens of thousands of objects on every full collection, a pause of
about 10 ms on the test host, in the path of every frame.
"""

import faulthandler
import gc
import signal
import sys

from lateral_line_estimator.nodes.dds_teardown import detach_discovery, DETACH_TIMEOUT_S
from lateral_line_estimator.nodes.executor import spin as spin_directly
import rclpy

#: Seconds the cleanup (destroy the node, shut rclpy down) may take before the process
#: exits with its stacks written: within the 3 s a stop may take, far above the
#: 0.1-0.3 s it takes.
CLEANUP_TIMEOUT_S = 2.0


def _stop_requested(signum, frame):
    """Let rclpy's SIGINT handler, which chains to this one, stop the node alone."""


def run_node(name, node_factory, args=None, errors=(ValueError,), report=None,
             spin=spin_directly):
    """
    Run one node from ``rclpy.init(args=args)`` to shutdown; return the exit code.

    ``node_factory()`` builds the node, then ``spin(node)`` (default: a
    :class:`~lateral_line_estimator.nodes.executor.DirectExecutor`) runs it until it returns or
    SIGINT/SIGTERM shuts the context down (exit code 0). An exception in ``errors``
    raised by either while the context is ok goes to ``report(error)`` (default:
    ``<name>: <error>`` printed to standard error) and gives exit code 1; any other
    exception while the context is ok propagates. In every case the node is destroyed
    and rclpy shut down, within ``CLEANUP_TIMEOUT_S``.
    """
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    # Before rclpy.init, which keeps the C handler it finds and calls it on SIGINT; it
    # stays for the rest of the process, which ends with this function. A SIGINT the
    # parent chose to ignore stays ignored.
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _stop_requested)
    rclpy.init(args=args)
    context = rclpy.get_default_context()
    node = None
    code = 0
    try:
        node = node_factory()
        gc.freeze()
        spin(node)
    except Exception as error:  # noqa: B902 - sorted out by the context's state below
        if context.ok() and isinstance(error, errors):
            if report is None:
                print(f'{name}: {error}', file=sys.stderr)
            else:
                report(error)
            code = 1
        elif context.ok():
            raise
        # Otherwise a signal shut the context down under the running callback or wait.
    finally:
        faulthandler.dump_traceback_later(CLEANUP_TIMEOUT_S, exit=True)
        try:
            if node is not None:
                if detach_discovery(node) == 'timed out':
                    node.get_logger().warning('a DDS discovery callback did not end in '
                                              f'{DETACH_TIMEOUT_S} s; destroying anyway')
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
    return code
