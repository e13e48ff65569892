"""
Forest size against accuracy: the study behind the shipped bundle's forest limits.

A fully grown 500-tree forest on the largest experiment is about 1 GB in scikit-learn;
the robot's bundle must stay under 25 MB. For each state, for tree counts and leaf
limits, this measures the grouped-CV R^2 (whole recordings held out) and the bundle
size in MB (compressed ``.npz`` as :func:`bundle.write_bundle` writes it). Trees of a
random forest are independent, so a forest of N trees is grown as chunks of
:data:`CHUNK_TREES` trees with distinct seeds whose predictions are accumulated: every
tree count of the grid comes from one growth, and memory stays bounded.

Run: ``python -m lateral_line_estimator.size_study --data DIR --out DIR
--analysis analysis.json`` (writes ``size_study.json`` and ``size_study.png``).
"""

import argparse
import io
import json
from pathlib import Path
import sys

from lateral_line_estimator.features import FEATURE_SETS, FeatureSpec
from lateral_line_estimator.forest import PackedForest
from lateral_line_estimator.layout import STATES
from lateral_line_estimator.training import (ForestLimits, make_forest, state_file,
                                             training_rows)
import numpy as np
from sklearn.metrics import r2_score
from tqdm import tqdm

#: Trees grown per chunk; every tree count of the grid is a multiple of it.
CHUNK_TREES = 50
TREE_COUNTS = (50, 100, 200, 500)
LEAF_LIMITS = (64, 256, 1024, None)


def _compressed_bytes(trees):
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **PackedForest.from_sklearn(list(trees)).to_arrays())
    return len(buffer.getvalue())


def size_curve(features, values, folds, spec, tree_counts=TREE_COUNTS,
               leaf_limits=LEAF_LIMITS, random_state=0, progress=None):
    """
    Return one row per (leaf limit, tree count): grouped-CV ``r2``, ``mae``, ``size_mb``.

    ``folds`` (n,) is each row's cross-validation fold (``training.cv_folds``);
    ``size_mb`` is the compressed size of the forest trained on all rows (what would
    ship), ``n_nodes`` its node count. ``progress`` is called after each chunk.
    """
    if any(count % CHUNK_TREES for count in tree_counts):
        raise ValueError(f'tree counts must be multiples of {CHUNK_TREES}, got {tree_counts}')
    chunks = max(tree_counts) // CHUNK_TREES
    splits = [(np.flatnonzero(folds != fold), np.flatnonzero(folds == fold))
              for fold in np.unique(folds)]
    rows = []
    for leaves in leaf_limits:
        limits = ForestLimits(n_estimators=CHUNK_TREES, max_leaf_nodes=leaves)
        summed = np.zeros(len(values))
        n_nodes = size_bytes = 0
        for chunk in range(chunks):
            seed = random_state + chunk
            for train, test in splits:
                forest = make_forest(spec.n_features, limits, seed)
                forest.fit(features[train], values[train])
                summed[test] += forest.predict(features[test]) * CHUNK_TREES
            full = make_forest(spec.n_features, limits, seed).fit(features, values)
            n_nodes += sum(tree.tree_.node_count for tree in full.estimators_)
            size_bytes += _compressed_bytes(full.estimators_)
            if progress is not None:
                progress()
            n_trees = (chunk + 1) * CHUNK_TREES
            if n_trees in tree_counts:
                predicted = summed / n_trees
                rows.append({'n_estimators': n_trees, 'max_leaf_nodes': leaves,
                             'r2': float(r2_score(values, predicted)),
                             'mae': float(np.abs(predicted - values).mean()),
                             'n_nodes': int(n_nodes), 'size_mb': size_bytes / 1e6})
    return rows


def choose_limits(curves, budget_mb=25.0, tolerance=0.01):
    """
    Return the smallest-total grid point whose R^2 is within ``tolerance`` everywhere.

    ``curves`` is ``{state: rows}``; the reference per state is the unconstrained
    forest (most trees, no leaf limit). Returns ``{'n_estimators', 'max_leaf_nodes',
    'total_mb', 'within_budget', 'worst_r2_loss'}``, or None if no point qualifies.
    """
    candidates = []
    points = {(row['n_estimators'], row['max_leaf_nodes']) for rows in curves.values()
              for row in rows}
    for point in points:
        total = loss = 0.0
        for rows in curves.values():
            reference = max((row for row in rows if row['max_leaf_nodes'] is None),
                            key=lambda row: row['n_estimators'])
            row = next(row for row in rows
                       if (row['n_estimators'], row['max_leaf_nodes']) == point)
            total += row['size_mb']
            loss = max(loss, reference['r2'] - row['r2'])
        if loss <= tolerance:
            candidates.append({'n_estimators': point[0], 'max_leaf_nodes': point[1],
                               'total_mb': total, 'within_budget': total < budget_mb,
                               'worst_r2_loss': loss})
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
        for leaves in dict.fromkeys(row['max_leaf_nodes'] for row in curves[state]):
            rows = sorted((row for row in curves[state] if row['max_leaf_nodes'] == leaves),
                          key=lambda row: row['n_estimators'])
            if not rows:
                continue
            axis.plot([row['size_mb'] for row in rows], [row['r2'] for row in rows], 'o-',
                      label=f'leaves {leaves or "unlimited"}')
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
             f"Feature set `{result['feature_set']}`, {result['cv_splits']}-fold grouped "
             'cross-validation by recording; size is the compressed `.npz` of the forest '
             'trained on all rows. Figure: size_study.png.', '',
             '| state | trees | leaf limit | nodes | size (MB) | grouped-CV R^2 | MAE (SI) |',
             '|---|---|---|---|---|---|---|']
    for state, rows in result['curves'].items():
        for row in rows:
            lines.append(f"| {state} | {row['n_estimators']} | "
                         f"{row['max_leaf_nodes'] or 'unlimited'} | {row['n_nodes']} | "
                         f"{row['size_mb']:.3f} | {row['r2']:.4f} | {row['mae']:.4g} |")
    choice = result['choice']
    lines += ['', 'Smallest grid point within 0.01 R^2 of the unconstrained forest (most '
              'trees, no leaf limit) for every state above: '
              + (f"{choice['n_estimators']} trees, leaf limit "
                 f"{choice['max_leaf_nodes'] or 'unlimited'}, {choice['total_mb']:.3f} MB, "
                 f"worst R^2 loss {choice['worst_r2_loss']:.4f}." if choice else 'none.'), '']
    Path(path).write_text('\n'.join(lines))


def main(argv=None):
    """Run the size study on the states of a dataset directory."""
    parser = argparse.ArgumentParser(prog='python -m lateral_line_estimator.size_study',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--data', required=True, type=Path, help='dataset directory')
    parser.add_argument('--out', required=True, type=Path, help='directory for the results')
    parser.add_argument('--states', nargs='+', default=list(STATES), choices=STATES)
    parser.add_argument('--analysis', type=Path, help='analysis.json for the M_r sensors')
    parser.add_argument('--sensors', action='append', default=[], metavar='STATE=S1,S2')
    parser.add_argument('--feature-set', default='sample', choices=FEATURE_SETS)
    parser.add_argument('--window-s', type=float, default=None)
    parser.add_argument('--trees', nargs='+', type=int, default=list(TREE_COUNTS))
    parser.add_argument('--leaves', nargs='+', default=[str(v) for v in LEAF_LIMITS],
                        help='leaf limits; "None" for unlimited')
    parser.add_argument('--cv-splits', type=int, default=5)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    from lateral_line_estimator.commands.train import sensor_selection
    from lateral_line_estimator.datasets import read_dataset
    leaves = [None if text == 'None' else int(text) for text in args.leaves]
    chosen = sensor_selection(args.analysis, args.sensors,
                              {state: (args.feature_set,) for state in args.states})
    args.out.mkdir(parents=True, exist_ok=True)
    curves = {}
    total = len(args.states) * len(leaves) * (max(args.trees) // CHUNK_TREES)
    with tqdm(total=total, desc='size study', unit='chunk') as bar:
        for state in args.states:
            spec = FeatureSpec(args.feature_set, chosen[state, args.feature_set][0], args.window_s)
            dataset = read_dataset(state_file(args.data, state))
            features, values, folds = training_rows(dataset, state, spec, args.cv_splits)
            curves[state] = size_curve(features, values, folds, spec, tuple(args.trees),
                                       tuple(leaves), args.seed, bar.update)
    result = {'feature_set': args.feature_set, 'window_s': args.window_s,
              'sensors': {state: list(chosen[state, args.feature_set][0])
                          for state in args.states},
              'cv_splits': args.cv_splits, 'seed': args.seed, 'curves': curves,
              'choice': choose_limits(curves)}
    (args.out / 'size_study.json').write_text(json.dumps(result, indent=2) + '\n')
    plot_curves(curves, args.out / 'size_study.png')
    write_markdown(result, args.out / 'size_study.md')
    print(json.dumps(result['choice']))
    return 0


if __name__ == '__main__':
    sys.exit(main())
