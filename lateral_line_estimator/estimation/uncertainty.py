"""
The published standard deviation of an estimate: the forest's tree spread, calibrated.

The spread of a forest's trees around their mean says how much the trees disagree, not
how far the mean is from the truth: on data where several states vary at once it is
several times too small (the error is mostly bias that every tree shares), elsewhere it
can be too large. Each state's model therefore carries a :class:`StdCalibration`
fitted on held-out predictions at training time (``offline.uncertainty``), and the
estimator publishes

    std = sqrt((scale * tree_std)^2 + floor^2)

in the state's SI unit: ``scale`` stretches the trees' own judgement, ``floor`` is the
error that remains where the trees agree. A bundle without a calibration gets scale 1
and floor 0, the raw tree spread.
"""

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class StdCalibration:
    """``scale`` (dimensionless, > 0) and ``floor`` (state's SI unit, >= 0) of the std."""

    scale: float = 1.0
    floor: float = 0.0

    def __post_init__(self):
        for name in ('scale', 'floor'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f'{name} must be a finite number, got {value!r}')
        if not self.scale > 0 or not self.floor >= 0:
            raise ValueError(f'scale must be > 0 and floor >= 0, got {self.scale}, {self.floor}')

    def apply(self, tree_std):
        """Return the calibrated std for tree spreads ``tree_std`` (float or array)."""
        return np.sqrt(np.square(self.scale * tree_std) + self.floor * self.floor)

    def to_dict(self):
        """Plain dict for the manifest."""
        return {'std_scale': float(self.scale), 'std_floor': float(self.floor)}

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; other keys (how it was fitted) are ignored."""
        return cls(scale=data['std_scale'], floor=data['std_floor'])


#: What a bundle without a calibration publishes: the raw tree spread.
UNCALIBRATED = StdCalibration()
