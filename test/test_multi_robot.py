"""
Two followers on one DDS domain, each in its own namespace, keep their topics apart.

Each follower is the real chain as separate processes started from the console scripts
with config/params.yaml: virtual_stm32 on a pseudo-terminal -> serial_driver ->
estimator (a small test bundle). :class:`Followers` is shared with the system fault
tests.
"""

import math
import os
from pathlib import Path
import re
import sys
import time
import uuid

from lateral_line_estimator.nodes.estimate_monitor import EstimateMonitor
from lateral_line_estimator.system import ChildProcess, FollowerStack, ros_environment
import numpy as np
import pytest
from test_estimator_support import small_bundle_dir

#: Still water at the start of every board run: covers the driver's connection and the
#: estimator's 1 s tare (the test bundle's 50 frames at 50 Hz).
LEAD_IN_S = 3.0
#: Retry the port every 0.2 s (params.yaml: 1 s), so a replugged cable is found quickly.
DRIVER_PARAMETERS = {'reconnect_period_s': 0.2}
STARTUP_TIMEOUT_S = 60.0
YAW_RAD = 0.35
CONTROLLER_DOC = Path(__file__).resolve().parents[1] / 'docs' / 'controllers.md'


def documented_subscriber():
    """Return the Python example of docs/controllers.md (its one python block)."""
    blocks = re.findall(r'```python\n(.*?)```', CONTROLLER_DOC.read_text(), re.S)
    assert len(blocks) == 1
    return blocks[0]


class Followers:
    """Several follower stacks in namespaces under one unique test prefix, plus a monitor."""

    def __init__(self, work_dir, bundle_dir, names, estimator_parameters=None):
        prefix = f'/t{uuid.uuid4().hex[:12]}'
        self.namespaces = {name: f'{prefix}/{name}' for name in names}
        domain_id = int(os.environ['ROS_DOMAIN_ID'])
        self.stacks = {name: FollowerStack(
            namespace, work_dir / name, domain_id, bundle_dir,
            driver_parameters=DRIVER_PARAMETERS, estimator_parameters=estimator_parameters)
            for name, namespace in self.namespaces.items()}
        self._name_of = {namespace: name for name, namespace in self.namespaces.items()}
        self.received = {name: [] for name in names}
        self.board_start_ns = {}
        self.monitor = EstimateMonitor(list(self.namespaces.values()),
                                       on_states=self._on_states)

    def _on_states(self, namespace, receive_ns, values, stds):
        self.received[self._name_of[namespace]].append((receive_ns, values, stds))

    def check_alive(self):
        """Fail the test with a child's log if one exited on its own."""
        for name, stack in self.stacks.items():
            failed = stack.failed()
            assert not failed, f'{name}: {failed}'

    def start(self, board_options):
        """Start the nodes, wait for every estimator, then the boards with their options."""
        for stack in self.stacks.values():
            stack.start_nodes()
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not all(self.monitor.connected(ns) for ns in self.namespaces.values()):
            self.check_alive()
            assert time.monotonic() < deadline, 'estimators did not come up'
            time.sleep(0.05)
        for name, options in board_options.items():
            self.stacks[name].start_board(['--lead-in-s', str(LEAD_IN_S), *options], wait_s=0)
        # The boards start in parallel; each one's clock starts as it prints its terminal.
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while len(self.board_start_ns) < len(board_options):
            for name in board_options:
                if name not in self.board_start_ns and self.stacks[name].board_started():
                    self.board_start_ns[name] = time.time_ns()
            assert time.monotonic() < deadline, 'boards did not start'
            time.sleep(0.005)

    def run_for(self, seconds):
        """Let the boards run for ``seconds`` of wall time, watching the children."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.check_alive()
            time.sleep(0.1)

    def series(self, name, state):
        """Return (board time s, value) arrays of ``state`` as received from ``name``."""
        rows = [((receive_ns - self.board_start_ns[name]) * 1e-9, values[state])
                for receive_ns, values, _ in self.received[name]]
        times, values = (np.array(column, dtype=float) for column in zip(*rows))
        return times, values

    def window(self, name, state, start_s, end_s=math.inf):
        """Return the values of ``state`` received at board times in [start_s, end_s)."""
        times, values = self.series(name, state)
        return values[(times >= start_s) & (times < end_s)]

    def close(self):
        """Stop every child (boards first) and the monitor; return {name: exit codes}."""
        codes = {name: stack.stop() for name, stack in self.stacks.items()}
        self.monitor.close()
        return codes

    def logs_of_failures(self, codes):
        """Return the last lines of the log of every child whose exit code was not 0."""
        return {f'{name}/{child}': self.stacks[name].children[child].log_text()[-4000:]
                for name, stack_codes in codes.items()
                for child, code in stack_codes.items() if code != 0}


@pytest.fixture
def bundle_dir(tmp_path_factory):
    return small_bundle_dir(tmp_path_factory)


def test_two_followers_in_two_namespaces_keep_their_estimates_apart(tmp_path, bundle_dir):
    followers = Followers(tmp_path, bundle_dir, ('follower1', 'follower2'))
    example = tmp_path / 'yaw_listener.py'
    example.write_text(documented_subscriber())
    listener = None
    try:
        followers.start({'follower1': ['--state', f'alpha={YAW_RAD}', '--seed', '1'],
                         'follower2': ['--state', f'alpha={-YAW_RAD}', '--seed', '2']})
        # The controller docs' example, run the way they say, on follower1 only.
        listener = ChildProcess(
            'yaw_listener', [sys.executable, example, '--ros-args', '-r',
                             f"__ns:={followers.namespaces['follower1']}"],
            ros_environment(os.environ['ROS_DOMAIN_ID']), tmp_path / 'yaw_listener.log')
        followers.run_for(LEAD_IN_S + 6.0)
    finally:
        if listener is not None:
            assert listener.stop() == 0, listener.log_text()
        codes = followers.close()
    assert all(code == 0 for stack in codes.values() for code in stack.values()), (
        codes, followers.logs_of_failures(codes))
    flow_s = LEAD_IN_S + 2.0  # past the tare, the smoothing and the median's window
    for name, yaw in (('follower1', YAW_RAD), ('follower2', -YAW_RAD)):
        times, _ = followers.series(name, 'alpha')
        # One estimate per frame of its own board (50 Hz), not of both boards (100 Hz).
        steady = (times > flow_s) & (times < times.max() - 0.5)
        rate_hz = steady.sum() / (times[steady].max() - times[steady].min())
        assert 40.0 < rate_hz < 55.0, (name, rate_hz)
        alpha = followers.window(name, 'alpha', flow_s)
        assert np.isfinite(alpha).mean() > 0.9, name
        # Each namespace follows its own board's yaw: opposite signs, each near its truth.
        assert abs(np.nanmedian(alpha) - yaw) < 0.12, (name, np.nanmedian(alpha))
        assert np.all(np.sign(alpha[np.isfinite(alpha)]) == np.sign(yaw)), name
    # The documented listener printed follower1's yaw (about +20 deg), never follower2's.
    printed = [float(value) for value in
               re.findall(r'^yaw ([+-][0-9.]+) deg', listener.log_text(), re.M)]
    assert len(printed) > 100, listener.log_text()[-2000:]
    # Its first lines come from the warm-up after the tare, when yaw is still near 0 and may
    # print -0.1; its last 100 lines (the run's last 2 s at 50 Hz) are all past flow_s.
    steady_printed = printed[-100:]
    assert abs(np.median(steady_printed) - np.degrees(YAW_RAD)) < 7.0, steady_printed
    assert min(steady_printed) > 0, steady_printed
