"""
Frame parser throughput, frames per second, on clean and corrupted streams.

    .venv/bin/python benchmarks/parser_throughput.py [--frames 200000] [--chunk-bytes 4096]

A stream of binary (and CSV-line) frames with realistic values is fed to the streaming
parser in fixed-size chunks, as the driver's reads deliver it; the figure is the best
of three runs. "5 % corrupted" flips one random byte in 5 % of the frames. Goal: at
least 100,000 frames/s on clean binary streams (500 times the fastest board rate).
"""

import argparse
import time

from lateral_line_estimator.driver.protocol import encode, Frame, make_parser
import numpy as np


def make_frames(count, seed=0):
    """Return ``count`` frames with noisy pressures around one atmosphere and water."""
    rng = np.random.default_rng(seed)
    pressures = 103000 + rng.integers(-300, 300, (count, 9))
    temperatures = np.round(20 + rng.normal(0, 0.2, (count, 9)), 2)
    imu = np.round(rng.normal([0, 0, 9.81, 0, 0, 0], 0.05, (count, 6)), 3)
    return [Frame(k & 0xFFFF, (k * 20000) & 0xFFFFFFFF, tuple(pressures[k].tolist()),
                  tuple(temperatures[k].tolist()), tuple(imu[k, :3].tolist()),
                  tuple(imu[k, 3:].tolist()))
            for k in range(count)]


def stream(frames, frame_format, corrupt_fraction, seed=1):
    """Return the encoded stream with one byte flipped in ``corrupt_fraction`` of frames."""
    rng = np.random.default_rng(seed)
    chunks = []
    for frame in frames:
        data = encode(frame, frame_format)
        if rng.random() < corrupt_fraction:
            data = bytearray(data)
            data[rng.integers(len(data))] ^= int(rng.integers(1, 256))
            data = bytes(data)
        chunks.append(data)
    return b''.join(chunks)


def throughput(data, frame_format, chunk_bytes, repeats=3):
    """Return (best seconds, frames decoded, parser counters of the last run)."""
    best = float('inf')
    for _ in range(repeats):
        parser = make_parser(frame_format)
        start = time.perf_counter()
        decoded = 0
        for offset in range(0, len(data), chunk_bytes):
            decoded += len(parser.feed(data[offset:offset + chunk_bytes]))
        best = min(best, time.perf_counter() - start)
    return best, decoded, parser.counters


def main():
    """Print the throughput table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=200_000)
    parser.add_argument('--chunk-bytes', type=int, default=4096)
    args = parser.parse_args()
    frames = make_frames(args.frames)
    # Stream frames/s counts every frame sent, decoded/s only the valid ones.
    print(f'{"format":8} {"stream":14} {"stream frames/s":>15} {"decoded/s":>10} '
          f'{"decoded":>9} {"crc errors":>10}')
    for frame_format, count in (('binary', args.frames), ('csv', args.frames // 4)):
        for label, fraction in (('clean', 0.0), ('5 % corrupted', 0.05)):
            data = stream(frames[:count], frame_format, fraction)
            seconds, decoded, counters = throughput(data, frame_format, args.chunk_bytes)
            print(f'{frame_format:8} {label:14} {count / seconds:15,.0f} '
                  f'{decoded / seconds:10,.0f} {decoded:9,} {counters.crc_errors:10,}')


if __name__ == '__main__':
    main()
