"""
Assemble synchronised sensor frames from per-sensor messages, by exact stamp (no ROS).

The serial driver publishes the nine pressures and the IMU of one board frame as ten
messages with the same stamp, over best-effort QoS. :class:`FrameSynchronizer` groups
them back by stamp and hands the estimator one :class:`SensorFrame` at a time, in stamp
order. The driver also publishes each frame whole, its withheld readings marked: that
one goes in through :meth:`FrameSynchronizer.add_frame`, waits for nothing, and meets
the same hold and withhold rules, so the same frames give the same SensorFrames by
either way in. Times are integers of nanoseconds for stamps (exact matching) and seconds of a
monotonic receive clock for the timeout.

Policy (why: one lost datagram must not blank a sensor for a whole smoothing window, but
a sensor the driver withholds must reach the estimator as missing, not as a frozen value):

- A frame is emitted as soon as every *expected* source (IMU or sensor that is not
  currently withheld) has arrived, or once each missing source has been
  superseded (a newer stamp arrived on that topic, so with per-topic in-order delivery
  the old message is lost), or ``timeout_s`` after its first message arrived.
- A missing pressure is filled with the sensor's last value for up to ``hold_frames``
  consecutive frames (a short gap: the smoothing window stays finite). From the next
  frame on the sensor is *withheld*: it reads NaN, so the estimator flags the states that
  use it, and frames no longer wait for it. Its first message clears that.
- A missing IMU reading is held the same way, then reads NaN (the driver withholds an
  invalid IMU); the estimator flags what needs it. A frame with no pressure at all is
  dropped: there is nothing honest to fill it with.
- Messages older than the last emitted frame are late: counted and ignored.
- A stamp more than ``max_gap_s`` older than the last emitted frame is no late message
  but a new stream: a looped or restarted bag, a driver restarted after the host's clock
  stepped back. Without this every frame would be late until the stamps caught up (a
  whole bag's length, or the clock's step). The frames still waiting are dropped, the
  hold state is cleared, and the restart is counted in ``stream_restarts``.
"""

from dataclasses import dataclass
import math
from typing import List, Optional

from lateral_line_estimator.estimation.settings import DEFAULTS
from lateral_line_estimator.layout import SENSORS
import numpy as np

IMU = 'imu'


@dataclass(frozen=True)
class SensorFrame:
    """
    One synchronised frame: what the estimator consumes.

    ``stamp_ns`` is the driver's stamp in ns; ``pressure_pa`` (9,) absolute pressures in
    Pa in ``layout.SENSORS`` order, NaN for a missing sensor; ``accel_mps2`` (3,) specific
    force in m/s^2 and ``gyro_radps`` (3,) angular rate in rad/s, body axes, NaN when the
    IMU is missing.
    """

    stamp_ns: int
    pressure_pa: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray

    @property
    def stamp_s(self):
        """Return the stamp in seconds."""
        return self.stamp_ns * 1e-9


@dataclass
class SyncCounts:
    """Frames and messages the synchroniser has seen, for diagnostics."""

    complete: int = 0
    partial: int = 0
    dropped: int = 0
    late_messages: int = 0
    stream_restarts: int = 0


@dataclass
class _PendingFrame:
    first_arrival_s: float
    # Plain floats, NaN where missing: on the per-frame path numpy's per-call cost on nine
    # values was most of the synchroniser's (issue 16).
    pressure_pa: List[float]
    accel_mps2: Optional[np.ndarray] = None
    gyro_radps: Optional[np.ndarray] = None

    def has(self, source):
        if source == IMU:
            return self.accel_mps2 is not None
        return not math.isnan(self.pressure_pa[source])


class FrameSynchronizer:
    """
    Group pressure and IMU messages into :class:`SensorFrame` objects by exact stamp.

    ``timeout_s`` (s of the receive clock) bounds how long a frame waits for a late
    message; ``hold_frames`` is how many consecutive frames a missing source is filled
    from its last value before it counts as withheld; a stamp more than ``max_gap_s``
    (s) before the last emitted frame starts a new stream (see the module docstring).
    """

    def __init__(self, timeout_s=DEFAULTS.sync_timeout_s, hold_frames=DEFAULTS.sync_hold_frames,
                 max_gap_s=DEFAULTS.max_gap_s, sensors=SENSORS):
        if not timeout_s > 0:
            raise ValueError(f'timeout_s must be positive, got {timeout_s}')
        if hold_frames < 0:
            raise ValueError(f'hold_frames must be >= 0, got {hold_frames}')
        if not max_gap_s > 0:
            raise ValueError(f'max_gap_s must be positive, got {max_gap_s}')
        self.timeout_s = float(timeout_s)
        self.hold_frames = int(hold_frames)
        self.max_gap_ns = int(max_gap_s * 1e9)
        self.sensors = tuple(sensors)
        self._index = {name: k for k, name in enumerate(self.sensors)}
        self.counts = SyncCounts()
        self._start_stream()

    def _start_stream(self):
        """Forget the frames waiting and the hold state: what a new stream starts from."""
        self._pending = {}
        self._last_emitted_ns = None
        self._newest_ns = {}
        sources = (*range(len(self.sensors)), IMU)
        self._missing_run = dict.fromkeys(sources, 0)
        self._last_pressure = [math.nan] * len(self.sensors)
        self._last_imu = None

    @property
    def withheld_sensors(self):
        """Return the names of the sensors currently withheld (reading NaN)."""
        return tuple(name for k, name in enumerate(self.sensors) if self._withheld(k))

    @property
    def pending_frames(self):
        """Return the number of frames waiting for messages."""
        return len(self._pending)

    def add_pressure(self, sensor, stamp_ns, pressure_pa, now_s):
        """
        Add one sensor's absolute pressure (Pa) stamped ``stamp_ns``, received at ``now_s``.

        Return the frames that became ready, oldest first.
        """
        k = self._index[sensor]
        frame = self._frame_for(stamp_ns, now_s, k)
        if frame is not None and not frame.has(k):
            frame.pressure_pa[k] = float(pressure_pa)
        return self.poll(now_s)

    def add_imu(self, stamp_ns, accel_mps2, gyro_radps, now_s):
        """
        Add one IMU reading (m/s^2, rad/s) stamped ``stamp_ns``, received at ``now_s``.

        Return the frames that became ready, oldest first.
        """
        frame = self._frame_for(stamp_ns, now_s, IMU)
        if frame is not None and not frame.has(IMU):
            frame.accel_mps2 = np.array(accel_mps2, dtype=float).reshape(3)
            frame.gyro_radps = np.array(gyro_radps, dtype=float).reshape(3)
        return self.poll(now_s)

    def add_frame(self, stamp_ns, pressure_pa, accel_mps2, gyro_radps, now_s):
        """
        Add one whole frame stamped ``stamp_ns``, received at ``now_s``.

        ``pressure_pa`` (9 values, Pa) is NaN where the driver withheld a sensor;
        ``accel_mps2`` and ``gyro_radps`` (m/s^2, rad/s) are None when it withheld the
        IMU. The frame itself says what is missing, so it is emitted at once (after any
        older frame still pending) and its missing readings are held or withheld as a
        frame assembled from per-sensor messages would be. Return the frames that
        became ready, oldest first.
        """
        stamp_ns = int(stamp_ns)
        if not self._in_stream(stamp_ns):
            return self.poll(now_s)
        ready = self._emit_older(stamp_ns)
        pressure = [float(value) for value in pressure_pa]
        if len(pressure) != len(self.sensors):
            raise ValueError(f'a frame needs {len(self.sensors)} pressures, got {len(pressure)}')
        frame = _PendingFrame(float(now_s), pressure)
        if accel_mps2 is not None:
            frame.accel_mps2 = np.array(accel_mps2, dtype=float).reshape(3)
            frame.gyro_radps = np.array(gyro_radps, dtype=float).reshape(3)
        # A whole frame holds every reading of its stamp: per-sensor messages of the same
        # stamp (the node takes one input or the other) add nothing to it.
        self._pending.pop(stamp_ns, None)
        emitted = self._emit(stamp_ns, frame)
        if emitted is not None:
            ready.append(emitted)
        return ready

    def _emit_older(self, stamp_ns):
        """Emit the pending frames older than ``stamp_ns`` (superseded); return them."""
        ready = []
        for older_ns in sorted(pending for pending in self._pending if pending < stamp_ns):
            frame = self._emit(older_ns, self._pending.pop(older_ns))
            if frame is not None:
                ready.append(frame)
        return ready

    def poll(self, now_s):
        """Return the frames that are ready at receive time ``now_s`` (timeouts), oldest first."""
        ready = []
        while self._pending:
            stamp_ns = min(self._pending)
            if not self._is_ready(stamp_ns, now_s):
                break
            frame = self._emit(stamp_ns, self._pending.pop(stamp_ns))
            if frame is not None:
                ready.append(frame)
        return ready

    def _in_stream(self, stamp_ns):
        """
        Return False for a late message (counted); True otherwise, after a restart.

        A stamp more than ``max_gap_s`` before the last emitted frame restarts the stream.
        """
        last = self._last_emitted_ns
        if last is None or stamp_ns > last:
            return True
        if last - stamp_ns <= self.max_gap_ns:
            self.counts.late_messages += 1
            return False
        self.counts.stream_restarts += 1
        self.counts.dropped += len(self._pending)
        self._start_stream()
        return True

    def _frame_for(self, stamp_ns, now_s, source):
        stamp_ns = int(stamp_ns)
        if not self._in_stream(stamp_ns):
            return None
        self._newest_ns[source] = max(stamp_ns, self._newest_ns.get(source, stamp_ns))
        if stamp_ns not in self._pending:
            self._pending[stamp_ns] = _PendingFrame(float(now_s),
                                                    [math.nan] * len(self.sensors))
        return self._pending[stamp_ns]

    def _withheld(self, source):
        # A source missing for hold_frames frames (or once, without holding) is withheld.
        return self._missing_run[source] >= max(self.hold_frames, 1)

    def _is_ready(self, stamp_ns, now_s):
        frame = self._pending[stamp_ns]
        if now_s - frame.first_arrival_s >= self.timeout_s:
            return True
        for source in self._missing_run:
            if not self._withheld(source) and not frame.has(source):
                if self._newest_ns.get(source, stamp_ns) <= stamp_ns:
                    return False
        return True

    def _emit(self, stamp_ns, frame):
        """Fill or drop what is missing, update the hold state, return the frame or None."""
        self._last_emitted_ns = stamp_ns
        pressure = frame.pressure_pa
        present = [not math.isnan(value) for value in pressure]
        if not any(present):
            self.counts.dropped += 1
            return None
        imu_missing = frame.accel_mps2 is None
        if imu_missing:
            if self._missing_run[IMU] < self.hold_frames and self._last_imu is not None:
                frame.accel_mps2, frame.gyro_radps = self._last_imu
            else:
                frame.accel_mps2, frame.gyro_radps = np.full(3, np.nan), np.full(3, np.nan)
            self._missing_run[IMU] += 1
        else:
            self._missing_run[IMU] = 0
            self._last_imu = (frame.accel_mps2, frame.gyro_radps)
        missing_run, last_pressure = self._missing_run, self._last_pressure
        for k, here in enumerate(present):
            if here:
                missing_run[k] = 0
                last_pressure[k] = pressure[k]
            else:
                if missing_run[k] < self.hold_frames:
                    pressure[k] = last_pressure[k]
                missing_run[k] += 1
        if all(present) and not imu_missing:
            self.counts.complete += 1
        else:
            self.counts.partial += 1
        return SensorFrame(stamp_ns, np.array(pressure), frame.accel_mps2, frame.gyro_radps)
