"""Synthetic study and joint datasets with known carrying sensors, for the analysis tests."""


from lateral_line_estimator.layout import STATE_SPECS, STATES
from lateral_line_estimator.offline.datasets import write_joint, write_metadata, write_study
import numpy as np

#: Synthetic HPV gain (Pa over the whole grid) per sensor: P0 strongest, then PL1.
GAINS = np.array([20.0, 8.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def _hpv(scaled, rng, count):
    """Return (count, 9) HPVs in Pa: GAINS times the scaled state plus recording noise."""
    offset = rng.normal(0.0, 0.3, 9)  # each recording's own offset, as after a tare
    return scaled * GAINS + offset + rng.normal(0.0, 1.0, (count, 9))


def write_synthetic_study(directory, state, recordings=5, samples=20, seed=0):
    """Write ``<state>.csv`` (+ pretreatment.json) whose HPVs P0 and PL1 carry the state."""
    rng = np.random.default_rng(seed)
    grid = np.asarray(STATE_SPECS[state].grid)
    values, recording, sample, hpv = [], [], [], []
    for value in grid:
        for number in range(recordings):
            values += [value] * samples
            recording += [number] * samples
            sample += list(range(samples))
            hpv.append(_hpv((value - grid.min()) / np.ptp(grid), rng, samples))
    write_study(directory / f'{state}.csv', state, values, recording, sample, np.vstack(hpv))
    write_metadata(directory, {'rate_hz': 50.0, 'simulated': True,
                               'smoothing': {'sigma_s': 0.04, 'width_sigmas': 3.0}})
    return directory / f'{state}.csv'


def write_synthetic_joint(directory, recordings=15, samples=12, seed=1):
    """Write joint.csv: every state on random grid values per recording; P0 carries A."""
    rng = np.random.default_rng(seed)
    values, hpv = [], []
    for _ in range(recordings):
        state = [rng.choice(STATE_SPECS[name].grid) for name in STATES]
        values += [state] * samples
        a_grid = np.asarray(STATE_SPECS['A'].grid)
        hpv.append(_hpv(state[STATES.index('A')] / a_grid.max(), rng, samples))
    write_joint(directory / 'joint.csv', np.array(values), np.repeat(np.arange(recordings),
                                                                     samples),
                np.tile(np.arange(samples), recordings), np.vstack(hpv))
    write_metadata(directory, {'rate_hz': 50.0, 'simulated': True,
                               'smoothing': {'sigma_s': 0.04, 'width_sigmas': 3.0}})
    return directory / 'joint.csv'
