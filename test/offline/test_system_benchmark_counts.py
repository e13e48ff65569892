"""benchmarks/system.py's frame counts: dropped frames at the bundle's rate and at a multiple."""

import numpy as np
import pytest
from support.scripts import load_script


@pytest.fixture(scope='module')
def system():
    return load_script('benchmarks/system.py')


@pytest.mark.parametrize('rate_hz, frames', [(50.0, 1), (100.0, 2), (200.0, 4), (60.0, 1)])
def test_frames_per_estimate_follow_the_averaging(system, rate_hz, frames):
    assert system.frames_per_estimate(rate_hz, 50.0) == frames


def test_frames_without_an_estimate_are_dropped_at_the_bundles_rate(system):
    window = np.arange(100, 140)
    assert system.uncovered_frames(window, np.arange(90, 150), 1) == 0
    estimated = np.setdiff1d(np.arange(100, 140), [100, 117, 118, 139])
    assert system.uncovered_frames(window, estimated, 1) == 4
    assert system.uncovered_frames(window, [], 1) == 40


def test_at_four_times_the_rate_each_frame_beyond_four_between_estimates_is_dropped(system):
    window = np.arange(100, 140)
    assert system.uncovered_frames(window, np.arange(98, 150, 4), 4) == 0
    # A block's closing frame lost: the next frame closes it, one frame too many.
    assert system.uncovered_frames(window, [102, 106, 111, 115, 119, 123, 127, 131, 135, 139],
                                   4) == 1
    # Nothing after 113: 26 frames, of which the last 3 may still be in an open block.
    assert system.uncovered_frames(window, [101, 105, 109, 113], 4) == 23


def test_frame_figures_count_a_decimated_stream_by_its_blocks(system):
    rate_hz, period_ns = 200.0, 5_000_000
    sends = np.array([(k, 10**9 + k * period_ns) for k in range(400)], dtype=np.int64)
    stamps = 10**9 + np.arange(3, 400, 4) * period_ns
    poses = np.stack([stamps + 2_000_000, stamps], axis=1)
    figures = system.frame_figures(sends, poses, rate_hz, 10**9, 10**9 + 400 * period_ns, 4)
    assert figures['frames_sent'] == 400 and figures['frames_dropped'] == 0
    assert figures['latency_median_ms'] == pytest.approx(2.0)
    assert system.frame_figures(sends, poses, rate_hz, 10**9, 10**9 + 400 * period_ns,
                                1)['frames_dropped'] == 300
