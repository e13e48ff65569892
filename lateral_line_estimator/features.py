"""
Features a state's forest sees, computed alike offline and on the robot.

A :class:`FeatureSpec` names a feature set and the state's ranked sensors; it
serialises into the model bundle's manifest. ``sample`` is the study's feature set: the
smoothed HPVs (Pa) of the ranked sensors at one sample. :class:`StreamFeatures` (one
sample at a time) and :func:`features_from_recording` (a whole recording) compute the
same numbers, with the same warm-up, so training and the live estimator agree.
"""

from dataclasses import dataclass

from lateral_line_estimator.layout import SENSORS
import numpy as np

#: Feature sets a spec may name. Window sets (issue 8) add entries here.
FEATURE_SETS = ('sample',)


@dataclass(frozen=True)
class FeatureSpec:
    """
    Which features one state's model takes.

    ``feature_set`` is one of :data:`FEATURE_SETS`; ``sensors`` the sensors in rank
    order (the first M_r of a ranking); ``window_s`` the window length in s of window
    feature sets (None for ``sample``).
    """

    feature_set: str
    sensors: tuple
    window_s: float = None

    def __post_init__(self):
        object.__setattr__(self, 'sensors', tuple(self.sensors))
        if self.feature_set not in FEATURE_SETS:
            raise ValueError(f'unknown feature set {self.feature_set!r}; known: '
                             f'{list(FEATURE_SETS)}')
        if not self.sensors:
            raise ValueError('a feature spec needs at least one sensor')
        unknown = [name for name in self.sensors if name not in SENSORS]
        if unknown:
            raise ValueError(f'unknown sensor(s) {unknown}; known: {list(SENSORS)}')
        if len(set(self.sensors)) != len(self.sensors):
            raise ValueError(f'sensors repeat in {list(self.sensors)}')
        if self.feature_set == 'sample' and self.window_s is not None:
            raise ValueError("feature set 'sample' takes no window_s")

    @property
    def sensor_indices(self):
        """Return the sensors' column indices in the nine-sensor arrays."""
        return tuple(SENSORS.index(name) for name in self.sensors)

    @property
    def names(self):
        """Return the feature names in column order (e.g. ``P0`` for its HPV in Pa)."""
        return tuple(self.sensors)

    @property
    def n_features(self):
        """Return the number of features."""
        return len(self.names)

    def warmup_samples(self, rate_hz):
        """Return how many samples precede the first complete feature vector."""
        return 0

    def to_dict(self):
        """Plain dict for the manifest."""
        return {'feature_set': self.feature_set, 'sensors': list(self.sensors),
                'm_r': len(self.sensors), 'window_s': self.window_s}

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; checks that ``m_r`` matches the sensors."""
        data = dict(data)
        m_r = data.pop('m_r', None)
        spec = cls(**data)
        if m_r is not None and m_r != len(spec.sensors):
            raise ValueError(f'm_r is {m_r} but {len(spec.sensors)} sensors are listed')
        return spec


class StreamFeatures:
    """Feature vectors from smoothed HPVs, one sample at a time."""

    def __init__(self, spec, rate_hz):
        self.spec = spec
        self.rate_hz = float(rate_hz)
        self._indices = np.array(spec.sensor_indices)
        self._seen = 0

    @property
    def warmup_samples(self):
        """Return how many samples are pushed before the first feature vector."""
        return self.spec.warmup_samples(self.rate_hz)

    def reset(self):
        """Forget the history (after a gap or a new tare)."""
        self._seen = 0

    def push(self, hpv_smoothed, imu=None):
        """
        Add one sample and return its features (k,) or None while warming up.

        ``hpv_smoothed`` is (9,) smoothed HPV in Pa (NaN for a missing sensor, which
        makes its features NaN); ``imu`` (6,) accelerometer m/s^2 and gyro rad/s, or
        None; the ``sample`` set ignores it.
        """
        self._seen += 1
        if self._seen <= self.warmup_samples:
            return None
        return np.asarray(hpv_smoothed, dtype=float)[self._indices]


def features_from_recording(hpv, imu, spec, rate_hz):
    """
    Return the features (T, k) of one recording, NaN rows during the warm-up.

    ``hpv`` is (T, 9) smoothed HPV in Pa of consecutive samples at ``rate_hz`` Hz;
    ``imu`` (T, 6) or None. Equal to :class:`StreamFeatures` pushed row by row.
    """
    hpv = np.asarray(hpv, dtype=float)
    if hpv.ndim != 2 or hpv.shape[1] != len(SENSORS):
        raise ValueError(f'hpv must be (T, {len(SENSORS)}) in Pa, got {hpv.shape}')
    features = hpv[:, list(spec.sensor_indices)].copy()
    features[:spec.warmup_samples(rate_hz)] = np.nan
    return features
