"""
The study's 80/20 validation: a random split of the samples, test MAE per true value.

The study checked yaw and amplitude this way. A random split puts samples of the same
recording (250 strongly correlated consecutive samples) on both sides, so it overstates
accuracy; it is reported for comparison with the study, next to grouped CV.
"""

from lateral_line_estimator.analysis.scoring import score
from sklearn.base import clone
from sklearn.model_selection import train_test_split


def holdout_validation(model, X, y, levels, test_fraction=0.2, seed=0):
    """
    Fit ``model`` on a random (1 - test_fraction) of the samples; score the rest.

    ``X`` (n, k) features, ``y`` (n,) truth (SI), ``levels`` (n,) each sample's grid
    value. Returns :func:`scoring.score` of the test samples (with ``mae_per_value``)
    plus ``n_train`` and ``test_fraction``.
    """
    train, test = train_test_split(range(len(y)), test_size=test_fraction,
                                   random_state=seed, shuffle=True)
    fitted = clone(model).fit(X[train], y[train])
    metrics = score(y[test], fitted.predict(X[test]), levels[test])
    metrics.update(n_train=len(train), test_fraction=test_fraction)
    return metrics
