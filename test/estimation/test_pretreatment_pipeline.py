"""The robot's pretreatment: tare, hydrostatic compensation, smoothing; stream == batch."""

import dataclasses
import math

from lateral_line_estimator.estimation.pretreatment import (HydrostaticCompensator,
                                                            pretreat_recording,
                                                            PretreatmentSettings,
                                                            SmoothingSettings,
                                                            STANDARD_GRAVITY_MPS2,
                                                            StreamPretreatment)
from lateral_line_estimator.geometry import DEFAULT_GEOMETRY
from lateral_line_estimator.layout import NOMINAL
from lateral_line_estimator.sim.config import SimConfig
from lateral_line_estimator.sim.flume import FlumeSimulator, Recording
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

ATMOSPHERE_PA = 101325.0


def raw_recording(count=400, seed=3):
    """Absolute pressures (count, 9) Pa with a flow signal after sample 100, level IMU."""
    rng = np.random.default_rng(seed)
    time_s = np.arange(count) / 50.0
    pressure = ATMOSPHERE_PA + 1000.0 + rng.normal(0.0, 2.0, (count, 9))
    pressure[100:] += 8.0 * np.sin(2 * np.pi * 0.8 * time_s[100:, None] + np.arange(9))
    accel = np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.05, (count, 3))
    return pressure, accel


def stream(settings, pressure, accel, tare_at=0):
    pretreatment = StreamPretreatment(settings)
    rows = []
    accel = [None] * len(pressure) if accel is None else accel
    for t, (p, a) in enumerate(zip(pressure, accel)):
        if t == tare_at:
            pretreatment.start_tare()
        out = pretreatment.push(p, a)
        rows.append(np.full(9, np.nan) if out is None else out)
    return np.array(rows), pretreatment


def test_settings_round_trip_and_validation():
    settings = PretreatmentSettings(rate_hz=100.0, smoothing=SmoothingSettings(0.08, 2.5),
                                    tare_samples=40, hydrostatic_compensation=False)
    assert PretreatmentSettings.from_dict(settings.to_dict()) == settings
    with pytest.raises(ValueError, match='tare_samples'):
        PretreatmentSettings(tare_samples=0)
    with pytest.raises(ValueError, match='rate_hz'):
        PretreatmentSettings(rate_hz=-1.0)
    with pytest.raises(TypeError):
        PretreatmentSettings.from_dict({**settings.to_dict(), 'bogus': 1})


@pytest.mark.parametrize('tare_at', [0, 30])
def test_stream_equals_batch_without_compensation(tare_at):
    settings = PretreatmentSettings(tare_samples=60, hydrostatic_compensation=False)
    pressure, accel = raw_recording()
    streamed, pretreatment = stream(settings, pressure, accel, tare_at)
    batch = pretreat_recording(pressure, accel, settings, slice(tare_at, tare_at + 60))
    assert pretreatment.tared
    assert np.isnan(streamed[:tare_at + 60]).all()
    assert np.isnan(batch[:tare_at + 60]).all()
    np.testing.assert_array_equal(streamed, batch)
    # Tared: still water reads about zero, the flow signal stands out.
    assert abs(np.nanmean(batch[tare_at + 60:100])) < 1.0
    assert np.nanstd(batch[150:]) > 4.0


def test_no_output_before_a_tare():
    pretreatment = StreamPretreatment(PretreatmentSettings(tare_samples=10,
                                                           hydrostatic_compensation=False))
    assert pretreatment.push(np.full(9, ATMOSPHERE_PA)) is None
    assert not pretreatment.tared
    pretreatment.start_tare()
    assert [pretreatment.push(np.full(9, ATMOSPHERE_PA)) for _ in range(10)] == [None] * 10
    np.testing.assert_allclose(pretreatment.push(np.full(9, ATMOSPHERE_PA + 3.0)),
                               np.full(9, 3.0 * SmoothingSettings().weights(50.0)[0]))


def test_missing_sensor_gives_nan_for_that_sensor_only():
    settings = PretreatmentSettings(tare_samples=20, hydrostatic_compensation=False)
    pressure, accel = raw_recording(200)
    pressure[120:125, 4] = np.nan
    streamed, _ = stream(settings, pressure, accel)
    window = settings.smoothing.window_samples(settings.rate_hz)
    assert np.isnan(streamed[120:125 + window - 1, 4]).all()
    assert np.isfinite(streamed[125 + window - 1:, 4]).all()
    assert np.isfinite(np.delete(streamed[20:], 4, axis=1)).all()
    np.testing.assert_array_equal(streamed, pretreat_recording(pressure, accel, settings))


def test_batch_rejects_bad_shapes():
    with pytest.raises(ValueError, match='pressure_pa'):
        pretreat_recording(np.zeros((10, 8)), None)
    with pytest.raises(ValueError, match='tare slice'):
        pretreat_recording(np.zeros((10, 9)), None, PretreatmentSettings(), slice(20, 30))


def rolled_recording(roll_rad, count=300, roll_from=150, seed=5):
    """Still water, level for ``roll_from`` samples, then rolled: hydrostatics only."""
    rng = np.random.default_rng(seed)
    roll = np.where(np.arange(count) < roll_from, 0.0, roll_rad)
    # Up (opposite to gravity) in body axes for a roll about x: (0, sin, cos).
    up = np.column_stack([np.zeros(count), np.sin(roll), np.cos(roll)])
    heights = up @ DEFAULT_GEOMETRY.sensor_positions().T
    pressure = ATMOSPHERE_PA + 1500.0 - 998.0 * STANDARD_GRAVITY_MPS2 * heights
    pressure += rng.normal(0.0, 1.0, pressure.shape)
    accel = STANDARD_GRAVITY_MPS2 * up + rng.normal(0.0, 0.03, up.shape)
    return pressure, accel


def test_hydrostatic_compensation_removes_a_posture_change():
    pressure, accel = rolled_recording(np.deg2rad(10.0))
    settings = PretreatmentSettings(tare_samples=100, attitude_tau_s=0.2)
    compensated = pretreat_recording(pressure, accel, settings)
    uncompensated = PretreatmentSettings(tare_samples=100, hydrostatic_compensation=False)
    raw = pretreat_recording(pressure, accel, uncompensated)
    settled = slice(200, None)
    # Without compensation PL3, 7 cm off the axis, shifts by about 120 Pa.
    assert np.abs(raw[settled, 3]).mean() > 100.0
    assert np.abs(compensated[settled]).mean() < 1.0
    assert np.abs(compensated[settled]).max() < 8.0
    correction = HydrostaticCompensator(DEFAULT_GEOMETRY).correction(
        np.array([0.0, np.sin(0.1), np.cos(0.1)]), np.array([0.0, 0.0, 1.0]))
    assert correction[0] == pytest.approx(0.0, abs=1e-9)
    assert correction[1] > 0 > correction[5]


def test_stream_equals_batch_with_compensation():
    pressure, accel = rolled_recording(np.deg2rad(-20.0), count=260, roll_from=120)
    pressure[200:203, 2] = np.nan
    settings = PretreatmentSettings(tare_samples=80)
    streamed, _ = stream(settings, pressure, accel)
    np.testing.assert_array_equal(streamed, pretreat_recording(pressure, accel, settings))
    assert np.isnan(streamed[200:203, 2]).all() and np.isfinite(streamed[220:]).all()


@pytest.mark.parametrize('beta_deg, gamma_deg', [(10.0, 0.0), (-15.0, 20.0), (0.0, -30.0)])
def test_compensation_follows_the_body_turning_about_its_pivot(beta_deg, gamma_deg):
    # Still water throughout: tared level, then held pitched and rolled. Only height
    # changes remain, which the compensation must remove whatever the sensor.
    simulator = FlumeSimulator(SimConfig(), 50.0, seed=5)
    level = simulator.advance(100, NOMINAL, flow_on=False)
    turned = simulator.advance(300, NOMINAL.replace(beta=math.radians(beta_deg),
                                                    gamma=math.radians(gamma_deg)),
                               flow_on=False)
    raw = Recording.concatenate([level, turned])
    settings = PretreatmentSettings(tare_samples=100)
    hpv = pretreat_recording(raw.pressure_pa, raw.accel_mps2, settings, slice(0, 100))
    # Once the attitude filter has settled (4 s after the turn): white noise 1.2 Pa per
    # sample, drift under 1 Pa and the accelerometer's bias leave about 1 Pa.
    assert np.abs(hpv[-100:].mean(axis=0)).max() < 2.0
    # Measured from the body centre, the rod's 0.1 m lever left a common offset (170 Pa
    # at 10 deg of pitch).
    geometry = DEFAULT_GEOMETRY
    centred = HydrostaticCompensator(dataclasses.replace(geometry, pivot_x_m=0.0))
    pivoted = HydrostaticCompensator(geometry)
    up_tare = np.array([0.0, 0.0, 1.0])
    up = Rotation.from_euler('ZYX', [0.0, math.radians(beta_deg),
                                     math.radians(gamma_deg)]).inv().apply(up_tare)
    offset = centred.correction(up, up_tare) - pivoted.correction(up, up_tare)
    lever = 998.0 * STANDARD_GRAVITY_MPS2 * 0.1 * (up - up_tare)[0]
    np.testing.assert_allclose(offset, np.full(9, lever), rtol=1e-9)
