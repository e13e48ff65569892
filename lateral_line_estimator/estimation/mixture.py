"""
Two expert bundles and a learned gate per state that picks which one answers.

The study's bundle is trained with one state varied at a time and the others nominal;
in a formation every state moves at once and its features leave the ranges it knows.
A bundle trained on that joint protocol works there but is far less accurate on the
study's protocol. A mixture bundle (docs/model_bundle.md) holds both as complete
bundles, its *experts*, and an :class:`ExpertGate` per state: a regression forest on a
0/1 label of windows, so its output is the share of training windows like this one
labelled for the first expert. At or above ``threshold`` the first expert answers,
below it the second; where the gate's own features cannot be formed (a sensor it reads
is missing) the ``fallback`` expert does. The shipped mixture's gate is one forest
shared by every state, labelled by the setting a window came from
(``offline.gate_training``).
"""

from dataclasses import dataclass, field

from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.estimation.forest import PackedForest
from lateral_line_estimator.estimation.uncertainty import UNCALIBRATED
import numpy as np

#: The estimator names a state's gate among its forests ``GATE_PREFIX + state``.
GATE_PREFIX = 'gate/'


@dataclass(frozen=True)
class ExpertGate:
    """
    The forest that picks, for a state, which expert answers on a window.

    ``experts`` names the expert at gate value 1 first and the one at 0 second;
    ``feature_min``/``feature_max`` (k,) the training range of its features; ``metrics``
    how well grouped cross-validation chose; ``dataset`` the data it learned from;
    ``hyperparameters`` the forest's limits.
    """

    features: FeatureSpec
    forest: PackedForest
    feature_min: np.ndarray
    feature_max: np.ndarray
    experts: tuple
    fallback: str
    threshold: float = 0.5
    metrics: dict = field(default_factory=dict)
    dataset: dict = field(default_factory=dict)
    hyperparameters: dict = field(default_factory=dict)
    #: The gate's output is a share, not a state: it publishes no std.
    uncertainty = UNCALIBRATED

    def choose(self, gate_values):
        """Return per gate value the index into :attr:`experts`; NaN picks the fallback."""
        values = np.asarray(gate_values, dtype=float)
        with np.errstate(invalid='ignore'):
            chosen = np.where(values >= self.threshold, 0, 1)
        return np.where(np.isfinite(values), chosen, self.experts.index(self.fallback))


@dataclass(frozen=True)
class GatedModel:
    """One state of a mixture bundle: each expert's model of it and its gate."""

    state: str
    unit: str
    experts: dict
    gate: ExpertGate

    @property
    def feature_specs(self):
        """Return the distinct feature specs this state needs: the experts' and the gate's."""
        return tuple(dict.fromkeys(
            [model.features for model in self.experts.values()] + [self.gate.features]))

    def warmup_samples(self, rate_hz):
        """Return the samples before every feature this state needs exists."""
        return max(spec.warmup_samples(rate_hz) for spec in self.feature_specs)

    def predict_with_std_from(self, features_of):
        """
        Return (state, calibrated std, chosen expert index), each (n,), for n samples.

        ``features_of(spec)`` returns the (n, k) feature rows of one of
        :attr:`feature_specs`; rows where the gate's features are not finite go to the
        gate's fallback expert.
        """
        gate_rows = features_of(self.gate.features)
        finite = np.isfinite(gate_rows).all(axis=1)
        values = np.full(len(gate_rows), np.nan)
        values[finite] = self.gate.forest.predict(gate_rows[finite])
        chosen = self.gate.choose(values)
        mean, std = np.full(len(chosen), np.nan), np.full(len(chosen), np.nan)
        for index, name in enumerate(self.gate.experts):
            rows = chosen == index
            if rows.any():
                model = self.experts[name]
                mean[rows], std[rows] = model.predict_with_std(features_of(model.features)[rows])
        return mean, std, chosen
