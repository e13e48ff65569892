"""virtual_stm32: the simulator as board frames, to a capture file or a pseudo-terminal."""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from lateral_line_estimator.commands.virtual_stm32 import main
from lateral_line_estimator.driver.protocol import make_parser
from lateral_line_estimator.layout import SENSORS, state_from_assignments
from lateral_line_estimator.sim.send_log import clock_start_ns, frame_indices, read_send_log
import numpy as np
import pytest
import serial


def capture(tmp_path, *options, name='capture.bin', frame_format='binary'):
    """Run the board into a capture file; return (frames, parser counters, stats)."""
    path = tmp_path / name
    stats = tmp_path / f'{name}.json'
    assert main(['--output', str(path), '--stats', str(stats), '--format', frame_format,
                 *options]) == 0
    parser = make_parser(frame_format)
    frames = parser.feed(path.read_bytes())
    return frames, parser.counters, json.loads(stats.read_text())


def test_capture_is_deterministic_and_carries_the_simulated_sensors(tmp_path):
    options = ['--duration', '4', '--lead-in-s', '1', '--state', 'A=0.35', '--seed', '3']
    frames, counters, stats = capture(tmp_path, *options)
    again, _, _ = capture(tmp_path, *options, name='again.bin')
    assert frames == again and len(frames) == 200 == stats['frames_sent']
    assert [f.seq for f in frames] == list(range(200))
    assert np.all(np.diff([f.mcu_time_us for f in frames]) == 20000)
    pressures = np.array([f.pressure_pa for f in frames], dtype=float)
    # Absolute pressure: atmosphere plus a few cm of water.
    assert np.all((pressures > 101325) & (pressures < 110000))
    accel = np.array([f.accel_mps2 for f in frames])
    assert abs(accel[:, 2].mean() - 9.81) < 0.3
    # Flow starts after the lead-in: the signal varies more then.
    assert pressures[100:, 0].std() > pressures[10:50, 0].std()
    assert counters.crc_errors == 0 and counters.dropped_frames == 0


def test_schedule_runs_then_holds_its_last_state(tmp_path):
    schedule = tmp_path / 'schedule.yaml'
    schedule.write_text('lead_in_s: 1.0\nsteps:\n  - {duration_s: 0.5, A: 0.5}\n')
    frames, _, stats = capture(tmp_path, '--schedule', str(schedule), '--duration', '4')
    assert len(frames) == 200 == stats['frames_sent']
    p0 = np.array([f.pressure_pa[0] for f in frames], dtype=float)
    # Still water for the lead-in, then the fin's wake for the rest of the run.
    assert p0[100:].std() > 2 * p0[5:50].std()


def test_csv_format_and_other_rate(tmp_path):
    frames, counters, stats = capture(tmp_path, '--duration', '1', '--rate-hz', '100',
                                      frame_format='csv')
    assert len(frames) == 100 and counters.crc_errors == 0
    assert frames[1].mcu_time_us - frames[0].mcu_time_us == 10000


def test_burst_corruption_flips_the_given_fraction_of_bytes_in_runs(tmp_path):
    # 5 % of all bytes, in runs of 64 (one USB full-speed packet): most frames survive.
    frames, counters, stats = capture(tmp_path, '--duration', '40', '--corrupt-byte-rate',
                                      '0.05', '--corrupt-burst-bytes', '64', '--seed', '2')
    generated = stats['frames_generated']
    assert generated == 2000
    assert 0.04 < stats['corrupted_bytes'] / (80 * generated) < 0.06, stats['corrupted_bytes']
    # A run spoils one frame or two adjacent ones: about 5 % x (64 + 79) / 64 of them.
    assert 0.07 < stats['corrupted_frames'] / generated < 0.16, stats['corrupted_frames']
    assert {f.seq for f in frames} == set(range(generated)) - set(stats['corrupted_seqs'])
    assert counters.crc_errors > 0
    assert main(['--output', str(tmp_path / 'x.bin'), '--duration', '1',
                 '--corrupt-burst-bytes', '0']) == 1


def test_injected_transport_faults_match_the_parser_counters(tmp_path):
    frames, counters, stats = capture(
        tmp_path, '--duration', '10', '--drop-frame-rate', '0.05',
        '--corrupt-byte-rate', '0.0005', '--garbage-burst-rate', '3',
        '--garbage-burst-bytes', '40', '--seed', '5')
    assert stats['dropped_frames'] > 5 and stats['corrupted_frames'] > 5
    assert stats['garbage_bursts'] > 10
    received = {f.seq for f in frames}
    lost = set(stats['dropped_seqs']) | set(stats['corrupted_seqs'])
    assert received == set(range(500)) - lost
    interior = {seq for seq in lost if min(received) < seq < max(received)}
    assert counters.dropped_frames == len(interior)
    rejected = counters.crc_errors + counters.length_errors + counters.version_errors
    assert 0 < counters.crc_errors and rejected >= stats['corrupted_frames'] * 0.5
    assert counters.resyncs >= stats['garbage_bursts'] * 0.9


def test_stuck_and_invalid_sensors(tmp_path):
    frames, _, _ = capture(tmp_path, '--duration', '2', '--stuck-sensor', 'PL2',
                           '--stuck-at-s', '1', '--invalid-sensor', 'PR3')
    pl2 = np.array([f.pressure_pa[SENSORS.index('PL2')] for f in frames])
    assert len(set(pl2[50:])) == 1 and len(set(pl2[:50])) > 1
    assert all(f.status == 1 << SENSORS.index('PR3') for f in frames)


def test_unplug_in_a_capture_leaves_a_gap(tmp_path):
    frames, counters, stats = capture(tmp_path, '--duration', '3', '--unplug-at-s', '1',
                                      '--unplug-for-s', '0.5')
    assert stats['frames_unplugged'] == 25 and len(frames) == 125
    assert counters.sequence_gaps == 1 and counters.dropped_frames == 25


def test_send_log_holds_every_frame_sent_whole_with_its_write_time(tmp_path):
    log = tmp_path / 'sends.txt'
    before_ns = time.time_ns()
    frames, _, stats = capture(tmp_path, '--duration', '2', '--drop-frame-rate', '0.1',
                               '--seed', '2', '--send-log', str(log))
    after_ns = time.time_ns()
    rows = np.loadtxt(log, dtype=np.int64, ndmin=2)
    assert stats['dropped_frames'] > 0
    assert list(rows[:, 0]) == [f.seq for f in frames] and len(rows) == stats['frames_sent']
    assert np.all(np.diff(rows[:, 1]) >= 0)
    assert before_ns <= rows[0, 1] and rows[-1, 1] <= after_ns


def test_state_argument_is_checked():
    assert state_from_assignments(['alpha=0.5', 'd=-0.03']).alpha == 0.5
    with pytest.raises(ValueError, match='NAME=VALUE'):
        state_from_assignments(['yaw=3'])


def start_board(*options):
    process = subprocess.Popen(
        [sys.executable, '-m', 'lateral_line_estimator.commands.virtual_stm32', *options],
        stdout=subprocess.PIPE, text=True)
    return process, process.stdout.readline().strip()


def test_pseudo_terminal_streams_in_real_time_and_survives_an_unplug(tmp_path):
    link = tmp_path / 'board'
    stats_path = tmp_path / 'stats.json'
    process, path = start_board('--lead-in-s', '0.5', '--link', str(link), '--stats',
                                str(stats_path), '--unplug-at-s', '1.5',
                                '--unplug-for-s', '0.5')
    try:
        assert path.startswith('/dev/') and os.path.realpath(link) == path
        port = serial.Serial(str(link), timeout=0.1)
        parser = make_parser()
        start = time.monotonic()
        frames = []
        while time.monotonic() - start < 1.0:
            frames += parser.feed(port.read(4096))
        # Real time: about 50 frames in a second, not thousands.
        assert 40 <= len(frames) <= 60
        with pytest.raises(serial.SerialException):
            while time.monotonic() - start < 3.0:
                port.read(4096)
        port.close()
        # The board prints the path of each new pseudo-terminal, on its own line.
        new_path = process.stdout.readline().strip()
        assert os.path.realpath(link) == new_path
        port = serial.Serial(str(link), timeout=0.1)
        parser.reset()
        frames = []
        while len(frames) < 10:
            frames += parser.feed(port.read(4096))
        assert frames[0].seq >= 100  # nothing from the unplugged 0.5 s queued up
        port.close()
    finally:
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
    stats = json.loads(Path(stats_path).read_text())
    assert stats['unplugs'] == 1 and stats['frames_sent'] >= 60


def test_send_log_gives_the_real_time_board_s_clock_start(tmp_path):
    link, log = tmp_path / 'board', tmp_path / 'sends.txt'
    before_ns = time.time_ns()
    process, _ = start_board('--lead-in-s', '0.5', '--link', str(link), '--send-log', str(log))
    try:
        port = serial.Serial(str(link), timeout=0.1)
        parser, frames = make_parser(), []
        while len(frames) < 50:
            frames += parser.feed(port.read(4096))
        port.close()
    finally:
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
    rows = read_send_log(log)
    start_ns = clock_start_ns(rows, 50.0)
    assert before_ns <= start_ns <= rows[0, 1]
    # Each frame goes out at its due time from that start, or later, never earlier.
    late_ns = rows[:, 1] - (start_ns + frame_indices(rows[:, 0]) * 20_000_000)
    assert late_ns.min() == 0 and np.median(late_ns) < 5_000_000
