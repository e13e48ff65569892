"""
The serial driver's ROS-free core: port, reconnect, parser, readings, stamps, counters.

:class:`SerialLink` owns the serial port (pyserial) and a reader thread. The thread
reads whatever bytes arrive, feeds the frame parser, turns each frame into
:class:`~lateral_line_estimator.driver.readings.Readings`, stamps it and hands
``(readings, stamp_ns)`` to a callback, from the thread itself. A missing or vanished
port is never fatal: the thread retries every ``reconnect_period_s`` and resumes when
the port is back. :meth:`SerialLink.status` gives a consistent snapshot of everything
the diagnostics report. :meth:`SerialLink.stop` ends the thread within a bounded time,
and once it has returned no callback runs any more: its owner may then free what the
callbacks use (the node's publishers and logger).
"""

from dataclasses import dataclass
import math
import os
import select
import threading
import time

from lateral_line_estimator.driver.protocol import FRAME_FORMATS, make_parser
from lateral_line_estimator.driver.readings import (DEFAULT_PRESSURE_VARIANCE_PA2,
                                                    readings_from_frame, StuckSensorDetector)
from lateral_line_estimator.driver.timestamps import (ReceiveStamps, StampSmoother,
                                                      TIMESTAMP_MODES)
from lateral_line_estimator.layout import SENSORS
import numpy as np
import serial

PORT_OPEN = 'open'
PORT_WAITING = 'waiting for port'
PORT_CLOSED = 'closed'
#: Most bytes taken by one read: 50 binary frames, far more than arrive between wake-ups.
READ_BYTES = 4096
#: Inclusive bounds of the numeric settings (the node's parameter ranges are these):
#: baud rates up to the 12 Mbit/s of fast USB-serial bridges (termios refuses more with an
#: OverflowError), a drift far beyond any crystal's, a retry period from 10 ms to an
#: hour, and a stuck run of 2 frames or more.
BAUD_RATE_BOUNDS = (50, 12_000_000)
CLOCK_DRIFT_PPM_BOUNDS = (0.0, 10_000.0)
RECONNECT_PERIOD_S_BOUNDS = (0.01, 3600.0)
STUCK_FRAMES_BOUNDS = (2, 100_000)
#: After the first, an unexpected reader error is logged at most once per this many s.
ERROR_LOG_PERIOD_S = 10.0
#: Seconds :meth:`SerialLink.stop` waits for the reader: it notices the stop within a
#: read timeout (0.05 s) or at once while waiting to retry the port, unless a callback
#: of its own blocks.
STOP_TIMEOUT_S = 1.0


@dataclass(frozen=True)
class LinkSettings:
    """
    How the link reads its board.

    ``port`` the serial device path; ``baud_rate`` in bit/s (ignored by pseudo-
    terminals and USB CDC); ``frame_format`` 'binary' or 'csv'; ``reconnect_period_s``
    the retry period (s) while the port is missing; ``read_timeout_s`` how long (s) one
    read waits, which bounds how fast :meth:`SerialLink.stop` returns;
    ``timestamp_mode`` 'smoothed' (receive time de-jittered with the MCU clock) or
    'receive' (raw receive time); ``max_clock_drift_ppm`` the MCU drift the smoother
    follows; ``pressure_variance_pa2`` nine variances (Pa^2); ``stuck_frames`` the
    identical consecutive readings after which a sensor counts as stuck.
    """

    port: str
    baud_rate: int = 921600
    frame_format: str = 'binary'
    reconnect_period_s: float = 1.0
    read_timeout_s: float = 0.05
    timestamp_mode: str = 'smoothed'
    max_clock_drift_ppm: float = 100.0
    pressure_variance_pa2: tuple = (DEFAULT_PRESSURE_VARIANCE_PA2,) * len(SENSORS)
    stuck_frames: int = 25

    def __post_init__(self):
        for name, (low, high) in (('baud_rate', BAUD_RATE_BOUNDS),
                                  ('max_clock_drift_ppm', CLOCK_DRIFT_PPM_BOUNDS),
                                  ('reconnect_period_s', RECONNECT_PERIOD_S_BOUNDS),
                                  ('stuck_frames', STUCK_FRAMES_BOUNDS)):
            value = getattr(self, name)
            integer = isinstance(low, int)
            if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
                raise ValueError(f'{name} must be {"an integer" if integer else "a number"}, '
                                 f'got {value!r}')
            # Written so that NaN fails too.
            if not low <= value <= high:
                raise ValueError(f'{name} must be from {low} to {high}, got {value!r}')
        if self.frame_format not in FRAME_FORMATS:
            raise ValueError(f'frame_format must be one of {FRAME_FORMATS}, '
                             f'got {self.frame_format!r}')
        if self.timestamp_mode not in TIMESTAMP_MODES:
            raise ValueError(f'timestamp_mode must be one of {TIMESTAMP_MODES}, '
                             f'got {self.timestamp_mode!r}')
        if not (self.reconnect_period_s > 0 and self.read_timeout_s > 0):
            raise ValueError('reconnect_period_s and read_timeout_s must be positive')
        variances = np.asarray(self.pressure_variance_pa2, dtype=float)
        if variances.shape != (len(SENSORS),) or not (np.isfinite(variances).all()
                                                      and (variances >= 0).all()):
            raise ValueError(f'pressure_variance_pa2 needs {len(SENSORS)} finite values '
                             f'>= 0, got {list(self.pressure_variance_pa2)}')


class SerialLink:
    """
    Read frames from a serial port in a thread; call ``on_readings(readings, stamp_ns)``.

    ``clock_ns`` returns the host time in ns that stamps are based on (the node passes
    its ROS clock); ``log(level, text)`` with level 'info', 'warn' or 'error' reports
    port events (once per change, not once per retry). Both run on the reader thread,
    one at a time, and never after :meth:`stop` has returned.
    """

    def __init__(self, settings, on_readings, clock_ns=time.time_ns, log=None):
        self.settings = settings
        self._on_readings = on_readings
        self._clock_ns = clock_ns
        self._log = log or (lambda level, text: None)
        self._parser = make_parser(settings.frame_format)
        self._stuck = StuckSensorDetector(settings.stuck_frames)
        self._stamps = (StampSmoother(settings.max_clock_drift_ppm)
                        if settings.timestamp_mode == 'smoothed' else ReceiveStamps())
        self._variance = tuple(float(value) for value in settings.pressure_variance_pa2)
        self._lock = threading.Lock()
        # Held while a callback runs; ``_closed`` under it means no callback may start.
        self._callback_lock = threading.Lock()
        self._closed = False
        self._stop = threading.Event()
        self._thread = None
        self._serial = None
        self._state = PORT_CLOSED
        self._port_error = ''
        self._opened = 0
        self._port_errors = 0
        self._callback_errors = 0
        self._reader_errors = 0
        self._last_error_log = -math.inf
        self._last_frame_monotonic = None
        self._withheld = {reason: [0] * len(SENSORS)
                          for reason in ('board_flagged', 'out_of_range', 'stuck')}
        self._stuck_now = (False,) * len(SENSORS)
        self._imu_invalid = 0
        self._imu_withheld = dict.fromkeys(('board_flagged', 'out_of_range'), 0)

    def start(self):
        """Start the reader thread (it opens the port)."""
        self._stop.clear()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name='serial_link', daemon=True)
        self._thread.start()

    def stop(self, timeout_s=STOP_TIMEOUT_S):
        """
        Stop the reader thread and close the port; return True if the thread has ended.

        Waits up to ``timeout_s`` in all for a callback in progress and for the thread.
        Afterwards no callback starts, even from a thread that did not end in time (it
        stays a daemon that ends with the process).
        """
        deadline = time.monotonic() + timeout_s
        self._stop.set()
        taken = self._callback_lock.acquire(timeout=timeout_s)
        self._closed = True
        if taken:
            self._callback_lock.release()
        ended = True
        if self._thread is not None:
            self._thread.join(max(deadline - time.monotonic(), 0.0))
            ended = not self._thread.is_alive()
            self._thread = None
        if ended:
            self._close()
        self._state = PORT_CLOSED
        return ended

    def _callback(self, function, *args):
        """Run ``function(*args)`` (a callback of the owner) unless the link is stopped."""
        with self._callback_lock:
            if not self._closed:
                function(*args)

    def status(self):
        """Return a snapshot dict of port state, parser counters and withheld readings."""
        with self._lock:
            age = (None if self._last_frame_monotonic is None
                   else time.monotonic() - self._last_frame_monotonic)
            return {
                'port': self.settings.port,
                'port_state': self._state,
                'port_error': self._port_error,
                'reconnects': max(self._opened - 1, 0),
                'port_errors': self._port_errors,
                **self._parser.counters.as_dict(),
                'last_frame_age_s': age,
                'stamp_restarts': self._stamps.restarts,
                'callback_errors': self._callback_errors,
                'reader_errors': self._reader_errors,
                'imu_invalid_frames': self._imu_invalid,
                **{f'imu_withheld_{reason}': count
                   for reason, count in self._imu_withheld.items()},
                'stuck_now': tuple(name for name, stuck in zip(SENSORS, self._stuck_now)
                                   if stuck),
                **{f'withheld_{reason}': dict(zip(SENSORS, counts))
                   for reason, counts in self._withheld.items()},
            }

    def _run(self):
        while not self._stop.is_set():
            try:
                self._step()
            except Exception as error:  # noqa: B902 - no input may stop the reader
                self._reader_failed(error)

    def _step(self):
        """Open the port if needed, or read once and deliver the frames completed."""
        if self._serial is None and not self._open():
            self._stop.wait(self.settings.reconnect_period_s)
            return
        try:
            data = self._read()
        except (serial.SerialException, OSError) as error:
            self._lost(error)
            return
        if data:
            receive_ns = self._clock_ns()
            with self._lock:
                frames = self._parser.feed(data)
            for frame in frames:
                try:
                    self._deliver(frame, receive_ns)
                except Exception as error:  # noqa: B902 - the next frame may be good
                    self._reader_failed(error)

    def _reader_failed(self, error):
        """
        Count and log an unexpected error inside the reader, which then goes on.

        A bug or an input nobody foresaw must cost one frame, not the thread: the first
        error is logged, later ones at most every ``ERROR_LOG_PERIOD_S``, all counted
        in ``reader_errors``.
        """
        now = time.monotonic()
        with self._lock:
            self._reader_errors += 1
            count = self._reader_errors
            due = now - self._last_error_log >= ERROR_LOG_PERIOD_S
            if due:
                self._last_error_log = now
        if due:
            self._callback(self._log, 'error',
                           f'serial reader error #{count} ({error!r}); reading goes on')

    def _read(self):
        """
        Return the bytes available now, waiting up to the read timeout for the first.

        One select and one read per wake-up take whatever has arrived, where pyserial's
        ``read`` would need a call for the first byte and another for the rest.
        """
        descriptor = self._serial.fileno()
        ready, _, _ = select.select([descriptor], [], [], self.settings.read_timeout_s)
        if not ready:
            return b''
        data = os.read(descriptor, READ_BYTES)
        if not data:
            raise serial.SerialException('device reports readiness to read but returned no '
                                         'data (device disconnected?)')
        return data

    def _open(self):
        try:
            port = serial.Serial(self.settings.port, self.settings.baud_rate,
                                 timeout=self.settings.read_timeout_s)
            # Bytes queued before we listened are stale: their receive time says nothing.
            port.reset_input_buffer()
        except Exception as error:  # noqa: B902 - pyserial and termios raise many kinds
            if self._state != PORT_WAITING:
                self._callback(self._log, 'warn',
                               f'serial port {self.settings.port} unavailable ({error}); '
                               f'retrying every {self.settings.reconnect_period_s} s')
            with self._lock:
                self._state, self._port_error = PORT_WAITING, str(error)
            return False
        with self._lock:
            self._serial = port
            self._parser.reset()
            self._stuck.reset()
            self._stuck_now = (False,) * len(SENSORS)
            self._stamps.reset()
            self._state, self._port_error = PORT_OPEN, ''
            self._opened += 1
        self._callback(self._log, 'info', f'serial port {self.settings.port} open '
                                          f'({self.settings.frame_format} frames)')
        return True

    def _lost(self, error):
        self._callback(self._log, 'error', f'serial port {self.settings.port} lost ({error}); '
                                           f'retrying every {self.settings.reconnect_period_s} s')
        self._close()
        with self._lock:
            self._port_errors += 1
            self._state, self._port_error = PORT_WAITING, str(error)

    def _close(self):
        if self._serial is not None:
            try:
                self._serial.close()
            except (serial.SerialException, OSError):
                pass  # the device is gone already; nothing is left to release
            self._serial = None

    def _deliver(self, frame, receive_ns):
        with self._lock:
            readings = readings_from_frame(frame, self._variance, self._stuck)
            for reason, counts in self._withheld.items():
                for index, withheld in enumerate(getattr(readings, reason)):
                    counts[index] += withheld
            self._stuck_now = readings.stuck
            self._imu_invalid += not readings.imu_valid
            self._imu_withheld['board_flagged'] += readings.imu_board_flagged
            self._imu_withheld['out_of_range'] += readings.imu_out_of_range
            self._last_frame_monotonic = time.monotonic()
            stamp_ns = self._stamps.stamp(receive_ns, frame.mcu_time_us)
        try:
            self._callback(self._on_readings, readings, stamp_ns)
        except Exception as error:  # noqa: B902 - a consumer bug must not kill the reader
            with self._lock:
                self._callback_errors += 1
                first = self._callback_errors == 1
            if first:
                self._callback(self._log, 'error', f'frame callback failed: {error!r}')
