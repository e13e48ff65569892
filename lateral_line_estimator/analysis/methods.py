"""
The study's four regression methods with its settings (METHOD.md), as sklearn estimators.

- RF: random forest, ``n_trees`` bootstrap trees (the study used 500), each split
  choosing among ``max(1, floor(M / 3))`` of the M features, fully grown.
- SVR: epsilon-regression with an RBF kernel on standardised features and target
  (sklearn's defaults C = 1, epsilon = 0.1 then mean 0.1 standard deviations of the
  state, which is what makes one setting serve metres and radians alike); fitted on at
  most ``svr_max_samples`` random training samples because its fit is quadratic in n.
- BPNN: one hidden layer of the study's size per experiment, trained by
  back-propagation (Adam) for at most the study's number of epochs, on standardised
  features and target.
- REG: ordinary least squares with the F-test that the slopes are not all zero.
"""

import numpy as np
from scipy import stats
from sklearn.base import BaseEstimator, clone, RegressorMixin
from sklearn.compose import TransformedTargetRegressor
from sklearn.ensemble import RandomForestRegressor
from sklearn.linear_model import LinearRegression
from sklearn.neural_network import MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR
from sklearn.utils.validation import check_is_fitted

METHODS = ('RF', 'SVR', 'BPNN', 'REG')

#: The study's BPNN per experiment: (hidden neurons, training iterations).
BPNN_SETTINGS = {
    'd': (11, 150), 'A': (10, 250), 'f': (9, 150), 'phi': (6, 200),
    'alpha': (13, 400), 'beta': (6, 150), 'gamma': (10, 300),
}


class LinearRegressionFTest(LinearRegression):
    """
    Multiple linear regression ``Y = a0 + sum_k a_k X(k) + e`` with its overall F-test.

    After :meth:`fit`, ``f_statistic_`` is the F statistic of the null hypothesis that
    all slopes a_1..a_M are zero and ``f_pvalue_`` its p-value (``scipy.stats.f``), both
    on the training samples.
    """

    def fit(self, X, y, sample_weight=None):
        """Fit by least squares, then compute the F-test on the same samples."""
        super().fit(X, y, sample_weight=sample_weight)
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float)
        n, k = X.shape
        residual = float(np.sum((y - self.predict(X)) ** 2))
        explained = float(np.sum((y - y.mean()) ** 2)) - residual
        dof_model, dof_residual = k, n - k - 1
        if dof_residual <= 0:
            self.f_statistic_, self.f_pvalue_ = float('nan'), float('nan')
        elif residual == 0:
            self.f_statistic_, self.f_pvalue_ = float('inf'), 0.0
        else:
            self.f_statistic_ = (explained / dof_model) / (residual / dof_residual)
            self.f_pvalue_ = float(stats.f.sf(self.f_statistic_, dof_model, dof_residual))
        return self


class SubsampledRegressor(RegressorMixin, BaseEstimator):
    """
    Fit ``estimator`` on at most ``max_samples`` training samples drawn at random.

    For methods whose fit cost grows faster than n (SVR); prediction uses the fitted
    clone unchanged. ``random_state`` (int) makes the draw reproducible.
    """

    def __init__(self, estimator, max_samples=3000, random_state=0):
        self.estimator = estimator
        self.max_samples = max_samples
        self.random_state = random_state

    def fit(self, X, y):
        """Fit a clone of ``estimator`` on the subsample; record its size."""
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float)
        rows = np.arange(len(X))
        if self.max_samples is not None and len(X) > self.max_samples:
            rng = np.random.default_rng(self.random_state)
            rows = np.sort(rng.choice(len(X), self.max_samples, replace=False))
        self.estimator_ = clone(self.estimator).fit(X[rows], y[rows])
        self.n_fit_samples_ = len(rows)
        return self

    def predict(self, X):
        """Predict with the fitted clone."""
        check_is_fitted(self, 'estimator_')
        return self.estimator_.predict(X)


def _standardised(regressor):
    """Wrap ``regressor`` so it sees standardised features and a standardised target."""
    return TransformedTargetRegressor(make_pipeline(StandardScaler(), regressor),
                                      transformer=StandardScaler())


def make_model(method, state, n_features, n_trees=500, svr_max_samples=3000, seed=0):
    """
    Return an unfitted estimator for ``method`` with the study's settings for ``state``.

    ``n_features`` is M, the number of sensors (features) the model will see; ``n_trees``
    the forest size; ``svr_max_samples`` SVR's training subsample (None: all); ``seed``
    fixes every random choice.
    """
    if method == 'RF':
        return RandomForestRegressor(n_estimators=n_trees,
                                     max_features=max(1, n_features // 3),
                                     bootstrap=True, oob_score=False,
                                     random_state=seed, n_jobs=1)
    if method == 'SVR':
        return SubsampledRegressor(_standardised(SVR(kernel='rbf')),
                                   max_samples=svr_max_samples, random_state=seed)
    if method == 'BPNN':
        if state not in BPNN_SETTINGS:
            raise ValueError(f'no BPNN settings for state {state!r}; known: '
                             f'{sorted(BPNN_SETTINGS)}')
        hidden, iterations = BPNN_SETTINGS[state]
        return _standardised(MLPRegressor(hidden_layer_sizes=(hidden,), solver='adam',
                                          max_iter=iterations, random_state=seed))
    if method == 'REG':
        return LinearRegressionFTest()
    raise ValueError(f'unknown method {method!r}; known: {list(METHODS)}')
