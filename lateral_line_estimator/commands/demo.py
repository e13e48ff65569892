"""
``lateral-line demo``: the whole stack with no hardware, live estimates against the truth.

It starts, through their installed console scripts and ``config/params.yaml`` in a
private namespace, the ``serial_driver`` and ``estimator`` nodes, then ``virtual_stm32``
on a pseudo-terminal running a flume session (``config/demo_schedule.yaml``: still water
for the tare, then yaw and amplitude steps, about a minute). It listens to
``relative_states``, prints a line of estimates and true values about every 0.5 s, and
ends with the mean absolute error per state, reported in degrees, mm or Hz. Ctrl-C ends
it early, still with the table, and every child is stopped.
"""

import argparse
import math
import os
from pathlib import Path
import signal
import tempfile
import time
import uuid

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.decimation import whole_multiple
from lateral_line_estimator.estimation.sample_rate import RATE_TOLERANCE
from lateral_line_estimator.layout import STATE_SPECS, STATES
from lateral_line_estimator.offline.stack import (default_params_file, FollowerStack,
                                                  ros_environment)
from lateral_line_estimator.sim.schedule import Schedule

#: Seconds to wait for the nodes to come up (loading a big bundle takes a few).
STARTUP_TIMEOUT_S = 60.0
#: Decimals shown per report unit: a tenth of a degree or mm, a hundredth of a Hz.
DIGITS = {'Hz': 2, 'deg': 1, 'mm': 1}


def default_schedule_file():
    """Return the demo's schedule, next to ``params.yaml``."""
    return default_params_file().with_name('demo_schedule.yaml')


def register(subparsers):
    """Add the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        'demo', help='run board simulator -> serial_driver -> estimator, live',
        description=__doc__.split('\n\n')[1],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--duration-s', type=float,
                        help='board time to run, s, lead-in included; None: the whole '
                             'schedule (68 s); 20 is a quick run')
    parser.add_argument('--models', type=Path,
                        help="model bundle directory; None: the estimator's default, the "
                             'shipped models/')
    parser.add_argument('--rate-hz', type=float, default=50.0,
                        help="board frame rate, Hz; a whole multiple of the bundle's (50 Hz) "
                             'is averaged to it, at any other rate the estimator flags '
                             'every state WRONG_RATE')
    parser.add_argument('--schedule', type=Path, default=default_schedule_file(),
                        help='flume session YAML (lateral_line_estimator/sim/schedule.py)')
    parser.add_argument('--params-file', type=Path, default=default_params_file(),
                        help='node parameters YAML')
    parser.add_argument('--seed', type=int, default=0, help='simulator seed')
    parser.add_argument('--domain-id', type=int, default=42,
                        help='ROS_DOMAIN_ID of the demo (discovery stays on this host)')
    parser.add_argument('--print-period-s', type=float, default=0.5,
                        help='period of the live lines, s')
    parser.add_argument('--settle-s', type=float, default=2.0,
                        help='time after each schedule step left out of the MAE, s')
    parser.add_argument('--log-dir', type=Path,
                        help="keep the children's logs here (default: a temporary directory)")
    parser.set_defaults(func=run)


class Truth:
    """The schedule's true state and flow at board time ``t`` (s)."""

    def __init__(self, schedule):
        self._segments = schedule.segments
        self._ends = []
        end = 0.0
        for segment in schedule.segments:
            end += segment.duration_s
            self._ends.append(end)

    def at(self, time_s):
        """Return ``(segment, seconds since it began)`` at board time ``time_s``."""
        start = 0.0
        for segment, end in zip(self._segments, self._ends):
            if time_s < end:
                return segment, time_s - start
            start = end
        return self._segments[-1], time_s - start


class Scoreboard:
    """Collect estimates against the truth; compute MAE per state in report units."""

    def __init__(self, truth, states, settle_s):
        self.truth = truth
        self.states = states
        self.settle_s = settle_s
        self.board_start_ns = None
        self.latest = None
        self.received = 0
        self._errors = {state: [] for state in states}
        self._scored = 0

    def on_states(self, namespace, receive_ns, values, stds):
        """Monitor callback: keep the latest estimate and score it."""
        if self.board_start_ns is None:
            return
        # The estimate of a frame arrives milliseconds after the board sent it.
        time_s = (receive_ns - self.board_start_ns) * 1e-9
        segment, since_s = self.truth.at(time_s)
        self.latest = (time_s, segment, values)
        self.received += 1
        if not segment.flow_on or since_s < self.settle_s:
            return
        self._scored += 1
        for state in self.states:
            if math.isfinite(values[state]):
                self._errors[state].append(abs(values[state] - getattr(segment.state, state)))

    def header(self):
        """Return the line that explains the live lines: states and their units."""
        units = ', '.join(f'{state} {STATE_SPECS[state].report_unit}' for state in self.states)
        return f'board time, then per state estimate(truth) in {units}; --- = not valid'

    def line(self):
        """Return the live line of the latest estimate, or a waiting note."""
        if self.latest is None:
            return 'waiting for estimates ...'
        time_s, segment, values = self.latest
        parts = [f'{time_s:6.1f} s']
        for state in self.states:
            spec = STATE_SPECS[state]
            digits = DIGITS.get(spec.report_unit, 1)
            true = spec.to_report(getattr(segment.state, state))
            estimate = values[state]
            shown = f'{spec.to_report(estimate):+.{digits}f}' if math.isfinite(estimate) \
                else '---'
            parts.append(f'{state} {shown:>6}({true:+.{digits}f})')
        if not segment.flow_on:
            parts.append('still water: tare')
        return '  '.join(parts)

    def table(self):
        """Return the mean absolute errors per state (report units) as a text table."""
        rows = [f'MAE over {self._scored} estimates with the flow on, leaving out '
                f'{self.settle_s:g} s after each step (simulated flume):',
                f"{'state':<7}{'unit':<6}{'MAE':>9}{'valid':>9}"]
        for state in self.states:
            spec = STATE_SPECS[state]
            errors = self._errors[state]
            mae = f'{spec.to_report(sum(errors) / len(errors)):9.3f}' if errors else \
                f"{'n/a':>9}"
            valid = 100.0 * len(errors) / self._scored if self._scored else 0.0
            rows.append(f'{state:<7}{spec.report_unit:<6}{mae}{valid:8.0f}%')
        return '\n'.join(rows)


def _wait_for_nodes(stack, monitor, namespace):
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not monitor.connected(namespace):
        failed = stack.failed()
        if failed:
            name, log = next(iter(failed.items()))
            raise RuntimeError(f'{name} exited while starting:\n{log}')
        if time.monotonic() > deadline:
            raise RuntimeError(f'the estimator did not come up in {STARTUP_TIMEOUT_S:g} s')
        time.sleep(0.05)


#: Longest demo run, s of board time (a demo is watched; the schedule lasts 68 s).
MAX_DURATION_S = 3600.0
#: ROS_DOMAIN_ID values that map to valid DDS ports on Linux.
DOMAIN_ID_RANGE = (0, 232)


def check_arguments(args):
    """Raise ``ValueError`` naming the first option out of its range."""
    checks = (
        ('--duration-s', args.duration_s, 0.0, MAX_DURATION_S, args.duration_s is None),
        ('--rate-hz', args.rate_hz, 0.0, 1000.0, False),
        ('--print-period-s', args.print_period_s, 0.0, 60.0, False),
    )
    for name, value, low, high, absent in checks:
        if not (absent or low < value <= high):
            raise ValueError(f'{name} must be in ({low:g}, {high:g}], got {value}')
    if not 0.0 <= args.settle_s <= MAX_DURATION_S:
        raise ValueError(f'--settle-s must be in [0, {MAX_DURATION_S:g}], got {args.settle_s}')
    if not DOMAIN_ID_RANGE[0] <= args.domain_id <= DOMAIN_ID_RANGE[1]:
        raise ValueError(f'--domain-id must be in {DOMAIN_ID_RANGE[0]}..{DOMAIN_ID_RANGE[1]}, '
                         f'got {args.domain_id}')


def run(args):
    """Run the demo; return 0, or 1 if a child failed."""
    check_arguments(args)
    # Imported here: rclpy loads only for the demo, not for every lateral-line command.
    from lateral_line_estimator.nodes.estimate_monitor import EstimateMonitor
    from lateral_line_estimator.paths import default_models_dir

    bundle = load_bundle(args.models or default_models_dir())
    schedule = Schedule.from_yaml(args.schedule)
    duration_s = schedule.duration_s if args.duration_s is None else args.duration_s
    states = [state for state in STATES if state in bundle.models]
    multiple = whole_multiple(args.rate_hz / bundle.pretreatment.rate_hz)
    if multiple > 1:
        print(f'the bundle was trained at {bundle.pretreatment.rate_hz:g} Hz: the estimator '
              f'averages every {multiple} frames into one sample', flush=True)
    elif args.rate_hz != bundle.pretreatment.rate_hz:
        print(f'warning: the bundle was trained at {bundle.pretreatment.rate_hz:g} Hz; at '
              f'{args.rate_hz:g} Hz its smoothing and windows mean other things, and the '
              'estimator flags every state WRONG_RATE when the rates differ by more than '
              f'{100 * RATE_TOLERANCE:g} % (a whole multiple is averaged to it)', flush=True)
    scoreboard = Scoreboard(Truth(schedule), states, args.settle_s)
    namespace = f'/demo_{uuid.uuid4().hex[:8]}'
    # The monitor below joins the same local domain as the children.
    os.environ.update({key: value for key, value in ros_environment(args.domain_id).items()
                       if key.startswith('ROS_')})
    # Ctrl-C and SIGTERM both end the demo through its clean-up, even when the shell
    # started it with SIGINT ignored (a background job).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    with tempfile.TemporaryDirectory(prefix='lateral_line_demo_') as temporary:
        work_dir = args.log_dir or Path(temporary)
        print(f'bundle {bundle.path} ({"simulated" if bundle.simulated else "recorded"} '
              f'training data), states {" ".join(states)}; namespace {namespace}, '
              f'ROS_DOMAIN_ID {args.domain_id}; logs in {work_dir}', flush=True)
        stack = FollowerStack(namespace, work_dir, args.domain_id, bundle.path,
                              params_file=args.params_file)
        monitor = EstimateMonitor([namespace], on_states=scoreboard.on_states)
        status = 0
        try:
            stack.start_nodes()
            _wait_for_nodes(stack, monitor, namespace)
            board = stack.start_board(['--schedule', str(args.schedule),
                                       '--rate-hz', str(args.rate_hz), '--seed', str(args.seed),
                                       '--duration', str(duration_s)])
            scoreboard.board_start_ns = time.time_ns()
            print(f'virtual_stm32 on {board.log_text().split()[0]}, {duration_s:g} s at '
                  f'{args.rate_hz:g} Hz (Ctrl-C ends early)\n{scoreboard.header()}', flush=True)
            while board.running():
                time.sleep(args.print_period_s)
                print(scoreboard.line(), flush=True)
                failed = {name: log for name, log in stack.failed().items() if name != 'board'}
                if failed:
                    for name, log in failed.items():
                        print(f'{name} exited:\n{log}')
                    status = 1
                    break
        except KeyboardInterrupt:
            print('\ninterrupted', flush=True)
        except RuntimeError as error:
            print(f'demo: {error}', flush=True)
            status = 1
        finally:
            # A second Ctrl-C must not leave children behind.
            for signum in (signal.SIGINT, signal.SIGTERM):
                signal.signal(signum, signal.SIG_IGN)
            codes = stack.stop()
            monitor.close()
        print(scoreboard.table())
        unclean = {name: code for name, code in codes.items() if code not in (0, None)}
        exits = ', '.join(f'{name} exit {code}' for name, code in codes.items())
        print(f'children stopped: {exits}')
        if unclean and status == 0:
            status = 1
    return status
