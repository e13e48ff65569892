"""
The whole stack's speed and memory: board bytes out -> estimate in, per frame.

    .venv/bin/python benchmarks/system.py                       # 50, 100, 200 Hz, 60 s each
    .venv/bin/python benchmarks/system.py --rates 100 --seconds 20
    .venv/bin/python benchmarks/system.py --rates --minutes 60  # soak only: RSS growth
    .venv/bin/python benchmarks/system.py --json results.json
    .venv/bin/python benchmarks/system.py --rates 50 100 200 --seconds 20 --pi-class

For each rate a fresh follower runs as processes, started the demo's way
(``lateral_line_estimator.offline.stack``): virtual_stm32 on a pseudo-terminal ->
serial_driver -> estimator with config/params.yaml and the model bundle, and this
process subscribes to the estimator's ``relative_pose`` (the latency) and
``relative_estimates`` (what a formation controller reads), so the estimator publishes
what it would on the robot.

Latency is measured from the moment a frame's bytes have been written to the
pseudo-terminal to the moment its estimate reaches this process's subscription. The
board is the real ``virtual_stm32``; its ``--send-log`` gives every frame's sequence
number and the system time its bytes were written. An estimate carries its frame's
stamp, which the driver derives from the board's MCU clock (``mcu_time + the smallest
latency seen``), so ``round((stamp - board start) / period)`` is the frame's index
whatever the delivery jitter. Frames dropped are frames the board sent in the measuring
window that no estimate accounts for: at the bundle's rate every frame has its own; at
a whole multiple k of it the estimator averages each k frames into one sample
(docs/estimator.md, "A board faster than the bundle"), so an estimate arrives for every
k-th frame, and each frame more than k between two estimates counts as dropped. CPU per node is
user + system time (psutil) over the window, as a share of one core; RSS is sampled
every second, and the soak (``--minutes N`` at ``--soak-rate-hz``) fits a line to the
RSS after its first minute to give the growth per hour.

Goals (issue 16): at 50 Hz the estimator at most 5 % and the driver at most 3 % of one
core; at 200 Hz no frame dropped and the estimator at most 20 %; at 100 Hz no frame
dropped and a p99 latency of at most 5 ms, judged only when the host's own timer jitter
p99 is at most 1 ms; RSS growth under 5 MB per hour. Before the runs it measures that
jitter: how late a bare Python loop wakes from sleeps to 100 Hz deadlines, the floor
under any latency figure of processes on this machine. The bundle is trained at 50 Hz:
at 100 and 200 Hz the estimator averages each 2 or 4 frames into one sample and
estimates once per 20 ms, as it would on a robot whose board runs at those rates.

For the CPU goals' rates it also measures what this host adds to any per-frame work:
the estimator's own update (the package's ``OnlineEstimator``, in this process, no ROS)
back to back and paced at the rate, and the CPU of a bare pseudo-terminal reader
(``select`` + ``read`` of one frame per period), the floor of any serial driver here.
A host whose idle cores come back cold (on this VM most likely because other guests
ran on them) makes the same work cost more per frame the longer a core sleeps between
frames;
each CPU goal line says how much of the node's figure that is.

``--pi-class`` adds a run at ``--pi-rate-hz`` (50) with each node pinned to a core of
its own (``sched_setaffinity``, what ``taskset`` does) and held by a CFS quota of the
Linux cpu cgroup to ``1 / --pi-slowdown`` of that core (default 3.5: a Raspberry Pi 4
core does the same Python work 3-4 times slower). A node that keeps up there (no frame
dropped) would fit on one Pi 4 core; its CPU share there is its share here times the
slowdown. The quota is a throughput model: the node runs at full speed for its slice
of each 10 ms period and then waits, so the run's latencies overstate a slow core's by
up to a period. It needs root and a writable cpu cgroup (v1 ``cpu.cfs_quota_us`` or v2
``cpu.max``); without them it says so and skips the run.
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

from lateral_line_estimator.sim.send_log import clock_start_ns, frame_indices, read_send_log
import numpy as np
import psutil

#: Nodes whose CPU and memory are reported, and the board for reference.
NODES = ('serial_driver', 'estimator')
PROCESSES = (*NODES, 'board')
GOAL_RATE_HZ = 100.0
GOAL_P99_MS = 5.0
#: The latency goal holds only on a host whose own timer jitter p99 is at most this.
GOAL_JITTER_P99_MS = 1.0
#: {rate Hz: {node: most CPU, % of one core}}.
GOAL_CPU_PERCENT = {50.0: {'estimator': 5.0, 'serial_driver': 3.0}, 200.0: {'estimator': 20.0}}
#: Rates at which no frame may be dropped.
GOAL_NO_DROP_RATES_HZ = (100.0, 200.0)
GOAL_GROWTH_MB_PER_H = 5.0
#: CFS period of the Pi-class quota, us.
QUOTA_PERIOD_US = 10_000
#: Seconds after the first estimate before measuring (discovery, tare, caches).
WARMUP_S = 5.0
#: The board's state unless --state says otherwise: yaw 20 deg, the rest nominal (the
#: default mixture's study expert answers).
DEFAULT_BOARD_STATE = ('alpha=0.35',)
#: Seconds at the end of a window whose frames may still be in flight.
IN_FLIGHT_S = 1.0


def frame_figures(sends, poses, rate_hz, start_ns, end_ns, frames_per_estimate=1):
    """
    Return the frame counts and latencies (ms) of the frames sent in [start_ns, end_ns).

    ``sends`` rows (seq, send ns) from the board, ``poses`` rows (receive ns, stamp ns)
    of the estimates, ``frames_per_estimate`` the frames the estimator averages into one
    sample (:func:`frames_per_estimate`).
    """
    index = frame_indices(sends[:, 0])
    sent_ns = sends[:, 1]
    period_ns = 1e9 / rate_hz
    # The driver stamps frame k the board's start + k periods + its smallest latency.
    board_start_ns = clock_start_ns(sends, rate_hz)
    pose_index = np.rint((poses[:, 1] - board_start_ns) / period_ns).astype(np.int64)
    in_window = (sent_ns >= start_ns) & (sent_ns < end_ns)
    position = np.clip(np.searchsorted(index, pose_index), 0, len(index) - 1)
    latency_ms = (poses[:, 0] - sent_ns[position]) * 1e-6
    # An estimate received before its frame was sent means the index is wrong: the
    # driver restarts its stamps when they trail the receive time by over 0.5 s, which
    # happens only when the board (or the driver) falls that far behind real time.
    matched = (index[position] == pose_index) & (latency_ms >= 0)
    window = index[in_window]
    dropped = uncovered_frames(window, pose_index[matched], frames_per_estimate)
    in_window_matched = matched & in_window[position]
    latency_ms = latency_ms[in_window_matched]
    board_late_ms = (sent_ns[in_window] - board_start_ns - index[in_window] * period_ns) * 1e-6

    def percentile(values, q):
        return float(np.percentile(values, q)) if len(values) else math.nan

    return {
        'frames_sent': int(len(window)),
        'frames_received': int(len(window) - dropped),
        'frames_dropped': int(dropped),
        'estimates_unmatched': int((~matched).sum()),
        'latency_median_ms': percentile(latency_ms, 50),
        'latency_p99_ms': percentile(latency_ms, 99),
        'latency_max_ms': percentile(latency_ms, 100),
        'board_late_p99_ms': percentile(board_late_ms, 99),
    }


def uncovered_frames(window, estimated, frames_per_estimate):
    """
    Return how many frames of ``window`` (consecutive indices) no estimate accounts for.

    ``estimated`` the indices of the frames whose estimate arrived. Between two estimates
    (and the window's edges) ``frames_per_estimate`` frames are expected; each one more
    is a frame dropped. With one frame per estimate, the frames without an estimate.
    """
    if len(window) == 0:
        return 0
    estimated = np.unique(estimated)
    inside = estimated[(estimated >= window[0]) & (estimated <= window[-1])]
    marks = np.concatenate(([window[0] - 1], inside, [window[-1] + 1]))
    return int(np.maximum(np.diff(marks) - frames_per_estimate, 0).sum())


def frames_per_estimate(rate_hz, bundle_rate_hz):
    """Return the frames the estimator averages into one sample at ``rate_hz`` (1 or k)."""
    from lateral_line_estimator.estimation.decimation import whole_multiple

    return max(whole_multiple(rate_hz / bundle_rate_hz), 1)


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


def run_rate(rate_hz, seconds, bundle, domain_id, work_dir, soak_skip_s=0.0,
             confine=None, board_state=DEFAULT_BOARD_STATE):
    """
    Run one follower at ``rate_hz`` for ``seconds`` of measurement; return its figures.

    ``bundle`` the loaded model bundle the estimator runs.

    ``confine({node name: pid})``, when given, is called once the nodes run (before the
    board starts): the Pi-class run's pinning and quota. ``board_state`` is the relative
    state the board simulates, ``NAME=VALUE`` strings in SI units (``virtual_stm32
    --state``).
    """
    from lateral_line_estimator.nodes.estimate_monitor import EstimateMonitor
    from lateral_line_estimator.offline.stack import FollowerStack

    namespace = f'/bench_{uuid.uuid4().hex[:8]}'
    poses = []
    stack = FollowerStack(namespace, work_dir, domain_id, bundle.path)
    estimates = []
    monitor = EstimateMonitor([namespace],
                              on_states=lambda *_: estimates.append(None),
                              on_pose=lambda _, receive, stamp: poses.append((receive, stamp)))
    # The receiving end is part of the measurement: keep its full collections short,
    # as the nodes do (nodes/run.py).
    gc.freeze()
    send_log = Path(work_dir) / 'sends.txt'
    rss_times, rss_rows = [], []
    try:
        stack.start_nodes()
        if confine is not None:
            confine({name: stack.children[name].pid for name in NODES})
        deadline = time.monotonic() + 60.0
        while not monitor.connected(namespace):
            if stack.failed() or time.monotonic() > deadline:
                raise RuntimeError(f'the nodes did not come up: {stack.failed()}')
            time.sleep(0.05)
        # A loaded host can take more than the default 10 s to start the board.
        states = [option for value in board_state for option in ('--state', value)]
        stack.start_board([*states, '--rate-hz', str(rate_hz),
                           '--lead-in-s', '3', '--send-log', str(send_log)], wait_s=60.0)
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
                            end_ns - int(IN_FLIGHT_S * 1e9),
                            frames_per_estimate(rate_hz, bundle.pretreatment.rate_hz))
    keep = np.array(rss_times) >= soak_skip_s
    rss = {name: np.array([row[name] for row in rss_rows]) for name in PROCESSES}
    return {
        'rate_hz': rate_hz,
        'seconds': elapsed,
        'confined': confine is not None,
        'estimates_received': len(estimates),
        **figures,
        'cpu_percent': {name: 100.0 * (cpu_after[name] - cpu_before[name]) / elapsed
                        for name in PROCESSES},
        'rss_mb': {name: float(values[-1]) for name, values in rss.items()},
        # The goal is the nodes'; the board is measured for reference only.
        'rss_growth_mb_per_h': {name: growth_mb_per_h(np.array(rss_times)[keep],
                                                      rss[name][keep])
                                for name in NODES},
    }


class CpuQuota:
    """
    Per-node cpu cgroups with a CFS quota, and pinning: the Pi-class run's confinement.

    ``share`` is the fraction of one core each node may use. Works with the cgroup v1
    cpu controller (``cpu.cfs_quota_us``) or cgroup v2 (``cpu.max``); :meth:`available`
    says why not when neither can be written. :meth:`close` removes the groups.
    """

    def __init__(self, share, root=Path('/sys/fs/cgroup')):
        self.share = float(share)
        self.groups = []
        self.base = None
        self.version = None
        if (root / 'cpu' / 'cpu.cfs_quota_us').exists():
            self.base, self.version = root / 'cpu' / f'lateral_line_bench_{os.getpid()}', 1
        elif (root / 'cgroup.controllers').exists() and 'cpu' in (
                root / 'cgroup.controllers').read_text().split():
            self.base, self.version = root / f'lateral_line_bench_{os.getpid()}', 2

    def available(self):
        """Return None if groups can be made here, else the reason they cannot."""
        if self.base is None:
            return 'no cpu cgroup controller under /sys/fs/cgroup'
        try:
            self.base.mkdir(exist_ok=True)
            if self.version == 2:
                (self.base / 'cgroup.subtree_control').write_text('+cpu')
        except OSError as error:
            return f'cannot create {self.base}: {error}'
        return None

    def confine(self, pids):
        """Pin each of ``{name: pid}`` to its own core and hold it to the share."""
        cores = sorted(os.sched_getaffinity(0))
        quota_us = max(1000, int(round(self.share * QUOTA_PERIOD_US)))
        for index, (name, pid) in enumerate(sorted(pids.items())):
            os.sched_setaffinity(pid, {cores[index % len(cores)]})
            group = self.base / name
            group.mkdir(exist_ok=True)
            if self.version == 1:
                (group / 'cpu.cfs_period_us').write_text(str(QUOTA_PERIOD_US))
                (group / 'cpu.cfs_quota_us').write_text(str(quota_us))
            else:
                (group / 'cpu.max').write_text(f'{quota_us} {QUOTA_PERIOD_US}')
            # cgroup.procs moves every thread of the process; threads started later follow.
            (group / 'cgroup.procs').write_text(str(pid))
            self.groups.append(group)

    def close(self):
        """Remove the groups (their processes have exited by then)."""
        for group in [*self.groups, self.base]:
            if group is not None and group.exists():
                try:
                    group.rmdir()
                except OSError as error:
                    print(f'could not remove {group}: {error}', file=sys.stderr)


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


def paced_update(bundle, rate_hz, updates=250):
    """
    Return the estimator's own update CPU: per estimate back to back and paced, and in all.

    The package's ``OnlineEstimator`` on a stream simulated at ``rate_hz``, in this
    process, no ROS, ``updates`` estimates timed: ``back_to_back_ms`` is the median
    thread CPU of an update that returns an estimate, called in a loop (what
    ``lateral-line bench`` reports), ``paced_ms`` the same when each frame waits for its
    deadline at ``rate_hz``, as the node's do, and ``paced_percent`` the CPU of every
    update of that paced run (the frames averaged into a later one's included) as a
    share of one core. The same work costs more paced on a host whose idle core comes
    back cold; the difference is this host's share of the node's CPU per frame.
    """
    from lateral_line_estimator.estimation.estimator import OnlineEstimator
    from lateral_line_estimator.offline.estimator_bench import simulated_stream
    from threadpoolctl import threadpool_limits

    timed = updates * frames_per_estimate(rate_hz, bundle.pretreatment.rate_hz)
    frames, _ = simulated_stream(bundle, 2 * updates / bundle.pretreatment.rate_hz + 10,
                                 rate_hz=rate_hz)
    figures = {}
    with threadpool_limits(limits=1):
        for name, period_s in (('back_to_back_ms', 0.0), ('paced_ms', 1.0 / rate_hz)):
            estimator = OnlineEstimator(bundle)
            for frame in frames[:-timed]:
                estimator.update(frame)
            cpu, estimated, start = [], [], time.monotonic()
            for index, frame in enumerate(frames[-timed:], 1):
                before = time.thread_time()
                estimated.append(estimator.update(frame) is not None)
                cpu.append(time.thread_time() - before)
                delay = start + index * period_s - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            cpu = np.array(cpu)
            figures[name] = 1e3 * float(np.median(cpu[estimated]))
        figures['paced_percent'] = 100.0 * float(cpu.mean()) * rate_hz
    return figures


def pty_reader_cpu(rate_hz, seconds=5.0, frame_bytes=64):
    """
    Return the CPU (% of one core) of a bare pseudo-terminal reader at ``rate_hz``.

    One thread writes a ``frame_bytes`` frame per period to a pseudo-terminal, another
    waits in ``select`` and reads it, as the driver's reader does; the reader's own
    thread CPU over the run is the floor of any serial driver's CPU on this host.
    """
    import select
    import threading

    controller, device = os.openpty()
    stop = threading.Event()
    used = []

    def read():
        before = time.thread_time()
        while not stop.is_set():
            if select.select([device], [], [], 0.1)[0]:
                os.read(device, 4096)
        used.append(time.thread_time() - before)

    reader = threading.Thread(target=read)
    start = time.monotonic()
    reader.start()
    for index in range(1, int(seconds * rate_hz) + 1):
        os.write(controller, bytes(frame_bytes))
        delay = start + index / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    stop.set()
    reader.join()
    elapsed = time.monotonic() - start
    os.close(controller)
    os.close(device)
    return 100.0 * used[0] / elapsed


def host_costs(bundle, rates):
    """Return, per rate, the paced update (ms) and the bare pty reader (% of a core)."""
    return {rate: {**paced_update(bundle, rate), 'pty_reader_percent': pty_reader_cpu(rate)}
            for rate in rates}


def print_table(results):
    """Print one row per rate: frames, latency, CPU and RSS per node."""
    print(f"{'rate Hz':>12}{'sent':>8}{'dropped':>9}{'lat med ms':>12}{'lat p99 ms':>12}"
          f"{'lat max ms':>12}{'CPU drv %':>11}{'CPU est %':>11}{'CPU board %':>13}"
          f"{'RSS drv MB':>12}{'RSS est MB':>12}{'board late p99 ms':>19}")
    for row in results:
        cpu, rss = row['cpu_percent'], row['rss_mb']
        label = f"{row['rate_hz']:g}{' (Pi)' if row.get('confined') else ''}"
        print(f"{label:>12}{row['frames_sent']:8d}{row['frames_dropped']:9d}"
              f"{row['latency_median_ms']:12.2f}{row['latency_p99_ms']:12.2f}"
              f"{row['latency_max_ms']:12.2f}{cpu['serial_driver']:11.1f}"
              f"{cpu['estimator']:11.1f}{cpu['board']:13.1f}"
              f"{rss['serial_driver']:12.1f}{rss['estimator']:12.1f}"
              f"{row['board_late_p99_ms']:19.1f}")
        if row['estimates_unmatched']:
            print(f"         {row['estimates_unmatched']} estimates could not be matched to "
                  'their frames (stamps restarted: something fell over 0.5 s behind real '
                  'time); the drop count is an upper bound')


def _check(passed, text):
    return f"{'PASS' if passed else 'FAIL'}: {text}"


def _host_share(name, rate, host):
    """Return what the host alone costs of ``name``'s CPU at ``rate`` (text)."""
    costs = host.get(rate)
    if costs is None:
        return ''
    if name == 'estimator':
        return (f'; the update alone, paced at {rate:g} Hz here, is '
                f"{costs['paced_percent']:.1f} % ({costs['paced_ms']:.2f} ms an estimate, "
                f"{costs['back_to_back_ms']:.2f} ms back to back)")
    return f"; a bare pty reader at {rate:g} Hz here: {costs['pty_reader_percent']:.1f} %"


def goal_lines(results, soak, jitter, host=None):
    """
    Return the goal checks as text lines (PASS/FAIL, or NOT JUDGED for latency).

    ``host`` (:func:`host_costs`) adds to each CPU line what the host alone costs.
    """
    host = host or {}
    lines = []
    for row in results:
        if row.get('confined'):
            continue
        rate = row['rate_hz']
        for name, most in GOAL_CPU_PERCENT.get(rate, {}).items():
            cpu = row['cpu_percent'][name]
            lines.append(_check(cpu <= most, f'{name} CPU {cpu:.1f} % of one core at {rate:g} '
                                             f'Hz (goal <= {most:g} %)'
                                             f'{_host_share(name, rate, host)}'))
        if rate in GOAL_NO_DROP_RATES_HZ:
            lines.append(_check(row['frames_dropped'] == 0,
                                f"{row['frames_dropped']} frames dropped at {rate:g} Hz "
                                '(goal 0)'))
        if rate == GOAL_RATE_HZ:
            text = (f"p99 latency {row['latency_p99_ms']:.2f} ms at {rate:g} Hz (goal <= "
                    f'{GOAL_P99_MS:g} ms while the host jitter p99 is <= '
                    f'{GOAL_JITTER_P99_MS:g} ms)')
            if jitter['p99_ms'] > GOAL_JITTER_P99_MS:
                lines.append(f"NOT JUDGED: {text}: host jitter p99 {jitter['p99_ms']:.2f} ms")
            else:
                lines.append(_check(row['latency_p99_ms'] <= GOAL_P99_MS, text))
    if soak is not None:
        for name in NODES:
            growth = soak['rss_growth_mb_per_h'][name]
            lines.append(_check(growth < GOAL_GROWTH_MB_PER_H,
                                f'{name} RSS growth {growth:+.2f} MB/h over a '
                                f"{soak['seconds'] / 60:.0f} min soak at {soak['rate_hz']:g} "
                                f'Hz (goal < {GOAL_GROWTH_MB_PER_H:g} MB/h)'))
    return lines


def pi_lines(row, slowdown):
    """Return what the Pi-class run says about a Raspberry Pi 4 (text lines)."""
    share = 100.0 / slowdown
    lines = [f"Pi-class run at {row['rate_hz']:g} Hz, each node pinned to one core and held "
             f'to {share:.0f} % of it (a Pi 4 core, {slowdown:g}x slower): '
             f"{row['frames_dropped']} of {row['frames_sent']} frames dropped, latency median "
             f"{row['latency_median_ms']:.2f} ms, p99 {row['latency_p99_ms']:.2f} ms"]
    for name in NODES:
        cpu = row['cpu_percent'][name]
        lines.append(f'  {name}: {cpu:.1f} % of a host core under the quota, about '
                     f'{cpu * slowdown:.0f} % of a Pi 4 core')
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
    parser.add_argument('--pi-class', action='store_true',
                        help='add a run with each node pinned to a core and held to '
                             '1/--pi-slowdown of it (root, cpu cgroup)')
    parser.add_argument('--pi-rate-hz', type=float, default=50.0,
                        help='frame rate of the Pi-class run, Hz')
    parser.add_argument('--pi-slowdown', type=float, default=3.5,
                        help="how many times slower a Pi 4 core is than this host's")
    parser.add_argument('--state', action='append', metavar='NAME=VALUE',
                        help='relative state the board simulates, SI units, repeatable '
                             f'(default: {" ".join(DEFAULT_BOARD_STATE)}); several states '
                             'off nominal make the default mixture answer with its joint '
                             'expert')
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    return parser


def main(argv=None):
    """Run the benchmark; return 0."""
    args = build_parser().parse_args(argv)
    from lateral_line_estimator.estimation.bundle import load_bundle
    from lateral_line_estimator.offline.stack import ros_environment

    bundle = load_bundle(args.models)
    board_state = tuple(args.state or DEFAULT_BOARD_STATE)
    os.environ.update({key: value for key, value in ros_environment(args.domain_id).items()
                       if key.startswith('ROS_')})
    print(f'bundle {bundle.path}: {" ".join(bundle.models)}; {psutil.cpu_count()} CPUs; '
          f'load average {os.getloadavg()[0]:.2f}; board state {" ".join(board_state)}',
          flush=True)
    jitter = timer_jitter()
    print('host timer jitter (a bare 100 Hz sleep loop, 10 s): late median '
          f"{jitter['median_ms']:.2f} ms, p99 {jitter['p99_ms']:.2f} ms, max "
          f"{jitter['max_ms']:.2f} ms", flush=True)
    host = host_costs(bundle, [rate for rate in GOAL_CPU_PERCENT if rate in args.rates])
    for rate, costs in host.items():
        print(f"host at {rate:g} Hz: estimator update {costs['back_to_back_ms']:.2f} ms back to "
              f"back, {costs['paced_ms']:.2f} ms paced at the rate (an estimate), "
              f"{costs['paced_percent']:.1f} % of a core in all; a bare pty reader "
              f"{costs['pty_reader_percent']:.1f} % of a core", flush=True)
    results, soak, pi_row = [], None, None
    with tempfile.TemporaryDirectory(prefix='lateral_line_bench_') as work_dir:
        for rate_hz in args.rates:
            print(f'{rate_hz:g} Hz for {args.seconds:g} s ...', flush=True)
            results.append(run_rate(rate_hz, args.seconds, bundle, args.domain_id,
                                    Path(work_dir) / f'rate_{rate_hz:g}',
                                    board_state=board_state))
        if args.pi_class:
            quota = CpuQuota(1.0 / args.pi_slowdown)
            reason = quota.available()
            if reason is not None:
                print(f'Pi-class run skipped: {reason}', flush=True)
            else:
                print(f'Pi-class: {args.pi_rate_hz:g} Hz for {args.seconds:g} s ...', flush=True)
                try:
                    pi_row = run_rate(args.pi_rate_hz, args.seconds, bundle,
                                      args.domain_id, Path(work_dir) / 'pi_class',
                                      confine=quota.confine, board_state=board_state)
                finally:
                    quota.close()
        if args.minutes > 0:
            print(f'soak: {args.soak_rate_hz:g} Hz for {args.minutes:g} min ...', flush=True)
            soak = run_rate(args.soak_rate_hz, 60.0 * args.minutes, bundle,
                            args.domain_id, Path(work_dir) / 'soak', soak_skip_s=60.0,
                            board_state=board_state)
    print_table(results + ([pi_row] if pi_row else []) + ([soak] if soak else []))
    if soak is not None:
        rss = soak['rss_growth_mb_per_h']
        print('soak RSS growth (linear fit after the first minute): serial_driver '
              f"{rss['serial_driver']:+.2f} MB/h, estimator {rss['estimator']:+.2f} MB/h")
    print(f'host timer jitter p99 {jitter["p99_ms"]:.2f} ms; load average at the end '
          f'{os.getloadavg()[0]:.2f}')
    for line in goal_lines(results, soak, jitter, host):
        print(line)
    if pi_row is not None:
        for line in pi_lines(pi_row, args.pi_slowdown):
            print(line)
    if args.json is not None:
        args.json.write_text(json.dumps({'host_timer_jitter': jitter, 'host_costs': host,
                                         'rates': results,
                                         'pi_class': pi_row, 'pi_slowdown': args.pi_slowdown,
                                         'soak': soak}, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
