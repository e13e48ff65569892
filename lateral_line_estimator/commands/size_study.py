"""
``lateral-line size-study``: forest size against accuracy, the limits of the shipped bundle.

For each state, tree counts and per-tree size limits (leaves, depth): grouped-CV R^2
and the bundle size in MB (``offline.size_study``). Each state's features as a bundle
has them (``--models``), or ``--feature-set`` on the sensors of ``--analysis`` /
``--sensors``; writes ``size_study.json``, ``size_study.md`` and ``size_study.png``.
"""

import argparse
import json
from pathlib import Path

from lateral_line_estimator.analysis.selection import sensor_selection
from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.features import FEATURE_SETS, FeatureSpec
from lateral_line_estimator.layout import STATES
from lateral_line_estimator.offline.cluster import connect, parse_scheduler
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.size_study import (choose_limits, plot_curves, size_curve,
                                                       SIZE_LIMITS, TREE_COUNTS,
                                                       write_markdown)
from lateral_line_estimator.offline.training import ForestSettings, state_file, training_rows


def _size_limit(text):
    """Parse LEAVES:DEPTH (each a number or None) into a (leaves, depth) pair."""
    parts = text.split(':')
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f'expected LEAVES:DEPTH such as 512:12, got {text!r}')
    return tuple(None if part in ('None', 'none', '') else int(part) for part in parts)


def study_specs(args):
    """
    Return ``{state: (FeatureSpec, ForestSettings)}`` to measure.

    With ``--models``, each state's features and forest algorithm as the bundle has
    them; otherwise ``--feature-set`` on the sensors of ``--analysis`` / ``--sensors``,
    with the study's random forest.
    """
    if args.models is not None:
        bundle = load_bundle(args.models, states=args.states, mixture=False)
        specs = {}
        for state in args.states:
            model = bundle.models[state]
            hyper = model.hyperparameters
            specs[state] = (model.features, ForestSettings(
                algorithm=hyper.get('algorithm', 'random_forest'),
                max_features=hyper.get('max_features')))
        return specs
    chosen = sensor_selection(args.analysis, args.sensors,
                              {state: (args.feature_set,) for state in args.states})
    return {state: (FeatureSpec(args.feature_set, chosen[state, args.feature_set][0],
                                args.window_s), ForestSettings()) for state in args.states}


def register(subparsers):
    """Add the ``size-study`` subcommand."""
    parser = subparsers.add_parser(
        'size-study', help='forest size against grouped-CV accuracy, per state',
        description=__doc__.strip().splitlines()[1])
    parser.add_argument('--data', required=True, type=Path, help='dataset directory')
    parser.add_argument('--out', required=True, type=Path, help='directory for the results')
    parser.add_argument('--states', nargs='+', default=list(STATES), choices=STATES)
    parser.add_argument('--models', type=Path,
                        help='bundle whose per-state feature specs are measured (else '
                             '--feature-set with --analysis or --sensors)')
    parser.add_argument('--analysis', type=Path, help='analysis.json for the M_r sensors')
    parser.add_argument('--sensors', action='append', default=[], metavar='STATE=S1,S2')
    parser.add_argument('--feature-set', default='sample', choices=FEATURE_SETS)
    parser.add_argument('--window-s', type=float, default=None)
    parser.add_argument('--trees', nargs='+', type=int, default=list(TREE_COUNTS))
    parser.add_argument('--limits', nargs='+', type=_size_limit,
                        default=list(SIZE_LIMITS), metavar='LEAVES:DEPTH',
                        help='size limits per tree, e.g. 512:12 or None:None (unlimited, '
                             'the reference)')
    parser.add_argument('--cv-splits', type=int, default=5)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--n-jobs', type=int, default=1,
                        help="parallel jobs (joblib): each state's chunks of trees and folds")
    parser.add_argument('--scheduler', metavar='ADDRESS|local[:N]',
                        help='fit on a Dask cluster: a running scheduler (tcp://HOST:8786) '
                             "or 'local:N' for N worker processes on this host (needs the "
                             'distributed extra; overrides --n-jobs; the same results)')
    parser.set_defaults(func=run)


def run(args):
    """Run the size study on the states of a dataset directory."""
    specs = study_specs(args)
    scheduler = parse_scheduler(args.scheduler) if args.scheduler else None
    args.out.mkdir(parents=True, exist_ok=True)
    curves = {}
    with connect(scheduler) as cluster:
        for state, (spec, forest) in specs.items():
            dataset = read_dataset(state_file(args.data, state))
            features, values, folds = training_rows(dataset, state, spec, args.cv_splits)
            curves[state] = size_curve(features, values, folds, spec, tuple(args.trees),
                                       tuple(args.limits), args.seed, True, args.n_jobs,
                                       forest, cluster, f'size study {state}')
    result = {'specs': {state: dict(spec.to_dict(), algorithm=forest.algorithm,
                                    max_features=forest.max_features)
                        for state, (spec, forest) in specs.items()},
              'cv_splits': args.cv_splits, 'seed': args.seed, 'curves': curves,
              'choice': choose_limits(curves)}
    (args.out / 'size_study.json').write_text(json.dumps(result, indent=2) + '\n')
    plot_curves(curves, args.out / 'size_study.png')
    write_markdown(result, args.out / 'size_study.md')
    print(json.dumps(result['choice']))
    return 0
