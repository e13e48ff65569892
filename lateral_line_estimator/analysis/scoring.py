"""Metrics of the analysis: the package's shared metrics, with MAE per grid value."""

from lateral_line_estimator.offline.metrics import mae_per_value, regression_metrics
import numpy as np


def score(truth, estimate, levels=None):
    """
    Return ``{'mae', 'r2', 'n'}`` (SI units) and, given ``levels``, ``mae_per_value``.

    ``levels`` (n,) is the grid value each sample belongs to (the truth itself in a
    study experiment); ``mae_per_value`` is a list of ``[grid value, MAE]`` pairs.
    """
    metrics = regression_metrics(truth, estimate, per_value=False)
    if levels is not None:
        # mae_per_value groups by its first argument; shifting the estimate by the same
        # offset keeps every sample's absolute error.
        levels = np.asarray(levels, dtype=float)
        shifted = levels + (np.asarray(estimate, dtype=float) - np.asarray(truth, dtype=float))
        metrics['mae_per_value'] = [[value, mae] for value, mae
                                    in mae_per_value(levels, shifted).items()]
    return metrics
