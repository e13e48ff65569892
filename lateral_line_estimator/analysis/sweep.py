"""
The M = 1..9 sweep: every method on the first M ranked sensors, both ways of scoring.

The study scored models on their own training samples (``in_sample``); the package's
headline figures hold out whole recordings (``grouped_cv``, see
:meth:`Experiment.folds`). Fits depend only on the set of sensors, not on the ranking
that produced it (the two rankings share prefixes and always share M = 9), so each set
is fitted once per method and the metrics are filed under every (criterion, M) that
names it.
"""

from dataclasses import dataclass
import warnings

from lateral_line_estimator.analysis.methods import make_model, METHODS
from lateral_line_estimator.layout import SENSORS
from lateral_line_estimator.offline.training import grouped_cv_predict
import numpy as np
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning


@dataclass(frozen=True)
class SweepSettings:
    """
    How the sweep fits its models.

    ``n_trees`` is the forest size of the sweep's RF fits (the study's 500 are used for
    importance, the OOB curve and validation; see ``AnalysisSettings``), ``n_splits`` the
    number of grouped cross-validation folds, ``svr_max_samples`` SVR's training
    subsample, ``seed`` every random choice, ``methods`` the methods swept.
    """

    n_trees: int = 50
    n_splits: int = 5
    svr_max_samples: int = 3000
    seed: int = 0
    methods: tuple = METHODS


def sensor_sets(rankings):
    """
    Return ``{criterion: [sensors of M = 1, ..., M = len(ranking)]}`` from rankings.

    Each entry is the first M sensors of that criterion's ranking, in rank order.
    """
    return {criterion: [tuple(order[:m]) for m in range(1, len(order) + 1)]
            for criterion, order in rankings.items()}


def canonical(sensors):
    """Return a sensor set in ``layout.SENSORS`` order: the key and column order of fits."""
    return tuple(name for name in SENSORS if name in set(sensors))


def fit_predictions(model, X, y, folds, n_splits):
    """
    Return ``(fitted, in_sample, grouped_cv)`` for ``model`` on ``X``.

    ``fitted`` is one fit on all samples and ``in_sample`` its predictions (n,) on
    those same samples (the study's scoring); ``grouped_cv`` (n,) comes from
    :func:`grouped_cv_predict` over ``folds``. Convergence warnings are silenced: BPNN
    stops at the study's iteration count on purpose.
    """
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', ConvergenceWarning)
        fitted = clone(model).fit(X, y)
        grouped_cv = grouped_cv_predict(clone(model), X, y, folds, n_splits)
    return fitted, fitted.predict(X), grouped_cv


def sweep_task(method, state, X, y, folds, settings):
    """
    Fit one method on one feature matrix; return its predictions and fit facts.

    Returns ``{'in_sample': (n,), 'grouped_cv': (n,), 'facts': dict}`` where ``facts``
    holds REG's F-test (``f_statistic``, ``f_pvalue``) or SVR's training subsample size.
    """
    model = make_model(method, state, X.shape[1], n_trees=settings.n_trees,
                       svr_max_samples=settings.svr_max_samples, seed=settings.seed)
    n_splits = min(settings.n_splits, len(np.unique(folds)))
    fitted, in_sample, grouped_cv = fit_predictions(model, X, y, folds, n_splits)
    facts = {}
    if method == 'REG':
        facts = {'f_statistic': float(fitted.f_statistic_), 'f_pvalue': float(fitted.f_pvalue_)}
    elif method == 'SVR':
        facts = {'n_fit_samples': int(fitted.n_fit_samples_)}
    return {'in_sample': in_sample, 'grouped_cv': grouped_cv, 'facts': facts}
