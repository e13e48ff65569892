"""
End to end: one binary frame with acceleration (0, 0, 0) through pty, driver and estimator.

Issue 19: the binary protocol carries that frame, the driver published it, and the
estimator's attitude low-pass went NaN for good, blanking every estimate until a
restart. Now the driver withholds the sample, the estimator holds the attitude across
it, and the estimates go on.
"""

import math
import os
import time
import tty

from lateral_line_estimator.driver.protocol import encode_binary
from lateral_line_estimator.layout import NOMINAL
from lateral_line_estimator.nodes.diagnostics import values_of
from lateral_line_estimator.nodes.estimate_messages import decode_relative_states
from lateral_line_estimator.sim.board import board_frames
from support.estimator_data import RATE_HZ, simulate, TARE_SAMPLES
from support.ros_graph import (connected, EstimateCollector, side_node, start_estimator,
                               wait_for)

YAW = 0.35


def test_a_zero_acceleration_frame_does_not_blank_the_estimates(graph, small_bundle):
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    collector = graph.collector()
    driver = graph.driver(port=path, diagnostics_period_s=0.2)
    start_estimator(graph, small_bundle, aggregation_samples=25)
    estimates = EstimateCollector(side_node(graph, 'estimates'))
    assert wait_for(lambda: connected(driver, collector))
    frames = board_frames(simulate(NOMINAL.replace(alpha=YAW), 250, seed=41), RATE_HZ)
    bad = TARE_SAMPLES + 120
    frames[bad] = frames[bad]._replace(accel_mps2=(0.0, 0.0, 0.0))
    time.sleep(0.5)
    start = time.monotonic()
    for index, frame in enumerate(frames):
        os.write(master, encode_binary(frame))
        time.sleep(max(0.0, start + (index + 1) / RATE_HZ - time.monotonic()))
    assert wait_for(lambda: len(estimates.states) >= 0.95 * len(frames))
    time.sleep(0.5)
    yaw = [decode_relative_states(message)[0]['alpha'] for _, message in estimates.states]
    # The last second, well after the bad frame: the yaw estimates are numbers again (a
    # best-effort message lost on this loaded host may cost a frame, never the stream).
    finite = [value for value in yaw[-50:] if math.isfinite(value)]
    assert len(finite) >= 45, yaw[-50:]
    assert abs(sorted(finite)[len(finite) // 2] - YAW) < 0.1
    assert wait_for(lambda: values_of(collector.sensor_status()).get(
        'imu_withheld_out_of_range') == '1')
    # The estimator got that frame without its IMU, and its synchroniser held the last.
    assert wait_for(lambda: int(estimates.estimator_values().get('frames_partial', 0)) >= 1)
    assert estimates.estimator_values()['imu_withheld'] == '0'
    os.close(master)
