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

from lateral_line_estimator.nodes.estimate_messages import decode_relative_states
from support.estimator_data import TARE_SAMPLES
from support.ros_graph import (driver_on, EstimateCollector, outputs_matched, side_node,
                               start_estimator, wait_for)

BOARD = [sys.executable, '-m', 'lateral_line_estimator.commands.virtual_stm32',
         '--state', 'f=0.7', '--lead-in-s', str(TARE_SAMPLES / 50 + 0.5), '--duration', '9',
         '--seed', '5']


def run_chain(graph, small_bundle, tmp_path, name, *faults):
    """Return (board stats, estimator diagnostics, f estimates) of one board session."""
    stats_path = tmp_path / f'{name}.json'
    collector = graph.collector()
    estimator = start_estimator(graph, small_bundle)
    estimates = EstimateCollector(side_node(graph, f'estimates_{name}'))
    board = subprocess.Popen([*BOARD, '--stats', str(stats_path), *faults],
                             stdout=subprocess.PIPE, text=True)
    try:
        # The port opens once the whole chain is matched: the board's first frame heard
        # is then the estimator's first frame.
        driver_on(graph, collector, board.stdout.readline().strip(), tmp_path / f'{name}_port',
                  ready=lambda driver: (driver._frame_publisher.subscriptions > 0
                                        and outputs_matched(estimator)),
                  diagnostics_period_s=0.2)
        assert board.wait(timeout=60) == 0
    finally:
        if board.poll() is None:
            board.kill()
    # The report made once frames stopped for max_gap_s carries the final counts.
    assert wait_for(lambda: estimator.stream_lost and estimates.estimator_status() is not None
                    and estimates.estimator_status().message.startswith('no frames'),
                    timeout_s=30)
    f = [decode_relative_states(message)[0]['f'] for _, message in estimates.states]
    return json.loads(stats_path.read_text()), estimates.estimator_values(), f


def test_lost_frames_are_filled_and_f_stays_put(graph, small_bundle, tmp_path):
    stats, values, f = run_chain(graph, small_bundle, tmp_path, 'lossy',
                                 '--drop-frame-rate', '0.2')
    # Frames the board dropped between the first and the last frame the chain heard
    # become filled samples (drops before the port opened or after the last frame leave
    # no gap between stamps); a few more may be lost on the way.
    dropped = len([seq for seq in stats['dropped_seqs']
                   if stats['first_sent_seq'] < seq < stats['last_sent_seq']])
    assert dropped > 50
    assert dropped - 5 <= int(values['samples_filled']) <= dropped + 20
    # Every valid estimate of the session, not only the last ones: on a loaded host the
    # driver's stamp smoother may restart near the end, and the windows warm up again.
    valid = [value for value in f if math.isfinite(value)]
    assert len(valid) >= 100
    assert abs(sorted(valid)[len(valid) // 2] - 0.7) < 0.1
