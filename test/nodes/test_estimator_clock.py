"""Every stamp the estimator makes follows the node's clock: sim time from /clock (issue 17)."""

import time

from lateral_line_estimator.estimation.estimator import EstimateFlag
from lateral_line_estimator.nodes.estimate_messages import decode_relative_estimates
from support.ros_graph import (EstimateCollector, HandBoard, side_node, start_estimator,
                               wait_for)

#: The replayed bag's time: far from the wall clock, so a wall-clock stamp cannot pass.
SIM_START_S = 1_000


def test_no_frames_estimates_and_diagnostics_are_stamped_in_sim_time(graph, small_bundle):
    # A replayed bag holds the per-sensor topics.
    # The default max_gap_s (0.5 s): a shorter one could find the stream lost while the
    # frames still come, on a host that stalls the publisher for a moment.
    node = start_estimator(graph, small_bundle, use_sim_time=True, input_topics='sensors')
    collector = EstimateCollector(side_node(graph, 'collector'))
    board = HandBoard(side_node(graph, 'board'), clock=True)
    assert wait_for(board.matched)
    start_ns = SIM_START_S * 1_000_000_000
    for i in range(20):
        board.tick(start_ns + i * 20_000_000)
        time.sleep(0.02)
    # The frames stop while /clock goes on (a paused or gapped replay).
    last_frame_ns = start_ns + 19 * 20_000_000
    for i in range(1, 60):
        board.tick(last_frame_ns + i * 20_000_000, frame=False)
        time.sleep(0.02)
    assert wait_for(lambda: any(decode_relative_estimates(m)['alpha'][2]
                                & EstimateFlag.NO_FRAMES.value for m in collector.estimates))
    lost = [m for m in collector.estimates
            if decode_relative_estimates(m)['alpha'][2] & EstimateFlag.NO_FRAMES.value]
    for message in lost:
        stamp_ns = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        # After the last frame, in the bag's time, not the wall clock's.
        assert last_frame_ns < stamp_ns <= last_frame_ns + 60 * 20_000_000, stamp_ns
    assert node.get_clock().now().nanoseconds < (SIM_START_S + 10) * 1_000_000_000
    # Diagnostics (on /diagnostics, this namespace's): stamped in sim time too, once the
    # first /clock message has arrived (before it the node's sim clock reads 0).
    stamps = [array.header.stamp.sec for array in collector.diagnostics]
    assert any(SIM_START_S <= sec < SIM_START_S + 10 for sec in stamps), stamps
    assert all(sec == 0 or SIM_START_S <= sec < SIM_START_S + 10 for sec in stamps), stamps
