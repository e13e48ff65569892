"""
What the driver publishes for one frame: readings with a validity verdict per sensor.

ROS-free, so the serial driver and the bag recorder turn frames into messages through
the same rules: a pressure is valid only if the board does not flag it, it and its
sensor's temperature lie inside the MS5803-01BA's ranges, and the sensor is not stuck;
the IMU only if the board does not flag it and its specific force has the magnitude
a swimming robot can feel. An invalid reading is withheld, never published as a number.
A frame whose status, sequence number or time the protocol cannot carry is refused
whole (``ValueError``).
"""

import math
import numbers
from typing import NamedTuple, Tuple

from lateral_line_estimator.driver.protocol import frame_problem, IMU_INVALID_BIT
from lateral_line_estimator.layout import SENSORS

#: The MS5803-01BA's measuring range (10 to 1300 mbar), Pa.
PRESSURE_RANGE_PA = (1000.0, 130000.0)
#: The MS5803-01BA's operating temperature range, degC; outside it (or not finite) the
#: sensor's compensated pressure is not trusted and is withheld as out of range.
TEMPERATURE_RANGE_C = (-40.0, 85.0)
#: Magnitudes of the specific force (m/s^2) a valid IMU sample may have: 0.5 g to 2 g.
#: The robot swims, never falls freely (0) and its tail beat accelerates it far less
#: than 1 g, so a sample outside (a zeroed, saturated or garbled reading) is withheld:
#: its direction is not gravity's and would poison the attitude estimate.
ACCEL_NORM_RANGE_MPS2 = (4.9, 19.6)
#: White-noise variance of one reading at the highest oversampling ratio (OSR 4096,
#: about 1.2 Pa RMS), Pa^2; the driver's default per-sensor variance.
DEFAULT_PRESSURE_VARIANCE_PA2 = 1.2 ** 2
_N_SENSORS = len(SENSORS)


class Readings(NamedTuple):
    """
    One frame ready for publishing, SI units.

    Tuples over sensors follow ``layout.SENSORS``. ``pressure_valid`` is False where
    ``board_flagged`` (status bit set), ``out_of_range`` (pressure outside
    ``PRESSURE_RANGE_PA``, temperature outside ``TEMPERATURE_RANGE_C``, or either not
    finite) or ``stuck`` (see :class:`StuckSensorDetector`) holds. ``imu_valid`` is
    False when ``imu_board_flagged`` (status bit 9) or ``imu_out_of_range`` (a value
    not finite, or the acceleration's norm outside ``ACCEL_NORM_RANGE_MPS2``) holds.
    Plain tuples of floats and bools, not arrays: the driver makes one per frame, and
    for nine values numpy's per-call cost was most of the conversion's (280 against
    110 us a frame at 50 Hz on the test host, issue 16).
    """

    seq: int
    mcu_time_us: int
    pressure_pa: Tuple[float, ...]
    pressure_valid: Tuple[bool, ...]
    board_flagged: Tuple[bool, ...]
    out_of_range: Tuple[bool, ...]
    stuck: Tuple[bool, ...]
    pressure_variance_pa2: Tuple[float, ...]
    temperature_c: Tuple[float, ...]
    accel_mps2: Tuple[float, float, float]
    gyro_radps: Tuple[float, float, float]
    imu_valid: bool
    imu_board_flagged: bool = False
    imu_out_of_range: bool = False

    @property
    def all_valid(self):
        """Return True if all nine pressures are valid."""
        return all(self.pressure_valid)


class StuckSensorDetector:
    """
    Flag sensors whose reading has not changed for ``frames`` consecutive frames.

    A live MS5803 reading carries about 1 to 6 Pa of white noise at its 1 Pa step, so
    the chance that it repeats the same value 25 times running is below 1e-14; a
    frozen value means a hung sensor or a board that resends its last conversion.
    """

    def __init__(self, frames=25):
        if frames < 2:
            raise ValueError(f'stuck detection needs at least 2 frames, got {frames}')
        self.frames = int(frames)
        self.reset()

    def reset(self):
        """Forget the history (after a reconnect)."""
        self._last = (math.nan,) * _N_SENSORS
        self._repeats = [0] * _N_SENSORS

    def update(self, pressure_pa):
        """Add one frame's pressures (Pa); return the (9,) tuple of bools, True if stuck."""
        repeats = self._repeats
        # NaN never equals itself: a non-finite reading never counts as stuck.
        for index, (value, last) in enumerate(zip(pressure_pa, self._last)):
            repeats[index] = repeats[index] + 1 if value == last else 1
        self._last = tuple(pressure_pa)
        frames = self.frames
        return tuple(count >= frames for count in repeats)


def readings_from_frame(frame, variance_pa2=DEFAULT_PRESSURE_VARIANCE_PA2,
                        stuck_detector=None):
    """
    Return the :class:`Readings` of a parsed ``protocol.Frame``.

    ``variance_pa2`` is the per-sensor pressure variance (a number or nine, Pa^2);
    ``stuck_detector`` (a :class:`StuckSensorDetector`, updated here) adds stuck
    detection, which needs the frames in order. A frame whose sequence number, time or
    status the protocol cannot carry (``protocol.frame_problem``: a status of 10**30, a
    negative time) raises ``ValueError`` naming it, before the detector sees it; a
    pressure, temperature or IMU value outside its range only withholds that reading.
    """
    problem = frame_problem(frame, measurements=False)
    if problem:
        raise ValueError(f'frame refused: {problem}')
    pressure = tuple(float(value) for value in frame.pressure_pa)
    temperature = tuple(float(value) for value in frame.temperature_c)
    status = frame.status
    flagged = tuple(bool(status >> index & 1) for index in range(_N_SENSORS))
    (pressure_low, pressure_high), (temperature_low, temperature_high) = (
        PRESSURE_RANGE_PA, TEMPERATURE_RANGE_C)
    # NaN fails every comparison, so a non-finite reading is out of range too.
    out_of_range = tuple(not (pressure_low <= value <= pressure_high
                              and temperature_low <= degrees <= temperature_high)
                         for value, degrees in zip(pressure, temperature))
    stuck = ((False,) * _N_SENSORS if stuck_detector is None
             else stuck_detector.update(pressure))
    if isinstance(variance_pa2, numbers.Real):
        variance = (float(variance_pa2),) * _N_SENSORS
    else:
        variance = tuple(float(value) for value in variance_pa2)
    accel = tuple(float(value) for value in frame.accel_mps2)
    gyro = tuple(float(value) for value in frame.gyro_radps)
    imu_flagged = bool(status & IMU_INVALID_BIT)
    imu_out_of_range = not (accel_norm_plausible(accel)
                            and all(math.isfinite(value) for value in gyro))
    valid = tuple(not (board or outside or frozen)
                  for board, outside, frozen in zip(flagged, out_of_range, stuck))
    return Readings(frame.seq, frame.mcu_time_us, pressure, valid, flagged, out_of_range,
                    stuck, variance, temperature, accel, gyro,
                    not (imu_flagged or imu_out_of_range), imu_flagged, imu_out_of_range)


def accel_norm_plausible(accel_mps2):
    """Return True if the (3,) specific force (m/s^2) is finite with a plausible norm."""
    norm = math.sqrt(sum(float(value) * float(value) for value in accel_mps2))
    return ACCEL_NORM_RANGE_MPS2[0] <= norm <= ACCEL_NORM_RANGE_MPS2[1]
