"""
``lateral-line train``: one random forest per state on its ranked sensors, as a bundle.

Each state's model is trained on ``DATA/<state>.csv`` (or with ``--protocol joint`` on
``DATA/joint.csv``, where all states vary at once) on the state's M_r sensors, taken
from the analysis (``--analysis REPORT/analysis.json``) or given (``--sensors``), and
the bundle (manifest.json + <state>.npz) is written to ``--out``. With several
candidates (``--features all`` or a list, several ``--window-s``) each state is trained
on every one and the simplest within ``training.CHOICE_TOLERANCE_R2`` of the best
grouped-CV R^2 is shipped; the manifest records all candidates' figures.
"""

from pathlib import Path

from lateral_line_estimator.analysis.selection import sensor_selection
from lateral_line_estimator.estimation.features import DEFAULT_WINDOW_S, FEATURE_SETS, FeatureSpec
from lateral_line_estimator.layout import STATES
from lateral_line_estimator.offline.bundle_writer import check_destination, write_bundle
from lateral_line_estimator.offline.cluster import connect, parse_scheduler
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.samples import metadata_path, pretreatment_of
from lateral_line_estimator.offline.training import (ALGORITHMS, best_state_model, dataset_info,
                                                     ForestSettings, state_file)
import numpy as np
from tqdm import tqdm


#: ``--features`` value that makes training try every feature set.
ALL_FEATURE_SETS = 'all'


def _candidates(text):
    """Return the feature sets a SET value names: one, a comma list, or ``all``."""
    if text == ALL_FEATURE_SETS:
        return FEATURE_SETS
    sets = tuple(dict.fromkeys(part.strip() for part in text.split(',')))
    unknown = [name for name in sets if name not in FEATURE_SETS]
    if unknown:
        raise ValueError(f'--features: unknown feature set(s) {unknown}; known: '
                         f'{list(FEATURE_SETS)} or {ALL_FEATURE_SETS}')
    return sets


def feature_sets_of(texts, states):
    """
    Return ``{state: candidate feature sets}`` from ``--features`` values.

    Each value is SETS or STATE=SETS, SETS one feature set, a comma-separated list of
    them or ``all`` (every one); later values win.
    """
    chosen = dict.fromkeys(states, ('sample',))
    for text in texts:
        state, separator, sets = text.partition('=')
        if not separator:
            chosen = dict.fromkeys(states, _candidates(text))
        elif state not in STATES:
            raise ValueError(f'--features takes SETS or STATE=SETS with STATE in {STATES}, '
                             f'got {text!r}')
        elif state in chosen:
            chosen[state] = _candidates(sets)
    return chosen


def windows_of(texts, states):
    """Return ``{state: candidate window lengths in s}`` from ``--window-s`` values."""
    chosen = dict.fromkeys(states, (DEFAULT_WINDOW_S,))
    for text in texts:
        state, separator, seconds = text.rpartition('=')
        try:
            windows = tuple(sorted({float(part) for part in seconds.split(',')}))
        except ValueError:
            raise ValueError(f'--window-s takes SECONDS[,...] or STATE=SECONDS[,...], '
                             f'got {text!r}') from None
        if not separator:
            chosen = dict.fromkeys(states, windows)
        elif state not in STATES:
            raise ValueError(f'--window-s: unknown state {state!r}; known: {STATES}')
        elif state in chosen:
            chosen[state] = windows
    return chosen


def _max_features(text):
    return None if text == 'third' else float(text)


def _optional_int(text):
    return None if text.lower() in ('none', 'unlimited') else int(text)


def register(subparsers):
    """Add the ``train`` subcommand."""
    parser = subparsers.add_parser(
        'train', help='train one random forest per state and write a model bundle',
        description=__doc__.strip().splitlines()[1])
    parser.add_argument('--data', required=True, type=Path,
                        help='dataset directory (<state>.csv files, pretreatment.json)')
    parser.add_argument('--out', required=True, type=Path,
                        help='bundle directory to write; refused if it exists and is not '
                             'empty, unless --force')
    parser.add_argument('--force', action='store_true',
                        help='replace a non-empty --out whole (its other states are lost)')
    parser.add_argument('--states', nargs='+', choices=STATES, default=list(STATES),
                        metavar='STATE', help=f'states to train (default: all of {STATES})')
    parser.add_argument('--protocol', choices=('study', 'joint'), default='study',
                        help='train each state on its experiment file <state>.csv (study, '
                             'the others nominal) or every state on joint.csv (all vary at '
                             'once; default: %(default)s)')
    parser.add_argument('--analysis', type=Path,
                        help='analysis.json of `lateral-line analyze`: the M_r sensors of '
                             'each state in rank order')
    parser.add_argument('--sensors', action='append', default=[],
                        metavar='STATE[:SET]=S1,S2,...|all',
                        help='sensors of one state in rank order, STATE=all for the nine, '
                             'or "all" for the nine in every state; STATE:SET=... gives them '
                             'for one candidate feature set only (overrides --analysis; '
                             'repeatable, later ones win)')
    parser.add_argument('--features', '--feature-set', action='append', default=[],
                        dest='features', metavar='SETS|STATE=SETS',
                        help=f'feature set {FEATURE_SETS} of every state, or of one state; '
                             f'several (comma-separated, or "{ALL_FEATURE_SETS}") train each '
                             f'and keep the first in the order {FEATURE_SETS} within 0.001 of '
                             'the best grouped-CV R^2; '
                             'repeatable, later ones win (default: sample, as in the study)')
    parser.add_argument('--window-s', action='append', default=[],
                        metavar='SECONDS[,...]|STATE=SECONDS[,...]',
                        help='window of the window feature sets, s, of every state or of '
                             'one; several (comma-separated) are candidates like several '
                             'feature sets; repeatable, later ones win (default: '
                             f'{DEFAULT_WINDOW_S})')
    parser.add_argument('--forest', choices=ALGORITHMS, default='random_forest',
                        help="forest algorithm: the study's random forest, or extremely "
                             'randomised trees (default: %(default)s)')
    parser.add_argument('--max-features', type=_max_features, default=None,
                        metavar='FRACTION|third',
                        help='features each split chooses among: a fraction of the k '
                             "features, or 'third' for the study's max(1, floor(k/3)) "
                             '(default: third)')
    parser.add_argument('--n-estimators', type=int, default=ForestSettings.n_estimators,
                        help='trees per forest (default: %(default)s)')
    parser.add_argument('--max-leaf-nodes', type=_optional_int, default=None,
                        help='leaf limit per tree, or "none" (default: none)')
    parser.add_argument('--max-depth', type=_optional_int, default=None,
                        help='depth limit per tree (edges root to leaf), or "none"; the '
                             "estimator's cost grows with the deepest tree (default: none)")
    parser.add_argument('--min-samples-leaf', type=int, default=1,
                        help='minimum samples per leaf (default: %(default)s)')
    parser.add_argument('--cv-splits', type=int, default=5,
                        help='folds of the grouped (by recording) cross-validation, '
                             '0 to skip (default: %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='random seed of the forests')
    parser.add_argument('--n-jobs', type=int, default=1,
                        help="parallel jobs (joblib): each state's candidates and folds")
    parser.add_argument('--scheduler', metavar='ADDRESS|local[:N]',
                        help='fit on a Dask cluster: a running scheduler (tcp://HOST:8786) '
                             "or 'local:N' for N worker processes on this host (needs the "
                             'distributed extra; overrides --n-jobs; the same forests)')
    parser.set_defaults(func=run)


def run(args):
    """Train the requested states and write the bundle."""
    feature_sets = feature_sets_of(args.features, args.states)
    windows = windows_of(args.window_s, args.states)
    specs = {state: [(feature_set, window_s)
                     for feature_set in feature_sets[state]
                     for window_s in ((None,) if feature_set == 'sample' else windows[state])]
             for state in args.states}
    if args.cv_splits == 0 and any(len(candidates) > 1 for candidates in specs.values()):
        raise ValueError('several feature sets or windows are chosen between by grouped-CV '
                         'R^2: that needs --cv-splits of 2 or more')
    chosen = sensor_selection(args.analysis, args.sensors, feature_sets)
    scheduler = parse_scheduler(args.scheduler) if args.scheduler else None
    forest = ForestSettings(n_estimators=args.n_estimators, max_leaf_nodes=args.max_leaf_nodes,
                            max_depth=args.max_depth, min_samples_leaf=args.min_samples_leaf,
                            algorithm=args.forest, max_features=args.max_features)
    check_destination(args.out, args.force)  # before hours of training, not after
    models = {}
    pretreatment = metadata = None
    joint = read_dataset(args.data / 'joint.csv') if args.protocol == 'joint' else None
    with connect(scheduler) as cluster:
        for state in tqdm(args.states, desc='train', unit='state', disable=None):
            dataset = joint if joint is not None else read_dataset(state_file(args.data, state))
            path = dataset.path
            if pretreatment is None:
                pretreatment = pretreatment_of(dataset.metadata, metadata_path(dataset))
                metadata = dataset.metadata
            incomplete = int((~np.isfinite(dataset.hpv).all(axis=1)).sum())
            if incomplete:
                tqdm.write(f'train: {path}: {incomplete} of {len(dataset)} rows hold NaN or '
                           'infinite pressures; their feature rows are left out of training')
            candidates = []
            for feature_set, window_s in specs[state]:
                sensors, selection = chosen[state, feature_set]
                candidates.append((FeatureSpec(feature_set, sensors, window_s), selection))
            models[state] = best_state_model(
                dataset, state, candidates, forest, random_state=args.seed,
                n_jobs=args.n_jobs, cv_splits=args.cv_splits, dataset_name=path.name,
                report=tqdm.write, cluster=cluster)
    write_bundle(args.out, models, pretreatment, dataset_info(args.data, metadata),
                 replace=args.force)
    print(f'wrote {args.out}/manifest.json and {len(models)} forest file(s)')
    return 0
