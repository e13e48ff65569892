"""
``lateral-line dataset``: flume sessions recorded as bags, written as a dataset.

Each bag (ground truth on ``ground_truth/relative_states`` and ``ground_truth/flow_on``,
a still-water lead-in first) goes the robot's way: its frames as the estimator node gets
them, the robot's pretreatment tared on its lead-in. The flow-on frames, ``--warmup-s``
after each start, change of state or gap, become the rows of ``DIR/joint.csv`` (joint
protocol) or, with ``--protocol study``, of ``DIR/<state>.csv`` for the one state each
session sweeps (docs/datasets.md), with ``DIR/pretreatment.json``. ``lateral-line
train`` trains on either; ``lateral-line fidelity`` compares study files with the study.
"""

from pathlib import Path

from lateral_line_estimator import __version__
from lateral_line_estimator.estimation.pretreatment import PretreatmentSettings
from lateral_line_estimator.layout import IMU_COLUMNS, STATE_SPECS, STATES
from lateral_line_estimator.offline.bag_dataset import bag_rows, join_rows, swept_state
from lateral_line_estimator.offline.bagio import INPUTS
from lateral_line_estimator.offline.datasets import (JOINT_EXPERIMENT, METADATA_FILE,
                                                     write_joint, write_metadata,
                                                     write_study)

#: The ``--protocol`` choices: every state varies, or one state per session.
PROTOCOLS = (JOINT_EXPERIMENT, 'study')

#: How the HPVs of a bag's rows are formed.
HPV_DEFINITION = (
    "absolute pressure minus the per-sensor mean of the bag's first tare_samples frames "
    '(its still-water lead-in), hydrostatic compensation from the accelerometer relative '
    'to the tare posture, then the causal Gaussian smoothing: '
    'pretreatment.pretreat_recording over the frames as the estimator node gets them')


def register(subparsers):
    """Add the ``dataset`` subcommand."""
    parser = subparsers.add_parser(
        'dataset', help='write flume sessions recorded as bags as a dataset',
        description=__doc__.strip().split('\n\n')[1])
    parser.add_argument('--bag', required=True, type=Path, action='append', metavar='BAG',
                        help='a bag with ground truth (repeat for several sessions)')
    parser.add_argument('--out', required=True, type=Path, metavar='DIR',
                        help='new dataset directory for the CSVs and pretreatment.json')
    parser.add_argument('--protocol', choices=PROTOCOLS, default=JOINT_EXPERIMENT,
                        help='joint: one joint.csv of all bags; study: each bag sweeps one '
                             'state, the others nominal, into <state>.csv (default joint)')
    parser.add_argument('--warmup-s', type=float, default=4.0,
                        help='seconds left out after the flow starts, the states change or '
                             'frames were lost (default 4)')
    parser.add_argument('--rate-hz', type=float, default=PretreatmentSettings().rate_hz,
                        help="the bags' frame rate, Hz (default %(default)g)")
    parser.add_argument('--tare-samples', type=int, default=PretreatmentSettings().tare_samples,
                        help="frames of each bag's lead-in the tare averages "
                             '(default %(default)d)')
    parser.add_argument('--namespace', help="namespace of the bags' topics (default: found)")
    parser.add_argument('--input-topics', choices=INPUTS, default='frame',
                        help="the frames' topics when a bag holds both (default frame)")
    parser.add_argument('--imu', action='store_true',
                        help=f'append the IMU columns {",".join(IMU_COLUMNS)} (m/s^2, rad/s)')
    parser.add_argument('--simulated', action='store_true',
                        help="the bags come from 'lateral-line record' (the dataset says so)")
    parser.set_defaults(func=run)


def run(args):
    """Write the dataset; return the exit code."""
    if (args.out / METADATA_FILE).exists():
        raise ValueError(f'{args.out} holds a dataset already; write to another directory')
    pretreatment = PretreatmentSettings(rate_hz=args.rate_hz, tare_samples=args.tare_samples)
    files = {}
    for bag in args.bag:
        rows = bag_rows(bag, pretreatment, args.warmup_s, args.namespace, args.input_topics)
        experiment = (JOINT_EXPERIMENT if args.protocol == JOINT_EXPERIMENT
                      else swept_state(rows, bag))
        print(f'{bag}: {rows.frames} frames, {len(rows.sample)} rows in {rows.recordings} '
              f'recordings ({experiment})')
        files.setdefault(experiment, []).append(rows)
    paths = {experiment: args.out / f'{experiment}.csv' for experiment in files}
    for path in paths.values():
        if path.exists():
            raise ValueError(f'{path} exists already; write to another directory')
    args.out.mkdir(parents=True, exist_ok=True)
    written = {}
    for experiment, parts in files.items():
        rows, path = join_rows(parts), paths[experiment]
        imu = rows.imu if args.imu else None
        if experiment == JOINT_EXPERIMENT:
            write_joint(path, rows.values, rows.recording, rows.sample, rows.hpv, imu)
        else:
            write_study(path, experiment, rows.values[:, STATES.index(experiment)],
                        rows.recording, rows.sample, rows.hpv, imu)
        written[experiment] = {'file': path.name, 'rows': len(rows.sample),
                               'recordings': rows.recordings}
        print(f'{path}: {len(rows.sample)} rows, {rows.recordings} recordings')
    write_metadata(args.out, {
        'simulated': args.simulated,
        'source': f'lateral_line_estimator {__version__} lateral-line dataset from bags',
        'bags': [str(bag) for bag in args.bag],
        'rate_hz': pretreatment.rate_hz,
        'smoothing': pretreatment.smoothing.to_dict(),
        'pretreatment': pretreatment.to_dict(),
        'hpv_definition': HPV_DEFINITION,
        'hpv_unit': 'Pa',
        'tare_samples': pretreatment.tare_samples,
        'warmup_samples_dropped': round(args.warmup_s * pretreatment.rate_hz),
        'nominal': {name: spec.nominal for name, spec in STATE_SPECS.items()},
        'units': {name: spec.unit for name, spec in STATE_SPECS.items()},
        'imu_columns': list(IMU_COLUMNS) if args.imu else [],
        'experiments': written,
    })
    return 0
