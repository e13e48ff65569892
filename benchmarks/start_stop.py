"""
Start and stop one follower many times: every node must exit 0, quickly, every time.

    .venv/bin/python benchmarks/start_stop.py                 # 100 cycles, a few s each
    .venv/bin/python benchmarks/start_stop.py --cycles 12 --keep-logs out/start_stop

Each cycle starts a fresh follower as processes, the demo's way
(``lateral_line_estimator.offline.stack``): serial_driver and estimator with
config/params.yaml and the model bundle, then virtual_stm32 on a pseudo-terminal. Once
this process receives the estimator's ``relative_pose``, both nodes get the same signal
at once: SIGINT and SIGTERM alternate, and every third cycle the board is stopped
first and the driver's "serial port ... lost" message awaited (a pulled cable, the
reconnect loop running). A cycle is clean when both nodes exit with code 0 within 3 s
of the signal and neither log holds a Python traceback; a cycle whose children did not
start within 60 s (a loaded host) is counted apart. It prints the counts, the
slowest exit, and per failure each node's exit code and the tail of its log (standard
output and error); a node still running after 3 s is stopped by
``stop_children`` (SIGINT, SIGTERM, then SIGUSR1 for its Python stacks, then SIGKILL),
and with ``--native-stacks`` gdb first writes its threads' native stacks to the log
directory. Exit code 0 when every cycle was clean, else 1.
"""

import argparse
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid

#: Lines of a failed node's log that are printed.
TAIL_LINES = 25


def native_stacks(pid, path):
    """Write every thread's native stack of process ``pid`` to ``path`` (gdb, if present)."""
    gdb = shutil.which('gdb')
    if gdb is None:
        path.write_text('gdb not found\n')
        return
    result = subprocess.run([gdb, '-p', str(pid), '-batch', '-ex', 'thread apply all bt'],
                            capture_output=True, text=True, timeout=60)
    path.write_text(result.stdout + result.stderr)


class PoseCounter:
    """Count the ``relative_pose`` messages received (from the monitor's thread)."""

    def __init__(self):
        self._lock = threading.Lock()
        self.count = 0

    def __call__(self, namespace, receive_ns, stamp_ns):
        with self._lock:
            self.count += 1


def run_cycles(cycles, models_dir, domain_id, work_dir, native, timeout_s):
    """Run the cycles; return one dict per cycle: signal, lost port, per node exit."""
    from lateral_line_estimator.nodes.estimate_monitor import EstimateMonitor
    from lateral_line_estimator.offline.stack import (FollowerStack, signal_and_time,
                                                      start_stop_plan, TRACEBACK)

    namespace = f'/start_stop_{uuid.uuid4().hex[:8]}'
    poses = PoseCounter()
    rows = []
    with EstimateMonitor([namespace], on_pose=poses):
        for index, (signum, lose_port) in enumerate(start_stop_plan(cycles)):
            stack = FollowerStack(namespace, Path(work_dir) / f'cycle_{index:03d}', domain_id,
                                  models_dir)
            seen = poses.count
            stopped = {}

            def timed_stop(children, signum, timeout_s, stack=stack, stopped=stopped):
                stopped.update(signal_and_time(children, signum, timeout_s))
                for child in children:
                    if stopped[child.name][0] is None and native:
                        native_stacks(child.pid, stack.work_dir / f'{child.name}.gdb.txt')
                return stopped

            error = None
            try:
                stack.start_stop_cycle(
                    signum, lose_port, lambda seen=seen: poses.count > seen + 5,
                    board_options=['--seed', str(index)], timeout_s=timeout_s,
                    stop_nodes=timed_stop)
            except RuntimeError as failure:
                error = str(failure)
            nodes = {name: {'code': code, 'seconds': seconds,
                            'traceback': TRACEBACK in stack.children[name].log_text(),
                            'log': stack.children[name].log_text()}
                     for name, (code, seconds) in stopped.items()}
            clean = error is None and all(node['code'] == 0 and not node['traceback']
                                          for node in nodes.values())
            rows.append({'index': index, 'signal': signal.Signals(signum).name,
                         'lost_port': lose_port, 'clean': clean, 'error': error,
                         'nodes': nodes, 'logs': str(stack.work_dir)})
            slowest = max((node['seconds'] or timeout_s for node in nodes.values()),
                          default=float('nan'))
            outcome = ('did not start' if error else 'clean' if clean else 'FAILED')
            print(f"cycle {index + 1}/{cycles}: {rows[-1]['signal']}"
                  f"{' after port lost' if lose_port else ''}: {outcome}"
                  + ('' if error else f' (slowest exit {slowest:.2f} s)'), flush=True)
    return rows


def summary(rows):
    """
    Return the one-line count: clean stops overall, per signal, after a lost port.

    A cycle that never got to the stop (a child that did not start in time on a loaded
    host) says nothing about stopping: it is counted apart, as not started.
    """
    stopped = [row for row in rows if row['error'] is None]

    def count(selected):
        return f"{sum(row['clean'] for row in selected)}/{len(selected)}"

    exits = [node['seconds'] for row in stopped for node in row['nodes'].values()
             if node['seconds'] is not None]
    slowest = f'{max(exits):.2f} s' if exits else 'n/a'
    not_started = len(rows) - len(stopped)
    return (f'start-stop: {count(stopped)} clean '
            f"(SIGINT {count([row for row in stopped if row['signal'] == 'SIGINT'])}, "
            f"SIGTERM {count([row for row in stopped if row['signal'] == 'SIGTERM'])}, "
            f"after port lost {count([row for row in stopped if row['lost_port']])}); "
            f'slowest exit {slowest}'
            + (f'; {not_started} of {len(rows)} cycles did not start' if not_started else ''))


def failure_lines(rows, timeout_s):
    """Return the report lines of every failed cycle: exit codes and log tails."""
    lines = []
    for row in rows:
        if row['clean']:
            continue
        lines.append(f"cycle {row['index'] + 1} ({row['signal']}"
                     f"{', after port lost' if row['lost_port'] else ''}), logs in "
                     f"{row['logs']}:")
        if row['error']:
            lines.append(f"  did not start: {row['error'][:2000]}")
        for name, node in row['nodes'].items():
            code = (f"exit code {node['code']} after {node['seconds']:.2f} s"
                    if node['code'] is not None else f'still running after {timeout_s:g} s')
            lines.append(f"  {name}: {code}{', traceback' if node['traceback'] else ''}")
            if node['code'] != 0 or node['traceback']:
                tail = node['log'].splitlines()[-TAIL_LINES:]
                lines.extend(f'    | {line}' for line in tail)
    return lines


def build_parser():
    """Return the benchmark's argument parser."""
    from lateral_line_estimator.offline.stack import EXIT_TIMEOUT_S
    from lateral_line_estimator.paths import default_models_dir

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip(),
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--cycles', type=int, default=100, help='start-stop cycles')
    parser.add_argument('--timeout-s', type=float, default=EXIT_TIMEOUT_S,
                        help='seconds a node may take to exit after the signal')
    parser.add_argument('--models', type=Path, default=default_models_dir(),
                        help='model bundle the estimator loads')
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '42')),
                        help='ROS_DOMAIN_ID (discovery stays on this host)')
    parser.add_argument('--keep-logs', type=Path,
                        help="write every cycle's logs here (default: a temporary folder, "
                             'kept only when a cycle failed)')
    parser.add_argument('--native-stacks', action='store_true',
                        help='run gdb on a node that did not exit in time (native stacks)')
    return parser


def main(argv=None):
    """Run the cycles; return 0 when all were clean, else 1."""
    args = build_parser().parse_args(argv)
    from lateral_line_estimator.offline.stack import ros_environment

    os.environ.update({key: value for key, value in ros_environment(args.domain_id).items()
                       if key.startswith('ROS_')})
    work_dir = args.keep_logs or Path(tempfile.mkdtemp(prefix='lateral_line_start_stop_'))
    print(f'{args.cycles} cycles, bundle {args.models}, logs in {work_dir}; load average '
          f'{os.getloadavg()[0]:.2f}', flush=True)
    start = time.monotonic()
    rows = run_cycles(args.cycles, args.models, args.domain_id, work_dir, args.native_stacks,
                      args.timeout_s)
    for line in failure_lines(rows, args.timeout_s):
        print(line)
    print(f'{time.monotonic() - start:.0f} s; load average {os.getloadavg()[0]:.2f}')
    print(summary(rows))
    clean = all(row['clean'] for row in rows)
    if clean and args.keep_logs is None:
        shutil.rmtree(work_dir)
    return 0 if clean else 1


if __name__ == '__main__':
    sys.exit(main())
