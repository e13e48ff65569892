"""
``lateral-line train``: one random forest per state on its ranked sensors, as a bundle.

Each state's model is trained on ``DATA/<state>.csv`` (or with ``--protocol joint`` on
``DATA/joint.csv``, where all states vary at once) on the state's M_r sensors, taken
from the analysis (``--analysis REPORT/analysis.json``) or given (``--sensors``), and
the bundle (manifest.json + <state>.npz) is written to ``--out``.
"""

from pathlib import Path

from lateral_line_estimator.bundle import write_bundle
from lateral_line_estimator.features import DEFAULT_WINDOW_S, FEATURE_SETS, FeatureSpec
from lateral_line_estimator.layout import SENSORS, STATES
from lateral_line_estimator.training import (dataset_info, ForestLimits, pretreatment_of,
                                             state_file, train_state_model)
from tqdm import tqdm


def _state_option(text, option, known=None):
    """Split ``STATE=VALUE`` (VALUE checked against ``known``) into (state, VALUE)."""
    state, _, value = text.partition('=')
    if state not in STATES or not value or (known is not None and value not in known):
        raise ValueError(f'{option} takes STATE=VALUE with STATE in {STATES}'
                         + (f' and VALUE in {known}' if known else '') + f', got {text!r}')
    return state, value


def feature_sets_of(texts, states):
    """Return ``{state: feature set}`` from ``--feature-set`` values (SET or STATE=SET)."""
    chosen = dict.fromkeys(states, 'sample')
    for text in texts:
        if text in FEATURE_SETS:
            chosen = dict.fromkeys(states, text)
        else:
            state, feature_set = _state_option(text, '--feature-set', FEATURE_SETS)
            chosen[state] = feature_set
    return chosen


def _optional_int(text):
    return None if text.lower() in ('none', 'unlimited') else int(text)


def register(subparsers):
    """Add the ``train`` subcommand."""
    parser = subparsers.add_parser(
        'train', help='train one random forest per state and write a model bundle',
        description=__doc__.strip().splitlines()[1])
    parser.add_argument('--data', required=True, type=Path,
                        help='dataset directory (<state>.csv files, pretreatment.json)')
    parser.add_argument('--out', required=True, type=Path, help='bundle directory to write')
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
                        metavar='STATE=S1,S2,...|all',
                        help='sensors of one state in rank order, STATE=all for the nine, '
                             'or "all" for the nine in every state (overrides --analysis; '
                             'repeatable, later ones win)')
    parser.add_argument('--feature-set', action='append', default=[],
                        metavar='SET|STATE=SET',
                        help=f'feature set {FEATURE_SETS} of every state, or of one state; '
                             'repeatable, later ones win (default: sample, as in the study)')
    parser.add_argument('--window-s', type=float, default=DEFAULT_WINDOW_S,
                        help='window of the window feature sets, s (default: %(default)s)')
    parser.add_argument('--n-estimators', type=int, default=ForestLimits.n_estimators,
                        help='trees per forest (default: %(default)s)')
    parser.add_argument('--max-leaf-nodes', type=_optional_int, default=None,
                        help='leaf limit per tree, or "none" (default: none)')
    parser.add_argument('--min-samples-leaf', type=int, default=1,
                        help='minimum samples per leaf (default: %(default)s)')
    parser.add_argument('--cv-splits', type=int, default=5,
                        help='folds of the grouped (by recording) cross-validation, '
                             '0 to skip (default: %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='random seed of the forests')
    parser.add_argument('--n-jobs', type=int, default=1, help='parallel jobs (joblib)')
    parser.set_defaults(func=run)


def sensor_selection(analysis_path, overrides, feature_sets):
    """
    Return ``{state: (sensors, selection record)}`` from the analysis and overrides.

    ``feature_sets`` is ``{state: feature set}``: the analysis holds one selection per
    feature set. ``overrides`` are ``--sensors STATE=S1,S2,...`` texts.
    """
    chosen = {}
    if analysis_path is not None:
        from lateral_line_estimator.analysis import load_selection
        for feature_set in sorted(set(feature_sets.values())):
            for state, selection in load_selection(analysis_path, feature_set).items():
                if feature_sets.get(state) == feature_set:
                    chosen[state] = (tuple(selection.sensors), {
                        'source': analysis_path.name, 'criterion': selection.criterion,
                        'm_r': selection.m_r, 'rule': selection.rule})
    for text in overrides:
        if text == 'all':
            chosen.update((state, (SENSORS, {'source': 'given', 'm_r': len(SENSORS)}))
                          for state in feature_sets)
            continue
        state, names = _state_option(text, '--sensors')
        sensors = SENSORS if names == 'all' else tuple(name.strip() for name in names.split(','))
        chosen[state] = (sensors, {'source': 'given', 'm_r': len(sensors)})
    missing = [state for state in feature_sets if state not in chosen]
    if missing:
        raise ValueError(f'no sensors for {missing}: pass --analysis analysis.json or '
                         '--sensors STATE=P0,PL1,...')
    return chosen


def run(args):
    """Train the requested states and write the bundle."""
    from lateral_line_estimator.datasets import read_dataset
    feature_sets = feature_sets_of(args.feature_set, args.states)
    chosen = sensor_selection(args.analysis, args.sensors, feature_sets)
    limits = ForestLimits(n_estimators=args.n_estimators, max_leaf_nodes=args.max_leaf_nodes,
                          min_samples_leaf=args.min_samples_leaf)
    models = {}
    pretreatment = metadata = None
    joint = read_dataset(args.data / 'joint.csv') if args.protocol == 'joint' else None
    for state in tqdm(args.states, desc='train', unit='state'):
        dataset = joint if joint is not None else read_dataset(state_file(args.data, state))
        path = dataset.path
        if pretreatment is None:
            pretreatment, metadata = pretreatment_of(dataset.metadata), dataset.metadata
        sensors, selection = chosen[state]
        window_s = None if feature_sets[state] == 'sample' else args.window_s
        spec = FeatureSpec(feature_sets[state], sensors, window_s)
        models[state] = train_state_model(
            dataset, state, spec, limits, random_state=args.seed, n_jobs=args.n_jobs,
            cv_splits=args.cv_splits, selection=selection, dataset_name=path.name)
        metrics = models[state].metrics
        cv = metrics.get('grouped_cv', {})
        tqdm.write(f'{state}: {spec.feature_set} on {list(sensors)}, in-sample R^2 '
                   f'{metrics["in_sample"]["r2"]:.4f}'
                   + (f', grouped-CV R^2 {cv["r2"]:.4f}' if cv else ''))
    write_bundle(args.out, models, pretreatment, dataset_info(args.data, metadata))
    print(f'wrote {args.out}/manifest.json and {len(models)} forest file(s)')
    return 0
