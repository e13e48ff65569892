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
experiment or the nominal values. ``--hold-s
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


def _hold_times(texts, experts):
    """Return ``{expert: seconds}`` from NAME=SECONDS values naming ``experts``."""
    hold_s = {}
    for text in texts:
        name, _, value = text.partition('=')
        try:
            seconds = float(value)
        except ValueError:
            seconds = math.nan
        if name not in experts or not math.isfinite(seconds) or seconds < 0:
            raise ValueError(f'--hold-s takes NAME=SECONDS with NAME one of {list(experts)} '
                             f'and SECONDS >= 0, got {text!r}')
        hold_s[name] = seconds
    return hold_s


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
    parser.add_argument('--threshold', type=float, default=0.5,
                        help="the first expert answers where a gate's value (the weighted "
                             'share of its training windows like this one that were '
                             'labelled for it) is at least this (default 0.5)')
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
    gates = fit_gates({name: data_dirs[name] for name in experts}, spec, first.pretreatment,
                      settings, args.fallback or next(iter(experts)), states=tuple(first.models),
                      labels=args.gate_labels, threshold=args.threshold,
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
