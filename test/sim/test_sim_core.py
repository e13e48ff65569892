"""Simulator mechanics: determinism, block continuity, config overrides, noise, speed."""

from dataclasses import fields
import math
from pathlib import Path
import time

from lateral_line_estimator.geometry import DEFAULT_GEOMETRY
from lateral_line_estimator.layout import NOMINAL, SENSORS, STATES
from lateral_line_estimator.sim import FlumeSimulator, MS5803_OSR, Recording, SimConfig
from lateral_line_estimator.sim.body import BodyPose
from lateral_line_estimator.sim.noise import PressureSensorNoise
from lateral_line_estimator.sim.schedule import Schedule
import numpy as np
import pytest
import yaml

STATE = NOMINAL.replace(A=math.radians(26), f=0.9, phi=math.radians(10),
                        alpha=math.radians(20), beta=math.radians(-5))


def assert_same(first, second):
    """Assert two recordings agree: exactly, but for float summation order in the physics."""
    for item in fields(Recording):
        if item.name in ('hpv_pa', 'flow_pa'):
            np.testing.assert_allclose(getattr(first, item.name), getattr(second, item.name),
                                       rtol=0, atol=1e-9, err_msg=item.name)
        else:
            np.testing.assert_array_equal(getattr(first, item.name),
                                          getattr(second, item.name), err_msg=item.name)


def test_recording_shapes_and_units():
    recording = FlumeSimulator(seed=1).advance(120, STATE)
    assert len(recording) == 120
    assert recording.time_s == pytest.approx(np.arange(120) / 50.0)
    for name in ('pressure_pa', 'hpv_pa', 'flow_pa', 'temperature_c'):
        assert getattr(recording, name).shape == (120, len(SENSORS))
    assert recording.accel_mps2.shape == recording.gyro_radps.shape == (120, 3)
    assert recording.imu.shape == (120, 6)
    assert recording.state.shape == (120, len(STATES))
    assert recording.state[0] == pytest.approx(STATE.as_array())
    assert recording.flow_on.dtype == bool and recording.flow_on.all()
    # Absolute pressure: atmosphere plus about 0.2 m of water, in whole pascals.
    assert np.all(np.abs(recording.pressure_pa - 101325 - 1958) < 700)
    assert np.all(recording.pressure_pa == np.round(recording.pressure_pa))
    assert np.all(np.abs(recording.temperature_c - 20.0) < 2.0)


def test_same_seed_same_numbers_and_other_seed_other_numbers():
    first = FlumeSimulator(seed=7).advance(300, STATE)
    assert_same(first, FlumeSimulator(seed=7).advance(300, STATE))
    other = FlumeSimulator(seed=8).advance(300, STATE)
    assert not np.array_equal(first.pressure_pa, other.pressure_pa)


def test_blocks_continue_seamlessly():
    whole = FlumeSimulator(seed=4)
    parts = FlumeSimulator(seed=4)
    one = Recording.concatenate([whole.advance(100, STATE, flow_on=False),
                                 whole.advance(1300, STATE)])
    sizes = [37, 63, 1, 499, 500, 300]
    pieces = [parts.advance(sizes[0], STATE, flow_on=False),
              parts.advance(sizes[1], STATE, flow_on=False)]
    pieces += [parts.advance(size, STATE) for size in sizes[2:]]
    assert_same(one, Recording.concatenate(pieces))
    assert parts.time_s == pytest.approx(1400 / 50.0)
    assert np.std(one.flow_pa[400:, 0]) > 1.0, 'the wake must be in the compared samples'


def test_run_is_the_schedule_s_advance_calls():
    schedule = Schedule.sweep('alpha', np.radians([0, 30]), step_s=3.0, lead_in_s=1.0)
    recording = FlumeSimulator(seed=2).run(schedule)
    manual = FlumeSimulator(seed=2)
    yawed = NOMINAL.replace(alpha=math.radians(30))
    expected = Recording.concatenate([manual.advance(50, NOMINAL, flow_on=False),
                                      manual.advance(150, NOMINAL), manual.advance(150, yawed)])
    assert_same(recording, expected)
    assert recording.flow_on.tolist() == [False] * 50 + [True] * 300


def test_still_water_noise_is_the_sensor_s():
    simulator = FlumeSimulator(seed=3)
    assert simulator.osr == 4096
    assert simulator.sensor_noise_pa == MS5803_OSR[4096].noise_pa == 1.2
    still = simulator.advance(3000, NOMINAL, flow_on=False)
    assert still.hpv_pa.std(axis=0) == pytest.approx(np.full(9, 1.2), rel=0.1)
    flowing = FlumeSimulator(seed=3).advance(3000, NOMINAL.replace(A=0.0))
    # Flume turbulence (0.7 Pa, below 5 Hz) adds to the white noise once the flow runs.
    total = math.hypot(1.2, SimConfig().turbulence_rms_pa)
    assert flowing.hpv_pa.std(axis=0) == pytest.approx(np.full(9, total), rel=0.15)


def test_turbulence_is_low_pass_and_correlated_between_neighbours():
    config = SimConfig()
    noise = PressureSensorNoise(config, 50.0, DEFAULT_GEOMETRY.sensor_positions(),
                                np.random.SeedSequence(1))
    turbulence = noise.turbulence(20000)
    assert turbulence.std(axis=0) == pytest.approx(np.full(9, 0.7), rel=0.1)
    spectrum = np.abs(np.fft.rfft(turbulence, axis=0)) ** 2
    frequency = np.fft.rfftfreq(len(turbulence), 1 / 50.0)
    assert spectrum[frequency > 10].sum() < 0.02 * spectrum.sum()
    correlation = np.corrcoef(turbulence.T)
    pl1, pl2, pl4 = (SENSORS.index(name) for name in ('PL1', 'PL2', 'PL4'))
    assert correlation[pl1, pl2] > 0.2
    assert abs(correlation[0, pl4]) < 0.1, 'the nose and the tail are 29 cm apart'
    assert correlation[pl1, pl2] > abs(correlation[0, pl4]) + 0.15


def test_drift_is_a_slow_random_walk():
    still = FlumeSimulator(seed=9).advance(50 * 240, NOMINAL, flow_on=False)
    minute = 50 * 60
    means = still.pressure_pa.reshape(4, minute, 9).mean(axis=1)
    steps = np.diff(means, axis=0)
    assert 0.2 < np.sqrt(np.mean(steps ** 2)) < 2.5


def test_osr_follows_the_rate_and_an_impossible_one_fails():
    assert FlumeSimulator(rate_hz=100.0).osr == 2048
    assert FlumeSimulator(rate_hz=100.0).sensor_noise_pa == 1.8
    with pytest.raises(ValueError, match='OSR 4096'):
        FlumeSimulator(SimConfig(osr=4096), rate_hz=100.0)
    with pytest.raises(ValueError, match='osr'):
        SimConfig(osr=300)


def test_yaml_override_takes_effect(tmp_path):
    path = tmp_path / 'sim.yaml'
    path.write_text('flow_speed_mps: 0.25\ngeometry:\n  flank_stations_m: [0.1, 0.05, 0, -0.1]\n')
    config = SimConfig.from_yaml(path)
    assert config.flow_speed_mps == 0.25
    assert config.geometry.flank_stations_m == (0.1, 0.05, 0.0, -0.1)
    assert config.water_density_kgpm3 == SimConfig().water_density_kgpm3
    simulator = FlumeSimulator(config, seed=0)
    flow = simulator.advance(20, NOMINAL.replace(A=0.0)).flow_pa
    assert flow[:, 0] == pytest.approx(0.5 * 998.0 * 0.25 ** 2, abs=0.05)
    assert SimConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize('text, key', [('flow_speed: 0.2\n', 'flow_speed'),
                                       ('geometry: {nose: 1}\n', 'nose'),
                                       ('osr: fast\n', 'osr')])
def test_yaml_unknown_or_bad_keys_fail_naming_them(tmp_path, text, key):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=key) as error:
        SimConfig.from_yaml(path)
    assert str(path) in str(error.value)


def test_shipped_config_file_lists_every_constant_with_its_default():
    path = Path(__file__).resolve().parents[2] / 'config' / 'simulator.yaml'
    data = yaml.safe_load(path.read_text())
    defaults = SimConfig().to_dict()
    assert set(data) == set(defaults)
    assert data == defaults
    assert SimConfig.from_yaml(path) == SimConfig()


def test_geometry_sensors_lie_on_the_ellipsoid():
    positions = DEFAULT_GEOMETRY.sensor_positions()
    normals = DEFAULT_GEOMETRY.sensor_normals()
    a, b, c = DEFAULT_GEOMETRY.semi_axes_m
    assert np.sum((positions / [a, b, c]) ** 2, axis=1) == pytest.approx(np.ones(9))
    assert np.linalg.norm(normals, axis=1) == pytest.approx(np.ones(9))
    assert positions[0] == pytest.approx([a, 0, 0])
    assert np.all(positions[1:5, 1] > 0) and np.all(positions[5:, 1] < 0)
    assert np.all(np.diff(positions[1:5, 0]) < 0), 'flank sensors run front to back'
    assert DEFAULT_GEOMETRY.added_mass_factors() == pytest.approx([1.13, 1.75, 1.85], abs=0.01)


def test_twenty_seconds_simulate_fast():
    simulator = FlumeSimulator(seed=0)
    start = time.perf_counter()
    recording = simulator.advance(1000, STATE)
    elapsed = time.perf_counter() - start
    print(f'\n20 s of 9 sensors at 50 Hz simulated in {elapsed * 1000:.1f} ms')
    assert len(recording) == 1000
    assert elapsed < 5.0


def test_the_body_turns_about_its_holding_rod():
    config = SimConfig()
    rod = config.geometry.pivot_m[None]
    level = BodyPose.from_state(NOMINAL, config)
    turned = BodyPose.from_state(NOMINAL.replace(alpha=0.8, beta=0.3, gamma=-0.5), config)
    assert turned.to_flume(rod) == pytest.approx(level.to_flume(rod))
    assert np.linalg.norm(turned.centre_m - level.centre_m) > 0.05, 'the centre moves'
    nose = level.to_flume([[config.geometry.semi_axes_m[0], 0.0, 0.0]])[0]
    assert nose[0] == pytest.approx(config.fin_chord_m + config.nose_gap_m)
