"""
``lateral-line simulate``: write the study's datasets from the flume simulator.

``--experiment all`` writes the seven study files (``DIR/<state>.csv``), ``joint`` the
joint-protocol file (with ``--joint-stepped`` also recordings whose states step once, with
``--joint-with-study`` also the study's recordings), with
``DIR/pretreatment.json`` recording how the HPVs were formed.
"""

import json
from pathlib import Path

from lateral_line_estimator import __version__
from lateral_line_estimator.layout import IMU_COLUMNS, STATE_SPECS, STATES
from lateral_line_estimator.offline.datasets import (JOINT_EXPERIMENT, read_metadata, write_joint,
                                                     write_metadata, write_study)
from lateral_line_estimator.sim.config import SimConfig
from lateral_line_estimator.sim.study import (experiment_jobs, joint_jobs, simulate_table,
                                              stepped_joint_jobs, study_as_joint_jobs,
                                              StudyProtocol)
from tqdm import tqdm

HPV_DEFINITION = (
    'absolute pressure minus the per-sensor mean of the still-water lead-in at the same '
    'posture (pretreatment.tare_reference), hydrostatic compensation from the '
    'accelerometer relative to the tare posture, then the causal Gaussian smoothing '
    '(pretreatment.smooth_causal): pretreatment.pretreat_recording, the path of the robot')


def register(subparsers):
    """Add the ``simulate`` subcommand."""
    parser = subparsers.add_parser(
        'simulate', help='write the study datasets from the flume simulator',
        description='Simulate the flume study and write dataset CSVs (docs/datasets.md): '
                    'one file per experiment (each state swept over its grid, the others at '
                    'their nominal values) or the joint file (all states drawn at random). '
                    'Every recording is still water for the tare, then the flow; the HPVs '
                    'are formed by the pretreatment the robot runs.')
    parser.add_argument('--experiment', required=True, choices=[*STATES, 'all', JOINT_EXPERIMENT],
                        help='state to sweep, "all" for the seven study files, or "joint"')
    parser.add_argument('--out', required=True, type=Path, metavar='DIR',
                        help='output directory (created if missing)')
    parser.add_argument('--seed', type=int, default=0,
                        help='master seed; each recording derives its own (default 0)')
    parser.add_argument('--recordings', type=int, default=5,
                        help='recordings per grid value (default 5)')
    parser.add_argument('--samples', type=int, default=250,
                        help='samples kept per recording after the warm-up (default 250)')
    parser.add_argument('--rate-hz', type=float, default=50.0,
                        help='sampling rate in Hz (default 50)')
    parser.add_argument('--lead-in-s', type=float, default=5.0,
                        help='still water before the flow starts, in s: the tare (default 5)')
    parser.add_argument('--warmup-s', type=float, default=4.0,
                        help='flow-on time dropped before samples are kept, in s; covers the '
                             'smoothing window and the wake reaching past the body (default 4)')
    parser.add_argument('--joint-recordings', type=int, default=200,
                        help='recordings of the joint file, each a random draw of all seven '
                             'states inside their grid ranges (default 200)')
    parser.add_argument('--joint-states', type=int, default=len(STATES), metavar='K',
                        help='states each joint recording draws (chosen at random per '
                             'recording; the others nominal); default all seven')
    parser.add_argument('--joint-stepped', type=int, default=0, metavar='N',
                        help='add N recordings to the joint file whose states step once, '
                             'from one draw to another, at a random kept sample: the windows '
                             'after a change of formation (default 0)')
    parser.add_argument('--joint-with-study', action='store_true',
                        help="add the study experiments' recordings (--recordings per grid "
                             'value, the other states nominal) to the joint file, all seven '
                             'values per row: for a bundle that knows both settings')
    parser.add_argument('--config', type=Path, metavar='YAML',
                        help='simulator constants to override (config/simulator.yaml lists '
                             'them, SI units)')
    parser.add_argument('--imu', action='store_true',
                        help=f'append the IMU columns {",".join(IMU_COLUMNS)} (m/s^2, rad/s)')
    parser.set_defaults(func=run)


def _metadata(protocol, config, imu):
    return {
        'simulated': True,
        'source': f'lateral_line_estimator {__version__} flume simulator (docs/simulator.md)',
        'rate_hz': protocol.rate_hz,
        'smoothing': protocol.smoothing.to_dict(),
        'pretreatment': protocol.pretreatment.to_dict(),
        'hpv_definition': HPV_DEFINITION,
        'hpv_unit': 'Pa',
        'lead_in_s': protocol.lead_in_s,
        'tare_samples': protocol.tare_samples,
        'warmup_samples_dropped': protocol.warmup_samples,
        'samples_per_recording': protocol.samples,
        'recordings_per_value': protocol.recordings,
        'seed': protocol.seed,
        'nominal': {name: spec.nominal for name, spec in STATE_SPECS.items()},
        'units': {name: spec.unit for name, spec in STATE_SPECS.items()},
        'imu_columns': list(IMU_COLUMNS) if imu else [],
        'simulator': config.to_dict(),
    }


def _merge_metadata(directory, metadata, files):
    """Return the metadata with ``files`` added to what the directory already describes."""
    existing = read_metadata(directory)
    merged = dict(metadata, experiments={})
    if existing:
        other = {key: value for key, value in existing.items() if key != 'experiments'}
        stored = json.loads(json.dumps(metadata))  # as it reads back: tuples become lists
        if other != stored:
            changed = sorted(key for key in set(other) | set(stored)
                             if other.get(key) != stored.get(key))
            raise ValueError(f'{directory}/pretreatment.json describes other settings '
                             f'({", ".join(changed)}); write to another directory')
        merged['experiments'] = dict(existing.get('experiments', {}))
    merged['experiments'].update(files)
    return merged


def run(args):
    """Simulate and write the requested files; return the exit code."""
    protocol = StudyProtocol(rate_hz=args.rate_hz, recordings=args.recordings,
                             samples=args.samples, lead_in_s=args.lead_in_s,
                             warmup_s=args.warmup_s, seed=args.seed)
    config = SimConfig.from_yaml(args.config) if args.config else SimConfig()
    if args.experiment == JOINT_EXPERIMENT:
        if args.joint_recordings < 1:
            raise ValueError(f'--joint-recordings must be at least 1, got {args.joint_recordings}')
        if args.joint_stepped < 0:
            raise ValueError(f'--joint-stepped must be 0 or more, got {args.joint_stepped}')
        plan = {JOINT_EXPERIMENT: joint_jobs(args.joint_recordings, protocol,
                                             args.joint_states)
                + stepped_joint_jobs(args.joint_stepped, protocol, args.joint_states)
                + (study_as_joint_jobs(protocol) if args.joint_with_study else [])}
    elif args.joint_with_study or args.joint_stepped:
        raise ValueError('--joint-with-study and --joint-stepped add to the joint file: use '
                         f'them with --experiment {JOINT_EXPERIMENT}')
    else:
        names = STATES if args.experiment == 'all' else (args.experiment,)
        plan = {name: experiment_jobs(name, protocol) for name in names}
    args.out.mkdir(parents=True, exist_ok=True)
    metadata = _merge_metadata(args.out, _metadata(protocol, config, args.imu), {})
    files = {}
    with tqdm(total=sum(len(jobs) for jobs in plan.values()), unit='recording',
              desc='simulate', disable=None) as bar:
        for name, jobs in plan.items():
            table = simulate_table(jobs, protocol, config, progress=bar.update)
            path = args.out / f'{name}.csv'
            imu = table.imu if args.imu else None
            if name == JOINT_EXPERIMENT:
                write_joint(path, table.values, table.recording, table.sample, table.hpv, imu)
            else:
                write_study(path, name, table.values, table.recording, table.sample,
                            table.hpv, imu)
            files[name] = {'file': path.name, 'rows': len(table.sample),
                           'recordings': len(jobs)}
            if name == JOINT_EXPERIMENT:
                files[name]['stepped_recordings'] = args.joint_stepped
                files[name]['study_recordings'] = (len(jobs) - args.joint_recordings
                                                   - args.joint_stepped)
                files[name]['drawn_states'] = args.joint_states
            tqdm.write(f'{path}: {len(table.sample)} rows, {len(jobs)} recordings')
    metadata['experiments'].update(files)
    write_metadata(args.out, metadata)
    return 0
