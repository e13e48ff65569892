"""
The virtual STM32 board: the flume simulator's samples as the board's frames, with faults.

:class:`FrameSource` turns the simulator's blocks into :class:`Frame` objects (sensor
faults, which the board itself measures, included); :class:`FaultInjector` applies the
transport faults to the encoded bytes. :class:`BoardSettings` holds every option; the
streaming loop is ``sim.virtual_board`` and its command line ``commands.virtual_stm32``.
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Optional, Tuple

from lateral_line_estimator.driver.protocol import Frame, FRAME_FORMATS, IMU_INVALID_BIT
from lateral_line_estimator.layout import NOMINAL, RelativeState, SENSORS
from lateral_line_estimator.sim.config import SimConfig
from lateral_line_estimator.sim.flume import FlumeSimulator
from lateral_line_estimator.sim.schedule import Schedule
import numpy as np

#: Length of one simulated block (s): the board runs this far ahead of real time.
BLOCK_S = 0.2


@dataclass(frozen=True)
class BoardSettings:
    """
    What the virtual board simulates, the faults it injects and where it writes.

    The flume: ``state`` (a ``layout.RelativeState``, SI) held after ``lead_in_s`` of
    still water, or a ``schedule`` YAML file instead; ``rate_hz`` frames per second;
    ``seed`` for the simulator and the faults; ``sim_config`` a YAML of ``SimConfig``
    overrides; ``frame_format`` 'binary' or 'csv'. Faults: ``corrupt_byte_rate`` the
    fraction of bytes flipped, in runs of ``corrupt_burst_bytes``; ``drop_frame_rate``
    the fraction of frames not sent; ``garbage_burst_rate`` bursts of
    ``garbage_burst_bytes`` random bytes per second; the cable unplugged at each time of
    ``unplug_at_s`` for ``unplug_for_s`` s; ``stuck_sensors`` frozen from
    ``stuck_at_s`` on; ``invalid_sensors`` (and with ``invalid_imu`` the IMU) flagged
    invalid in every frame. Output: a pseudo-terminal (with ``link`` a symlink kept
    pointing at it) or, with ``output``, a capture file written as fast as possible for
    ``duration_s`` of board time (None: until stopped); ``sent_log`` every generated
    frame before faults (binary capture), ``send_log`` the frames sent whole with the
    wall time (ns) of their write.
    """

    state: RelativeState = NOMINAL
    schedule: Optional[Path] = None
    lead_in_s: float = 5.0
    rate_hz: float = 50.0
    seed: int = 0
    sim_config: Optional[Path] = None
    frame_format: str = 'binary'
    corrupt_byte_rate: float = 0.0
    corrupt_burst_bytes: int = 1
    drop_frame_rate: float = 0.0
    garbage_burst_rate: float = 0.0
    garbage_burst_bytes: int = 64
    unplug_at_s: Tuple[float, ...] = ()
    unplug_for_s: float = 2.0
    stuck_sensors: Tuple[str, ...] = ()
    stuck_at_s: float = 0.0
    invalid_sensors: Tuple[str, ...] = ()
    invalid_imu: bool = False
    link: Optional[Path] = None
    output: Optional[Path] = None
    duration_s: Optional[float] = None
    sent_log: Optional[Path] = None
    send_log: Optional[Path] = None

    def __post_init__(self):
        if self.frame_format not in FRAME_FORMATS:
            raise ValueError(f'frame_format must be one of {FRAME_FORMATS}, '
                             f'got {self.frame_format!r}')
        if self.corrupt_burst_bytes < 1:
            raise ValueError(f'--corrupt-burst-bytes must be >= 1, got '
                             f'{self.corrupt_burst_bytes}')
        if not self.rate_hz > 0:
            raise ValueError(f'rate_hz must be positive, got {self.rate_hz}')
        if self.output is not None and self.duration_s is None:
            raise ValueError('a capture file (output) needs a duration')
        for name in (*self.stuck_sensors, *self.invalid_sensors):
            if name not in SENSORS:
                raise ValueError(f'unknown sensor {name!r}; known: {list(SENSORS)}')

    def unplugged(self, time_s):
        """Return True if the cable is unplugged at board time ``time_s`` (s)."""
        return any(start <= time_s < start + self.unplug_for_s for start in self.unplug_at_s)


def segments_forever(schedule, rate_hz):
    """
    Yield ``(samples, state, flow_on)`` per segment, then the last one held forever.

    Sample counts come from ``Schedule.sample_counts``, so rounding never accumulates.
    """
    for segment, samples in zip(schedule.segments, schedule.sample_counts(rate_hz)):
        yield samples, segment.state, segment.flow_on
    yield math.inf, segment.state, segment.flow_on


def board_frames(recording, rate_hz, first_index=0, pressure_pa=None, status=0):
    """
    Return the board's :class:`Frame` of each sample of a simulated Recording.

    Sample ``i`` is the board's frame ``first_index + i``: its sequence number and MCU
    clock (us) count from the board's first frame, wrapped as on the wire.
    ``pressure_pa`` (n, 9) replaces the recording's pressures (stuck sensors);
    ``status`` is every frame's status bits.
    """
    pressure_pa = recording.pressure_pa if pressure_pa is None else pressure_pa
    frames = []
    for row in range(len(recording)):
        index = first_index + row
        frames.append(Frame(
            index & 0xFFFF, round(index * 1e6 / rate_hz) & 0xFFFFFFFF,
            tuple(pressure_pa[row]), tuple(recording.temperature_c[row]),
            tuple(recording.accel_mps2[row]), tuple(recording.gyro_radps[row]), status))
    return frames


class FrameSource:
    """
    Generate the board's frames from the simulator, block by block, without faults.

    Sensor faults are part of what the board measures, so they are applied here:
    stuck sensors freeze, invalid sensors (and the IMU) get their status bit.
    """

    def __init__(self, settings):
        config = SimConfig.from_yaml(settings.sim_config) if settings.sim_config else SimConfig()
        self.rate_hz = settings.rate_hz
        self._simulator = FlumeSimulator(config, rate_hz=settings.rate_hz, seed=settings.seed)
        if settings.schedule is not None:
            schedule = Schedule.from_yaml(settings.schedule)
        else:
            # The state is held forever after the lead-in (see segments_forever).
            schedule = Schedule.steady(settings.state, 0.0, lead_in_s=settings.lead_in_s)
        self._segments = segments_forever(schedule, settings.rate_hz)
        self._segment_left = 0
        self._segment = None
        self._block = max(1, round(BLOCK_S * settings.rate_hz))
        self._count = 0
        self._status = sum(1 << SENSORS.index(name) for name in settings.invalid_sensors)
        if settings.invalid_imu:
            self._status |= IMU_INVALID_BIT
        self._stuck = [SENSORS.index(name) for name in settings.stuck_sensors]
        self._stuck_at = settings.stuck_at_s
        self._stuck_values = None

    def _next_states(self):
        """Return (n, state, flow_on) of the next block, never across a segment end."""
        while self._segment_left <= 0:
            self._segment_left, *self._segment = next(self._segments)
        n = int(min(self._block, self._segment_left))
        self._segment_left -= n
        return (n, *self._segment)

    def frames(self):
        """Return the next block of :class:`Frame` objects."""
        n, state, flow_on = self._next_states()
        recording = self._simulator.advance(n, state, flow_on=flow_on)
        pressures = np.array(recording.pressure_pa, dtype=float)
        times = (self._count + np.arange(n)) / self.rate_hz
        if self._stuck:
            for row, time_s in enumerate(times):
                if time_s >= self._stuck_at:
                    if self._stuck_values is None:
                        self._stuck_values = pressures[row, self._stuck].copy()
                    pressures[row, self._stuck] = self._stuck_values
        frames = board_frames(recording, self.rate_hz, self._count, pressures, self._status)
        self._count += n
        return frames


class FaultInjector:
    """Apply the transport faults to encoded frames and keep the tally (:attr:`stats`)."""

    def __init__(self, settings):
        self._rng = np.random.default_rng([settings.seed, 1])
        self._settings = settings
        self._bursts_per_frame = settings.garbage_burst_rate / settings.rate_hz
        # Bytes of a corruption run that started in an earlier frame and reach this one.
        self._corrupt_carry = 0
        self.stats = {'frames_generated': 0, 'frames_sent': 0, 'dropped_frames': 0,
                      'dropped_seqs': [], 'corrupted_frames': 0, 'corrupted_seqs': [],
                      'corrupted_bytes': 0, 'garbage_bursts': 0, 'garbage_bytes': 0,
                      'unplugs': 0, 'frames_unplugged': 0, 'frames_unheard': 0,
                      'frames_truncated': 0, 'first_sent_seq': None, 'last_sent_seq': None}

    def sent(self, frame):
        """Count a frame that went out whole to a listener."""
        self.stats['frames_sent'] += 1
        if self.stats['first_sent_seq'] is None:
            self.stats['first_sent_seq'] = frame.seq
        self.stats['last_sent_seq'] = frame.seq

    def apply(self, frame, data):
        """
        Return ``(wire bytes, carries the frame)`` for one encoded frame.

        The wire bytes are any garbage burst followed by the (maybe corrupted) frame,
        or the garbage alone when the frame is dropped.
        """
        self.stats['frames_generated'] += 1
        rng = self._rng
        wire = bytearray()
        for _ in range(rng.poisson(self._bursts_per_frame) if self._bursts_per_frame else 0):
            wire += rng.integers(0, 256, self._settings.garbage_burst_bytes,
                                 dtype=np.uint8).tobytes()
            self.stats['garbage_bursts'] += 1
            self.stats['garbage_bytes'] += self._settings.garbage_burst_bytes
        if self._settings.drop_frame_rate and rng.random() < self._settings.drop_frame_rate:
            self.stats['dropped_frames'] += 1
            self.stats['dropped_seqs'].append(frame.seq)
            return bytes(wire), False
        if self._settings.corrupt_byte_rate:
            body = np.frombuffer(data, dtype=np.uint8).copy()
            hit = self._corrupted_bytes(len(body))
            if hit.any():
                body[hit] ^= rng.integers(1, 256, int(hit.sum()), dtype=np.uint8)
                data = body.tobytes()
                self.stats['corrupted_frames'] += 1
                self.stats['corrupted_seqs'].append(frame.seq)
                self.stats['corrupted_bytes'] += int(hit.sum())
        return bytes(wire) + data, True

    def _corrupted_bytes(self, size):
        """
        Return which of the next ``size`` bytes are corrupted, a bool mask.

        Runs of ``corrupt_burst_bytes`` bytes start at a byte with probability
        rate / run length, so that the fraction of corrupted bytes is the rate (less the
        rare overlaps); a run may continue into the next frame.
        """
        run = self._settings.corrupt_burst_bytes
        starts = self._rng.random(size) < self._settings.corrupt_byte_rate / run
        # Mark run bytes: each start covers itself and the run - 1 bytes after it.
        covered = np.convolve(starts, np.ones(run, dtype=int))
        hit = covered[:size] > 0
        hit[:self._corrupt_carry] = True
        ends = np.flatnonzero(starts) + run
        self._corrupt_carry = max(0, self._corrupt_carry - size,
                                  int(ends.max()) - size if ends.size else 0)
        return hit
