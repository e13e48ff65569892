"""
The whole chain on this host: virtual_stm32 -> serial_driver -> estimator -> a subscriber.

The board runs a schedule in real time (still water for the tare, then yaw 0, then a
yaw step to 30 deg); the estimator publishes at a fixed rate. The subscriber checks the
rate, the values against the simulated state, and how fast the estimate follows the step.
"""

import math
import subprocess
import sys
import time

from lateral_line_estimator.nodes.estimate_messages import decode_relative_states
import numpy as np
import pytest
from support.ros_graph import (EstimateCollector, outputs_matched, side_node, start_estimator,
                               wait_for, wait_until_quiet)

DEG = math.pi / 180.0
LEAD_IN_S, HOLD_S, STEP_RAD = 2.0, 3.0, 30 * DEG
PUBLISH_RATE_HZ = 20.0
SCHEDULE = f"""
lead_in_s: {LEAD_IN_S}
steps:
  - {{duration_s: {HOLD_S}, alpha: 0.0}}
  - {{duration_s: {HOLD_S}, alpha: {STEP_RAD}}}
"""


class YawStepBoard:
    """The virtual board on the yaw-step schedule, its pty behind ``link`` once started."""

    def __init__(self, folder):
        self.link, self.schedule = folder / 'board', folder / 'yaw_step.yaml'
        self.schedule.write_text(SCHEDULE)
        self.process = None

    def start(self):
        """Start the schedule; return its wall time of start, s."""
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'lateral_line_estimator.commands.virtual_stm32', '--schedule',
             str(self.schedule), '--seed', '3', '--duration', str(LEAD_IN_S + 2 * HOLD_S),
             '--link', str(self.link)], stdout=subprocess.PIPE, text=True)
        self.process.stdout.readline()
        return time.time()


@pytest.fixture
def board(tmp_path):
    """Return a board not yet started; stops it after the test."""
    board = YawStepBoard(tmp_path)
    yield board
    if board.process is not None:
        if board.process.poll() is None:
            board.process.kill()
        board.process.wait()


def test_estimates_follow_a_yaw_step_through_driver_and_estimator(graph, board, small_bundle):
    estimator = start_estimator(graph, small_bundle,
                                publish_rate_hz=PUBLISH_RATE_HZ, aggregation_samples=25)
    collector = EstimateCollector(side_node(graph, 'collector'))
    # The driver waits for the link and opens it within its reconnect period. The board
    # starts its schedule only once the chain is matched: on a loaded host discovery can
    # take longer than the lead-in's still water.
    driver = graph.driver(port=str(board.link), reconnect_period_s=0.1)
    assert wait_for(lambda: driver._frame_publisher.subscriptions > 0
                    and outputs_matched(estimator, 'relative_states', 'relative_pose'))
    started = board.start()
    step_time = started + LEAD_IN_S + HOLD_S
    end_time = step_time + HOLD_S
    # Past the end by more than max_gap_s (0.5 s): the lost stream is reported too.
    assert wait_for(lambda: time.time() > end_time + 1.5, timeout_s=3 * HOLD_S + LEAD_IN_S)
    # Lost-stream estimates keep coming: stop the estimator, then read what it sent.
    graph.remove(estimator)
    assert wait_until_quiet(collector.states, collector.poses)
    arrivals = np.array([t for t, _ in collector.states])
    yaw = np.array([decode_relative_states(m)[0]['alpha'] for _, m in collector.states])
    stamps = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec
                       for p in collector.poses])
    assert len(stamps) == len(yaw)
    # After the board's last frame the estimator reports the lost stream: all NaN.
    ended = stamps > end_time
    assert ended.any() and np.isnan(yaw[ended]).all()
    arrivals, yaw, stamps = arrivals[~ended], yaw[~ended], stamps[~ended]
    # The tare began in the still water of the lead-in.
    assert stamps[0] - started < LEAD_IN_S - 1.0
    # The configured rate, once estimates flow.
    flowing = arrivals[arrivals > arrivals[0] + 1.0]
    assert np.median(np.diff(flowing)) == pytest.approx(1 / PUBLISH_RATE_HZ, rel=0.2)
    # Allow for a busy 2-core host stalling the publisher now and then.
    assert len(flowing) >= 0.7 * PUBLISH_RATE_HZ * (flowing[-1] - flowing[0])
    # Near the simulated state before and after the step.
    before = yaw[(stamps > step_time - 1.5) & (stamps < step_time - 0.2)]
    after = yaw[(stamps > end_time - 1.5) & (stamps < end_time - 0.2)]
    assert len(before) > 10 and len(after) > 10
    assert np.isfinite(before).all() and np.isfinite(after).all()
    assert abs(np.median(before)) < 6 * DEG
    assert abs(np.median(after) - STEP_RAD) < 6 * DEG
    # Follows the step: within 8 deg of the new yaw, for good, within 2 s.
    late = stamps > step_time
    away = np.flatnonzero(late & ~(np.abs(yaw - STEP_RAD) < 8 * DEG))
    settled_at = stamps[away[-1] + 1] if away.size else stamps[late][0]
    assert settled_at - step_time < 2.0
