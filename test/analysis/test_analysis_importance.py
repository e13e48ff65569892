"""Per-tree OOB rows, permutation importance I_k and the OOB error curve."""

from lateral_line_estimator.analysis import oob_error_curve, oob_permutation_importance
from lateral_line_estimator.analysis.importance import oob_rows
import numpy as np
import pytest
from sklearn.ensemble import RandomForestRegressor


@pytest.fixture(scope='module')
def fitted():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(600, 4))
    y = np.sin(2.0 * X[:, 2]) + 0.3 * X[:, 0] + rng.normal(0.0, 0.05, 600)
    forest = RandomForestRegressor(n_estimators=40, max_features=2, oob_score=True,
                                   random_state=0).fit(X, y)
    return forest, X, y


def test_oob_rows_are_the_complement_of_the_bootstrap(fitted):
    forest, X, _ = fitted
    for drawn, rows in zip(forest.estimators_samples_, oob_rows(forest, len(X))):
        assert not set(rows) & set(drawn)
        assert set(rows) | set(drawn) == set(range(len(X)))
        assert 0.3 < len(rows) / len(X) < 0.45  # about exp(-1) of the samples


def test_importance_ranks_the_informative_features(fitted):
    forest, X, y = fitted
    result = oob_permutation_importance(forest, X, y, seed=0)
    importance = result['importance']
    assert np.argmax(importance) == 2
    assert importance[0] > max(importance[1], importance[3])
    assert result['mean_delta_mse'][2] > 0.5  # permuting the sine feature costs its variance
    # I_k is the mean increase over its spread between trees.
    assert importance == pytest.approx(result['mean_delta_mse'] / result['std_delta_mse'])


def test_importance_of_an_unused_feature_is_zero():
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.normal(size=200), np.zeros(200)])
    forest = RandomForestRegressor(n_estimators=10, random_state=0).fit(X, X[:, 0])
    result = oob_permutation_importance(forest, X, X[:, 0])
    assert result['importance'][1] == 0.0 and result['importance'][0] > 1.0


def test_oob_curve_ends_at_sklearns_oob_error(fitted):
    forest, X, y = fitted
    trees, mse = oob_error_curve(forest, X, y, [1, 5, 20, 40])
    assert trees.tolist() == [1, 5, 20, 40]
    assert mse[-1] == pytest.approx(np.mean((forest.oob_prediction_ - y) ** 2), rel=1e-9)
    assert mse[-1] < mse[0]
    with pytest.raises(ValueError, match='1..40'):
        oob_error_curve(forest, X, y, [41])
