"""
The follower's IMU: specific force and angular rate of the held posture, with noise.

The accelerometer reads specific force (``+g`` on body z when level, at rest); the gyro
reads the body's angular rate (zero while the posture is held). Both carry a turn-on
bias and white noise of an MPU-6050 class MEMS part (config.py gives the figures).
"""

import numpy as np


def specific_force(rotation, gravity_mps2):
    """Return the at-rest specific force (3,) m/s^2 in body axes for a body-to-flume rotation."""
    return np.asarray(rotation).T @ np.array([0.0, 0.0, gravity_mps2])


class ImuModel:
    """Accelerometer and gyro noise and turn-on biases of an MPU-6050 class IMU."""

    def __init__(self, config, rate_hz, seed):
        bias_seed, noise_seed = seed.spawn(2)
        bias_rng = np.random.default_rng(bias_seed)
        bandwidth_hz = rate_hz / 2.0
        self.accel_bias_mps2 = bias_rng.normal(0.0, config.accel_bias_mps2, 3)
        self.gyro_bias_radps = bias_rng.normal(0.0, config.gyro_bias_radps, 3)
        self._accel_rms = config.accel_noise_density * np.sqrt(bandwidth_hz)
        self._gyro_rms = config.gyro_noise_density * np.sqrt(bandwidth_hz)
        self._rng = np.random.default_rng(noise_seed)

    def read(self, count, specific_force_mps2, angular_rate_radps):
        """Return (accel (count, 3) m/s^2, gyro (count, 3) rad/s) for a held posture."""
        noise = self._rng.standard_normal((count, 6))
        accel = specific_force_mps2 + self.accel_bias_mps2 + noise[:, :3] * self._accel_rms
        gyro = angular_rate_radps + self.gyro_bias_radps + noise[:, 3:] * self._gyro_rms
        return accel, gyro
