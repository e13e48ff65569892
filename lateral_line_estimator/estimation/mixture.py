"""
Two expert bundles and a learned gate per state that picks which one answers.

The study's bundle is trained with one state varied at a time and the others nominal;
in a formation every state moves at once and its features leave the ranges it knows.
A bundle trained on that joint protocol works there but is far less accurate on the
study's protocol. A mixture bundle (docs/model_bundle.md) holds both as complete
bundles, its *experts*, and an :class:`ExpertGate` per state: a regression forest on a
0/1 label of windows, so its output is the (weighted) share of training windows like
this one labelled for the first expert. At or above ``threshold`` the first expert
answers, below it the second; where the gate's own features cannot be formed (a sensor
it reads is missing) the ``fallback`` expert does. The shipped mixture has a gate per
state, which lets the study's expert answer a state only where the window looks like
that state's own experiment or the nominal values (``offline.gate_training``); so in
one frame some states may come from one expert and the rest from the other.

Over time an :class:`ExpertHold` stands between the gate and the estimates: an expert
with a hold time in :attr:`ExpertGate.hold_s` keeps answering until the gate has
preferred the other for that long, by the frames' stamps. In a formation a few states
at a time pass near their nominal values, and for some seconds the window looks like
the study's protocol to the gate although the joint expert is the better one there
(docs/formation.md has the measurements).
"""

from dataclasses import dataclass, field
import math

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
    ``hyperparameters`` the forest's limits; ``hold_s`` {expert: s}, how long the gate
    must prefer the other expert before that one stops answering (:class:`ExpertHold`;
    an expert not named has none).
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
    hold_s: dict = field(default_factory=dict)
    #: The gate's output is a share, not a state: it publishes no std.
    uncertainty = UNCALIBRATED

    def choose_one(self, gate_value):
        """Return the index into :attr:`experts` for one gate value; NaN picks the fallback."""
        if not math.isfinite(gate_value):
            return self.experts.index(self.fallback)
        return 0 if gate_value >= self.threshold else 1

    def choose(self, gate_values):
        """Return :meth:`choose_one` of every gate value, in the shape of ``gate_values``."""
        # One rule for the estimator's frames and for batches: no numpy version to drift.
        values = np.asarray(gate_values, dtype=float)
        return np.array([self.choose_one(value) for value in values.ravel().tolist()],
                        dtype=np.intp).reshape(values.shape)


class ExpertHold:
    """
    A gate's choice over a stream of frames, with hold times.

    ``experts`` are the gate's expert names in its order, ``hold_s`` {expert: s} as
    :attr:`ExpertGate.hold_s`. :meth:`choose` takes the index of the expert the gate
    prefers on a frame and returns the index of the one that answers: the expert
    answering goes on answering until the gate has preferred the other on every frame
    for at least the answering expert's hold time, measured between frame stamps (ns);
    an expert without one gives way at once.
    """

    def __init__(self, experts, hold_s):
        self._hold_ns = [round(hold_s.get(name, 0.0) * 1e9) for name in experts]
        self.clear()

    def clear(self):
        """Forget the choice (the stream restarted): the next frame's choice answers."""
        self._current = None
        self._other_since_ns = None

    def choose(self, preferred, stamp_ns):
        """Return the index of the expert that answers at ``stamp_ns`` (ns)."""
        if self._current is None or preferred == self._current:
            self._current, self._other_since_ns = preferred, None
        else:
            if self._other_since_ns is None:
                self._other_since_ns = stamp_ns
            if stamp_ns - self._other_since_ns >= self._hold_ns[self._current]:
                self._current, self._other_since_ns = preferred, None
        return self._current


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
