"""
The flume simulator: a follower downstream of a pitching fin, sampled like the STM32 does.

``FlumeSimulator.advance`` produces the next ``n`` samples for a held relative state and
continues seamlessly from the previous call (time, fin phase, vortices, drift, filters,
random streams), so a real-time board can call it block by block and get the numbers of
one long call.
"""

from dataclasses import dataclass, fields
import math

from lateral_line_estimator.layout import SENSORS
from lateral_line_estimator.sim.body import (BodyPose, free_stream_mps, nose_arc_lengths,
                                             separation_weight, surface_pressure)
from lateral_line_estimator.sim.config import SimConfig
from lateral_line_estimator.sim.imu import ImuModel, specific_force
from lateral_line_estimator.sim.jet import jet_velocity
from lateral_line_estimator.sim.noise import PressureSensorNoise
from lateral_line_estimator.sim.wake import VortexStreet
import numpy as np

#: Samples computed per vectorised block (bounds memory on long segments).
_BLOCK_SAMPLES = 500


@dataclass
class Recording:
    """
    Simulated samples, one row each (SI units).

    ``time_s`` (n,) s; ``pressure_pa`` (n, 9) absolute pressure as the MS5803 reports it
    (atmosphere + the sensor's own hydrostatic depth + flow + offset + drift + noise,
    quantised); ``hpv_pa`` (n, 9) the hydrodynamic pressure variation from still water at
    the same posture (flow + turbulence + white noise; unsmoothed, unquantised);
    ``flow_pa`` (n, 9) the noise-free flow pressure alone (the physics, 0 in still water);
    ``temperature_c`` (n, 9); ``accel_mps2`` (n, 3) specific force and ``gyro_radps``
    (n, 3) in body axes; ``state`` (n, 7) truth in ``layout.STATES`` order; ``flow_on`` (n,).
    """

    time_s: np.ndarray
    pressure_pa: np.ndarray
    hpv_pa: np.ndarray
    flow_pa: np.ndarray
    temperature_c: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray
    state: np.ndarray
    flow_on: np.ndarray

    def __len__(self):
        """Return the number of samples."""
        return len(self.time_s)

    def __getitem__(self, index):
        """Return the samples selected by a slice or index array, as a Recording."""
        return Recording(**{item.name: getattr(self, item.name)[index] for item in fields(self)})

    @property
    def imu(self):
        """Return (n, 6) accelerometer then gyro, the dataset's IMU column order."""
        return np.hstack([self.accel_mps2, self.gyro_radps])

    @classmethod
    def concatenate(cls, recordings):
        """Join recordings end to end (in the order given)."""
        recordings = list(recordings)
        if not recordings:
            raise ValueError('concatenate needs at least one recording')
        return cls(**{item.name: np.concatenate([getattr(r, item.name) for r in recordings])
                      for item in fields(cls)})


def _seed_sequence(seed):
    if isinstance(seed, np.random.SeedSequence):
        return seed
    return np.random.SeedSequence(seed)


class FlumeSimulator:
    """
    The flume, the fin, the follower and its sensors, sampled at ``rate_hz`` (Hz).

    ``seed`` (int, sequence of ints or ``numpy.random.SeedSequence``) fixes everything
    random: sensor offsets, drift, noise, turbulence, IMU biases and the fin's phase at
    time 0.
    """

    def __init__(self, config=SimConfig(), rate_hz=50.0, seed=0):
        if not rate_hz > 0:
            raise ValueError(f'rate_hz must be positive, got {rate_hz}')
        self.config = config
        self.rate_hz = float(rate_hz)
        geometry = config.geometry
        self._positions = geometry.sensor_positions()
        self._normals = geometry.sensor_normals()
        self._factors = geometry.added_mass_factors()
        # Share of the nose's total head each sensor's surface streamline still carries.
        self._head_share = np.exp(-nose_arc_lengths(geometry) / config.head_mixing_length_m)
        phase_seed, pressure_seed, imu_seed = _seed_sequence(seed).spawn(3)
        phase = np.random.default_rng(phase_seed).uniform(0.0, 2.0 * math.pi)
        self._sample = 0
        self._wake = VortexStreet(config, phase, start_time_s=-1.0 / self.rate_hz)
        self._noise = PressureSensorNoise(config, self.rate_hz, self._positions, pressure_seed)
        self._imu = ImuModel(config, self.rate_hz, imu_seed)

    @property
    def time_s(self):
        """Return the time (s) of the next sample."""
        return self._sample / self.rate_hz

    @property
    def osr(self):
        """Return the MS5803 oversampling ratio in use."""
        return self._noise.osr

    @property
    def sensor_noise_pa(self):
        """Return the white-noise RMS (Pa) of one pressure sample at that OSR."""
        return self._noise.white_rms_pa

    def advance(self, n_samples, state, flow_on=True):
        """
        Return the next ``n_samples`` samples with the follower held at ``state``.

        ``state`` is a ``layout.RelativeState`` (SI). ``flow_on=False`` is still water:
        flume and fin stopped, no wake and no flow pressure; the follower holds the
        posture of ``state``.
        """
        n_samples = int(n_samples)
        if n_samples < 0:
            raise ValueError(f'n_samples must be >= 0, got {n_samples}')
        blocks = [self._advance_block(min(_BLOCK_SAMPLES, n_samples - start), state, flow_on)
                  for start in range(0, n_samples, _BLOCK_SAMPLES)]
        return Recording.concatenate(blocks) if blocks else self._advance_block(0, state, flow_on)

    def run(self, schedule):
        """Return the whole ``schedule.Schedule``, segment after segment, as one Recording."""
        counts = schedule.sample_counts(self.rate_hz)
        return Recording.concatenate(
            self.advance(count, segment.state, segment.flow_on)
            for segment, count in zip(schedule.segments, counts))

    def _advance_block(self, count, state, flow_on):
        config = self.config
        times = (self._sample + np.arange(count)) / self.rate_hz
        self._sample += count
        pose = BodyPose.from_state(state, config)
        points = pose.to_flume(self._positions)
        heights = points[:, 2]

        if count:
            self._wake.advance_to(times[-1], state, flow_on)
        white = self._noise.white(count)
        drift = self._noise.drift(count)
        turbulence = self._noise.turbulence(count)
        if flow_on:
            flow = self._flow_pressure(times, points, pose, state)
            hpv = flow + turbulence + white
        else:
            flow = np.zeros((count, len(SENSORS)))
            hpv = white

        hydrostatic = config.water_density_kgpm3 * config.gravity_mps2 * (
            config.water_depth_m - config.fin_height_above_bed_m - heights)
        baseline = config.atmospheric_pressure_pa + hydrostatic + self._noise.offset_pa
        quantum = config.pressure_quantum_pa
        pressure = np.round((baseline + drift + hpv) / quantum) * quantum

        accel, gyro = self._imu.read(count, specific_force(pose.rotation, config.gravity_mps2),
                                     np.zeros(3))
        return Recording(
            time_s=times, pressure_pa=pressure, hpv_pa=hpv, flow_pa=flow,
            temperature_c=self._noise.temperature(count), accel_mps2=accel, gyro_radps=gyro,
            state=np.tile(state.as_array(), (count, 1)),
            flow_on=np.full(count, bool(flow_on)))

    def _flow_pressure(self, times, points, pose, state):
        """
        Return (n, 9) flow pressure (Pa) at the sensors: body flow plus wake.

        The mean jet (``sim.jet``) adds to the local stream at each sensor and raises its
        total head; the vortices add their unsteady velocity and ``dphi/dt``.
        """
        config = self.config
        free_speed = free_stream_mps(points[:, 2], config)
        free_stream = np.zeros((len(points), 3))
        free_stream[:, 0] = free_speed
        separated = separation_weight(pose.to_body(free_stream), self._normals, config)
        free_stream[:, :2] += jet_velocity(points, state, config)
        local_sq = np.einsum('pk,pk->p', free_stream, free_stream)
        nose = pose.to_flume(self._positions[:1])
        nose_stream = np.array([free_stream_mps(nose[0, 2], config), 0.0])
        nose_sq = np.sum((nose_stream + jet_velocity(nose, state, config)[0]) ** 2)
        share = self._head_share
        local_speed = np.sqrt((1.0 - share) * local_sq + share * nose_sq)
        velocity, dphi_dt = self._wake.induced(times, points, pose)
        inflow = np.broadcast_to(free_stream, (len(times),) + free_stream.shape).copy()
        inflow[..., :2] += velocity
        return surface_pressure(pose.to_body(inflow), local_speed, dphi_dt, self._normals,
                                self._factors, separated, config)
