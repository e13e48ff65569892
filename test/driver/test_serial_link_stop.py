"""SerialLink.stop: the reader ends in bounded time and no callback runs afterwards."""

import os
import threading
import time

from lateral_line_estimator.driver.protocol import encode_binary
from lateral_line_estimator.driver.serial_link import LinkSettings, SerialLink
from support.driver_io import open_pty, sample_frame


def wait_for(condition, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline
        time.sleep(0.01)


def feed(master, stop, first_seq=0):
    """Write a frame every 5 ms until ``stop`` is set (the board keeps sending)."""
    seq = first_seq
    while not stop.is_set():
        try:
            os.write(master, encode_binary(sample_frame(seq % 65536)))
        except OSError:
            return
        seq += 1
        time.sleep(0.005)


def reader_threads():
    return [thread for thread in threading.enumerate() if thread.name == 'serial_link']


def test_stop_joins_the_reader_and_no_callback_runs_after_it_while_frames_keep_coming():
    master, path = open_pty()
    calls, after_stop = [], []
    stopped = threading.Event()

    def on_readings(readings, stamp_ns):
        calls.append(readings.seq)
        if stopped.is_set():
            after_stop.append(readings.seq)

    def log(level, text):
        if stopped.is_set():
            after_stop.append(text)

    link = SerialLink(LinkSettings(port=path, read_timeout_s=0.02), on_readings, log=log)
    board_done = threading.Event()
    board = threading.Thread(target=feed, args=(master, board_done))
    link.start()
    board.start()
    try:
        wait_for(lambda: len(calls) >= 20)
        start = time.monotonic()
        assert link.stop() is True
        stopped.set()
        assert time.monotonic() - start < 0.5
        assert reader_threads() == []
        assert link.status()['port_state'] == 'closed'
        time.sleep(0.2)  # frames still arrive at the terminal: nobody may hear of them
    finally:
        board_done.set()
        board.join()
        os.close(master)
    assert after_stop == []


def test_a_blocked_callback_bounds_stop_and_no_further_callback_starts():
    master, path = open_pty()
    entered, release = threading.Event(), threading.Event()
    calls = []

    def on_readings(readings, stamp_ns):
        calls.append(readings.seq)
        entered.set()
        release.wait(10.0)  # a publish that hangs

    link = SerialLink(LinkSettings(port=path, read_timeout_s=0.02), on_readings)
    board_done = threading.Event()
    board = threading.Thread(target=feed, args=(master, board_done))
    link.start()
    board.start()
    try:
        assert entered.wait(10.0)
        start = time.monotonic()
        assert link.stop(timeout_s=0.2) is False
        assert time.monotonic() - start < 1.0
        count = len(calls)
        release.set()  # the hung call returns; frames are still queued and arriving
        time.sleep(0.3)
        assert len(calls) == count
        wait_for(lambda: reader_threads() == [])  # it ends on its own, having seen the stop
    finally:
        release.set()
        board_done.set()
        board.join()
        os.close(master)
