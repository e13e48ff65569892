"""
One regression problem of the analysis: a state, its true value per sample, the HPVs.

A study experiment file (one state varied, the others nominal) gives one
:class:`Experiment`; a joint-protocol file (all seven states vary at once) gives one per
state, named ``joint:<state>``. Features, truth, recording groups and folds come from
``offline.samples``, so the analysis sees exactly what training sees, and
the feature matrix of any sensor set and feature set comes from
:meth:`Experiment.features` alone.
"""

from dataclasses import dataclass

from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.layout import STATE_SPECS
from lateral_line_estimator.offline.samples import (dataset_features, dataset_rate_hz,
                                                    recording_folds, recording_groups,
                                                    state_values)
import numpy as np

PROTOCOLS = ('study', 'joint')


@dataclass(frozen=True, eq=False)
class Experiment:
    """
    The samples of one state to regress, from a dataset of ``datasets.read_dataset``.

    ``protocol`` is 'study' (only ``state`` varies) or 'joint' (all states vary);
    ``source`` names the file for reports.
    """

    name: str
    state: str
    protocol: str
    dataset: object
    source: str = ''

    def __post_init__(self):
        if self.state not in STATE_SPECS:
            raise ValueError(f'unknown state {self.state!r}; known: {list(STATE_SPECS)}')
        if self.protocol not in PROTOCOLS:
            raise ValueError(f'unknown protocol {self.protocol!r}; known: {list(PROTOCOLS)}')

    @property
    def hpv(self):
        """Return the smoothed HPVs (n, 9) in Pa, ``layout.SENSORS`` order."""
        return np.asarray(self.dataset.hpv, dtype=float)

    @property
    def target(self):
        """Return the true value (n,) of the state, SI units."""
        return state_values(self.dataset, self.state)

    @property
    def n_samples(self):
        """Return the number of samples."""
        return len(self.target)

    @property
    def groups(self):
        """Return the recording id (n,) of each sample."""
        return recording_groups(self.dataset)

    @property
    def levels(self):
        """
        Return the grid value (SI) each sample belongs to, for per-value statistics.

        A study experiment's values lie on the grid already; joint-protocol values may
        lie anywhere, so each is snapped to the nearest value of the state's study grid.
        """
        if self.protocol == 'study':
            return self.target
        grid = np.asarray(STATE_SPECS[self.state].grid)
        return grid[np.abs(self.target[:, None] - grid[None, :]).argmin(axis=1)]

    def features(self, sensors, feature_set='sample'):
        """
        Return the feature matrix (n, k) of ``sensors`` (rank order) in ``feature_set``.

        Rows still warming up (window feature sets) are NaN.
        """
        spec = FeatureSpec(feature_set, tuple(sensors))
        return dataset_features(self.dataset, spec, dataset_rate_hz(self.dataset))

    def folds(self, n_splits=5):
        """Return the cross-validation fold of each sample (``samples.recording_folds``)."""
        return recording_folds(self.dataset, self.state, n_splits)


def experiments_from_dataset(dataset, source=''):
    """
    Return the experiments of a dataset read by ``datasets.read_dataset``.

    A study file (``values`` of shape (n,)) gives one experiment named after its state;
    a joint-protocol file (``values`` (n, 7)) one ``joint:<state>`` experiment per state.
    """
    if 'rate_hz' not in (dataset.metadata or {}):
        raise ValueError(f'{source or dataset.path}: the dataset directory has no '
                         'pretreatment.json with rate_hz (see docs/analysis.md)')
    values = np.asarray(dataset.values)
    names = list(dict.fromkeys(str(name) for name in np.atleast_1d(dataset.states)))
    if values.ndim == 1:
        if len(names) != 1:
            raise ValueError(f'{source}: a study experiment file varies one state, found '
                             f'{names}')
        return [Experiment(names[0], names[0], 'study', dataset, str(source))]
    return [Experiment(f'joint:{state}', state, 'joint', dataset, str(source))
            for state in names]
