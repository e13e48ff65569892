"""
``virtual_stm32``: the flume simulator streamed as STM32 frames, in real time.

The command line of ``sim.virtual_board``: a relative state (``--state NAME=VALUE``, SI
units) or a schedule file, ``--lead-in-s`` of still water first, the frames on a
pseudo-terminal whose slave path is the first line of standard output (``--link``: a
symlink kept pointing at it), or with ``--output FILE --duration S`` a raw capture
written as fast as possible. Faults for testing the driver: flipped bytes, dropped
frames, garbage bursts, an unplugged cable, a stuck sensor and a sensor flagged
invalid. ``--stats FILE`` writes at exit a JSON summary of what was sent and injected;
``--send-log FILE`` logs every frame sent whole with the wall time of its write.
"""

import argparse
import json
from pathlib import Path
import signal
import sys

from lateral_line_estimator.driver.protocol import FRAME_FORMATS
from lateral_line_estimator.layout import SENSORS, state_from_assignments
from lateral_line_estimator.sim.board import BoardSettings
from lateral_line_estimator.sim.virtual_board import run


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


def settings_from(args):
    """Return the :class:`BoardSettings` of parsed command-line ``args``."""
    return BoardSettings(
        state=state_from_assignments(args.state), schedule=args.schedule,
        lead_in_s=args.lead_in_s, rate_hz=args.rate_hz, seed=args.seed,
        sim_config=args.sim_config, frame_format=args.format,
        corrupt_byte_rate=args.corrupt_byte_rate, corrupt_burst_bytes=args.corrupt_burst_bytes,
        drop_frame_rate=args.drop_frame_rate, garbage_burst_rate=args.garbage_burst_rate,
        garbage_burst_bytes=args.garbage_burst_bytes, unplug_at_s=tuple(args.unplug_at_s),
        unplug_for_s=args.unplug_for_s, stuck_sensors=tuple(args.stuck_sensor),
        stuck_at_s=args.stuck_at_s, invalid_sensors=tuple(args.invalid_sensor),
        invalid_imu=args.invalid_imu, link=args.link, output=args.output,
        duration_s=args.duration, sent_log=args.sent_log, send_log=args.send_log)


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
        stats = run(settings_from(args), lambda: bool(stopping))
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
