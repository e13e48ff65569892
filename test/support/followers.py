"""
Several follower stacks (board, driver, estimator processes) in namespaces, and a monitor.

Each follower is the real chain as separate processes started from the console scripts
with config/params.yaml: virtual_stm32 on a pseudo-terminal -> serial_driver ->
estimator.
"""

import math
import os
import time
import uuid

from lateral_line_estimator.nodes.estimate_monitor import EstimateMonitor
from lateral_line_estimator.offline.stack import FollowerStack
from lateral_line_estimator.sim.send_log import clock_start_ns, read_send_log
import numpy as np


#: Still water at the start of every board run: covers the driver's connection and the
#: estimator's 1 s tare (the test bundle's 50 frames at 50 Hz).
LEAD_IN_S = 3.0
#: Retry the port every 0.2 s (params.yaml: 1 s), so a replugged cable is found quickly.
DRIVER_PARAMETERS = {'reconnect_period_s': 0.2}
STARTUP_TIMEOUT_S = 60.0
YAW_RAD = 0.35
#: virtual_stm32's frame rate without --rate-hz.
BOARD_RATE_HZ = 50.0


def _rate_hz(board_options):
    """Return the frame rate (Hz) ``virtual_stm32`` runs at with these options."""
    if '--rate-hz' in board_options:
        return float(board_options[board_options.index('--rate-hz') + 1])
    return BOARD_RATE_HZ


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
        self._board_start_ns, self.board_rate_hz = {}, {}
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
            self.stacks[name].start_board(
                ['--lead-in-s', str(LEAD_IN_S), '--send-log', str(self._send_log(name)),
                 *options], wait_s=0)
        # The boards start in parallel; their clocks come from their send logs (series).
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not all(self.stacks[name].board_started() for name in board_options):
            assert time.monotonic() < deadline, 'boards did not start'
            time.sleep(0.01)
        self.board_rate_hz = {name: _rate_hz(options) for name, options in board_options.items()}

    def run_for(self, seconds, until=None, timeout_s=STARTUP_TIMEOUT_S):
        """
        Let the boards run for ``seconds`` of wall time, watching the children.

        With ``until``, they run on until it returns True, at most ``timeout_s`` more:
        for what depends on a process that starts at its own pace.
        """
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline or (until is not None and not until()):
            self.check_alive()
            assert time.monotonic() < deadline + timeout_s, f'{until} did not come true'
            time.sleep(0.1)

    def _send_log(self, name):
        return self.stacks[name].work_dir / 'sends.txt'

    def board_start_ns(self, name):
        """
        Return the system time (ns) of board ``name``'s time 0, from its send log.

        Not the moment its start was noticed here: this process shares two cores with
        the stacks, and a poll that came late shifted every board time by as much.
        Ask once the boards have stopped (:meth:`close`), when their logs are complete.
        """
        if name not in self._board_start_ns:
            self._board_start_ns[name] = clock_start_ns(read_send_log(self._send_log(name)),
                                                        self.board_rate_hz[name])
        return self._board_start_ns[name]

    def series(self, name, state):
        """Return (board time s, value) arrays of ``state`` as received from ``name``."""
        start_ns = self.board_start_ns(name)
        rows = [((receive_ns - start_ns) * 1e-9, values[state])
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
