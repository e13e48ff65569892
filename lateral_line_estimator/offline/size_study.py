"""
Forest size against accuracy: the study behind the shipped bundle's forest limits.

A fully grown 500-tree forest on the largest experiment is about 1 GB in scikit-learn;
the robot's bundle must stay under 25 MB. For each state, for tree counts and size
limits (leaves and depth per tree), this measures the grouped-CV R^2 (whole recordings
held out) and the bundle size in MB (compressed ``.npz`` as
:func:`offline.bundle_writer.write_bundle` writes it). Trees of a random forest are
independent, so a forest of N trees is grown as chunks of :data:`CHUNK_TREES` trees
with distinct seeds whose predictions are accumulated: every tree count of the grid
comes from one growth, and memory stays bounded.

``lateral-line size-study`` runs it (``commands.size_study``) and writes
``size_study.json``, ``size_study.md`` and ``size_study.png``.
"""

from dataclasses import replace
import io
from pathlib import Path

from lateral_line_estimator.offline.parallel import workers
from lateral_line_estimator.offline.sklearn_forest import pack_sklearn
from lateral_line_estimator.offline.training import ForestSettings, make_forest
import numpy as np
from sklearn.metrics import r2_score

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
    np.savez_compressed(buffer, **pack_sklearn(list(trees)).to_arrays())
    return len(buffer.getvalue())


def _chunk_task(n_features, limits, seed, features, values, folds, held_out):
    """
    Grow one chunk of trees on the rows outside fold ``held_out``, or on all rows (None).

    Returns the chunk's predictions of the held-out rows, or, grown on all rows, its
    ``(node count, deepest tree, compressed bytes)``.
    """
    train = np.ones(len(values), dtype=bool) if held_out is None else folds != held_out
    forest = make_forest(n_features, limits, seed).fit(features[train], values[train])
    if held_out is not None:
        return forest.predict(features[~train])
    return (sum(tree.tree_.node_count for tree in forest.estimators_),
            max(tree.tree_.max_depth for tree in forest.estimators_),
            _compressed_bytes(forest.estimators_))


def size_curve(features, values, folds, spec, tree_counts=TREE_COUNTS,
               size_limits=SIZE_LIMITS, random_state=0, progress=False, n_jobs=1,
               settings=ForestSettings(), cluster=None, description='size study'):
    """
    Return one row per (size limit, tree count): grouped-CV ``r2``, ``mae``, ``size_mb``.

    ``size_limits`` are (max leaves, max depth) pairs, None unlimited; ``folds`` (n,)
    is each row's cross-validation fold (``training.cv_folds``); ``size_mb`` is the
    compressed size of the forest trained on all rows (what would ship), ``n_nodes``
    its node count, ``depth`` its deepest tree. ``progress`` draws a bar (named
    ``description``) over the chunks' fits. ``settings`` give the algorithm and split
    features (their size fields are replaced). The fits run on ``n_jobs`` local
    processes or on ``cluster`` (``offline.cluster.Cluster``), with the same rows.
    """
    if any(count % CHUNK_TREES for count in tree_counts):
        raise ValueError(f'tree counts must be multiples of {CHUNK_TREES}, got {tree_counts}')
    chunks = max(tree_counts) // CHUNK_TREES
    held_out = (*np.unique(folds), None)
    calls = [(_chunk_task, (spec.n_features,
                            replace(settings, n_estimators=CHUNK_TREES, max_leaf_nodes=leaves,
                                    max_depth=depth),
                            random_state + chunk, features, values, folds, fold))
             for leaves, depth in size_limits for chunk in range(chunks)
             for fold in held_out]
    with workers(n_jobs, cluster, (features, values, folds)) as pool:
        results = iter(pool.run(calls, progress, description))
    rows = []
    for leaves, depth in size_limits:
        summed = np.zeros(len(values))
        n_nodes = size_bytes = deepest = 0
        for chunk in range(chunks):
            for fold in held_out[:-1]:
                summed[folds == fold] += next(results) * CHUNK_TREES
            nodes, depth_of_chunk, chunk_bytes = next(results)
            n_nodes += nodes
            deepest = max(deepest, depth_of_chunk)
            size_bytes += chunk_bytes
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
