"""run_node in a process of its own: which errors are a stop and which are real."""

import os
import signal
import subprocess
import sys
import time

import pytest
from support.processes import default_sigint

PRELUDE = '''
import sys, rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from lateral_line_estimator.nodes.run import run_node

def busy_node():
    """A node that nearly always publishes (a timer's burst): a stop lands mid-publish."""
    node = Node('run_node_probe')
    publisher = node.create_publisher(Float64MultiArray, 'run_node_probe', 10)
    message = Float64MultiArray(data=[0.0] * 100)
    node.create_timer(0.01, lambda: [publisher.publish(message) for _ in range(200)])
    print('ready', flush=True)
    return node
'''
#: spin stand-ins: what the running node raises, with the context up or already down.
SPINS = {
    'shut down, then a publish error': """
def spin(node):
    rclpy.get_default_context().shutdown()
    raise RuntimeError("Failed to publish: publisher's context is invalid")
""",
    'a publish error, the context up': """
def spin(node):
    raise RuntimeError("Failed to publish: publisher's context is invalid")
""",
    'a reported error, the context up': """
def spin(node):
    raise ValueError('bad parameter x')
""",
}


def run(code, timeout_s=60.0):
    """Run ``code`` after the prelude; return (exit code, output)."""
    result = subprocess.run([sys.executable, '-c', PRELUDE + code], capture_output=True,
                            text=True, timeout=timeout_s)
    return result.returncode, result.stdout + result.stderr


def test_an_error_raised_after_the_context_went_down_is_a_clean_stop():
    code, output = run(SPINS['shut down, then a publish error']
                       + "sys.exit(run_node('probe', busy_node, spin=spin))\n")
    assert code == 0 and 'Traceback' not in output, output


def test_the_same_error_while_the_context_is_up_is_real_and_raised():
    code, output = run(SPINS['a publish error, the context up']
                       + "sys.exit(run_node('probe', busy_node, spin=spin))\n")
    assert code == 1 and 'Traceback' in output and 'context is invalid' in output, output


def test_an_expected_error_while_running_gives_one_line_and_exit_code_1():
    code, output = run(SPINS['a reported error, the context up']
                       + "sys.exit(run_node('probe', busy_node, spin=spin))\n")
    assert code == 1 and 'probe: bad parameter x' in output, output
    assert 'Traceback' not in output, output


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_fast_publishing_exits_0_without_a_traceback(tmp_path, signum):
    log_path = tmp_path / 'probe.log'
    with open(log_path, 'w') as log:
        probe = subprocess.Popen([sys.executable, '-c', PRELUDE
                                  + "sys.exit(run_node('probe', busy_node))\n"],
                                 stdout=log, stderr=subprocess.STDOUT,
                                 preexec_fn=default_sigint)
    try:
        deadline = time.monotonic() + 60.0
        while 'ready' not in log_path.read_text():
            assert probe.poll() is None and time.monotonic() < deadline, log_path.read_text()
            time.sleep(0.02)
        time.sleep(0.5)
        os.kill(probe.pid, signum)
        code = probe.wait(timeout=3.0)
    finally:
        if probe.poll() is None:
            probe.kill()
    output = log_path.read_text()
    assert code == 0 and 'Traceback' not in output, output
