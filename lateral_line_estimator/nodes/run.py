"""
The start-up and shutdown every node's ``main`` shares: init, run, clean exit, exit code.

``rclpy.init`` installs rclpy's SIGINT and SIGTERM handlers, so both end a node like
Ctrl-C does: a clean shutdown and exit code 0. An error the node raises while it is
built or run exits with code 1 after one message.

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

import rclpy
from rclpy.executors import ExternalShutdownException


def run_node(name, node_factory, args=None, errors=(ValueError,), report=None,
             spin=rclpy.spin):
    """
    Run one node from ``rclpy.init(args=args)`` to shutdown; return the exit code.

    ``node_factory()`` builds the node, then ``spin(node)`` runs it until it returns or
    SIGINT/SIGTERM arrives (exit code 0). An exception in ``errors`` raised by either
    goes to ``report(error)`` (default: ``<name>: <error>`` printed to standard error)
    and gives exit code 1. In every case the node is destroyed and rclpy shut down.
    """
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        gc.freeze()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except errors as error:
        if report is None:
            print(f'{name}: {error}', file=sys.stderr)
        else:
            report(error)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
