"""
``lateral-line mix``: one bundle from two expert bundles and a gate that picks between them.

Each ``--expert NAME=BUNDLE`` is a plain bundle (``lateral-line train``); the first is
the one at gate value 1. Each ``--data NAME=DIR`` holds recordings of that expert's
setting (its training data, or more like them: study files, or ``joint.csv``; repeat
it to give an expert several directories). The
gate, an extremely randomised regression forest (``offline.gate_training``), learns
from which setting a window of features comes, and the estimator lets that setting's
expert answer for every state (docs/model_bundle.md, "Mixture bundles"). With
``--gate-labels experiment`` each state gets a gate of its own, and the first expert
(given study files) answers a state only where the window looks like that state's own
experiment or the nominal values, where its gate's value reaches ``--threshold`` (one
value, or ``STATE=T`` per state). ``--hold-s
NAME=SECONDS`` keeps that expert answering until the gate has preferred the other for
that long. The experts are copied whole into ``--out``.
"""

import dataclasses
import math
from pathlib import Path

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.layout import SENSORS
from lateral_line_estimator.offline.bundle_writer import check_destination, write_mixture_bundle
from lateral_line_estimator.offline.gate_training import fit_gates, GATE_LABELS
from lateral_line_estimator.offline.training import ForestSettings


def _named(texts, option):
    """Return ``{name: [Path, ...]}`` from NAME=PATH values, in the order given."""
    named = {}
    for text in texts:
        name, separator, value = text.partition('=')
        if not separator or not name or not value:
            raise ValueError(f'{option} takes NAME=PATH, got {text!r}')
        named.setdefault(name, []).append(Path(value))
    return named


def _number(text):
    """Return ``text`` as a float; NaN for text that is not a finite number."""
    try:
        number = float(text)
    except ValueError:
        return math.nan
    return number if math.isfinite(number) else math.nan


def _hold_times(texts, experts):
    """Return ``{expert: seconds}`` from NAME=SECONDS values naming ``experts``."""
    hold_s = {}
    for text in texts:
        name, _, value = text.partition('=')
        seconds = _number(value)
        if name not in experts or not seconds >= 0:
            raise ValueError(f'--hold-s takes NAME=SECONDS with NAME one of {list(experts)} '
                             f'and SECONDS >= 0, got {text!r}')
        hold_s[name] = seconds
    return hold_s


def _parse_thresholds(texts, states):
    """
    Return the gate threshold: one float, or ``{state: float}`` if a value names a state.

    ``texts`` are ``--threshold`` values: ``T`` for every gate (0.5 if none is given)
    and ``STATE=T`` for one state's, which wins over ``T``.
    """
    default, named = 0.5, {}
    for text in texts:
        name, separator, value = text.rpartition('=')
        number = _number(value)
        if (separator and name not in states) or math.isnan(number):
            raise ValueError(f'--threshold takes T or STATE=T with STATE one of {list(states)} '
                             f'and T a number, got {text!r}')
        if separator:
            named[name] = number
        else:
            default = number
    return {state: named.get(state, default) for state in states} if named else default


def register(subparsers):
    """Add the ``mix`` subcommand."""
    parser = subparsers.add_parser(
        'mix', help='join two bundles under a learned gate into one mixture bundle',
        description=__doc__.strip().splitlines()[1])
    parser.add_argument('--expert', action='append', required=True, metavar='NAME=BUNDLE',
                        help='an expert bundle, twice; the first is the one at gate value 1')
    parser.add_argument('--data', action='append', required=True, metavar='NAME=DIR',
                        help="recordings of an expert's setting; at least once per expert")
    parser.add_argument('--out', required=True, type=Path,
                        help='mixture bundle directory to write; refused if it exists and '
                             'is not empty, unless --force')
    parser.add_argument('--force', action='store_true', help='replace a non-empty --out whole')
    parser.add_argument('--hold-s', action='append', default=[], metavar='NAME=SECONDS',
                        help='keep expert NAME answering until the gate has preferred the '
                             'other for SECONDS (by frame stamps); repeatable (default: '
                             'none, every frame follows the gate)')
    parser.add_argument('--fallback', help='expert that answers when a sensor the gate reads '
                                           'is missing (default: the first)')
    parser.add_argument('--gate-labels', choices=GATE_LABELS, default='setting',
                        help="'setting': one gate for every state, learning from which "
                             "expert's setting a window comes; 'experiment': a gate per "
                             'state, the first expert (study files) answering it only on '
                             "its own experiment's and the nominal windows (default "
                             'setting)')
    parser.add_argument('--threshold', action='append', default=[], metavar='[STATE=]T',
                        help="the first expert answers where a gate's value (the weighted "
                             'share of its training windows like this one that were '
                             "labelled for it) is at least T; STATE=T sets that state's own "
                             '(--gate-labels experiment); repeatable (default 0.5)')
    parser.add_argument('--features', choices=('window', 'window+imu'), default='window+imu',
                        help="the gate's feature set, on all nine sensors (default window+imu)")
    parser.add_argument('--window-s', type=float, default=4.0,
                        help="the gate's feature window, s (default 4)")
    parser.add_argument('--n-estimators', type=int, default=50,
                        help='trees of the gate (default 50)')
    parser.add_argument('--max-leaf-nodes', type=int, default=512,
                        help='leaves per tree at most (default 512)')
    parser.add_argument('--max-depth', type=int, default=16,
                        help='levels per tree at most (default 16)')
    parser.add_argument('--cv-splits', type=int, default=3,
                        help='grouped-CV folds for the routing figures (0: none; default 3)')
    parser.add_argument('--seed', type=int, default=0, help='random seed of the gate')
    parser.add_argument('--n-jobs', type=int, default=1, help='parallel jobs while fitting')
    parser.set_defaults(func=run)


def run(args):
    """Train the gate and write the mixture bundle; return the exit code."""
    expert_dirs = _named(args.expert, '--expert')
    data_dirs = _named(args.data, '--data')
    if (len(expert_dirs) != 2 or any(len(paths) > 1 for paths in expert_dirs.values())
            or set(data_dirs) != set(expert_dirs)):
        raise ValueError(f'give two --expert NAME=BUNDLE and --data NAME=DIR for each; got '
                         f'experts {list(expert_dirs)}, data {list(data_dirs)}')
    hold_s = _hold_times(args.hold_s, expert_dirs)
    check_destination(args.out, args.force)
    experts = {name: load_bundle(paths[0], mixture=False)
               for name, paths in expert_dirs.items()}
    first = next(iter(experts.values()))
    spec = FeatureSpec(args.features, SENSORS, args.window_s)
    settings = ForestSettings(n_estimators=args.n_estimators, max_leaf_nodes=args.max_leaf_nodes,
                              max_depth=args.max_depth, algorithm='extra_trees',
                              max_features=1.0)
    states = tuple(first.models)
    gates = fit_gates({name: data_dirs[name] for name in experts}, spec, first.pretreatment,
                      settings, args.fallback or next(iter(experts)), states=states,
                      labels=args.gate_labels, threshold=_parse_thresholds(args.threshold, states),
                      cv_splits=args.cv_splits,
                      random_state=args.seed, n_jobs=args.n_jobs)
    # One shared gate stays one object, so that it is written and evaluated once.
    held = {id(gate): dataclasses.replace(gate, hold_s=hold_s) for gate in gates.values()}
    gates = {state: held[id(gate)] for state, gate in gates.items()}
    write_mixture_bundle(args.out, experts, gates, replace=args.force)
    shared = len(held) == 1
    for state, gate in list(gates.items())[:1] if shared else gates.items():
        routed = gate.metrics.get('grouped_cv', {}).get('routed_to_own_expert', {})
        for name in gate.experts:
            share = f', {100 * routed[name]:.1f} % of its held-out windows sent to it' \
                if name in routed else ''
            print(f'{"gate" if shared else f"gate of {state}"}: {name}: '
                  f'{gate.metrics["rows"][name]} training windows{share}')
    print(f'wrote {args.out}/manifest.json')
    return 0
