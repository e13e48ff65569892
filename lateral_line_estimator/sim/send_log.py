"""
The board's send log (``virtual_stm32 --send-log``): when each frame's bytes went out.

Each line is ``seq send_ns``: a frame's 16-bit sequence number (the board counts its
frames from 0) and the system time, in ns, just before its bytes were written. Frames
lost to an unplugged cable or spoiled by corruption are not in it.
"""

import numpy as np


def read_send_log(path):
    """Return the rows (seq, send ns) of a send log, (n, 2) int64."""
    with open(path, encoding='ascii') as stream:
        rows = [line.split() for line in stream if line.strip()]
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


def frame_indices(seq):
    """Return the board's frame counts from its u16 sequence numbers, in sending order."""
    seq = np.asarray(seq, dtype=np.int64)
    if len(seq) == 0:
        return seq
    steps = np.diff(seq) % 65536
    return seq[0] + np.concatenate(([0], np.cumsum(steps)))


def clock_start_ns(rows, rate_hz):
    """
    Return the system time (ns) of the board's time 0 from its send log ``rows``.

    Frame k is due at the start plus k periods of ``1 / rate_hz`` and is written then
    or later (when the board falls behind), never earlier, so the start is the
    smallest send time less its frame's due offset: what the process polling the
    board's output could only guess to within its own scheduling delay.
    """
    if len(rows) == 0:
        raise ValueError('the send log holds no frame: the board sent nothing whole')
    due_ns = np.rint(frame_indices(rows[:, 0]) * (1e9 / rate_hz)).astype(np.int64)
    return int(np.min(rows[:, 1] - due_ns))
