"""C1, C2 and the rankings on hand-computed examples."""

from lateral_line_estimator.analysis import rank_sensors, sensitivity
from lateral_line_estimator.analysis.sensitivity import level_means
from lateral_line_estimator.layout import SENSORS
import numpy as np
import pytest


def _samples(means_per_level, repeats=4, seed=0):
    """Return (hpv, values): samples whose per-level means are exactly the given ones."""
    rng = np.random.default_rng(seed)
    levels = np.array([0.3, -0.1, 0.1])  # unsorted on purpose
    hpv, values = [], []
    for level, means in zip(levels, means_per_level):
        noise = rng.normal(0.0, 1.0, (repeats, len(means)))
        noise -= noise.mean(axis=0)  # keep the level means exact
        hpv.append(np.asarray(means) + noise)
        values += [level] * repeats
    order = rng.permutation(len(values))
    return np.vstack(hpv)[order], np.array(values)[order]


def test_c1_c2_match_a_hand_computation():
    # Means at the sorted levels -0.1, 0.1, 0.3 (given in the order 0.3, -0.1, 0.1):
    # sensor a: 0, 2, 6 -> D = 2, 4; C2 = 3 Pa; R = 6; C1 = 0.5
    # sensor b: 0, 4, 0 -> D = 4, 4; C2 = 4 Pa; R = 4; C1 = 1
    # sensor c: 5, 5, 5 -> C2 = 0; R = 0 -> C1 = 0 by definition
    hpv, values = _samples([[6.0, 0.0, 5.0], [0.0, 0.0, 5.0], [2.0, 4.0, 5.0]])
    criteria = sensitivity(hpv, values, sensors=('a', 'b', 'c'))
    assert criteria['C2'] == pytest.approx({'a': 3.0, 'b': 4.0, 'c': 0.0})
    assert criteria['C1'] == pytest.approx({'a': 0.5, 'b': 1.0, 'c': 0.0})


def test_level_means_sorts_levels():
    hpv, values = _samples([[6.0], [0.0], [2.0]])
    levels, means = level_means(hpv, values)
    assert levels.tolist() == pytest.approx([-0.1, 0.1, 0.3])
    assert means[:, 0] == pytest.approx([0.0, 2.0, 6.0])


def test_nine_sensor_default_and_ranking():
    rng = np.random.default_rng(1)
    values = np.repeat(np.arange(5.0), 50)
    gains = np.array([9.0, 7.0, 5.0, 3.0, 1.0, 8.0, 6.0, 4.0, 2.0])
    hpv = values[:, None] * gains[None, :] + rng.normal(0.0, 0.01, (len(values), 9))
    criteria = sensitivity(hpv, values)
    assert set(criteria['C2']) == set(SENSORS)
    assert rank_sensors(criteria['C2']) == ('P0', 'PR1', 'PL1', 'PR2', 'PL2', 'PR3', 'PL3',
                                            'PR4', 'PL4')
    # Linear means: every step is R / 4, so C1 = 0.25 for all sensors (up to the noise).
    assert list(criteria['C1'].values()) == pytest.approx([0.25] * 9, abs=1e-3)


def test_rank_ties_keep_layout_order():
    assert rank_sensors({'PR4': 1.0, 'P0': 1.0, 'PL2': 2.0}) == ('PL2', 'P0', 'PR4')


def test_one_level_is_an_error():
    with pytest.raises(ValueError, match='two or more'):
        sensitivity(np.ones((10, 9)), np.zeros(10))
