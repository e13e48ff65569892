"""The four regression methods carry the study's settings; REG's F-test is right."""

from lateral_line_estimator.analysis import BPNN_SETTINGS, make_model, METHODS
from lateral_line_estimator.analysis.methods import LinearRegressionFTest, SubsampledRegressor
import numpy as np
import pytest
from scipy import stats
from sklearn.linear_model import LinearRegression


@pytest.mark.parametrize('m, expected', [(1, 1), (2, 1), (3, 1), (5, 1), (6, 2), (9, 3)])
def test_rf_split_features_are_a_third_of_m(m, expected):
    forest = make_model('RF', 'alpha', m, n_trees=7)
    assert forest.max_features == expected
    assert forest.n_estimators == 7
    assert forest.bootstrap and forest.max_depth is None


@pytest.mark.parametrize('state', sorted(BPNN_SETTINGS))
def test_bpnn_hidden_size_and_iterations_per_state(state):
    network = make_model('BPNN', state, 4).regressor[-1]
    assert network.hidden_layer_sizes == (BPNN_SETTINGS[state][0],)
    assert network.max_iter == BPNN_SETTINGS[state][1]
    assert BPNN_SETTINGS['alpha'] == (13, 400) and BPNN_SETTINGS['phi'] == (6, 200)


def test_f_test_equals_simple_regression_for_one_feature():
    rng = np.random.default_rng(0)
    x = rng.normal(size=200)
    y = 0.3 * x + rng.normal(size=200)
    model = LinearRegressionFTest().fit(x[:, None], y)
    reference = stats.linregress(x, y)
    # With one regressor the overall F statistic is the square of the slope's t.
    t = reference.slope / reference.stderr
    assert model.f_statistic_ == pytest.approx(t ** 2, rel=1e-9)
    assert model.f_pvalue_ == pytest.approx(reference.pvalue, rel=1e-6)
    assert model.coef_ == pytest.approx(LinearRegression().fit(x[:, None], y).coef_)


def test_f_test_of_pure_noise_is_not_significant_and_of_signal_is():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 3))
    assert LinearRegressionFTest().fit(X, rng.normal(size=300)).f_pvalue_ > 0.01
    assert LinearRegressionFTest().fit(X, X @ [1.0, 2.0, 0.0]
                                       + rng.normal(size=300)).f_pvalue_ < 1e-12


def test_svr_fits_on_its_subsample_only():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 2))
    y = X[:, 0] * 0.01  # a target in metres: the standardised SVR still fits it
    model = make_model('SVR', 'd', 2, svr_max_samples=100).fit(X, y)
    assert isinstance(model, SubsampledRegressor) and model.n_fit_samples_ == 100
    assert np.corrcoef(model.predict(X), y)[0, 1] > 0.95


def test_every_method_fits_and_unknown_is_rejected():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(120, 3))
    y = X[:, 0] - 0.5 * X[:, 1]
    for method in METHODS:
        estimate = make_model(method, 'A', 3, n_trees=5, svr_max_samples=50).fit(X, y)
        assert estimate.predict(X).shape == (120,)
    with pytest.raises(ValueError, match='unknown method'):
        make_model('GBM', 'A', 3)
