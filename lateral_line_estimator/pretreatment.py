"""
Pretreatment of raw pressure streams, shared by datasets, training, evaluation and nodes.

The study smoothed its hydrodynamic pressure variations (HPVs) with a Gaussian window.
On the robot no future samples exist, so the window here is causal: the smoothed value
at sample ``t`` is a Gaussian-weighted mean of samples ``t, t-1, ..., t-n+1``. Offline
(batch) and online (streaming) smoothing run the same arithmetic in the same order, so
they give bit-identical numbers: a model never sees features other than those it was
trained on.
"""

from dataclasses import asdict, dataclass
import math

import numpy as np


@dataclass(frozen=True)
class SmoothingSettings:
    """
    Causal Gaussian smoothing.

    ``sigma_s`` is the Gaussian's standard deviation in seconds; the window reaches
    ``width_sigmas`` standard deviations into the past.
    """

    sigma_s: float = 0.04
    width_sigmas: float = 3.0

    def __post_init__(self):
        if not (self.sigma_s > 0 and math.isfinite(self.sigma_s)):
            raise ValueError(f'sigma_s must be a positive number of seconds, got {self.sigma_s}')
        if not (self.width_sigmas > 0 and math.isfinite(self.width_sigmas)):
            raise ValueError(f'width_sigmas must be positive, got {self.width_sigmas}')

    def weights(self, rate_hz):
        """Return the normalised weights; ``weights[k]`` multiplies sample ``t - k``."""
        if not rate_hz > 0:
            raise ValueError(f'rate_hz must be positive, got {rate_hz}')
        sigma = self.sigma_s * rate_hz
        lags = np.arange(int(math.floor(self.width_sigmas * sigma)) + 1, dtype=float)
        weights = np.exp(-0.5 * (lags / sigma) ** 2)
        return weights / weights.sum()

    def window_samples(self, rate_hz):
        """Return the number of samples the window spans at ``rate_hz``."""
        return len(self.weights(rate_hz))

    def to_dict(self):
        """Plain dict for JSON files (datasets, manifests)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; unknown keys raise ``TypeError``."""
        return cls(**data)


def tare_reference(still_pressures):
    """
    Return the per-sensor tare: the mean of samples taken in still water.

    ``still_pressures`` is (T, 9) absolute pressure in Pa, flow and fin stopped, at the
    posture the recording will hold. Subtracting the result turns absolute pressures
    into hydrodynamic pressure variations (HPVs) relative to still water, which is what
    the study's HPVs and the models are.
    """
    still_pressures = np.asarray(still_pressures, dtype=float)
    if still_pressures.ndim != 2 or len(still_pressures) == 0:
        raise ValueError('tare needs a (T, sensors) array with at least one still-water sample')
    return still_pressures.mean(axis=0)


def _weighted_sum(history, weights):
    """
    Sum ``weights[k] * history[-1 - k]`` in order k = 0, 1, ...; history is time-first.

    Batch and streaming smoothing both end here, which is what makes them identical.
    """
    total = weights[0] * history[-1]
    for k in range(1, len(weights)):
        total = total + weights[k] * history[-1 - k]
    return total


def smooth_causal(samples, rate_hz, settings=SmoothingSettings()):
    """
    Smooth a recording along axis 0 with the causal Gaussian window.

    ``samples`` has time on axis 0 (any trailing shape, e.g. (T, 9) pressures in Pa).
    The first ``n - 1`` outputs, before the window is full, use the available samples
    with renormalised weights; callers that need full windows drop them.
    """
    samples = np.asarray(samples, dtype=float)
    weights = settings.weights(rate_hz)
    n = len(weights)
    out = np.empty_like(samples)
    count = len(samples)
    if count >= n:
        total = weights[0] * samples[n - 1:]
        for k in range(1, n):
            total = total + weights[k] * samples[n - 1 - k:count - k]
        out[n - 1:] = total
    for t in range(min(n - 1, count)):
        partial = weights[:t + 1]
        out[t] = _weighted_sum(samples[:t + 1], partial / partial.sum())
    return out


class StreamingSmoother:
    """Sample-by-sample causal Gaussian smoothing, identical to :func:`smooth_causal`."""

    def __init__(self, rate_hz, settings=SmoothingSettings()):
        self._weights = settings.weights(rate_hz)
        self._history = []

    @property
    def window_samples(self):
        """Return the number of samples the window spans."""
        return len(self._weights)

    @property
    def is_full(self):
        """Return True once the window holds ``window_samples`` samples."""
        return len(self._history) >= len(self._weights)

    def reset(self):
        """Forget the history (after a gap in the stream)."""
        self._history.clear()

    def push(self, sample):
        """Add one sample (array of any shape) and return the smoothed sample."""
        self._history.append(np.asarray(sample, dtype=float))
        n = len(self._weights)
        if len(self._history) > n:
            del self._history[0]
        if len(self._history) == n:
            return _weighted_sum(self._history, self._weights)
        partial = self._weights[:len(self._history)]
        return _weighted_sum(self._history, partial / partial.sum())
