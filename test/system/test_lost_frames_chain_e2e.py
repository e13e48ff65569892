"""
End to end: virtual_stm32 dropping 20 % of its frames -> serial_driver -> estimator.

Issue 19: the estimator's windows counted frames, so lost frames stretched them in time
and biased f silently. Now the estimator fills each missing sample period between the
stamps; its diagnostics count them, close to the frames the board dropped, and the
tail-beat frequency stays at the board's true 0.7 Hz.
"""

import json
import math
import subprocess
import sys
import time

from lateral_line_estimator.nodes.estimate_messages import decode_relative_states
from support.estimator_data import TARE_SAMPLES
from support.ros_graph import (connected, EstimateCollector, side_node, start_estimator,
                               wait_for)

BOARD = [sys.executable, '-m', 'lateral_line_estimator.commands.virtual_stm32',
         '--state', 'f=0.7', '--lead-in-s', str(TARE_SAMPLES / 50 + 0.5), '--duration', '9',
         '--seed', '5']


def run_chain(graph, small_bundle, tmp_path, name, *faults):
    """Return (board stats, estimator diagnostics, f estimates) of one board session."""
    stats_path = tmp_path / f'{name}.json'
    collector = graph.collector()
    board = subprocess.Popen([*BOARD, '--stats', str(stats_path), *faults],
                             stdout=subprocess.PIPE, text=True)
    try:
        port = board.stdout.readline().strip()
        driver = graph.driver(port=port, diagnostics_period_s=0.2)
        start_estimator(graph, small_bundle)
        estimates = EstimateCollector(side_node(graph, f'estimates_{name}'))
        assert wait_for(lambda: connected(driver, collector))
        assert board.wait(timeout=60) == 0
    finally:
        if board.poll() is None:
            board.kill()

    def frames_seen():
        values = estimates.estimator_values()
        return int(values.get('frames_complete', 0)) + int(values.get('frames_partial', 0))

    def settled():
        # On a loaded host the estimator still works through the board's last second
        # after the board has exited: read its counts once they stop growing.
        before = frames_seen()
        time.sleep(0.5)
        return before >= 0.7 * 450 and frames_seen() == before

    assert wait_for(settled, timeout_s=30)
    f = [decode_relative_states(message)[0]['f'] for _, message in estimates.states]
    return json.loads(stats_path.read_text()), estimates.estimator_values(), f


def test_lost_frames_are_filled_and_f_stays_put(graph, small_bundle, tmp_path):
    stats, values, f = run_chain(graph, small_bundle, tmp_path, 'lossy',
                                 '--drop-frame-rate', '0.2')
    dropped = stats['dropped_frames']
    assert dropped > 50
    # Frames the board dropped become filled samples: drops after the last frame received
    # have no later stamp to show them, and a few more may be lost on the way.
    assert dropped - 5 <= int(values['samples_filled']) <= dropped + 20
    # Every valid estimate of the session, not only the last ones: on a loaded host the
    # driver's stamp smoother may restart near the end, and the windows warm up again.
    valid = [value for value in f if math.isfinite(value)]
    assert len(valid) >= 100
    assert abs(sorted(valid)[len(valid) // 2] - 0.7) < 0.1
