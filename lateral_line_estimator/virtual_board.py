"""
``virtual_stm32``: the flume simulator streamed as STM32 frames, in real time.

It runs :class:`~lateral_line_estimator.sim.FlumeSimulator` for a relative state
(``--state NAME=VALUE``, SI units) or a schedule file, starting with ``--lead-in-s``
of still water (flow and fin stopped, the way a flume session starts), and writes the
encoded frames to a pseudo-terminal whose slave path is the first line of standard
output (and, with ``--link``, a symlink kept pointing at it). With ``--output FILE
--duration S`` it writes a raw capture as fast as it can instead.

Faults for testing the driver: flipped bytes, dropped frames, garbage bursts, an
unplugged cable (the pseudo-terminal closed and re-created), a stuck sensor and a
sensor flagged invalid. ``--stats FILE`` writes at exit a JSON summary of what was
sent and injected, with the sequence numbers of the faulted frames; ``--send-log FILE``
logs every frame sent whole with the wall time of its write (for latency measurements).

Like a UART with nothing on the other end, the board sends into the void while no
program holds the pseudo-terminal open: such frames are counted, not queued, so a
driver never receives stale frames.
"""

import argparse
import fcntl
import gc
import json
import math
import os
from pathlib import Path
import select
import signal
import struct
import sys
import termios
import time
import tty

from lateral_line_estimator.layout import NOMINAL, SENSORS, STATES
from lateral_line_estimator.protocol import encode, Frame, FRAME_FORMATS, IMU_INVALID_BIT
from lateral_line_estimator.schedule import Schedule
from lateral_line_estimator.sim import FlumeSimulator, SimConfig
import numpy as np

#: Length of one simulated block (s): the board runs this far ahead of real time.
BLOCK_S = 0.2


def parse_state(items):
    """Return the RelativeState of ``NAME=VALUE`` strings (SI units), others nominal."""
    changes = {}
    for item in items:
        name, sep, value = item.partition('=')
        if not sep or name not in STATES:
            raise ValueError(f'--state wants NAME=VALUE with NAME in {list(STATES)}, '
                             f'got {item!r}')
        changes[name] = float(value)
    return NOMINAL.replace(**changes)


def build_parser():
    """Return the argument parser of ``virtual_stm32``."""
    parser = argparse.ArgumentParser(
        prog='virtual_stm32',
        description='The flume simulator streamed in real time as STM32 frames on a '
                    'pseudo-terminal (its path is the first line of output), or written '
                    'to a capture file with --output; faults on request. See '
                    'docs/driver.md and docs/protocol.md.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--state', action='append', default=[], metavar='NAME=VALUE',
                        help='relative state in SI units (m, rad, Hz), repeatable; '
                             'the others stay nominal')
    source.add_argument('--schedule', type=Path, help='YAML schedule of segments')
    parser.add_argument('--lead-in-s', type=float, default=5.0,
                        help='still water at the start (with --state), s')
    parser.add_argument('--rate-hz', type=float, default=50.0, help='frame rate, Hz')
    parser.add_argument('--seed', type=int, default=0, help='simulator and fault seed')
    parser.add_argument('--sim-config', type=Path, help='YAML overrides of SimConfig')
    parser.add_argument('--format', choices=FRAME_FORMATS, default='binary',
                        help='frame format')
    parser.add_argument('--link', type=Path,
                        help='symlink kept pointing at the current pseudo-terminal')
    parser.add_argument('--output', type=Path,
                        help='write a raw capture file as fast as possible (needs --duration)')
    parser.add_argument('--duration', type=float,
                        help='stop after this many seconds of board time (default: run '
                             'until SIGINT/SIGTERM)')
    parser.add_argument('--stats', type=Path, help='JSON summary written at exit')
    parser.add_argument('--sent-log', type=Path,
                        help='also write every generated frame, before faults, to this '
                             'binary capture (what tests compare the received values with)')
    parser.add_argument('--send-log', type=Path,
                        help='text log of the frames sent whole (not dropped, unheard, '
                             'truncated or unplugged), one line each: the sequence number '
                             'and the wall time its bytes were written, ns since the Unix '
                             'epoch')
    faults = parser.add_argument_group('faults')
    faults.add_argument('--corrupt-byte-rate', type=float, default=0.0,
                        help='fraction of bytes flipped')
    faults.add_argument('--corrupt-burst-bytes', type=int, default=1,
                        help='corrupted bytes come in runs of this many consecutive bytes '
                             '(across frame boundaries), as electrical noise on a cable '
                             'hits a stretch of bytes; the fraction flipped stays '
                             '--corrupt-byte-rate')
    faults.add_argument('--drop-frame-rate', type=float, default=0.0,
                        help='fraction of frames not sent')
    faults.add_argument('--garbage-burst-rate', type=float, default=0.0,
                        help='bursts of random bytes between frames, per second')
    faults.add_argument('--garbage-burst-bytes', type=int, default=64,
                        help='bytes per garbage burst')
    faults.add_argument('--unplug-at-s', type=float, action='append', default=[],
                        help='board time of an unplugged cable (repeatable), s')
    faults.add_argument('--unplug-for-s', type=float, default=2.0,
                        help='how long the cable stays unplugged, s')
    faults.add_argument('--stuck-sensor', action='append', default=[], choices=SENSORS,
                        help="this sensor's reading freezes from --stuck-at-s on")
    faults.add_argument('--stuck-at-s', type=float, default=0.0,
                        help='board time the stuck sensors freeze, s')
    faults.add_argument('--invalid-sensor', action='append', default=[], choices=SENSORS,
                        help='the board flags this sensor invalid in every frame')
    faults.add_argument('--invalid-imu', action='store_true',
                        help='the board flags its IMU invalid in every frame')
    return parser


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

    def __init__(self, args):
        config = SimConfig.from_yaml(args.sim_config) if args.sim_config else SimConfig()
        self.rate_hz = args.rate_hz
        self._simulator = FlumeSimulator(config, rate_hz=args.rate_hz, seed=args.seed)
        if args.schedule is not None:
            schedule = Schedule.from_yaml(args.schedule)
        else:
            # The state is held forever after the lead-in (see segments_forever).
            schedule = Schedule.steady(parse_state(args.state), 0.0, lead_in_s=args.lead_in_s)
        self._segments = segments_forever(schedule, args.rate_hz)
        self._segment_left = 0
        self._segment = None
        self._block = max(1, round(BLOCK_S * args.rate_hz))
        self._count = 0
        self._status = sum(1 << SENSORS.index(name) for name in args.invalid_sensor)
        if args.invalid_imu:
            self._status |= IMU_INVALID_BIT
        self._stuck = [SENSORS.index(name) for name in args.stuck_sensor]
        self._stuck_at = args.stuck_at_s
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
    """Apply the transport faults to encoded frames and keep the tally for ``--stats``."""

    def __init__(self, args):
        self._rng = np.random.default_rng([args.seed, 1])
        self._args = args
        self._bursts_per_frame = args.garbage_burst_rate / args.rate_hz
        if args.corrupt_burst_bytes < 1:
            raise ValueError(f'--corrupt-burst-bytes must be >= 1, got {args.corrupt_burst_bytes}')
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
            wire += rng.integers(0, 256, self._args.garbage_burst_bytes,
                                 dtype=np.uint8).tobytes()
            self.stats['garbage_bursts'] += 1
            self.stats['garbage_bytes'] += self._args.garbage_burst_bytes
        if self._args.drop_frame_rate and rng.random() < self._args.drop_frame_rate:
            self.stats['dropped_frames'] += 1
            self.stats['dropped_seqs'].append(frame.seq)
            return bytes(wire), False
        if self._args.corrupt_byte_rate:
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

        Runs of ``--corrupt-burst-bytes`` bytes start at a byte with probability
        rate / run length, so that the fraction of corrupted bytes is the rate (less the
        rare overlaps); a run may continue into the next frame.
        """
        run = self._args.corrupt_burst_bytes
        starts = self._rng.random(size) < self._args.corrupt_byte_rate / run
        # Mark run bytes: each start covers itself and the run - 1 bytes after it.
        covered = np.convolve(starts, np.ones(run, dtype=int))
        hit = covered[:size] > 0
        hit[:self._corrupt_carry] = True
        ends = np.flatnonzero(starts) + run
        self._corrupt_carry = max(0, self._corrupt_carry - size,
                                  int(ends.max()) - size if ends.size else 0)
        return hit


class PseudoTerminal:
    """The board's end of a pseudo-terminal; the driver opens the slave path."""

    def __init__(self, link=None):
        self._link = link
        self.master = None
        self.path = None

    def create(self):
        """Create a new pseudo-terminal (raw mode) and point the link at it."""
        self.master, slave = os.openpty()
        # Raw mode on the slave, so bytes reach the reader untranslated.
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(self.master, False)
        self._poll = select.poll()
        self._poll.register(self.master, select.POLLOUT)
        if self._link is not None:
            temporary = self._link.with_name(self._link.name + '.tmp')
            temporary.unlink(missing_ok=True)
            temporary.symlink_to(self.path)
            temporary.replace(self._link)
        print(self.path, flush=True)

    def drain(self, timeout_s=1.0):
        """
        Wait until a listening reader has read every byte written (at most ``timeout_s``).

        Closing the master discards what the reader has not read yet; a real board's last
        frames are on the wire when it stops, so a session's end waits for them.
        """
        if self.master is None or not self.listened():
            return
        try:
            reader_side = os.open(self.path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            return
        try:
            deadline = time.monotonic() + timeout_s
            # The kernel moves written bytes to the reader's queue asynchronously: look
            # only after a moment, and for an empty queue twice in a row.
            empty_polls = 0
            while empty_polls < 2 and time.monotonic() < deadline:
                time.sleep(0.01)
                pending = fcntl.ioctl(reader_side, termios.FIONREAD, b'\0' * 4)
                empty_polls = empty_polls + 1 if struct.unpack('i', pending)[0] == 0 else 0
        finally:
            os.close(reader_side)

    def close(self):
        """Close the pseudo-terminal: the reader sees the device vanish."""
        if self._link is not None:
            self._link.unlink(missing_ok=True)
        if self.master is not None:
            os.close(self.master)
            self.master = None

    def listened(self):
        """Return True if a program holds the slave open (no hang-up on the master)."""
        return not any(event & select.POLLHUP for _, event in self._poll.poll(0))

    def write(self, data):
        """Write all of ``data`` or as much as fits; return the bytes written."""
        try:
            return os.write(self.master, data)
        except OSError:
            # Full (EAGAIN) or the reader just hung up (EIO): the bytes are lost, as on a
            # UART; the board carries on.
            return 0


def unplugged(time_s, args):
    """Return True if the cable is unplugged at board time ``time_s``."""
    return any(start <= time_s < start + args.unplug_for_s for start in args.unplug_at_s)


class RealTimeClock:
    """
    Pace frames at their board time, counted from the first frame.

    The board's clock (``mcu_time_us``) never pauses, like a real MCU's: if the host
    falls behind, the late frames go out at once, as a stalled USB link delivers them.
    """

    def __init__(self):
        self._start = None

    def wait_until(self, time_s):
        """Sleep until board time ``time_s`` (s) is due."""
        now = time.monotonic()
        if self._start is None:
            self._start = now - time_s
        delay = self._start + time_s - now
        if delay > 0:
            time.sleep(delay)


def run(args, stop):
    """Generate, fault and send frames until ``--duration`` or ``stop()``; return stats."""
    source = FrameSource(args)
    faults = FaultInjector(args)
    stats = faults.stats
    sent_log = open(args.sent_log, 'wb') if args.sent_log else None
    send_log = open(args.send_log, 'w', encoding='ascii') if args.send_log else None
    capture = open(args.output, 'wb') if args.output else None
    terminal = None
    if capture is None:
        terminal = PseudoTerminal(args.link)
        terminal.create()
    clock = RealTimeClock()
    count = 0
    # Set-up objects (simulator, scipy) never become garbage: keep full collections,
    # which would delay frames, from walking them.
    gc.freeze()
    try:
        while not stop():
            for frame in source.frames():
                time_s = count / args.rate_hz
                if args.duration is not None and time_s >= args.duration or stop():
                    return stats
                count += 1
                data = encode(frame, args.format)
                if sent_log is not None:
                    sent_log.write(data)
                wire, carries_frame = faults.apply(frame, data)
                if capture is None:
                    clock.wait_until(time_s)
                if unplugged(time_s, args):
                    if terminal is not None and terminal.master is not None:
                        terminal.close()
                        stats['unplugs'] += 1
                    stats['frames_unplugged'] += 1
                    continue
                if terminal is not None:
                    if terminal.master is None:
                        terminal.create()
                    if not terminal.listened():
                        stats['frames_unheard'] += 1
                        continue
                # Taken before the write: a board descheduled right after it would
                # otherwise log a send time later than the frame's arrival.
                sent_ns = time.time_ns()
                if capture is not None:
                    capture.write(wire)
                elif terminal.write(wire) < len(wire):
                    stats['frames_truncated'] += 1
                    continue
                if carries_frame:
                    faults.sent(frame)
                    if send_log is not None:
                        send_log.write(f'{frame.seq} {sent_ns}\n')
    finally:
        for handle in (sent_log, send_log, capture):
            if handle is not None:
                handle.close()
        if terminal is not None:
            terminal.drain()
            terminal.close()
    return stats


def main(argv=None):
    """Entry point of ``virtual_stm32``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.output is not None and args.duration is None:
        parser.error('--output needs --duration')
    stopping = []
    previous = {signum: signal.signal(signum, lambda *_: stopping.append(True))
                for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = run(args, lambda: bool(stopping))
    except (OSError, ValueError) as error:
        print(f'virtual_stm32: error: {error}', file=sys.stderr)
        return 1
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if args.stats is not None:
        args.stats.write_text(json.dumps(stats, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
