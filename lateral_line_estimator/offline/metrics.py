"""
Accuracy metrics of state estimates, shared by training, evaluation and bag evaluation.

Metrics are in the state's SI unit (m, rad, Hz): ``mae`` the mean absolute error,
``r2`` the coefficient of determination, ``n`` the sample count and ``mae_per_value``
the MAE of the samples at each true value (the study's per-value check). Given the
estimates' standard deviations, ``coverage_1std`` and ``coverage_2std`` are the shares
of samples with ``|error| <= 1 std`` and ``<= 2 std`` (about 0.68 and 0.95 when the stds
mean what they say).
"""

from lateral_line_estimator.estimation.bundle import feature_limits
from lateral_line_estimator.estimation.settings import DEFAULTS
from lateral_line_estimator.layout import IMU_COLUMNS
from lateral_line_estimator.offline.samples import dataset_features, state_values
from lateral_line_estimator.offline.uncertainty import coverage
import numpy as np
from sklearn.metrics import mean_absolute_error, r2_score


def mae_per_value(truth, estimate, decimals=9):
    """
    Return ``{true value: MAE}`` over the samples at each distinct true value.

    True values are rounded to ``decimals`` so that grid values written to CSV and read
    back group together; keys are floats in the state's SI unit.
    """
    truth = np.round(np.asarray(truth, dtype=float), decimals)
    errors = np.abs(np.asarray(estimate, dtype=float) - truth)
    values, inverse = np.unique(truth, return_inverse=True)
    sums = np.bincount(inverse, weights=errors)
    counts = np.bincount(inverse)
    return {float(value): float(total / count)
            for value, total, count in zip(values, sums, counts)}


def regression_metrics(truth, estimate, per_value=True, std=None):
    """
    Return ``{'mae', 'r2', 'n'[, 'coverage_1std', 'coverage_2std'][, 'mae_per_value']}``.

    ``estimate`` against ``truth``, both (n,); ``std`` (n,) the estimates' standard
    deviations, if any. ``mae_per_value`` is a list of ``[true value, MAE]`` pairs (JSON
    keeps it exact).
    """
    truth = np.asarray(truth, dtype=float)
    estimate = np.asarray(estimate, dtype=float)
    if truth.shape != estimate.shape or truth.ndim != 1 or len(truth) == 0:
        raise ValueError(f'truth {truth.shape} and estimate {estimate.shape} must be the '
                         'same non-empty 1-D shape')
    metrics = {'mae': float(mean_absolute_error(truth, estimate)),
               'r2': float(r2_score(truth, estimate)) if len(np.unique(truth)) > 1
               else float('nan'),
               'n': int(len(truth))}
    if std is not None:
        metrics.update({f'coverage_{k}std': coverage(estimate - truth, std, k) for k in (1, 2)})
    if per_value:
        metrics['mae_per_value'] = [[value, mae] for value, mae
                                    in mae_per_value(truth, estimate).items()]
    return metrics


def evaluate_model(model, dataset, rate_hz, state=None, features_of=None,
                   range_margin=DEFAULTS.range_margin):
    """
    Return :func:`regression_metrics` of one state's model on a dataset, with ``in_range``.

    ``model`` is a :class:`StateModel` or a mixture's :class:`GatedModel`; for the
    latter the metrics add ``experts``, the share of rows each expert answered. The
    coverage figures use the model's calibrated std, as the estimator publishes it.
    ``in_range`` is the share of rows whose answering model's features all lie within
    its training range widened by ``range_margin`` (``bundle.feature_limits``): the
    rows the estimator would not flag ``OUT_OF_RANGE``. Every row counts in the other
    metrics, as the estimator publishes a flagged estimate's value too.
    ``features_of(spec)`` may supply the dataset's features (a cache shared by the
    states of one file); by default they are computed here.

    ``dataset`` is a study experiment file or a joint file (``datasets.read_dataset``)
    holding smoothed HPVs; features are formed recording by recording exactly as in
    training, and warm-up rows are left out. MAE per value only for a study file
    (``Dataset.swept``). A model on IMU features and a dataset without IMU columns
    is a ``ValueError`` naming the missing columns.
    """
    for spec in model.feature_specs:
        if spec.uses_imu and dataset.imu is None:
            raise ValueError(f'{dataset.path}: the model of {state or model.state} uses IMU '
                             f'features ({spec.label}) but the dataset has no IMU columns '
                             f'({", ".join(IMU_COLUMNS)})')
    if features_of is None:
        features_of = FeatureCache(dataset, rate_hz)
    keep = np.logical_and.reduce([np.isfinite(features_of(spec)).all(axis=1)
                                  for spec in model.feature_specs])
    truth = state_values(dataset, state or model.state)[keep]

    def inside(state_model, rows):
        low, high = feature_limits(state_model, range_margin)
        window = features_of(state_model.features)[keep][rows]
        return ((window >= low) & (window <= high)).all(axis=1)

    if not hasattr(model, 'gate'):
        estimate, std = model.predict_with_std(features_of(model.features)[keep])
        metrics = regression_metrics(truth, estimate, per_value=dataset.swept, std=std)
        metrics['in_range'] = float(np.mean(inside(model, slice(None))))
        return metrics
    estimate, std, chosen = model.predict_with_std_from(lambda spec: features_of(spec)[keep])
    metrics = regression_metrics(truth, estimate, per_value=dataset.swept, std=std)
    metrics['experts'] = {name: float(np.mean(chosen == index))
                          for index, name in enumerate(model.gate.experts)}
    metrics['in_range'] = float(sum(np.count_nonzero(inside(model.experts[name], chosen == index))
                                    for index, name in enumerate(model.gate.experts))
                                / len(chosen))
    return metrics


class FeatureCache:
    """A dataset's features per spec, each computed once (:func:`dataset_features`)."""

    def __init__(self, dataset, rate_hz):
        self._dataset, self._rate_hz, self._features = dataset, rate_hz, {}

    def __call__(self, spec):
        """Return the (n, k) features of ``spec`` for every row of the dataset."""
        if spec not in self._features:
            self._features[spec] = dataset_features(self._dataset, spec, self._rate_hz)
        return self._features[spec]
