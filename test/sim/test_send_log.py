"""``sim.send_log``: a board's send log read back, its frame counts and its clock's start."""

from lateral_line_estimator.sim.send_log import clock_start_ns, frame_indices, read_send_log
import numpy as np
import pytest

PERIOD_NS = 20_000_000  # 50 Hz


def test_sequence_numbers_unwrap_past_65535_and_over_lost_frames():
    assert frame_indices([65533, 65534, 65535, 0, 3, 4]).tolist() == [
        65533, 65534, 65535, 65536, 65539, 65540]
    assert frame_indices([]).tolist() == []


def test_the_clock_starts_at_the_earliest_send_less_its_frame_s_due_time(tmp_path):
    start_ns = 1_700_000_000_123_456_789
    # Frames 0-4 and 7-9 (5 and 6 lost); 0 and 2 went out late, 3 on time.
    late_ns = {0: 900_000, 1: 150_000, 2: 4_000_000, 3: 0, 4: 60_000}
    rows = [(k, start_ns + k * PERIOD_NS + late_ns.get(k, 30_000))
            for k in (0, 1, 2, 3, 4, 7, 8, 9)]
    log = tmp_path / 'sends.txt'
    log.write_text(''.join(f'{seq} {sent}\n' for seq, sent in rows))
    read = read_send_log(log)
    assert read.dtype == np.int64 and read.tolist() == [list(row) for row in rows]
    assert clock_start_ns(read, 50.0) == start_ns


def test_a_log_without_frames_is_refused(tmp_path):
    log = tmp_path / 'sends.txt'
    log.write_text('')
    with pytest.raises(ValueError, match='no frame'):
        clock_start_ns(read_send_log(log), 50.0)
