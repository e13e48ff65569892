"""
``lateral-line decode CAPTURE``: decode a raw byte capture of a board, one line a frame.

Firmware authors check their encoder with it: every valid frame goes to standard output
with all its fields (CSV with a header, or JSON lines), the parser's counters (CRC
errors, resyncs, sequence gaps, ...) go to standard error.
"""

import csv
import json
import os
import sys

from lateral_line_estimator.driver.protocol import FRAME_FORMATS, make_parser
from lateral_line_estimator.layout import SENSORS

CHUNK_BYTES = 1 << 16
CSV_COLUMNS = ('seq', 'mcu_time_us', *(f'{name}_pa' for name in SENSORS),
               *(f'{name}_c' for name in SENSORS), 'ax_mps2', 'ay_mps2', 'az_mps2',
               'gx_radps', 'gy_radps', 'gz_radps', 'status')


def register(subparsers):
    """Add the ``decode`` subcommand."""
    parser = subparsers.add_parser(
        'decode', help='decode a raw capture of board frames to text',
        description='Decode a raw byte capture (binary or CSV-line frames, see '
                    'docs/protocol.md) to standard output, one line per valid frame with '
                    'every field in SI units; the parser counters go to standard error.')
    parser.add_argument('capture', help='raw byte capture file (- for standard input)')
    parser.add_argument('--frame-format', choices=FRAME_FORMATS, default='binary',
                        help='frame format of the capture (default: binary)')
    parser.add_argument('--format', choices=('csv', 'jsonl'), default='csv',
                        help='output format (default: csv with a header row)')
    parser.set_defaults(func=run)


def frame_row(frame):
    """Return the frame's fields as a flat tuple in ``CSV_COLUMNS`` order."""
    return (frame.seq, frame.mcu_time_us, *frame.pressure_pa, *frame.temperature_c,
            *frame.accel_mps2, *frame.gyro_radps, frame.status)


def run(args):
    """Decode ``args.capture``; return 0."""
    parser = make_parser(args.frame_format)
    source = sys.stdin.buffer if args.capture == '-' else open(args.capture, 'rb')
    out = sys.stdout
    writer = csv.writer(out, lineterminator='\n')
    try:
        with source:
            if args.format == 'csv':
                writer.writerow(CSV_COLUMNS)
            while chunk := source.read(CHUNK_BYTES):
                for frame in parser.feed(chunk):
                    if args.format == 'csv':
                        writer.writerow(frame_row(frame))
                    else:
                        out.write(json.dumps(frame._asdict()) + '\n')
            out.flush()
    except BrokenPipeError:
        # The reader stopped early (``| head``): not an error. Point stdout at devnull so
        # the interpreter's final flush does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), out.fileno())
    for name, value in parser.counters.as_dict().items():
        print(f'{name}: {value}', file=sys.stderr)
    return 0
