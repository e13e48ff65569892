"""
End to end: virtual_stm32 on a pseudo-terminal -> serial_driver -> a subscriber.

The board runs as a subprocess in real time at 50 Hz; the driver runs in-process (and
once as its own process, the way ``ros2 run`` starts it); a collector node on the same
private namespace checks what arrives against what the board sent.
"""

import json
import signal
import subprocess
import sys

from lateral_line_estimator.driver.protocol import make_parser
from lateral_line_estimator.nodes.diagnostics import values_of
import numpy as np
import pytest
from support.ros_graph import driver_on, RosGraph, wait_for

BOARD = [sys.executable, '-m', 'lateral_line_estimator.commands.virtual_stm32', '--lead-in-s',
         '0.5']


def start_board(tmp_path, *options):
    """Start the board; return (process, pty path, stats path, sent-log path)."""
    stats, sent = tmp_path / 'stats.json', tmp_path / 'sent.bin'
    process = subprocess.Popen([*BOARD, '--stats', str(stats), '--sent-log', str(sent),
                                *options], stdout=subprocess.PIPE, text=True)
    return process, process.stdout.readline().strip(), stats, sent


def finish(process, stats):
    assert process.wait(timeout=20) == 0
    return json.loads(stats.read_text())


@pytest.fixture
def boards():
    """Yield a board starter (like start_board); kill the boards still running at the end."""
    started = []

    def start(tmp_path, *options):
        board = start_board(tmp_path, *options)
        started.append(board[0])
        return board
    yield start
    for process in started:
        if process.poll() is None:
            process.kill()
            process.wait()


def sent_frames(sent_log):
    return {frame.seq: frame for frame in make_parser().feed(sent_log.read_bytes())}


def received_seqs(collector, sent):
    """Return the sequence numbers of the frames the collector got, by their values."""
    seq_of = {(*frame.pressure_pa, *frame.accel_mps2, *frame.gyro_radps): seq
              for seq, frame in sent.items()}
    assert len(seq_of) == len(sent)
    return [seq_of[(*array.data, imu.linear_acceleration.x, imu.linear_acceleration.y,
                    imu.linear_acceleration.z, imu.angular_velocity.x, imu.angular_velocity.y,
                    imu.angular_velocity.z)]
            for array, imu in zip(collector.arrays, collector.imu, strict=True)]


def settle(driver, collector, arrays=True):
    """Wait for the board's exit to reach the driver and all messages the collector."""
    assert wait_for(lambda: driver.link.status()['port_state'] == 'waiting for port')
    frames = driver.link.status()['frames']
    assert wait_for(lambda: len(collector.imu) == len(collector.pressure['pl1']) == frames
                    and len(collector.arrays) == (frames if arrays else 0))
    # A report made while the board drained its end already has the final count, but
    # still says 'open': wait for one made after the port went.
    assert wait_for(lambda: collector.link_values().get('frames') == str(frames)
                    and collector.link_values().get('port_state') == 'waiting for port')
    return collector.link_values()


def test_every_frame_arrives_with_the_values_sent(graph, boards, tmp_path):  # noqa: F811
    process, path, stats_path, sent_log = boards(tmp_path, '--duration', '4',
                                                 '--state', 'A=0.4')
    collector = graph.collector()
    driver = driver_on(graph, collector, path, tmp_path / 'port', diagnostics_period_s=0.25)
    stats = finish(process, stats_path)
    sent = sent_frames(sent_log)
    first, last = stats['first_sent_seq'], stats['last_sent_seq']
    assert last == 199 and first < 150
    values = settle(driver, collector)
    seqs = received_seqs(collector, sent)
    # Every frame the board sent to a listener arrives, except perhaps the first (written
    # while the driver was opening the port) and the last (flushed when the board closed
    # its end on exit).
    assert seqs == list(range(seqs[0], seqs[-1] + 1))
    assert seqs[0] - first <= 1 and last - seqs[-1] <= 1
    expected = np.array([sent[seq].pressure_pa for seq in seqs], float)
    for index, leaf in enumerate(('p0', 'pl1', 'pl2', 'pl3', 'pl4', 'pr1', 'pr2', 'pr3',
                                  'pr4')):
        received = [message.fluid_pressure for message in collector.pressure[leaf]]
        np.testing.assert_array_equal(received, expected[:, index])
    # Smoothed stamps tick at the board's 20 ms, whatever the serial jitter, but for the
    # steps down when the smoother finds a lower latency floor.
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                       for m in collector.pressure['p0']])
    tick_error_s = np.abs(np.diff(stamps) - 0.02)
    assert np.mean(tick_error_s < 1e-4) > 0.9 and np.median(tick_error_s) < 1e-5
    assert values['crc_errors'] == '0' and values['dropped_frames'] == '0'
    rates = [float(values_of(status)['frame_rate_hz']) for array in collector.diagnostics
             for status in array.status if status.name.endswith('serial link')]
    assert 45 < np.median([rate for rate in rates if rate > 0]) < 55
    # The board has exited: its pseudo-terminal is gone, which the driver reports.
    assert values['port_state'] == 'waiting for port'


def test_injected_faults_show_in_the_diagnostics_counters(graph, boards,  # noqa: F811
                                                          tmp_path):
    process, path, stats_path, sent_log = boards(
        tmp_path, '--duration', '5', '--seed', '11', '--drop-frame-rate', '0.05',
        '--corrupt-byte-rate', '0.0005', '--garbage-burst-rate', '4',
        '--garbage-burst-bytes', '48')
    collector = graph.collector()
    driver = driver_on(graph, collector, path, tmp_path / 'port', diagnostics_period_s=0.25)
    stats = finish(process, stats_path)
    values = settle(driver, collector)
    seqs = received_seqs(collector, sent_frames(sent_log))
    lost = set(stats['dropped_seqs'] + stats['corrupted_seqs'])
    # Exactly the frames that were neither dropped nor corrupted arrive.
    assert seqs == [seq for seq in range(seqs[0], seqs[-1] + 1) if seq not in lost]
    missed_at_ends = [seq for seq in (*range(stats['first_sent_seq'], seqs[0]),
                                      *range(seqs[-1] + 1, stats['last_sent_seq'] + 1))
                      if seq not in lost]
    assert len(missed_at_ends) <= 2
    interior = {seq for seq in lost if seqs[0] < seq < seqs[-1]}
    assert len(interior) > 5
    assert values['dropped_frames'] == str(len(interior))
    assert int(values['sequence_gaps']) <= len(interior)
    rejected = sum(int(values[key]) for key in ('crc_errors', 'length_errors',
                                                'version_errors'))
    corrupted = sum(seqs[0] < seq < seqs[-1] for seq in stats['corrupted_seqs'])
    # A corrupted frame is rejected by its CRC (or version, length), unless the flip hit
    # its sync word: then it is skipped as garbage.
    assert int(values['crc_errors']) > 0 and rejected >= corrupted / 2
    assert int(values['resyncs']) >= 1 and int(values['discarded_bytes']) > 0


def test_stuck_and_flagged_sensors_are_withheld(graph, boards, tmp_path):  # noqa: F811
    process, path, stats_path, _ = boards(
        tmp_path, '--duration', '3', '--stuck-sensor', 'PL2', '--stuck-at-s', '1',
        '--invalid-sensor', 'PR3')
    collector = graph.collector()
    driver = driver_on(graph, collector, path, tmp_path / 'port', diagnostics_period_s=0.25,
                       stuck_frames=10)
    finish(process, stats_path)
    settle(driver, collector, arrays=False)
    frames = driver.link.status()['frames']
    # PR3 is flagged in every frame: never published, and so no whole-array message.
    assert collector.pressure['pr3'] == [] and collector.arrays == []
    assert len(collector.pressure['pl1']) == frames
    # PL2 froze at 1 s: published until its 10th identical reading, then withheld.
    pl2 = [message.fluid_pressure for message in collector.pressure['pl2']]
    assert frames - 100 < len(pl2) < frames - 50
    assert len(set(pl2[-9:])) == 1
    sensors = collector.sensor_status()
    assert sensors.level == b'\x01'
    values = values_of(sensors)
    assert f'PR3:{frames}' in values['withheld_board_flagged']
    assert values['stuck_now'] == 'PL2' and 'PL2:' in values['withheld_stuck']


def test_driver_process_resumes_after_an_unplug_and_stops_cleanly(boards, tmp_path):
    link = tmp_path / 'board'
    log_path = tmp_path / 'driver.log'
    ros = RosGraph()
    driver = None
    try:
        collector = ros.collector()
        # The driver starts first, without a board: it waits for the port.
        with open(log_path, 'wb') as log:
            driver = subprocess.Popen(
                [sys.executable, '-m', 'lateral_line_estimator.nodes.serial_driver',
                 '--ros-args', '-r', f'__ns:={ros.namespace}', '-p', f'port:={link}',
                 '-p', 'reconnect_period_s:=0.2', '-p', 'diagnostics_period_s:=0.25'],
                stderr=log)
        assert wait_for(lambda: collector.link_values().get('port_state') == 'waiting for port',
                        20)
        process, _, stats_path, _ = boards(
            tmp_path, '--duration', '6', '--link', str(link), '--unplug-at-s', '2',
            '--unplug-for-s', '1')
        assert wait_for(lambda: collector.link_values().get('port_state') == 'open')
        assert wait_for(lambda: collector.link_values().get('port_state') != 'open')
        before = len(collector.pressure['p0'])
        assert before > 50
        assert wait_for(lambda: collector.link_values().get('reconnects') == '1')
        assert wait_for(lambda: len(collector.pressure['p0']) > before + 50)
        stats = finish(process, stats_path)
        assert stats['unplugs'] == 1
        # SIGUSR1 writes the node's stacks to its log (what stop_children sends a hung
        # node before SIGKILL) and leaves it running.
        driver.send_signal(signal.SIGUSR1)
        # The dump is written thread by thread, the main thread (in run_node) last: wait
        # for it rather than for the first thread's header.
        assert wait_for(lambda: 'run_node' in log_path.read_text(), 10)
        assert driver.poll() is None
        driver.send_signal(signal.SIGTERM)
        assert driver.wait(timeout=10) == 0
    finally:
        if driver is not None and driver.poll() is None:
            driver.kill()
        ros.close()
