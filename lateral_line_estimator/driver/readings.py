"""
What the driver publishes for one frame: readings with a validity verdict per sensor.

ROS-free, so the serial driver and the bag recorder turn frames into messages through
the same rules: a pressure is valid only if the board does not flag it, it lies inside
the MS5803-01BA's range, and the sensor is not stuck. An invalid pressure is withheld,
never published as a number.
"""

from dataclasses import dataclass
import math

from lateral_line_estimator.driver.protocol import IMU_INVALID_BIT
from lateral_line_estimator.layout import SENSORS
import numpy as np

#: The MS5803-01BA's measuring range (10 to 1300 mbar), Pa.
PRESSURE_RANGE_PA = (1000.0, 130000.0)
#: White-noise variance of one reading at the highest oversampling ratio (OSR 4096,
#: about 1.2 Pa RMS), Pa^2; the driver's default per-sensor variance.
DEFAULT_PRESSURE_VARIANCE_PA2 = 1.2 ** 2
_SENSOR_BITS = 1 << np.arange(len(SENSORS))


@dataclass(frozen=True)
class Readings:
    """
    One frame ready for publishing, SI units.

    Arrays over sensors follow ``layout.SENSORS``. ``pressure_valid`` is False where
    ``board_flagged`` (status bit set), ``out_of_range`` (outside ``PRESSURE_RANGE_PA``
    or not finite) or ``stuck`` (see :class:`StuckSensorDetector`) holds.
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
    detection, which needs the frames in order.
    """
    pressure = np.array(frame.pressure_pa, dtype=float)
    flagged = (frame.status & _SENSOR_BITS) != 0
    # NaN fails both comparisons, so a non-finite reading is out of range too.
    out_of_range = ~((pressure >= PRESSURE_RANGE_PA[0]) & (pressure <= PRESSURE_RANGE_PA[1]))
    if stuck_detector is None:
        stuck = np.zeros(len(SENSORS), dtype=bool)
    else:
        stuck = stuck_detector.update(pressure)
    variance = np.asarray(variance_pa2, dtype=float)
    if variance.shape != pressure.shape:
        variance = np.full(pressure.shape, variance)
    accel = np.array(frame.accel_mps2, dtype=float)
    gyro = np.array(frame.gyro_radps, dtype=float)
    return Readings(
        seq=frame.seq, mcu_time_us=frame.mcu_time_us, pressure_pa=pressure,
        pressure_valid=~(flagged | out_of_range | stuck), board_flagged=flagged,
        out_of_range=out_of_range, stuck=stuck, pressure_variance_pa2=variance,
        temperature_c=np.array(frame.temperature_c, dtype=float),
        accel_mps2=accel, gyro_radps=gyro,
        imu_valid=not frame.status & IMU_INVALID_BIT and all(
            map(math.isfinite, (*frame.accel_mps2, *frame.gyro_radps))))
