"""
Accuracy metrics of state estimates, shared by training, evaluation and bag evaluation.

Metrics are in the state's SI unit (m, rad, Hz): ``mae`` the mean absolute error,
``r2`` the coefficient of determination, ``n`` the sample count and ``mae_per_value``
the MAE of the samples at each true value (the study's per-value check). Given the
estimates' standard deviations, ``coverage_1std`` and ``coverage_2std`` are the shares
of samples with ``|error| <= 1 std`` and ``<= 2 std`` (about 0.68 and 0.95 when the stds
mean what they say).
"""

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


def evaluate_model(model, dataset, rate_hz, state=None):
    """
    Return :func:`regression_metrics` of one :class:`StateModel` on a dataset.

    The coverage figures use the model's calibrated std, as the estimator publishes it.

    ``dataset`` is a study experiment file or a joint file (``datasets.read_dataset``)
    holding smoothed HPVs; features are formed recording by recording exactly as in
    training, and warm-up rows are left out. MAE per value only for a study file
    (``Dataset.swept``). A model on IMU features and a dataset without IMU columns
    is a ``ValueError`` naming the missing columns.
    """
    if model.features.uses_imu and dataset.imu is None:
        raise ValueError(f'{dataset.path}: the model of {state or model.state} uses IMU features '
                         f'({model.features.label}) but the dataset has no IMU columns '
                         f'({", ".join(IMU_COLUMNS)})')
    features = dataset_features(dataset, model.features, rate_hz)
    keep = np.isfinite(features).all(axis=1)
    truth = state_values(dataset, state or model.state)[keep]
    estimate, std = model.predict_with_std(features[keep])
    return regression_metrics(truth, estimate, per_value=dataset.swept, std=std)
