"""
Per-tree out-of-bag (OOB) quantities of a fitted random forest (METHOD.md).

Each tree's OOB samples are the training rows its bootstrap did not draw. scikit-learn
exposes the drawn (in-bag) rows of every tree through the public
``RandomForestRegressor.estimators_samples_``; the OOB rows are their complement.

Importance: for tree i, ``MSE_i`` on its OOB rows and ``MSE_i(k)`` after permuting
feature k's column within those rows; ``dMSE_i(k) = MSE_i(k) - MSE_i`` and
``I_k = mean_i dMSE_i(k) / SE_k`` with ``SE_k`` the standard deviation (ddof = 1) of
``dMSE_i(k)`` over the trees. A feature no tree ever splits on has dMSE = 0 for every
tree and gets I_k = 0.
"""

import numpy as np


def oob_rows(forest, n_samples):
    """Return, per tree, the indices of the training rows it did not draw."""
    rows = []
    for drawn in forest.estimators_samples_:
        out_of_bag = np.ones(n_samples, dtype=bool)
        out_of_bag[drawn] = False
        rows.append(np.flatnonzero(out_of_bag))
    return rows


def oob_permutation_importance(forest, X, y, seed=0):
    """
    Return ``{'importance', 'mean_delta_mse', 'std_delta_mse'}``, each (k,) arrays.

    ``forest`` is a fitted bootstrap ``RandomForestRegressor``, ``X`` (n, k) and ``y``
    (n,) exactly the samples it was fitted on (else the OOB rows are wrong); ``seed``
    fixes the permutations. ``mean_delta_mse`` is in the target's unit squared.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    rng = np.random.default_rng(seed)
    deltas = []
    for tree, rows in zip(forest.estimators_, oob_rows(forest, len(X))):
        if len(rows) == 0:
            continue
        X_oob, y_oob = X[rows], y[rows]
        baseline = np.mean((tree.predict(X_oob) - y_oob) ** 2)
        tree_deltas = np.empty(X.shape[1])
        for k in range(X.shape[1]):
            permuted = X_oob.copy()
            permuted[:, k] = rng.permutation(permuted[:, k])
            tree_deltas[k] = np.mean((tree.predict(permuted) - y_oob) ** 2) - baseline
        deltas.append(tree_deltas)
    deltas = np.array(deltas)
    if len(deltas) < 2:
        raise ValueError('OOB permutation importance needs at least two trees with OOB rows')
    mean = deltas.mean(axis=0)
    spread = deltas.std(axis=0, ddof=1)
    importance = np.divide(mean, spread, out=np.zeros_like(mean), where=spread > 0)
    return {'importance': importance, 'mean_delta_mse': mean, 'std_delta_mse': spread}


def oob_error_curve(forest, X, y, n_trees):
    """
    Return the OOB mean squared error (target unit squared) of the first t trees.

    ``n_trees`` lists the t to evaluate (increasing, each <= the forest's size); each
    sample's OOB prediction averages the trees among the first t that did not draw it,
    and samples that no such tree left out are skipped, as sklearn's ``oob_score`` does.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    checkpoints = sorted({int(t) for t in n_trees})
    if not checkpoints or checkpoints[0] < 1 or checkpoints[-1] > len(forest.estimators_):
        raise ValueError(f'tree counts must lie in 1..{len(forest.estimators_)}, got '
                         f'{checkpoints}')
    totals = np.zeros(len(X))
    counts = np.zeros(len(X))
    errors = []
    trees = zip(forest.estimators_, oob_rows(forest, len(X)))
    for index, (tree, rows) in enumerate(trees, start=1):
        totals[rows] += tree.predict(X[rows])
        counts[rows] += 1
        if index in checkpoints:
            covered = counts > 0
            errors.append(float(np.mean((totals[covered] / counts[covered]
                                         - y[covered]) ** 2)))
        if index == checkpoints[-1]:
            break
    return np.array(checkpoints), np.array(errors)
