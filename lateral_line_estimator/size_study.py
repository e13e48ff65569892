"""
Forest size against accuracy: the study behind the shipped bundle's forest limits.

A fully grown 500-tree forest on the largest experiment is about 1 GB in scikit-learn;
the robot's bundle must stay under 25 MB. For each state, for tree counts and size
limits (leaves and depth per tree), this measures the grouped-CV R^2 (whole recordings
held out) and the bundle size in MB (compressed ``.npz`` as :func:`bundle.write_bundle`
writes it). Trees of a random forest are independent, so a forest of N trees is grown
as chunks of
:data:`CHUNK_TREES` trees with distinct seeds whose predictions are accumulated: every
tree count of the grid comes from one growth, and memory stays bounded.

Run: ``python -m lateral_line_estimator.size_study --data DIR --out DIR --models DIR``
(each state's features as a bundle has them; or ``--analysis analysis.json`` /
``--sensors`` with ``--feature-set``); it writes ``size_study.json``, ``size_study.md``
and ``size_study.png``.
"""

import argparse
from dataclasses import replace
import io
import json
from pathlib import Path
import sys

from lateral_line_estimator.features import FEATURE_SETS, FeatureSpec
from lateral_line_estimator.forest import PackedForest
from lateral_line_estimator.layout import STATES
from lateral_line_estimator.training import (ForestSettings, make_forest, state_file,
                                             training_rows)
import numpy as np
from sklearn.metrics import r2_score
from tqdm import tqdm

#: Trees grown per chunk; every tree count of the grid is a multiple of it.
CHUNK_TREES = 50
TREE_COUNTS = (50, 100, 200, 500)
#: (max leaves, max depth) per tree; None is unlimited. The last is the reference.
SIZE_LIMITS = ((128, None), (512, 12), (512, None), (None, None))


def limit_label(leaves, depth):
    """Return a short text for a (leaves, depth) limit, e.g. '512 leaves, depth 12'."""
    if leaves is None and depth is None:
        return 'unlimited'
    return ', '.join(part for part in (leaves and f'{leaves} leaves',
                                       depth and f'depth {depth}') if part)


def _compressed_bytes(trees):
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **PackedForest.from_sklearn(list(trees)).to_arrays())
    return len(buffer.getvalue())


def size_curve(features, values, folds, spec, tree_counts=TREE_COUNTS,
               size_limits=SIZE_LIMITS, random_state=0, progress=None, n_jobs=1,
               settings=ForestSettings()):
    """
    Return one row per (size limit, tree count): grouped-CV ``r2``, ``mae``, ``size_mb``.

    ``size_limits`` are (max leaves, max depth) pairs, None unlimited; ``folds`` (n,)
    is each row's cross-validation fold (``training.cv_folds``); ``size_mb`` is the
    compressed size of the forest trained on all rows (what would ship), ``n_nodes``
    its node count, ``depth`` its deepest tree. ``progress`` is called after each chunk.
    ``settings`` give the algorithm and split features (their size fields are replaced).
    """
    if any(count % CHUNK_TREES for count in tree_counts):
        raise ValueError(f'tree counts must be multiples of {CHUNK_TREES}, got {tree_counts}')
    chunks = max(tree_counts) // CHUNK_TREES
    splits = [(np.flatnonzero(folds != fold), np.flatnonzero(folds == fold))
              for fold in np.unique(folds)]
    rows = []
    for leaves, depth in size_limits:
        limits = replace(settings, n_estimators=CHUNK_TREES, max_leaf_nodes=leaves,
                         max_depth=depth)
        summed = np.zeros(len(values))
        n_nodes = size_bytes = deepest = 0
        for chunk in range(chunks):
            seed = random_state + chunk
            for train, test in splits:
                forest = make_forest(spec.n_features, limits, seed, n_jobs=n_jobs)
                forest.fit(features[train], values[train])
                summed[test] += forest.predict(features[test]) * CHUNK_TREES
            full = make_forest(spec.n_features, limits, seed, n_jobs=n_jobs)
            full.fit(features, values)
            n_nodes += sum(tree.tree_.node_count for tree in full.estimators_)
            deepest = max(deepest, max(tree.tree_.max_depth for tree in full.estimators_))
            size_bytes += _compressed_bytes(full.estimators_)
            if progress is not None:
                progress()
            n_trees = (chunk + 1) * CHUNK_TREES
            if n_trees in tree_counts:
                predicted = summed / n_trees
                rows.append({'n_estimators': n_trees, 'max_leaf_nodes': leaves,
                             'max_depth': depth, 'depth': int(deepest),
                             'r2': float(r2_score(values, predicted)),
                             'mae': float(np.abs(predicted - values).mean()),
                             'n_nodes': int(n_nodes), 'size_mb': size_bytes / 1e6})
    return rows


def choose_limits(curves, budget_mb=25.0, tolerance=0.01):
    """
    Return the smallest-total grid point whose R^2 is within ``tolerance`` everywhere.

    ``curves`` is ``{state: rows}``; the reference per state is the unconstrained
    forest (most trees, no leaf or depth limit). Returns ``{'n_estimators',
    'max_leaf_nodes', 'max_depth', 'total_mb', 'within_budget', 'worst_r2_loss'}``, or
    None if no point qualifies.
    """
    def point_of(row):
        return row['n_estimators'], row['max_leaf_nodes'], row.get('max_depth')

    candidates = []
    points = {point_of(row) for rows in curves.values() for row in rows}
    for point in points:
        total = loss = 0.0
        for rows in curves.values():
            reference = max((row for row in rows if point_of(row)[1:] == (None, None)),
                            key=lambda row: row['n_estimators'])
            row = next(row for row in rows if point_of(row) == point)
            total += row['size_mb']
            loss = max(loss, reference['r2'] - row['r2'])
        if loss <= tolerance:
            candidates.append({'n_estimators': point[0], 'max_leaf_nodes': point[1],
                               'max_depth': point[2], 'total_mb': total,
                               'within_budget': total < budget_mb, 'worst_r2_loss': loss})
    return min(candidates, key=lambda c: c['total_mb']) if candidates else None


def plot_curves(curves, path):
    """Write grouped-CV R^2 against forest size (MB, log) per state and leaf limit."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot, ticker

    states = list(curves)
    figure, axes = pyplot.subplots(1, len(states), figsize=(4.2 * len(states), 3.8),
                                   squeeze=False)
    for axis, state in zip(axes[0], states):
        limits = dict.fromkeys((row['max_leaf_nodes'], row.get('max_depth'))
                               for row in curves[state])
        for leaves, depth in limits:
            rows = sorted((row for row in curves[state] if row['max_leaf_nodes'] == leaves
                           and row.get('max_depth') == depth),
                          key=lambda row: row['n_estimators'])
            axis.plot([row['size_mb'] for row in rows], [row['r2'] for row in rows], 'o-',
                      label=limit_label(leaves, depth))
            for row in rows:
                axis.annotate(str(row['n_estimators']), (row['size_mb'], row['r2']),
                              fontsize=7, textcoords='offset points', xytext=(3, -8))
        axis.set_xscale('log')
        # Minor log ticks label every 2..9 x 10^k and overlap; the major ones suffice.
        axis.xaxis.set_minor_formatter(ticker.NullFormatter())
        axis.set_xlabel('forest file size (MB, compressed .npz)')
        axis.set_ylabel('grouped-CV R^2')
        axis.set_title(f'{state} (labels: trees)')
        axis.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    pyplot.close(figure)


def write_markdown(result, path):
    """Write the study's table (one row per state and grid point) and choice as Markdown."""
    lines = ['# Forest size against accuracy', '',
             f"{result['cv_splits']}-fold grouped cross-validation by recording; size is "
             'the compressed `.npz` of the forest trained on all rows; depth the deepest '
             'tree of that forest. Figure: size_study.png.', '',
             '| state | features, forest | trees | limit | nodes | depth | size (MB) | '
             'grouped-CV R^2 | MAE (SI) |',
             '|---|---|---|---|---|---|---|---|---|']
    for state, rows in result['curves'].items():
        spec = result['specs'][state]
        for row in rows:
            sensors = f"{len(spec['sensors'])} sensor{'s' if len(spec['sensors']) > 1 else ''}"
            lines.append(f"| {state} | {spec['feature_set']} ({sensors}), "
                         f"{spec.get('algorithm', 'random_forest')} | "
                         f"{row['n_estimators']} | "
                         f"{limit_label(row['max_leaf_nodes'], row.get('max_depth'))} | "
                         f"{row['n_nodes']} | {row.get('depth', 'n/a')} | "
                         f"{row['size_mb']:.3f} | {row['r2']:.4f} | {row['mae']:.4g} |")
    choice = result['choice']
    lines += ['', 'Smallest grid point within 0.01 R^2 of the unconstrained forest (most '
              'trees, no leaf or depth limit) for every state above: '
              + (f"{choice['n_estimators']} trees, "
                 f"{limit_label(choice['max_leaf_nodes'], choice.get('max_depth'))}, "
                 f"{choice['total_mb']:.3f} MB, worst R^2 loss "
                 f"{choice['worst_r2_loss']:.4f}." if choice else 'none.'), '']
    Path(path).write_text('\n'.join(lines))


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
        from lateral_line_estimator.bundle import load_bundle
        bundle = load_bundle(args.models, states=args.states)
        specs = {}
        for state in args.states:
            model = bundle.models[state]
            hyper = model.hyperparameters
            specs[state] = (model.features, ForestSettings(
                algorithm=hyper.get('algorithm', 'random_forest'),
                max_features=hyper.get('max_features')))
        return specs
    from lateral_line_estimator.commands.train import sensor_selection
    chosen = sensor_selection(args.analysis, args.sensors,
                              {state: (args.feature_set,) for state in args.states})
    return {state: (FeatureSpec(args.feature_set, chosen[state, args.feature_set][0],
                                args.window_s), ForestSettings()) for state in args.states}


def main(argv=None):
    """Run the size study on the states of a dataset directory."""
    parser = argparse.ArgumentParser(prog='python -m lateral_line_estimator.size_study',
                                     description=__doc__.strip().splitlines()[0])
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
    parser.add_argument('--n-jobs', type=int, default=1, help='parallel jobs per forest')
    args = parser.parse_args(argv)
    from lateral_line_estimator.datasets import read_dataset
    specs = study_specs(args)
    args.out.mkdir(parents=True, exist_ok=True)
    curves = {}
    total = len(args.states) * len(args.limits) * (max(args.trees) // CHUNK_TREES)
    with tqdm(total=total, desc='size study', unit='chunk') as bar:
        for state, (spec, forest) in specs.items():
            dataset = read_dataset(state_file(args.data, state))
            features, values, folds = training_rows(dataset, state, spec, args.cv_splits)
            curves[state] = size_curve(features, values, folds, spec, tuple(args.trees),
                                       tuple(args.limits), args.seed, bar.update, args.n_jobs,
                                       forest)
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


if __name__ == '__main__':
    sys.exit(main())
