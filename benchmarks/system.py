"""
The whole stack's speed and memory: board bytes out -> estimate in, per frame.

    .venv/bin/python benchmarks/system.py                       # 50, 100, 200 Hz, 60 s each
    .venv/bin/python benchmarks/system.py --rates 100 --seconds 20
    .venv/bin/python benchmarks/system.py --rates --minutes 60  # soak only: RSS growth
    .venv/bin/python benchmarks/system.py --json results.json

For each rate a fresh follower runs as processes, started the demo's way
(``lateral_line_estimator.offline.stack``): virtual_stm32 on a pseudo-terminal ->
serial_driver -> estimator with config/params.yaml and the model bundle, and this
process subscribes to the estimator's ``relative_pose``.

Latency is measured from the moment a frame's bytes have been written to the
pseudo-terminal to the moment its estimate reaches this process's subscription. The
board is the real ``virtual_stm32``; its ``--send-log`` gives every frame's sequence
number and the system time its bytes were written. An estimate carries its frame's
stamp, which the driver derives from the board's MCU clock (``mcu_time + the smallest
latency seen``), so ``round((stamp - board start) / period)`` is the frame's index
whatever the delivery jitter. Frames dropped are frames
the board sent in the measuring window whose estimate never arrived. CPU per node is
user + system time (psutil) over the window, as a share of one core; RSS is sampled
every second, and the soak (``--minutes N`` at ``--soak-rate-hz``) fits a line to the
RSS after its first minute to give the growth per hour.

Goals on this machine: no dropped frames at 100 Hz, p99 latency under 10 ms at 100 Hz,
RSS growth under 5 MB per hour. Before the runs it measures the host's own timer
jitter: how late a bare Python loop wakes from sleeps to 100 Hz deadlines, the floor
under any latency figure of processes on this machine. The bundle is trained at 50 Hz:
at other rates the estimates are wrong but cost the same work per frame, which is what
is measured here.
"""

import argparse
import gc
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time
import uuid

import numpy as np
import psutil

#: Nodes whose CPU and memory are reported, and the board for reference.
NODES = ('serial_driver', 'estimator')
PROCESSES = (*NODES, 'board')
GOAL_RATE_HZ = 100.0
GOAL_P99_MS = 10.0
GOAL_GROWTH_MB_PER_H = 5.0
#: Seconds after the first estimate before measuring (discovery, tare, caches).
WARMUP_S = 5.0
#: Seconds at the end of a window whose frames may still be in flight.
IN_FLIGHT_S = 1.0


def read_send_log(path):
    """Return the rows (seq, send ns) of a ``virtual_stm32 --send-log`` file."""
    with open(path, encoding='ascii') as stream:
        rows = [line.split() for line in stream if line.strip()]
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


def unwrap_seq(seq):
    """Return frame indices from u16 sequence numbers (board count from 0, in order)."""
    seq = np.asarray(seq, dtype=np.int64)
    if len(seq) == 0:
        return seq
    steps = np.diff(seq) % 65536
    return seq[0] + np.concatenate(([0], np.cumsum(steps)))


def frame_figures(sends, poses, rate_hz, start_ns, end_ns):
    """
    Return the frame counts and latencies (ms) of the frames sent in [start_ns, end_ns).

    ``sends`` rows (seq, send ns) from the board, ``poses`` rows (receive ns, stamp ns)
    of the estimates.
    """
    index = unwrap_seq(sends[:, 0])
    sent_ns = sends[:, 1]
    period_ns = 1e9 / rate_hz
    # The board sends frame k at start + k periods, or later when it falls behind; the
    # driver stamps it start + k periods + its smallest latency.
    board_start_ns = np.min(sent_ns - index * period_ns)
    pose_index = np.rint((poses[:, 1] - board_start_ns) / period_ns).astype(np.int64)
    in_window = (sent_ns >= start_ns) & (sent_ns < end_ns)
    position = np.clip(np.searchsorted(index, pose_index), 0, len(index) - 1)
    latency_ms = (poses[:, 0] - sent_ns[position]) * 1e-6
    # An estimate received before its frame was sent means the index is wrong: the
    # driver restarts its stamps when they trail the receive time by over 0.5 s, which
    # happens only when the board (or the driver) falls that far behind real time.
    matched = (index[position] == pose_index) & (latency_ms >= 0)
    window = index[in_window]
    received = np.isin(window, pose_index[matched])
    in_window_matched = matched & in_window[position]
    latency_ms = latency_ms[in_window_matched]
    board_late_ms = (sent_ns[in_window] - board_start_ns - index[in_window] * period_ns) * 1e-6

    def percentile(values, q):
        return float(np.percentile(values, q)) if len(values) else math.nan

    return {
        'frames_sent': int(len(window)),
        'frames_received': int(received.sum()),
        'frames_dropped': int((~received).sum()),
        'estimates_unmatched': int((~matched).sum()),
        'latency_median_ms': percentile(latency_ms, 50),
        'latency_p99_ms': percentile(latency_ms, 99),
        'latency_max_ms': percentile(latency_ms, 100),
        'board_late_p99_ms': percentile(board_late_ms, 99),
    }


def sample_processes(stack):
    """Return {name: psutil.Process} of the stack's children."""
    return {name: psutil.Process(stack.children[name].pid) for name in PROCESSES}


def cpu_seconds(processes):
    """Return {name: user + system CPU s} of each process."""
    return {name: sum(process.cpu_times()[:2]) for name, process in processes.items()}


def rss_mb(processes):
    """Return {name: resident set size MB} of each process."""
    return {name: process.memory_info().rss / 1e6 for name, process in processes.items()}


def growth_mb_per_h(times_s, rss):
    """Return the slope of a line fitted to RSS (MB) over time (s), in MB per hour."""
    if len(times_s) < 3:
        return math.nan
    return float(np.polyfit(times_s, rss, 1)[0] * 3600.0)


def run_rate(rate_hz, seconds, models_dir, domain_id, work_dir, soak_skip_s=0.0):
    """Run one follower at ``rate_hz`` for ``seconds`` of measurement; return its figures."""
    from lateral_line_estimator.nodes.estimate_monitor import EstimateMonitor
    from lateral_line_estimator.offline.stack import FollowerStack

    namespace = f'/bench_{uuid.uuid4().hex[:8]}'
    poses = []
    stack = FollowerStack(namespace, work_dir, domain_id, models_dir)
    monitor = EstimateMonitor([namespace],
                              on_pose=lambda _, receive, stamp: poses.append((receive, stamp)))
    # The receiving end is part of the measurement: keep its full collections short,
    # as the nodes do (nodes/run.py).
    gc.freeze()
    send_log = Path(work_dir) / 'sends.txt'
    rss_times, rss_rows = [], []
    try:
        stack.start_nodes()
        deadline = time.monotonic() + 60.0
        while not monitor.connected(namespace):
            if stack.failed() or time.monotonic() > deadline:
                raise RuntimeError(f'the nodes did not come up: {stack.failed()}')
            time.sleep(0.05)
        stack.start_board(['--state', 'alpha=0.35', '--rate-hz', str(rate_hz),
                           '--lead-in-s', '3', '--send-log', str(send_log)])
        processes = sample_processes(stack)
        while not poses:
            if stack.failed() or time.monotonic() > deadline:
                raise RuntimeError(f'no estimates arrived: {stack.failed()}')
            time.sleep(0.05)
        time.sleep(WARMUP_S)
        start_ns, start = time.time_ns(), time.monotonic()
        cpu_before = cpu_seconds(processes)
        while time.monotonic() - start < seconds:
            rss_times.append(time.monotonic() - start)
            rss_rows.append(rss_mb(processes))
            if stack.failed():
                raise RuntimeError(f'a child exited: {stack.failed()}')
            time.sleep(1.0)
        elapsed = time.monotonic() - start
        end_ns = time.time_ns()
        cpu_after = cpu_seconds(processes)
    finally:
        stack.stop()
        monitor.close()
    poses = np.array(poses, dtype=np.int64).reshape(-1, 2)
    figures = frame_figures(read_send_log(send_log), poses, rate_hz, start_ns,
                            end_ns - int(IN_FLIGHT_S * 1e9))
    keep = np.array(rss_times) >= soak_skip_s
    rss = {name: np.array([row[name] for row in rss_rows]) for name in PROCESSES}
    return {
        'rate_hz': rate_hz,
        'seconds': elapsed,
        **figures,
        'cpu_percent': {name: 100.0 * (cpu_after[name] - cpu_before[name]) / elapsed
                        for name in PROCESSES},
        'rss_mb': {name: float(values[-1]) for name, values in rss.items()},
        # The goal is the nodes'; the board is measured for reference only.
        'rss_growth_mb_per_h': {name: growth_mb_per_h(np.array(rss_times)[keep],
                                                      rss[name][keep])
                                for name in NODES},
    }


def timer_jitter(seconds=10.0, period_s=0.01):
    """
    Return how late (ms: median, p99, max) a bare loop wakes from sleeps to deadlines.

    Nothing else runs in it: its lateness is the scheduler's, what every process of the
    stack sees as well.
    """
    late, start = [], time.monotonic()
    for index in range(1, int(seconds / period_s) + 1):
        deadline = start + index * period_s
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        late.append(time.monotonic() - deadline)
    late_ms = 1e3 * np.array(late)
    return {'median_ms': float(np.median(late_ms)),
            'p99_ms': float(np.percentile(late_ms, 99)), 'max_ms': float(late_ms.max())}


def print_table(results):
    """Print one row per rate: frames, latency, CPU and RSS per node."""
    print(f"{'rate Hz':>8}{'sent':>8}{'dropped':>9}{'lat med ms':>12}{'lat p99 ms':>12}"
          f"{'lat max ms':>12}{'CPU drv %':>11}{'CPU est %':>11}{'CPU board %':>13}"
          f"{'RSS drv MB':>12}{'RSS est MB':>12}{'board late p99 ms':>19}")
    for row in results:
        cpu, rss = row['cpu_percent'], row['rss_mb']
        print(f"{row['rate_hz']:8g}{row['frames_sent']:8d}{row['frames_dropped']:9d}"
              f"{row['latency_median_ms']:12.2f}{row['latency_p99_ms']:12.2f}"
              f"{row['latency_max_ms']:12.2f}{cpu['serial_driver']:11.1f}"
              f"{cpu['estimator']:11.1f}{cpu['board']:13.1f}"
              f"{rss['serial_driver']:12.1f}{rss['estimator']:12.1f}"
              f"{row['board_late_p99_ms']:19.1f}")
        if row['estimates_unmatched']:
            print(f"         {row['estimates_unmatched']} estimates could not be matched to "
                  'their frames (stamps restarted: something fell over 0.5 s behind real '
                  'time); the drop count is an upper bound')


def goal_lines(results, soak):
    """Return the goal checks as text lines (PASS/FAIL)."""
    lines = []
    at_goal = [row for row in results if row['rate_hz'] == GOAL_RATE_HZ]
    for row in at_goal:
        lines.append(f"{'PASS' if row['frames_dropped'] == 0 else 'FAIL'}: "
                     f"{row['frames_dropped']} frames dropped at {GOAL_RATE_HZ:g} Hz (goal 0)")
        lines.append(f"{'PASS' if row['latency_p99_ms'] < GOAL_P99_MS else 'FAIL'}: "
                     f"p99 latency {row['latency_p99_ms']:.2f} ms at {GOAL_RATE_HZ:g} Hz "
                     f'(goal < {GOAL_P99_MS:g} ms)')
    if soak is not None:
        for name in NODES:
            growth = soak['rss_growth_mb_per_h'][name]
            lines.append(f"{'PASS' if growth < GOAL_GROWTH_MB_PER_H else 'FAIL'}: {name} RSS "
                         f"growth {growth:+.2f} MB/h over a {soak['seconds'] / 60:.0f} min soak "
                         f"at {soak['rate_hz']:g} Hz (goal < {GOAL_GROWTH_MB_PER_H:g} MB/h)")
    return lines


def build_parser():
    """Return the benchmark's argument parser."""
    from lateral_line_estimator.paths import default_models_dir

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip(),
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--rates', type=float, nargs='*', default=[50.0, 100.0, 200.0],
                        help='frame rates, Hz (none: soak only)')
    parser.add_argument('--seconds', type=float, default=60.0,
                        help='measuring window per rate, s')
    parser.add_argument('--minutes', type=float, default=0.0,
                        help='soak run length, min (0: no soak)')
    parser.add_argument('--soak-rate-hz', type=float, default=GOAL_RATE_HZ,
                        help='frame rate of the soak, Hz')
    parser.add_argument('--models', type=Path, default=default_models_dir(),
                        help='model bundle the estimator loads')
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '42')),
                        help='ROS_DOMAIN_ID (discovery stays on this host)')
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    return parser


def main(argv=None):
    """Run the benchmark; return 0."""
    args = build_parser().parse_args(argv)
    from lateral_line_estimator.estimation.bundle import load_bundle
    from lateral_line_estimator.offline.stack import ros_environment

    bundle = load_bundle(args.models)
    os.environ.update({key: value for key, value in ros_environment(args.domain_id).items()
                       if key.startswith('ROS_')})
    print(f'bundle {bundle.path}: {" ".join(bundle.models)}; {psutil.cpu_count()} CPUs; '
          f'load average {os.getloadavg()[0]:.2f}', flush=True)
    jitter = timer_jitter()
    print('host timer jitter (a bare 100 Hz sleep loop, 10 s): late median '
          f"{jitter['median_ms']:.2f} ms, p99 {jitter['p99_ms']:.2f} ms, max "
          f"{jitter['max_ms']:.2f} ms", flush=True)
    results, soak = [], None
    with tempfile.TemporaryDirectory(prefix='lateral_line_bench_') as work_dir:
        for rate_hz in args.rates:
            print(f'{rate_hz:g} Hz for {args.seconds:g} s ...', flush=True)
            results.append(run_rate(rate_hz, args.seconds, bundle.path, args.domain_id,
                                    Path(work_dir) / f'rate_{rate_hz:g}'))
        if args.minutes > 0:
            print(f'soak: {args.soak_rate_hz:g} Hz for {args.minutes:g} min ...', flush=True)
            soak = run_rate(args.soak_rate_hz, 60.0 * args.minutes, bundle.path,
                            args.domain_id, Path(work_dir) / 'soak', soak_skip_s=60.0)
    print_table(results + ([soak] if soak else []))
    if soak is not None:
        rss = soak['rss_growth_mb_per_h']
        print('soak RSS growth (linear fit after the first minute): serial_driver '
              f"{rss['serial_driver']:+.2f} MB/h, estimator {rss['estimator']:+.2f} MB/h")
    for line in goal_lines(results, soak):
        print(line)
    if args.json is not None:
        args.json.write_text(json.dumps({'host_timer_jitter': jitter, 'rates': results,
                                         'soak': soak}, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
