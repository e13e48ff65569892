"""
Frame stamps: the host receive time with the serial jitter taken out by the MCU clock.

A frame reaches the host ``latency`` after the board sampled it; the latency has a
fixed floor (transfer time of the frame) plus jitter (USB polling, scheduling, several
frames arriving in one read). The board's clock ticks evenly, so
``offset = receive_time - mcu_time`` is the floor plus jitter plus the (fixed) clock
offset. The smoother keeps a running minimum of ``offset``: each frame's stamp is
``mcu_time + minimum offset``, so every frame is stamped as if it had arrived with
the smallest latency seen, which removes the jitter. Crystals drift (tens of ppm), so
the minimum is allowed to rise by ``max_drift_ppm`` of the elapsed MCU time per frame;
if the MCU clock runs slower than the host's, the estimate follows. Stamps never lie
ahead of the receive time (but for the 1 ns steps that keep them strictly increasing).

The MCU time is a u32 count of microseconds that wraps every 71.6 minutes; it is
unwrapped here. A backward jump (board reset), or stamps lagging the receive time by
more than ``max_lag_s`` (host clock stepped forward), restart the estimate; so does a
receive time more than ``max_lag_s`` before the last stamp (host clock stepped back:
NTP, a clock set by hand). There the stamps go back with the clock: kept increasing,
they would run ahead of it by 1 ns a frame for as long as the step. The estimator
takes such a jump back as a new stream (``estimation.frame_sync``).

:class:`ReceiveStamps` is ``timestamp_mode: receive``: the raw receive time, with the
same 1 ns steps and the same rule for a clock stepped back.
"""

_WRAP_US = 1 << 32
TIMESTAMP_MODES = ('smoothed', 'receive')
#: How far (s) a stamp may trail its receive time, or lie ahead of it, before the stamps
#: restart.
MAX_LAG_S = 0.5


def _clock_stepped_back(receive_ns, last_stamp_ns, max_lag_ns):
    """Return True when ``receive_ns`` lies more than ``max_lag_ns`` before the last stamp."""
    return last_stamp_ns is not None and receive_ns < last_stamp_ns - max_lag_ns


class StampSmoother:
    """
    Turn (receive time, MCU time) pairs into jitter-free, strictly increasing stamps.

    ``max_drift_ppm`` bounds the clock drift the estimate follows upward (ppm of MCU
    time); ``max_lag_s`` is how far (s) a stamp may trail its receive time, or the
    receive time the last stamp, before the estimate restarts (counted in ``restarts``).
    """

    def __init__(self, max_drift_ppm=100.0, max_lag_s=MAX_LAG_S):
        if max_drift_ppm < 0:
            raise ValueError(f'max_drift_ppm must be >= 0, got {max_drift_ppm}')
        if not max_lag_s > 0:
            raise ValueError(f'max_lag_s must be positive, got {max_lag_s}')
        self.max_drift_ppm = float(max_drift_ppm)
        self.max_lag_ns = int(max_lag_s * 1e9)
        self.restarts = 0
        self.reset()

    def reset(self):
        """Forget the clock relation (after a reconnect or a board restart)."""
        self._last_raw_us = None
        self._mcu_ns = 0
        self._offset_ns = 0
        self._last_stamp_ns = None

    def stamp(self, receive_ns, mcu_time_us):
        """Return the frame's stamp in ns of the host clock, given its receive time in ns."""
        if _clock_stepped_back(receive_ns, self._last_stamp_ns, self.max_lag_ns):
            self._last_stamp_ns = None
            return self._restart(receive_ns, mcu_time_us)
        if self._last_raw_us is None:
            return self._restart(receive_ns, mcu_time_us)
        elapsed_us = (mcu_time_us - self._last_raw_us) % _WRAP_US
        if elapsed_us >= _WRAP_US // 2:
            return self._restart(receive_ns, mcu_time_us)
        self._last_raw_us = mcu_time_us
        self._mcu_ns += elapsed_us * 1000
        allowed = self._offset_ns + int(elapsed_us * self.max_drift_ppm * 1e-3)
        self._offset_ns = min(allowed, receive_ns - self._mcu_ns)
        stamp = self._mcu_ns + self._offset_ns
        if receive_ns - stamp > self.max_lag_ns:
            return self._restart(receive_ns, mcu_time_us)
        stamp = max(stamp, self._last_stamp_ns + 1)
        self._last_stamp_ns = stamp
        return stamp

    def _restart(self, receive_ns, mcu_time_us):
        if self._last_raw_us is not None:
            self.restarts += 1
        self._last_raw_us = mcu_time_us
        self._mcu_ns = 0
        self._offset_ns = receive_ns
        stamp = receive_ns
        if self._last_stamp_ns is not None:
            stamp = max(stamp, self._last_stamp_ns + 1)
        self._last_stamp_ns = stamp
        return stamp


class ReceiveStamps:
    """
    The raw receive time as the stamp, strictly increasing (``timestamp_mode: receive``).

    Frames of one read share a receive time: each later one is stamped 1 ns after the
    one before. A receive time more than ``max_lag_s`` (s) before the last stamp (the
    host clock stepped back) is taken as it is, counted in ``restarts``.
    """

    def __init__(self, max_lag_s=MAX_LAG_S):
        if not max_lag_s > 0:
            raise ValueError(f'max_lag_s must be positive, got {max_lag_s}')
        self.max_lag_ns = int(max_lag_s * 1e9)
        self.restarts = 0
        self._last_stamp_ns = None

    def reset(self):
        """Nothing to forget: the receive time needs no clock relation."""

    def stamp(self, receive_ns, mcu_time_us):
        """Return the frame's stamp in ns: ``receive_ns``, made later than the last one."""
        if _clock_stepped_back(receive_ns, self._last_stamp_ns, self.max_lag_ns):
            self.restarts += 1
        elif self._last_stamp_ns is not None:
            receive_ns = max(receive_ns, self._last_stamp_ns + 1)
        self._last_stamp_ns = receive_ns
        return receive_ns
