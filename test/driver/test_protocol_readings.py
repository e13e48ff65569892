"""From frames to readings: validity per sensor, variance, stuck detection."""

from lateral_line_estimator.driver.protocol import Frame, IMU_INVALID_BIT
from lateral_line_estimator.driver.readings import (DEFAULT_PRESSURE_VARIANCE_PA2,
                                                    readings_from_frame, StuckSensorDetector)
import numpy as np
import pytest


def frame(pressures, status=0, seq=0, accel=(0.0, 0.0, 9.81)):
    return Frame(seq, seq * 20000, tuple(pressures), (20.0,) * 9, accel, (0.0,) * 3, status)


def test_valid_frame_converts_to_floats_in_sensor_order():
    pressures = [101000 + 10 * k for k in range(9)]
    readings = readings_from_frame(frame(pressures, seq=5))
    assert readings.seq == 5 and readings.mcu_time_us == 100000
    assert readings.pressure_pa == tuple(float(value) for value in pressures)
    assert all(type(value) is float for value in readings.pressure_pa)
    assert readings.pressure_valid == (True,) * 9 and readings.all_valid and readings.imu_valid
    assert readings.pressure_variance_pa2 == (DEFAULT_PRESSURE_VARIANCE_PA2,) * 9
    assert readings.accel_mps2 == (0.0, 0.0, 9.81)


def test_board_flag_and_range_withhold_a_sensor():
    pressures = [101325] * 9
    pressures[4] = 999
    pressures[7] = 130001
    readings = readings_from_frame(frame(pressures, status=1 << 2 | IMU_INVALID_BIT),
                                   variance_pa2=np.arange(9.0))
    assert list(np.flatnonzero(np.logical_not(readings.pressure_valid))) == [2, 4, 7]
    assert list(np.flatnonzero(readings.board_flagged)) == [2]
    assert list(np.flatnonzero(readings.out_of_range)) == [4, 7]
    assert not readings.all_valid and not readings.imu_valid
    assert readings.pressure_variance_pa2[8] == 8.0


def test_non_finite_values_are_never_valid():
    pressures = [101325.0] * 9
    pressures[0] = float('nan')
    readings = readings_from_frame(frame(pressures, accel=(float('inf'), 0.0, 9.81)))
    assert readings.pressure_valid == (False,) + (True,) * 8
    assert not readings.imu_valid


def test_stuck_sensor_is_flagged_after_the_window_and_released_when_it_moves():
    detector = StuckSensorDetector(frames=5)
    rng = np.random.default_rng(0)
    verdicts = []
    for step in range(12):
        pressures = 101325 + rng.integers(-5, 6, 9)
        pressures[3] = 100000 if step < 10 else 100000 + step
        verdicts.append(readings_from_frame(frame(pressures), stuck_detector=detector))
    stuck_sensor3 = [r.stuck[3] for r in verdicts]
    assert stuck_sensor3 == [False] * 4 + [True] * 6 + [False] * 2
    assert not any(any(r.stuck[:3] + r.stuck[4:]) for r in verdicts)
    assert not verdicts[6].pressure_valid[3]
    detector.reset()
    assert detector.update((100000.0,) * 9) == (False,) * 9


def test_stuck_window_must_span_two_frames():
    with pytest.raises(ValueError):
        StuckSensorDetector(frames=1)
