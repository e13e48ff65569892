"""
What the sensors add to the true pressure: MS5803-01BA noise, offset, drift, turbulence.

The flume's own turbulence is here too, and the sensors' temperature readings.

Each component draws from its own random stream, so drawing one block of ``n`` samples
or several smaller blocks gives the same numbers: a real-time board and a batch run of
the same seed agree sample for sample.
"""

from lateral_line_estimator.sim.config import MS5803_OSR
import numpy as np
from scipy import signal
from scipy.spatial.distance import cdist

#: Seconds the turbulence filter runs at construction, so it starts stationary.
_TURBULENCE_SETTLE_S = 2.0


class PressureSensorNoise:
    """
    Noise of the nine pressure sensors and of the flume, continued across calls.

    ``positions_m`` (p, 3) are the sensors in body axes (for the turbulence's spatial
    correlation); ``seed`` a ``numpy.random.SeedSequence``.
    """

    def __init__(self, config, rate_hz, positions_m, seed):
        offset_seed, white_seed, drift_seed, turbulence_seed, temperature_seed = seed.spawn(5)
        count = len(positions_m)
        self.osr = config.osr_for_rate(rate_hz)
        self.white_rms_pa = MS5803_OSR[self.osr].noise_pa
        self.offset_pa = np.random.default_rng(offset_seed).normal(
            0.0, config.sensor_offset_pa, count)
        temperature_rng = np.random.default_rng(temperature_seed)
        self._temperature = config.water_temperature_c + temperature_rng.normal(
            0.0, config.temperature_offset_c, count)
        self._temperature_rng = temperature_rng
        self._temperature_noise_c = config.temperature_noise_c
        self._white_rng = np.random.default_rng(white_seed)
        self._drift_rng = np.random.default_rng(drift_seed)
        self._drift_step_pa = config.drift_pa_per_sqrt_min / np.sqrt(60.0 * rate_hz)
        self._drift_pa = np.zeros(count)

        self._turbulence_rng = np.random.default_rng(turbulence_seed)
        self._b, self._a = signal.butter(2, config.turbulence_cutoff_hz / (rate_hz / 2.0))
        impulse = signal.lfilter(self._b, self._a, np.r_[1.0, np.zeros(int(20 * rate_hz))])
        self._turbulence_scale = config.turbulence_rms_pa / np.sqrt(np.sum(impulse ** 2))
        distance = cdist(positions_m, positions_m)
        self._mixing = np.linalg.cholesky(np.exp(-distance / config.turbulence_correlation_m))
        self._filter_state = np.zeros((max(len(self._a), len(self._b)) - 1, count))
        self.turbulence(int(_TURBULENCE_SETTLE_S * rate_hz))

    def white(self, count):
        """Return (count, p) white sensor noise, Pa RMS of the OSR."""
        return self._white_rng.standard_normal((count, len(self.offset_pa))) * self.white_rms_pa

    def drift(self, count):
        """Return the (count, p) random-walk drift of the sensors, Pa, continuing the last call."""
        steps = self._drift_rng.standard_normal((count, len(self._drift_pa))) * self._drift_step_pa
        walk = np.cumsum(np.vstack([self._drift_pa, steps]), axis=0)[1:]
        if count:
            self._drift_pa = walk[-1]
        return walk

    def turbulence(self, count):
        """Return (count, p) flume turbulence pressure, Pa: low-pass, correlated in space."""
        white = self._turbulence_rng.standard_normal((count, len(self.offset_pa)))
        mixed = white @ self._mixing.T
        filtered, self._filter_state = signal.lfilter(
            self._b, self._a, mixed, axis=0, zi=self._filter_state)
        return filtered * self._turbulence_scale

    def temperature(self, count):
        """Return (count, p) sensor temperatures, deg C, at the 0.01 deg C resolution."""
        noise = self._temperature_rng.standard_normal((count, len(self._temperature)))
        return np.round((self._temperature + noise * self._temperature_noise_c) * 100.0) / 100.0
