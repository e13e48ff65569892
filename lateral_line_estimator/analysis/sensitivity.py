"""
Sensor sensitivity criteria C1 and C2 and the rankings they induce (METHOD.md).

For one experiment with p distinct values of the state, ``m_i(k)`` is sensor k's mean
HPV (Pa) at value i (values sorted), ``D_i(k) = |m_{i+1}(k) - m_i(k)|`` the step change
between neighbouring values and ``R(k) = max_i m_i(k) - min_i m_i(k)`` the range of the
means. ``C2(k) = mean_i D_i(k)`` is in Pa; ``C1(k) = C2(k) / R(k)`` is dimensionless.
"""

from lateral_line_estimator.layout import SENSORS
import numpy as np

CRITERIA = ('C1', 'C2')


def level_means(hpv, levels):
    """
    Return ``(values, means)``: the sorted distinct levels and each sensor's mean HPV.

    ``hpv`` is (n, sensors) in Pa, ``levels`` (n,) the state value of each sample (SI);
    ``means`` is (p, sensors) in Pa, row i the mean over the samples at ``values[i]``.
    """
    hpv = np.asarray(hpv, dtype=float)
    levels = np.asarray(levels, dtype=float)
    if hpv.ndim != 2 or levels.shape != (len(hpv),):
        raise ValueError(f'hpv must be (n, sensors) and levels (n,), got {hpv.shape} and '
                         f'{levels.shape}')
    values, inverse = np.unique(levels, return_inverse=True)
    counts = np.bincount(inverse)
    means = np.stack([np.bincount(inverse, weights=column) / counts for column in hpv.T],
                     axis=1)
    return values, means


def sensitivity(hpv, values, sensors=SENSORS):
    """
    Return ``{'C1': {sensor: C1}, 'C2': {sensor: C2 in Pa}}`` of one experiment.

    ``hpv`` is (n, len(sensors)) smoothed HPV in Pa and ``values`` (n,) the state value
    of each sample; at least two distinct values are needed. A sensor whose means do not
    change at all (R = 0) gets C1 = 0 rather than 0 / 0.
    """
    levels, means = level_means(hpv, values)
    if len(levels) < 2:
        raise ValueError('sensitivity needs samples at two or more state values, got '
                         f'{len(levels)}')
    if means.shape[1] != len(sensors):
        raise ValueError(f'hpv has {means.shape[1]} columns but {len(sensors)} sensors '
                         'are named')
    steps = np.abs(np.diff(means, axis=0)).mean(axis=0)
    spans = np.ptp(means, axis=0)
    normalised = np.divide(steps, spans, out=np.zeros_like(steps), where=spans > 0)
    return {'C1': {name: float(c) for name, c in zip(sensors, normalised)},
            'C2': {name: float(c) for name, c in zip(sensors, steps)}}


def rank_sensors(criterion_values):
    """
    Return the sensor names ordered by criterion value, largest first.

    ``criterion_values`` maps sensor name to value (one entry of :func:`sensitivity`'s
    result). Ties keep the fixed order of ``layout.SENSORS`` so a ranking is
    reproducible.
    """
    order = {name: index for index, name in enumerate(SENSORS)}
    return tuple(sorted(criterion_values,
                        key=lambda name: (-criterion_values[name], order.get(name, 0))))
