"""
Every constant of the flume simulator, in one place, with its unit and source.

``SimConfig`` holds them; ``SimConfig.from_yaml`` overrides any subset from a YAML file
(config/simulator.yaml lists them all). docs/simulator.md explains each one. The noise
levels belong to the specification of the sensors (SIMULATOR.md), not to tuning: a
change needs a physical reason written down there.
"""

from dataclasses import asdict, dataclass, field, fields, replace
import math

from lateral_line_estimator.geometry import BodyGeometry
from lateral_line_estimator.yaml_files import load_yaml


@dataclass(frozen=True)
class OsrSpec:
    """One MS5803-01BA oversampling ratio: RMS noise (Pa) and one conversion time (s)."""

    noise_pa: float
    conversion_s: float


#: MS5803-01BA datasheet (TE Connectivity, DA5803-01BA): pressure resolution RMS and
#: maximum ADC conversion time per oversampling ratio. One sample needs one pressure
#: and one temperature conversion.
MS5803_OSR = {
    256: OsrSpec(6.5, 0.60e-3),
    512: OsrSpec(4.2, 1.17e-3),
    1024: OsrSpec(2.7, 2.28e-3),
    2048: OsrSpec(1.8, 4.54e-3),
    4096: OsrSpec(1.2, 9.04e-3),
}


@dataclass(frozen=True)
class SimConfig:
    """
    Named constants of the flume, the fin's wake, the body's flow and the sensors.

    SI units throughout (m, s, rad, Pa, kg). Frames: flume x downstream, y lateral,
    z up, origin at the fin's pivot at mid-span.
    """

    # --- flume and water --------------------------------------------------------
    flow_speed_mps: float = 0.175            # study's flume speed at fin height, m/s
    water_density_kgpm3: float = 998.0       # fresh water at 20 C, kg/m^3
    gravity_mps2: float = 9.80665            # standard gravity, m/s^2
    atmospheric_pressure_pa: float = 101325.0  # standard atmosphere, Pa
    water_temperature_c: float = 20.0        # lab water, deg C
    water_depth_m: float = 0.40              # flume water depth, m (assumed)
    fin_height_above_bed_m: float = 0.20     # fin mid-span above the bed, m (mid-depth)
    profile_exponent: float = 1.0 / 7.0      # power-law velocity profile of open channels

    # --- fin (the leader's caudal fin) ------------------------------------------------
    fin_chord_m: float = 0.08                # pivot to trailing edge, m
    fin_span_m: float = 0.10                 # vertical span, centred on z = 0, m
    nose_gap_m: float = 0.10                 # trailing edge (at rest) to follower nose, m

    # --- wake: reverse Karman street --------------------------------------------------
    circulation_coefficient: float = 0.5 * math.pi  # quasi-steady thin aerofoil, Gamma/(c A V)
    heave_velocity_factor: float = 0.75      # 3/4-chord point of the pitching plate
    core_radius_m: float = 0.02              # Lamb-Oseen core at shedding, m
    eddy_viscosity_m2ps: float = 5e-5        # core growth r^2 = r0^2 + 4 nu_t age, m^2/s
    street_deflection_ratio: float = 0.5     # street axis angle / fin offset phi
    shielding_length_m: float = 0.20         # e-folding of vortex strength past the body front
    wake_length_m: float = 1.2               # vortices farther downstream are dropped, m

    # --- wake: time-mean thrust jet (sim/jet.py) ----------------------------------------
    jet_velocity_ratio: float = 1.0          # excess at the trailing edge / (2 pi f c sin A)
    jet_decay_wavelengths: float = 2.0       # e-folding of the excess, in wavelengths U_c/f
    jet_vertical_sigma_m: float = 0.02       # vertical Gaussian width (a fifth of the span), m
    jet_centre_height_m: float = -0.01       # jet centre below the fin's mid-span (rod above), m
    head_mixing_length_m: float = 0.1        # skin distance to forget the nose's total head, m

    # --- body flow ----------------------------------------------------------------
    separation_onset_rad: float = math.radians(15.0)  # cross-flow angle where lee side separates
    separation_full_rad: float = math.radians(40.0)   # fully separated lee side beyond this
    separated_pressure_coefficient: float = -0.6      # base Cp of separated bluff-body flow
    lee_full_cosine: float = 0.5             # normals within 60 deg of the cross-flow: fully lee
    lee_onset_cosine: float = -0.17          # separation starts 80 deg from the stagnation line

    # --- MS5803-01BA pressure sensors --------------------------------------------------
    osr: int = 0                             # 0: the finest OSR whose two conversions fit
    pressure_quantum_pa: float = 1.0         # output resolution 0.01 mbar = 1 Pa
    sensor_offset_pa: float = 2.0            # per-sensor offset after zeroing, RMS, Pa
    drift_pa_per_sqrt_min: float = 1.0       # random-walk drift, RMS after one minute, Pa
    temperature_offset_c: float = 0.3        # per-sensor temperature offset, RMS, deg C
    temperature_noise_c: float = 0.01        # temperature resolution, RMS, deg C
    turbulence_rms_pa: float = 0.7           # flume turbulence pressure, RMS, Pa
    turbulence_cutoff_hz: float = 5.0        # turbulence is low-pass below this, Hz
    turbulence_correlation_m: float = 0.06   # spatial correlation length along the skin, m

    # --- IMU (MPU-6050 class MEMS) --------------------------------------------------
    accel_noise_density: float = 400e-6 * 9.80665  # m/s^2/sqrt(Hz) (400 ug/sqrt(Hz))
    accel_bias_mps2: float = 0.02            # per-axis turn-on bias, RMS, m/s^2
    gyro_noise_density: float = math.radians(0.005)  # rad/s/sqrt(Hz) (0.005 deg/s/sqrt(Hz))
    gyro_bias_radps: float = math.radians(0.1)       # per-axis turn-on bias, RMS, rad/s

    geometry: BodyGeometry = field(default_factory=BodyGeometry)

    def __post_init__(self):
        if self.osr and self.osr not in MS5803_OSR:
            raise ValueError(f'osr must be 0 (auto) or one of {sorted(MS5803_OSR)}, '
                             f'got {self.osr}')
        if not self.separation_full_rad > self.separation_onset_rad:
            raise ValueError('separation_full_rad must exceed separation_onset_rad')
        if not self.lee_full_cosine > self.lee_onset_cosine:
            raise ValueError('lee_full_cosine must exceed lee_onset_cosine')
        for name in ('flow_speed_mps', 'water_density_kgpm3', 'fin_chord_m', 'fin_span_m',
                     'core_radius_m', 'shielding_length_m', 'wake_length_m',
                     'jet_decay_wavelengths', 'jet_vertical_sigma_m', 'head_mixing_length_m',
                     'turbulence_cutoff_hz', 'turbulence_correlation_m', 'water_depth_m',
                     'fin_height_above_bed_m', 'pressure_quantum_pa'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be positive, got {getattr(self, name)}')

    def osr_for_rate(self, rate_hz):
        """
        Return the oversampling ratio used at ``rate_hz`` (Hz).

        ``osr = 0`` picks the finest ratio whose pressure and temperature conversions
        (two per sample) fit in one sample period; an explicit ratio that does not fit
        raises ``ValueError``.
        """
        period_s = 1.0 / rate_hz
        fitting = [osr for osr, spec in MS5803_OSR.items() if 2 * spec.conversion_s <= period_s]
        if self.osr:
            if self.osr not in fitting:
                needed = 2 * MS5803_OSR[self.osr].conversion_s
                raise ValueError(f'OSR {self.osr} needs {needed:.4f} s per sample, more than '
                                 f'the {period_s:.4f} s period at {rate_hz} Hz')
            return self.osr
        if not fitting:
            raise ValueError(f'no MS5803 OSR converts fast enough for {rate_hz} Hz')
        return max(fitting)

    def to_dict(self):
        """Plain nested dict (for YAML/JSON files)."""
        data = asdict(self)
        data['geometry'] = {key: list(value) if isinstance(value, tuple) else value
                            for key, value in data['geometry'].items()}
        return data

    @classmethod
    def from_dict(cls, data):
        """Override the defaults with ``data``; an unknown key raises ``ValueError``."""
        data = dict(data or {})
        known = {item.name: item for item in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(f'unknown simulator constant(s) {unknown}; known: {sorted(known)}')
        changes = {}
        geometry_data = data.pop('geometry', None)
        if geometry_data is not None:
            if not isinstance(geometry_data, dict):
                raise ValueError('geometry must be a mapping of BodyGeometry fields')
            geometry_known = {item.name for item in fields(BodyGeometry)}
            bad = sorted(set(geometry_data) - geometry_known)
            if bad:
                raise ValueError(f'unknown geometry constant(s) {bad}; known: '
                                 f'{sorted(geometry_known)}')
            changes['geometry'] = replace(BodyGeometry(), **geometry_data)
        for key, value in data.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'simulator constant {key} must be a number, got {value!r}')
            changes[key] = int(value) if key == 'osr' else float(value)
        return replace(cls(), **changes)

    @classmethod
    def from_yaml(cls, path):
        """Read overrides from a YAML mapping file (any subset of the fields)."""
        with open(path, encoding='utf-8') as stream:
            data = load_yaml(stream, path)
        if data is not None and not isinstance(data, dict):
            raise ValueError(f'{path}: expected a mapping of simulator constants')
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as error:
            raise ValueError(f'{path}: {error}') from None
