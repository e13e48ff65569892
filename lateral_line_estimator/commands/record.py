"""
``lateral-line record``: a simulated flume session written as a rosbag2 bag.

The simulator runs a schedule, a sweep of one state through its study grid, or one held
state, and its samples take the robot's path: board frame, binary encoding, the
driver's parser, readings and stamps. The bag holds the nine ``pressure/<sensor>``
topics and ``imu/data_raw`` (sensor-data QoS), or the driver's whole-frame
``lateral_line/frame``, or both (``--input-topics``), and the ground truth
``ground_truth/relative_states`` and ``ground_truth/flow_on`` (reliable); docs/bags.md
describes it. Every session starts with still water (flow and fin stopped), marked by
``flow_on`` false, so that the estimator's tare sees still water.
"""

import json
import math
from pathlib import Path
import sys

from lateral_line_estimator.layout import SENSORS, state_from_assignments, STATE_SPECS, STATES
from lateral_line_estimator.offline.bag_recording import (DEFAULT_START_TIME_NS, MAX_DURATION_S,
                                                          record_bag, RecordSettings, truncated)
from lateral_line_estimator.offline.bagio import INPUTS, STORAGES
from lateral_line_estimator.sim import SimConfig
from lateral_line_estimator.sim.schedule import Schedule
from tqdm import tqdm

#: Flow-on seconds of a ``--state`` session when no ``--duration`` is given.
DEFAULT_STATE_DURATION_S = 30.0


def register(subparsers):
    """Add the ``record`` subcommand."""
    parser = subparsers.add_parser(
        'record', help='simulate a flume session and write it as a rosbag2 bag',
        description=__doc__.strip().split('\n\n')[1])
    parser.add_argument('--out', required=True, type=Path,
                        help='bag directory to create (must not exist)')
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--schedule', type=Path,
                        help='YAML schedule of held states (lateral_line_estimator.sim.schedule)')
    source.add_argument('--sweep', choices=STATES, metavar='NAME',
                        help='step state NAME through its whole study grid, --step-s '
                             f'each value (NAME in {STATES})')
    parser.add_argument('--state', action='append', default=[], metavar='NAME=VALUE',
                        help='held relative state in SI units (m, rad, Hz), repeatable; '
                             'the others stay nominal (with --sweep: the held others)')
    parser.add_argument('--step-s', type=float, default=10.0,
                        help='seconds per value of --sweep')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='total length in s including the lead-in (default: the '
                             f'schedule; with --state the lead-in + '
                             f'{DEFAULT_STATE_DURATION_S:g} s); a schedule is cut, or its '
                             f'last step held, to this length; at most {MAX_DURATION_S:g} s')
    parser.add_argument('--lead-in-s', type=float, default=5.0,
                        help='still water at the start with --state, s (a schedule sets '
                             'its own lead_in_s)')
    parser.add_argument('--seed', type=int, default=0, help='simulator seed')
    parser.add_argument('--rate-hz', type=float, default=50.0, help='board frame rate, Hz')
    parser.add_argument('--storage', choices=STORAGES, default=STORAGES[0],
                        help='rosbag2 storage (MCAP chunks are zstd-compressed)')
    parser.add_argument('--namespace', default='',
                        help='robot namespace of every topic (e.g. /fish2)')
    parser.add_argument('--input-topics', nargs='+', choices=INPUTS, default=['sensors'],
                        help="the frames' topics: 'sensors' (pressure/<sensor> and "
                             "imu/data_raw), 'frame' (lateral_line/frame) or both")
    parser.add_argument('--sim-config', type=Path, help='YAML overrides of SimConfig')
    parser.add_argument('--start-time-s', type=float, default=DEFAULT_START_TIME_NS * 1e-9,
                        help='stamp of the first frame, s since the Unix epoch (fixed by '
                             'default, so a bag depends on its command line only)')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.set_defaults(func=run)


def _check_seconds(name, value, high=MAX_DURATION_S):
    """Raise ``ValueError`` unless ``value`` (s) is None or a number in (0, high]."""
    if value is not None and not 0 < value <= high:
        raise ValueError(f'{name} must be a number of seconds in (0, {high:g}], got {value}')


def session_schedule(args):
    """Return the Schedule of ``--schedule``, ``--sweep`` or ``--state``, cut to length."""
    _check_seconds('--duration', args.duration)
    _check_seconds('--step-s', args.step_s)
    if not 0 <= args.lead_in_s <= MAX_DURATION_S:
        raise ValueError(f'--lead-in-s must be a number of seconds in [0, {MAX_DURATION_S:g}], '
                         f'got {args.lead_in_s}')
    if not 0 < args.rate_hz <= 1000:
        raise ValueError(f'--rate-hz must be in (0, 1000] Hz, got {args.rate_hz}')
    if args.schedule is not None:
        if args.state:
            raise ValueError('--state and --schedule exclude each other: the schedule '
                             'sets every state')
        return truncated(Schedule.from_yaml(args.schedule), args.duration)
    if not args.lead_in_s > 0:
        raise ValueError(f'--lead-in-s must be positive (the tare needs still water), got '
                         f'{args.lead_in_s}')
    if args.sweep is not None:
        if not args.step_s > 0:
            raise ValueError(f'--step-s must be positive, got {args.step_s}')
        sweep = Schedule.sweep(args.sweep, STATE_SPECS[args.sweep].grid, args.step_s,
                               lead_in_s=args.lead_in_s, base=state_from_assignments(args.state))
        return truncated(sweep, args.duration)
    duration = DEFAULT_STATE_DURATION_S if args.duration is None \
        else args.duration - args.lead_in_s
    if not duration > 0:
        raise ValueError(f'--duration {args.duration} s leaves no flow after the '
                         f'{args.lead_in_s} s lead-in')
    return Schedule.steady(state_from_assignments(args.state), duration, lead_in_s=args.lead_in_s)


def run(args):
    """Record the bag and print its summary; return the exit code."""
    if args.out.exists():
        raise ValueError(f'{args.out} exists already; a bag is never overwritten')
    if not (math.isfinite(args.start_time_s) and args.start_time_s >= 0):
        raise ValueError(f'--start-time-s must be a time >= 0, got {args.start_time_s}')
    schedule = session_schedule(args)
    if schedule.segments[0].flow_on:
        print('warning: the schedule starts with the flow on: no still water for the '
              "estimator's tare", file=sys.stderr)
    settings = RecordSettings(
        rate_hz=args.rate_hz, seed=args.seed, storage=args.storage, namespace=args.namespace,
        start_time_ns=round(args.start_time_s * 1e9), input_topics=tuple(args.input_topics),
        sim_config=SimConfig.from_yaml(args.sim_config) if args.sim_config else SimConfig())
    frames = round(schedule.duration_s * args.rate_hz)
    with tqdm(total=frames, desc='record', unit='frame', file=sys.stderr,
              disable=args.json) as bar:
        try:
            summary = record_bag(args.out, schedule, settings,
                                 progress=lambda done, total: bar.update(done - bar.n))
        except KeyboardInterrupt:
            # Still simulating: nothing was written yet.
            print(f'record: interrupted before the first frame; no bag at {args.out}',
                  file=sys.stderr)
            return 130
    if summary['frames'] and summary['withheld_readings'] == len(SENSORS) * summary['frames']:
        print(f'warning: {args.out} holds no pressure message: the driver withheld every '
              'reading (outside the MS5803-01BA range 1000-130000 Pa at this depth or '
              'distance?)', file=sys.stderr)
    if summary['interrupted']:
        print(f'record: interrupted: {args.out} is closed with the first '
              f'{summary["frames"]} frames', file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f'{summary["path"]}: {summary["frames"]} frames, {summary["duration_s"]:g} s '
              f'({summary["lead_in_s"]:g} s still-water lead-in), '
              f'{sum(summary["messages"].values())} messages, '
              f'{summary["size_bytes"] / 1e6:.2f} MB, {args.storage}')
    return 130 if summary['interrupted'] else 0
