"""
Fitting a state's :class:`~lateral_line_estimator.estimation.uncertainty.StdCalibration`.

The calibration is fitted on held-out predictions (training's grouped cross-validation:
whole recordings the forest never saw), so that the published std means what a
controller takes it to mean: about 68 % of the errors within one std and 95 % within
two, as for a normal error. Forest errors are heavier-tailed than normal: a std that
puts 68.3 % within one leaves only 83 to 91 % within two on the study's data. So the
fit looks over a grid of scales and floors for the pair whose two shares lie nearest
the normal ones, each share's miss counted in units of its tolerance (0.1 for the
one-std share, 0.04 for the two-std share: the 0.6-0.8 and 0.9-0.98 a controller can
live with). Matching the shares, rather than a normal likelihood, keeps a few gross
errors (a window that caught the wrong harmonic) from inflating every std.
"""

from lateral_line_estimator.estimation.uncertainty import StdCalibration, UNCALIBRATED
import numpy as np

#: Shares of a normal error within one and two standard deviations.
TARGET_COVERAGE = (0.6827, 0.9545)
#: How far each share may miss, in the objective's units (see the module docstring).
COVERAGE_TOLERANCE = (0.1, 0.04)
#: Scales tried, as multiples of the one that alone puts 68.3 % within one tree spread.
_SCALE_FACTORS = 10.0 ** np.linspace(-0.5, 0.5, 61)
#: Floors tried, as fractions of the errors' 68.3 % quantile (with a scale near 0 that
#: quantile alone would be the std).
_FLOOR_FRACTIONS = np.linspace(0.0, 1.0, 21)
#: Held-out rows used at most (every k-th): enough for shares to 0.01, fast.
_MAX_ROWS = 50_000
#: How the fit is described in the manifest (``{fitted_on}``: what it was fitted on).
METHOD = ('std = sqrt((std_scale * tree_std)^2 + std_floor^2), fitted on {fitted_on}: the '
          'pair whose shares of errors within one and two stds lie nearest 68.3 % and '
          '95.4 % (misses in units of 0.1 and 0.04)')
#: What ``train`` fits on.
OUT_OF_FOLD = 'the grouped cross-validation out-of-fold predictions'


def coverage(errors, std, multiple):
    """Return the share of ``|errors| <= multiple * std`` (NaN for no rows)."""
    errors = np.abs(np.asarray(errors, dtype=float))
    if errors.size == 0:
        return float('nan')
    return float(np.mean(errors <= multiple * np.asarray(std, dtype=float)))


def _base_scale(errors, tree_std):
    """Return the scale that alone puts 68.3 % of the errors within one tree spread."""
    spread = np.maximum(tree_std, np.finfo(float).tiny)
    return float(np.quantile(errors / spread, TARGET_COVERAGE[0]))


def _miss(errors, std):
    """Return the objective: the two shares' squared misses in units of their tolerance."""
    return sum(((coverage(errors, std, k) - target) / tolerance) ** 2
               for k, target, tolerance in zip((1, 2), TARGET_COVERAGE, COVERAGE_TOLERANCE))


def fit_std_calibration(errors, tree_std, fitted_on=OUT_OF_FOLD):
    """
    Return ``(StdCalibration, fit record)`` for held-out ``errors`` and tree spreads.

    Both are (n,) in the state's SI unit; ``fitted_on`` says where they come from. The
    record (manifest text) holds the method, the rows used and the one- and two-std
    shares reached on them. Without rows, or with errors all zero, the calibration is
    the raw tree spread.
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
    base = _base_scale(errors, tree_std)
    # Trees that agree on most rows leave the floor alone to carry the std.
    scales = base * _SCALE_FACTORS if 0 < base < 1e12 else (1.0,)
    best = None
    for floor in quantile * _FLOOR_FRACTIONS:
        for scale in scales:
            miss = _miss(errors, np.hypot(scale * tree_std, floor))
            if best is None or miss < best[0] - 1e-12:
                best = (miss, scale, floor)
    calibration = StdCalibration(scale=best[1], floor=best[2])
    std = calibration.apply(tree_std)
    return calibration, {'method': METHOD.format(fitted_on=fitted_on), 'rows': int(len(errors)),
                         'coverage_1std': coverage(errors, std, 1),
                         'coverage_2std': coverage(errors, std, 2)}
