"""Calibrated standard deviations: the fit, the coverage figures, and training's use of them."""

from lateral_line_estimator.estimation.uncertainty import StdCalibration, UNCALIBRATED
from lateral_line_estimator.offline.metrics import regression_metrics
from lateral_line_estimator.offline.uncertainty import coverage, fit_std_calibration
import numpy as np
import pytest


def test_coverage_counts_errors_within_the_multiple():
    errors = np.array([-0.5, 1.0, 1.5, -3.0])
    assert coverage(errors, np.ones(4), 1) == 0.5
    assert coverage(errors, np.ones(4), 2) == 0.75
    assert np.isnan(coverage([], [], 1))


def test_fit_recovers_a_known_scale_and_floor():
    rng = np.random.default_rng(0)
    tree_std = rng.uniform(0.01, 0.2, 40_000)
    true_std = np.hypot(3.0 * tree_std, 0.05)
    errors = rng.normal(0.0, true_std)
    calibration, record = fit_std_calibration(errors, tree_std)
    assert calibration.scale == pytest.approx(3.0, rel=0.1)
    assert calibration.floor == pytest.approx(0.05, abs=0.02)
    assert record['coverage_1std'] == pytest.approx(0.683, abs=0.005)
    assert record['coverage_2std'] == pytest.approx(0.954, abs=0.01)
    # The raw spread is three times too small: it covers far fewer errors.
    assert coverage(errors, tree_std, 1) < 0.35


def test_heavy_tails_trade_the_one_std_share_for_the_two_std_share():
    rng = np.random.default_rng(2)
    tree_std = rng.uniform(0.05, 0.1, 40_000)
    errors = tree_std * rng.laplace(0.0, 1.0, 40_000)
    calibration, record = fit_std_calibration(errors, tree_std)
    # Pinning one std at 68.3 % would leave about 89 % within two; the fit gives both
    # shares their tolerance.
    assert 0.6 <= record['coverage_1std'] <= 0.8
    assert 0.9 <= record['coverage_2std'] <= 0.98


def test_heavy_tails_do_not_inflate_every_std():
    rng = np.random.default_rng(1)
    tree_std = np.full(20_000, 0.1)
    errors = rng.normal(0.0, 0.1, 20_000)
    errors[:400] = 50.0   # 2 % gross errors
    calibration, record = fit_std_calibration(errors, tree_std)
    std = calibration.apply(tree_std)
    assert 0.6 <= coverage(errors, std, 1) <= 0.8
    assert np.median(std) < 0.2


def test_nothing_to_fit_on_gives_the_raw_spread():
    calibration, record = fit_std_calibration(np.zeros(10), np.ones(10))
    assert calibration == UNCALIBRATED
    assert record['method'].startswith('none')
    with pytest.raises(ValueError, match='same 1-D shape'):
        fit_std_calibration(np.zeros(3), np.ones(4))


def test_calibration_values_are_checked():
    assert StdCalibration(2.0, 0.1).apply(np.array([0.0, 1.0])) == pytest.approx([0.1,
                                                                                  2.0025],
                                                                                 rel=1e-3)
    for scale, floor in ((0.0, 0.0), (-1.0, 0.0), (1.0, -0.1), (float('nan'), 0.0),
                         (True, 0.0)):
        with pytest.raises(ValueError):
            StdCalibration(scale, floor)


def test_regression_metrics_report_coverage_only_with_stds():
    truth = np.array([0.0, 1.0, 2.0, 3.0])
    estimate = truth + np.array([0.1, -0.3, 0.5, 0.0])
    assert 'coverage_1std' not in regression_metrics(truth, estimate)
    metrics = regression_metrics(truth, estimate, std=np.full(4, 0.2))
    assert metrics['coverage_1std'] == 0.5
    assert metrics['coverage_2std'] == 0.75
