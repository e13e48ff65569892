"""
Fitting a state's :class:`~lateral_line_estimator.estimation.uncertainty.StdCalibration`.

The calibration is fitted on held-out predictions (training's grouped cross-validation:
whole recordings the forest never saw), so that the published std means what a
controller takes it to mean: about 68 % of the errors within one std and about 95 %
within two, as for a normal error. For each floor on a grid the scale is found that
puts 68.3 % of the held-out errors within one std; of those pairs the one whose
two-std share is nearest 95.4 % wins. Matching the two shares directly, rather than a
normal likelihood, keeps a few gross errors (a window that caught the wrong harmonic)
from inflating every std.
"""

from lateral_line_estimator.estimation.uncertainty import StdCalibration, UNCALIBRATED
import numpy as np

#: Shares of a normal error within one and two standard deviations.
TARGET_COVERAGE = (0.6827, 0.9545)
#: Floors tried, as fractions of the errors' 68.3 % quantile (with a scale near 0 that
#: quantile alone would be the std).
_FLOOR_FRACTIONS = np.linspace(0.0, 1.0, 41)
#: Held-out rows used at most (every k-th): enough for shares to 0.01, fast.
_MAX_ROWS = 50_000
#: How the fit is described in the manifest.
METHOD = ('std = sqrt((std_scale * tree_std)^2 + std_floor^2), fitted on the grouped '
          'cross-validation out-of-fold predictions so that 68.3 % of the errors lie within '
          'one std and as near 95.4 % as possible within two')


def coverage(errors, std, multiple):
    """Return the share of ``|errors| <= multiple * std`` (NaN for no rows)."""
    errors = np.abs(np.asarray(errors, dtype=float))
    if errors.size == 0:
        return float('nan')
    return float(np.mean(errors <= multiple * np.asarray(std, dtype=float)))


def _scale_for(errors, tree_std, floor, target):
    """Return the smallest scale (bisection in log space) reaching ``target`` within 1 std."""
    low, high = -6.0, 6.0
    if coverage(errors, np.hypot(10.0 ** low * tree_std, floor), 1) >= target:
        return 10.0 ** low
    for _ in range(50):
        middle = 0.5 * (low + high)
        if coverage(errors, np.hypot(10.0 ** middle * tree_std, floor), 1) >= target:
            high = middle
        else:
            low = middle
    return 10.0 ** high


def fit_std_calibration(errors, tree_std):
    """
    Return ``(StdCalibration, fit record)`` for held-out ``errors`` and tree spreads.

    Both are (n,) in the state's SI unit. The record (manifest text) holds the method,
    the rows used and the one- and two-std shares reached on them. Without rows, or
    with errors all zero, the calibration is the raw tree spread.
    """
    errors = np.abs(np.asarray(errors, dtype=float))
    tree_std = np.asarray(tree_std, dtype=float)
    if errors.shape != tree_std.shape or errors.ndim != 1:
        raise ValueError(f'errors {errors.shape} and tree_std {tree_std.shape} must be the '
                         'same 1-D shape')
    keep = np.isfinite(errors) & np.isfinite(tree_std)
    errors, tree_std = errors[keep], tree_std[keep]
    step = max(1, len(errors) // _MAX_ROWS)
    errors, tree_std = errors[::step], tree_std[::step]
    if len(errors) == 0 or not errors.any():
        return UNCALIBRATED, {'method': 'none: no held-out errors to fit on'}
    quantile = float(np.quantile(errors, TARGET_COVERAGE[0]))
    best = None
    for floor in quantile * _FLOOR_FRACTIONS:
        scale = _scale_for(errors, tree_std, floor, TARGET_COVERAGE[0])
        std = np.hypot(scale * tree_std, floor)
        miss = abs(coverage(errors, std, 2) - TARGET_COVERAGE[1])
        if best is None or miss < best[0] - 1e-12:
            best = (miss, scale, floor)
    calibration = StdCalibration(scale=best[1], floor=best[2])
    std = calibration.apply(tree_std)
    return calibration, {'method': METHOD, 'rows': int(len(errors)),
                         'coverage_1std': coverage(errors, std, 1),
                         'coverage_2std': coverage(errors, std, 2)}
