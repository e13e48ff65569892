"""
Faults end to end: a pulled cable, corrupted bytes, a stuck sensor, a bad bundle.

The whole chain runs: virtual_stm32 -> serial_driver -> estimator as processes from the
console scripts and config/params.yaml, one follower per fault, side by side.

The test bundle estimates yaw (alpha, from P0, PL1, PR1, PL2, PR2) and the tail-beat
frequency (f, from P0, PL1, PR1 over a 2 s window); PL2 feeds only alpha.
"""

import json
import os
import shutil
import subprocess
import uuid

from lateral_line_estimator.offline.stack import (console_script, default_params_file,
                                                  node_command, ros_environment)
import numpy as np
import pytest
from support.followers import Followers, LEAD_IN_S, YAW_RAD

#: Board time by which the estimates have settled: tare, smoothing, median window and
#: the frequency model's 2 s feature window are all past.
SETTLED_S = LEAD_IN_S + 3.0
#: 5 % of all bytes corrupted, in runs of 64 bytes (one USB full-speed packet), as
#: electrical noise on a cable hits a stretch of bytes: about 11 % of the 80-byte frames
#: are spoiled. (Scattered single bytes at 5 % would spoil 98 % of the frames.)
CORRUPT_BYTE_RATE, CORRUPT_BURST_BYTES = 0.05, 64


UNPLUG_S, UNPLUGGED_S = SETTLED_S + 1.0, 2.0
REPLUG_S = UNPLUG_S + UNPLUGGED_S
STUCK_S = SETTLED_S + 1.0
#: The driver withholds a stuck sensor after 25 identical readings (0.5 s), the
#: synchroniser after 5 more frames: a second after the fault it reads missing.
FLAGGED_S = STUCK_S + 1.0
#: Every fault's follower with its board options; they run side by side (fast tests).
#: 'clean' and 'noisy' share the flume (seed and state) and differ in the cable only.
BOARDS = {
    'unplug': ['--unplug-at-s', str(UNPLUG_S), '--unplug-for-s', str(UNPLUGGED_S)],
    'clean': ['--state', f'alpha={YAW_RAD}', '--seed', '5'],
    'noisy': ['--state', f'alpha={YAW_RAD}', '--seed', '5',
              '--corrupt-byte-rate', str(CORRUPT_BYTE_RATE),
              '--corrupt-burst-bytes', str(CORRUPT_BURST_BYTES)],
    'stuck': ['--stuck-sensor', 'PL2', '--stuck-at-s', str(STUCK_S)],
}
RUN_S = max(REPLUG_S, FLAGGED_S) + 6.0


@pytest.fixture(scope='module')
def followers(tmp_path_factory, small_bundle):
    """Run the four faulty followers once for the module; return them, stopped."""
    work_dir = tmp_path_factory.mktemp('faults')
    runs = Followers(work_dir, small_bundle, tuple(BOARDS))
    runs.noisy_stats_path = work_dir / 'noisy_board_stats.json'
    boards = dict(BOARDS, noisy=[*BOARDS['noisy'], '--stats', str(runs.noisy_stats_path)])
    try:
        runs.start(boards)
        runs.run_for(RUN_S)
    finally:
        codes = runs.close()
    assert all(code == 0 for stack in codes.values() for code in stack.values()), (
        codes, runs.logs_of_failures(codes))
    return runs


def test_pulled_cable_invalidates_the_estimates_which_recover_after_replug(followers):
    times, alpha = followers.series('unplug', 'alpha')
    _, frequency = followers.series('unplug', 'f')
    before = (times > SETTLED_S) & (times < UNPLUG_S)
    assert np.isfinite(alpha[before]).all() and abs(np.median(alpha[before])) < 0.12
    assert np.isfinite(frequency[before]).mean() > 0.9
    # While the cable is out the estimator says so: every max_gap_s (0.5 s) an estimate
    # with every state invalid (NaN), and nothing valid.
    during = (times > UNPLUG_S + 0.2) & (times < REPLUG_S)
    assert 2 <= during.sum() <= 6, times[during]
    assert not np.isfinite(alpha[during]).any() and not np.isfinite(frequency[during]).any()
    resumed_s = times[(times > UNPLUG_S + 0.2) & np.isfinite(alpha)].min()
    assert resumed_s > 0.9 * REPLUG_S
    # After the gap the estimator restarts its feature windows: the frequency's 2 s
    # window is not valid until it has refilled.
    assert not np.isfinite(frequency[(times >= resumed_s) & (times < resumed_s + 1.0)]).any()
    # Then the driver's re-opened port carries valid estimates near the truth again.
    after = times > resumed_s + 3.0
    assert after.sum() > 50
    assert np.isfinite(alpha[after]).mean() > 0.9 and np.isfinite(frequency[after]).mean() > 0.9
    assert abs(np.nanmedian(alpha[after])) < 0.12
    assert abs(np.nanmedian(frequency[after]) - 0.8) < 0.1


def test_corrupted_bytes_keep_the_estimates_within_their_normal_error(followers):
    errors = {name: np.abs(followers.window(name, 'alpha', SETTLED_S) - YAW_RAD)
              for name in ('clean', 'noisy')}
    for name, error in errors.items():
        assert len(error) > 200 and np.isfinite(error).mean() > 0.9, name
    clean, noisy = (np.nanmean(errors[name]) for name in ('clean', 'noisy'))
    assert clean < 0.1
    # Lost frames thin the stream; they must not make the estimates worse than usual.
    assert noisy < max(1.5 * clean, clean + np.radians(2.0)), (clean, noisy)
    assert np.nanmax(errors['noisy']) < np.nanmax(errors['clean']) + np.radians(5.0)
    # The corruption really happened: the board's own tally of what it spoiled.
    stats = json.loads(followers.noisy_stats_path.read_text())
    frame_bytes = 80
    assert 0.04 < stats['corrupted_bytes'] / (frame_bytes * stats['frames_generated']) < 0.06
    assert 0.05 < stats['corrupted_frames'] / stats['frames_generated'] < 0.2, stats


def test_stuck_sensor_flags_its_states_and_the_others_keep_going(followers):
    alpha_before = followers.window('stuck', 'alpha', SETTLED_S, STUCK_S)
    f_before = followers.window('stuck', 'f', SETTLED_S, STUCK_S)
    assert np.isfinite(alpha_before).all() and np.isfinite(f_before).mean() > 0.9
    alpha_after = followers.window('stuck', 'alpha', FLAGGED_S)
    f_after = followers.window('stuck', 'f', FLAGGED_S)
    assert len(alpha_after) > 150
    assert not np.isfinite(alpha_after).any()  # PL2 feeds alpha: flagged, NaN
    assert np.isfinite(f_after).mean() > 0.9  # f does not use PL2: keeps going
    assert abs(np.nanmedian(f_after) - 0.8) < 0.1


def test_bundle_with_a_wrong_checksum_stops_the_estimator_with_the_reason(
        tmp_path, small_bundle):
    broken = tmp_path / 'broken_bundle'
    shutil.copytree(small_bundle, broken)
    forest = broken / 'alpha.npz'
    data = bytearray(forest.read_bytes())
    data[len(data) // 2] ^= 0xFF
    forest.write_bytes(bytes(data))
    command = node_command('estimator', f'/t{uuid.uuid4().hex[:12]}', default_params_file(),
                           {'models_dir': str(broken)})
    assert command[0] == str(console_script('estimator'))
    result = subprocess.run(command, env=ros_environment(os.environ['ROS_DOMAIN_ID']),
                            capture_output=True, text=True, timeout=60)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    assert 'cannot start' in output and 'alpha.npz' in output
    assert 'checksum mismatch' in output
