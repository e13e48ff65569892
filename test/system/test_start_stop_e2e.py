"""
Start and stop the whole follower, six times: every node exits 0 within 3 s, cleanly.

Each cycle is the real chain as processes (virtual_stm32 on a pseudo-terminal ->
serial_driver -> estimator with the small test bundle), stopped once its estimates
arrive: SIGINT and SIGTERM, each with and without a lost port first (the board
stopped, the driver's "lost" message awaited). benchmarks/start_stop.py runs the same
cycles a hundred times.
"""

import os
import signal
import uuid

from lateral_line_estimator.nodes.estimate_monitor import EstimateMonitor
from lateral_line_estimator.offline.stack import (EXIT_TIMEOUT_S, FollowerStack,
                                                  start_stop_plan, TRACEBACK)

CYCLES = 6


def test_every_stop_exits_0_in_time_with_no_traceback(tmp_path, small_bundle):
    namespace = f'/t{uuid.uuid4().hex[:12]}'
    poses = []
    failures = []
    with EstimateMonitor([namespace], on_pose=lambda *pose: poses.append(pose)):
        for index, (signum, lose_port) in enumerate(start_stop_plan(CYCLES)):
            stack = FollowerStack(namespace, tmp_path / f'cycle_{index}',
                                  int(os.environ['ROS_DOMAIN_ID']), small_bundle)
            seen = len(poses)
            exits = stack.start_stop_cycle(signum, lose_port, lambda: len(poses) > seen + 5,
                                           board_options=['--seed', str(index)])
            for name, (code, seconds) in exits.items():
                log = stack.children[name].log_text()
                if code != 0 or TRACEBACK in log:
                    failures.append((index, signal.Signals(signum).name, lose_port, name,
                                     code, log[-3000:]))
                else:
                    assert seconds < EXIT_TIMEOUT_S
    assert not failures, failures
