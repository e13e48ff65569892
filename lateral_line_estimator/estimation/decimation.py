"""
A board faster than the bundle: one averaged frame per bundle sample period.

The pretreatment and the features count samples at the bundle's rate (50 Hz for the
shipped one), so a faster stream would squeeze every window in time
(``estimation/sample_rate.py`` flags that ``WRONG_RATE``). A board set to a whole
multiple of that rate (100 or 200 Hz) gives the same samples after averaging each
bundle period's frames, and averaging is what makes them the same: the MS5803 converts
with a coarser oversampling ratio at those rates, so one frame of a 200 Hz stream holds
about twice the noise of a 50 Hz one (2.7 against 1.2 Pa RMS, datasheet) and the mean
of four about the same (1.35 Pa). The wake's tail beat is near 1 Hz; a 20 ms mean
lowers it by less than 0.1 %.

Which frames form a block comes from their stamps, not from counting them. The stream's
frame interval is the (higher) median of its last :data:`INTERVALS_KEPT`; when a whole number k
of them, 2 to :data:`MAX_MULTIPLE`, makes one bundle period (within
``sample_rate.RATE_TOLERANCE``), a block closes at the first frame at least one bundle
period, less half an interval, after the frame that closed the last one. Any other
stream passes frame by frame, unchanged: one at the bundle's rate (also with stamps
jittered by a fifth of a period either way), and one at a rate that is no whole multiple
of it, which ``WRONG_RATE`` then tells of. A stream's first frame stands alone; from its
second on, its interval decides. A lost frame makes its block one shorter; the next
closes on time. A new stream lets the open block's frames go with the old one.
"""

from collections import deque
import math
import statistics

from lateral_line_estimator.estimation.frame_sync import SensorFrame
from lateral_line_estimator.estimation.pretreatment import accel_usable
from lateral_line_estimator.estimation.sample_rate import RATE_TOLERANCE
import numpy as np

#: Frame intervals the stream's own interval is the median of (fewer at its start).
INTERVALS_KEPT = 9
#: The largest multiple of the bundle's rate averaged (400 Hz for a 50 Hz bundle): below
#: a few ms any interval is near some whole fraction of a period, and receive stamps of
#: frames read together are that close.
MAX_MULTIPLE = 8


class FrameDecimator:
    """
    Average the frames of each bundle sample period of a stream faster than ``rate_hz``.

    :meth:`push` takes each :class:`SensorFrame` in stamp order and returns the frame to
    estimate from when a block closes (stamped like the block's last frame), else None.
    The block's pressures are averaged per sensor (NaN if the sensor is missing in one
    of its frames); its IMU is the mean of the frames with a usable one, or the last
    frame's when none has. A block of one frame is that frame itself. Stamps that jump
    back, or forward by more than ``max_gap_s``, start a new stream, as the estimator's
    do (:meth:`reset`).
    """

    def __init__(self, rate_hz, max_gap_s=math.inf):
        if not rate_hz > 0:
            raise ValueError(f'rate_hz must be positive, got {rate_hz}')
        self.period_ns = 1e9 / rate_hz
        self.max_gap_ns = max_gap_s * 1e9
        #: Frames taken into a block that closed with later ones (not estimated alone).
        self.merged_frames = 0
        self._block = []
        self._closed_ns = None
        self._previous_ns = None
        self._intervals_ns = deque(maxlen=INTERVALS_KEPT)

    def reset(self):
        """Start over: the next frame closes a block of its own (a new stream)."""
        self._block.clear()
        self._closed_ns = None
        self._previous_ns = None
        self._intervals_ns.clear()

    def push(self, frame):
        """Return the frame to estimate from if ``frame`` closes a block, else None."""
        stamp_ns = frame.stamp_ns
        if self._previous_ns is not None:
            interval_ns = stamp_ns - self._previous_ns
            if 0 <= interval_ns <= self.max_gap_ns:
                self._intervals_ns.append(min(interval_ns, self.period_ns))
            else:  # a new stream: the open block was the old one's
                self.reset()
        self._previous_ns = stamp_ns
        if self._closed_ns is not None and self._inside_block(stamp_ns):
            self._block.append(frame)
            return None
        self._closed_ns = stamp_ns
        if not self._block:
            return frame
        self._block.append(frame)
        self.merged_frames += len(self._block) - 1
        merged = _average(self._block)
        self._block.clear()
        return merged

    def _inside_block(self, stamp_ns):
        """Return True if a frame stamped ``stamp_ns`` joins the open block."""
        # The higher middle value, not the mean of two: one of the intervals seen, so
        # frames read in pairs (0.1 ms, then 40 ms apart) never look like 100 Hz.
        interval_ns = statistics.median_high(self._intervals_ns)
        multiple = whole_multiple(self.period_ns / interval_ns) if interval_ns > 0 else 0
        return (1 < multiple <= MAX_MULTIPLE
                and stamp_ns - self._closed_ns < self.period_ns - 0.5 * interval_ns)


def whole_multiple(ratio):
    """
    Return k if a stream at ``ratio`` times the bundle's rate is k times it, else 0.

    k is the nearest whole number, accepted within ``RATE_TOLERANCE`` of the ratio.
    """
    multiple = round(ratio)
    return multiple if multiple >= 1 and abs(multiple / ratio - 1.0) <= RATE_TOLERANCE else 0


def _average(frames):
    """Return one frame: the mean of ``frames``' readings, stamped like the last."""
    pressure = np.mean([frame.pressure_pa for frame in frames], axis=0)
    usable = [frame for frame in frames if accel_usable(frame.accel_mps2)
              and np.isfinite(frame.gyro_radps).all()]
    if usable:
        accel = np.mean([frame.accel_mps2 for frame in usable], axis=0)
        gyro = np.mean([frame.gyro_radps for frame in usable], axis=0)
    else:
        accel, gyro = frames[-1].accel_mps2, frames[-1].gyro_radps
    return SensorFrame(frames[-1].stamp_ns, pressure, accel, gyro)
