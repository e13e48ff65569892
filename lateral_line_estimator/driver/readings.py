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

from dataclasses import dataclass
import math

from lateral_line_estimator.driver.protocol import frame_problem, IMU_INVALID_BIT
from lateral_line_estimator.layout import SENSORS
import numpy as np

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
_SENSOR_BITS = 1 << np.arange(len(SENSORS))


@dataclass(frozen=True)
class Readings:
    """
    One frame ready for publishing, SI units.

    Arrays over sensors follow ``layout.SENSORS``. ``pressure_valid`` is False where
    ``board_flagged`` (status bit set), ``out_of_range`` (pressure outside
    ``PRESSURE_RANGE_PA``, temperature outside ``TEMPERATURE_RANGE_C``, or either not
    finite) or ``stuck`` (see :class:`StuckSensorDetector`) holds. ``imu_valid`` is
    False when ``imu_board_flagged`` (status bit 9) or ``imu_out_of_range`` (a value
    not finite, or the acceleration's norm outside ``ACCEL_NORM_RANGE_MPS2``) holds.
    """

    seq: int
    mcu_time_us: int
    pressure_pa: np.ndarray
    pressure_valid: np.ndarray
    board_flagged: np.ndarray
    out_of_range: np.ndarray
    stuck: np.ndarray
    pressure_variance_pa2: np.ndarray
    temperature_c: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray
    imu_valid: bool
    imu_board_flagged: bool = False
    imu_out_of_range: bool = False

    @property
    def all_valid(self):
        """Return True if all nine pressures are valid."""
        return bool(self.pressure_valid.all())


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
        self._last = np.full(len(SENSORS), np.nan)
        self._repeats = np.zeros(len(SENSORS), dtype=int)

    def reset(self):
        """Forget the history (after a reconnect)."""
        self._last[:] = np.nan
        self._repeats[:] = 0

    def update(self, pressure_pa):
        """Add one frame's pressures (Pa); return the (9,) bool mask of stuck sensors."""
        changed = pressure_pa != self._last  # NaN never equals: never stuck, out of range
        self._repeats += 1
        self._repeats[changed] = 1
        self._last[:] = pressure_pa
        return self._repeats >= self.frames


def readings_from_frame(frame, variance_pa2=DEFAULT_PRESSURE_VARIANCE_PA2,
                        stuck_detector=None):
    """
    Return the :class:`Readings` of a parsed ``protocol.Frame``.

    ``variance_pa2`` is the per-sensor pressure variance (scalar or (9,), Pa^2);
    ``stuck_detector`` (a :class:`StuckSensorDetector`, updated here) adds stuck
    detection, which needs the frames in order. A frame whose sequence number, time or
    status the protocol cannot carry (``protocol.frame_problem``: a status of 10**30, a
    negative time) raises ``ValueError`` naming it, before the detector sees it; a
    pressure, temperature or IMU value outside its range only withholds that reading.
    """
    problem = frame_problem(frame, measurements=False)
    if problem:
        raise ValueError(f'frame refused: {problem}')
    pressure = np.array(frame.pressure_pa, dtype=float)
    temperature = np.array(frame.temperature_c, dtype=float)
    flagged = (frame.status & _SENSOR_BITS) != 0
    # NaN fails both comparisons, so a non-finite reading is out of range too.
    out_of_range = ~((pressure >= PRESSURE_RANGE_PA[0]) & (pressure <= PRESSURE_RANGE_PA[1])
                     & (temperature >= TEMPERATURE_RANGE_C[0])
                     & (temperature <= TEMPERATURE_RANGE_C[1]))
    if stuck_detector is None:
        stuck = np.zeros(len(SENSORS), dtype=bool)
    else:
        stuck = stuck_detector.update(pressure)
    variance = np.asarray(variance_pa2, dtype=float)
    if variance.shape != pressure.shape:
        variance = np.full(pressure.shape, variance)
    accel = np.array(frame.accel_mps2, dtype=float)
    gyro = np.array(frame.gyro_radps, dtype=float)
    imu_flagged = bool(frame.status & IMU_INVALID_BIT)
    imu_out_of_range = not (accel_norm_plausible(accel) and np.isfinite(gyro).all())
    return Readings(
        seq=frame.seq, mcu_time_us=frame.mcu_time_us, pressure_pa=pressure,
        pressure_valid=~(flagged | out_of_range | stuck), board_flagged=flagged,
        out_of_range=out_of_range, stuck=stuck, pressure_variance_pa2=variance,
        temperature_c=temperature, accel_mps2=accel, gyro_radps=gyro,
        imu_valid=not (imu_flagged or imu_out_of_range), imu_board_flagged=imu_flagged,
        imu_out_of_range=imu_out_of_range)


def accel_norm_plausible(accel_mps2):
    """Return True if the (3,) specific force (m/s^2) is finite with a plausible norm."""
    norm = math.sqrt(sum(float(value) * float(value) for value in accel_mps2))
    return ACCEL_NORM_RANGE_MPS2[0] <= norm <= ACCEL_NORM_RANGE_MPS2[1]
