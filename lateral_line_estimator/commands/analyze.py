"""
``lateral-line analyze``: the study's sensor analysis of dataset CSVs, with a report.

Reads ``DATA/<state>.csv`` study experiment files and ``DATA/joint.csv`` (the joint
protocol) as written by ``lateral-line simulate`` or converted from one's own flume
recordings, and writes ``REPORT/analysis.json``, ``REPORT/report.md`` and PNG figures.
docs/analysis.md explains every number.
"""

from datetime import datetime, timezone
import os
from pathlib import Path
import time

from lateral_line_estimator import __version__
from lateral_line_estimator.analysis import (AnalysisSettings, experiments_from_dataset,
                                             main_table, METHODS, run_analysis, SweepSettings,
                                             write_report)
from lateral_line_estimator.estimation.features import FEATURE_SETS
from lateral_line_estimator.layout import STATE_SPECS, STATES
from lateral_line_estimator.offline.cluster import connect, parse_scheduler
from lateral_line_estimator.offline.datasets import read_dataset
import psutil
import sklearn

JOINT = 'joint'

#: ``--quick`` settings: a smoke run in seconds, numbers not meant to be read.
QUICK = {'trees': 10, 'final_trees': 20, 'svr_max_samples': 500}


def register(subparsers):
    """Add the ``analyze`` subcommand."""
    parser = subparsers.add_parser(
        'analyze', help="the study's sensor analysis and report of dataset CSVs",
        description='C1/C2 sensitivity and rankings, the M = 1..9 sweep of RF, SVR, BPNN '
                    'and REG (in-sample and grouped CV by recording), M_r, OOB permutation '
                    'importance, OOB error against trees and the 80/20 validation, written '
                    'to REPORT/analysis.json, REPORT/report.md and PNG figures.')
    parser.add_argument('--data', required=True, type=Path,
                        help='dataset directory (<state>.csv, joint.csv, pretreatment.json)')
    parser.add_argument('--out', required=True, type=Path, help='report directory to write')
    parser.add_argument('--experiments', nargs='+', choices=(*STATES, JOINT),
                        help='experiments to analyse (default: every file present)')
    parser.add_argument('--n-jobs', type=int, default=1,
                        help='parallel worker processes (-1: all cores; default 1)')
    parser.add_argument('--scheduler', metavar='ADDRESS|local[:N]',
                        help='run the fits on a Dask cluster: a running scheduler '
                             "(tcp://HOST:8786) or 'local:N' for N worker processes on this "
                             'host (needs the distributed extra; overrides --n-jobs; same '
                             'results)')
    parser.add_argument('--trees', type=int, default=SweepSettings.n_trees,
                        help='trees per forest in the M sweep (default %(default)s)')
    parser.add_argument('--final-trees', type=int, default=AnalysisSettings.final_trees,
                        help='trees of the importance, OOB-curve and validation forests '
                             "(default %(default)s, the study's)")
    parser.add_argument('--svr-max-samples', type=int, default=SweepSettings.svr_max_samples,
                        help='largest SVR training subsample (default %(default)s)')
    parser.add_argument('--folds', type=int, default=SweepSettings.n_splits,
                        help='grouped cross-validation folds (default %(default)s)')
    parser.add_argument('--methods', nargs='+', choices=METHODS, default=list(METHODS),
                        help='methods to sweep (RF is always needed; default all)')
    parser.add_argument('--features', '--feature-sets', nargs='+', dest='features',
                        choices=(*FEATURE_SETS, 'all'), default=['sample'],
                        help="feature sets analysed side by side, 'all' for every one "
                             "(default 'sample': the study's method)")
    parser.add_argument('--seed', type=int, default=SweepSettings.seed,
                        help='seed of every random choice (default %(default)s)')
    parser.add_argument('--quick', action='store_true',
                        help=f'smoke run: {QUICK} (overrides those options)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')
    parser.set_defaults(func=run)


def dataset_files(data_dir, experiments=None):
    """Return ``{experiment: csv path}`` of the requested (default: present) files."""
    names = experiments or [name for name in (*STATES, JOINT)
                            if (data_dir / f'{name}.csv').is_file()]
    files = {name: data_dir / f'{name}.csv' for name in names}
    missing = [str(path) for path in files.values() if not path.is_file()]
    if missing:
        raise ValueError(f'dataset file(s) not found: {", ".join(missing)}')
    if not files:
        raise ValueError(f'no dataset CSV ({", ".join(STATES)}, {JOINT}) in {data_dir}')
    return files


def cpu_seconds():
    """
    Return the CPU time (s) of this process and all its workers so far.

    joblib keeps its worker processes alive for reuse, so the live children are asked
    directly (psutil) and the reaped ones come from ``os.times``. Unlike the wall time
    this does not depend on what else runs on the machine.
    """
    processes = [psutil.Process()]
    processes += processes[0].children(recursive=True)
    live = 0.0
    for process in processes:
        try:
            times = process.cpu_times()
        except psutil.NoSuchProcess:
            continue
        live += times.user + times.system
    reaped = os.times()
    return live + reaped.children_user + reaped.children_system


def settings_from(args):
    """Return the AnalysisSettings the arguments ask for."""
    if 'RF' not in args.methods:
        raise ValueError('--methods must include RF: M_r, importance and validation use it')
    options = {'trees': args.trees, 'final_trees': args.final_trees,
               'svr_max_samples': args.svr_max_samples}
    if args.quick:
        options.update(QUICK)
    sweep = SweepSettings(n_trees=options['trees'], n_splits=args.folds,
                          svr_max_samples=options['svr_max_samples'], seed=args.seed,
                          methods=tuple(args.methods))
    return AnalysisSettings(sweep=sweep, final_trees=options['final_trees'],
                            feature_sets=FEATURE_SETS if 'all' in args.features
                            else tuple(dict.fromkeys(args.features)))


def run(args):
    """Analyse the datasets and write the report; return 0."""
    started = time.monotonic()
    settings = settings_from(args)
    scheduler = parse_scheduler(args.scheduler) if args.scheduler else None
    files = dataset_files(args.data, args.experiments)
    experiments, metadata = [], {}
    for name, path in files.items():
        dataset = read_dataset(path)
        metadata = dataset.metadata or metadata
        experiments += experiments_from_dataset(dataset, source=path.name)
    with connect(scheduler) as cluster:
        result = run_analysis(experiments, settings, n_jobs=args.n_jobs,
                              progress=not args.no_progress, cluster=cluster)
        workers = {'n_jobs': args.n_jobs} if cluster is None else {
            'scheduler': scheduler.describe(), 'n_jobs': cluster.n_threads}
    header = {
        'package_version': __version__, 'sklearn_version': sklearn.__version__,
        'created_utc': datetime.now(timezone.utc).isoformat(timespec='seconds'),
        **workers, 'wall_time_s': time.monotonic() - started,
        'cpu_time_s': cpu_seconds(), 'load_average_1min': os.getloadavg()[0],
        'data': {'dir': str(args.data), 'files': sorted(path.name for path in files.values()),
                 'simulated': bool(metadata.get('simulated', False)),
                 'pretreatment': metadata},
    }
    write_report(result, args.out, header)
    print(f'wrote {args.out / "analysis.json"}, {args.out / "report.md"} and figures '
          f'in {time.monotonic() - started:.0f} s')
    for feature_set in settings.feature_sets:
        if len(settings.feature_sets) > 1:
            print(f'feature set {feature_set}:')
        for name, row in main_table(result.summary, feature_set).items():
            spec = STATE_SPECS[row['state']]
            scale, unit = spec.report_scale, spec.report_unit
            print(f'{name:>12}: {row["criterion"]} M_r={row["m_r"]}  R^2 in-sample '
                  f'{row["r2_in_sample"]:.3f} grouped CV {row["r2_grouped_cv"]:.3f}  MAE '
                  f'in-sample {row["mae_in_sample"] * scale:.3g} {unit} grouped CV '
                  f'{row["mae_grouped_cv"] * scale:.3g} {unit}')
    return 0
