"""
The fixed layout shared by every part of the package: sensors, states, units, grids.

Everything here is in SI units (m, rad, Hz, Pa). Degrees and millimetres appear only in
reports, through ``StateSpec.report_scale``.
"""

from dataclasses import dataclass, fields
import math

import numpy as np

#: The nine pressure sensors in the fixed order of every array: nose, left flank front
#: to back, right flank front to back.
SENSORS = ('P0', 'PL1', 'PL2', 'PL3', 'PL4', 'PR1', 'PR2', 'PR3', 'PR4')

#: ROS topic leaf per sensor (``pressure/<name>``).
SENSOR_TOPICS = tuple(name.lower() for name in SENSORS)

#: The seven relative states in the fixed order of ``relative_states``.
STATES = ('d', 'A', 'f', 'phi', 'alpha', 'beta', 'gamma')

#: Dataset columns of the study's protocol, in order.
STUDY_COLUMNS = ('state', 'value', 'recording', 'sample', *SENSORS)

#: IMU columns that may follow the pressure columns of a dataset: accelerometer in
#: m/s^2 and gyro in rad/s, body axes (x forward, y left, z up).
IMU_COLUMNS = ('ax', 'ay', 'az', 'gx', 'gy', 'gz')


def _grid(start, stop, step, scale=1.0):
    count = int(round((stop - start) / step)) + 1
    return tuple(round(start + i * step, 10) * scale for i in range(count))


@dataclass(frozen=True)
class StateSpec:
    """One relative state: name, meaning, SI unit, study grid and nominal value."""

    name: str
    description: str
    unit: str
    report_unit: str
    report_scale: float
    grid: tuple
    nominal: float

    def to_report(self, value):
        """Convert an SI value (or array) to the report unit (deg or mm)."""
        return np.asarray(value) * self.report_scale


DEG = math.pi / 180.0

STATE_SPECS = {
    spec.name: spec
    for spec in (
        StateSpec('d', 'vertical distance of the leader above the follower', 'm', 'mm',
                  1000.0, _grid(-45, 45, 15, 1e-3), 0.0),
        StateSpec('A', 'leader tail-beat (fin oscillating) amplitude', 'rad', 'deg',
                  1 / DEG, _grid(0, 30, 2, DEG), 20 * DEG),
        StateSpec('f', 'leader tail-beat (fin oscillating) frequency', 'Hz', 'Hz',
                  1.0, _grid(0.5, 1.0, 0.1), 0.8),
        StateSpec('phi', 'leader tail-beat (fin oscillating) offset', 'rad', 'deg',
                  1 / DEG, _grid(-30, 30, 5, DEG), 0.0),
        StateSpec('alpha', 'relative yaw', 'rad', 'deg', 1 / DEG, _grid(-90, 90, 10, DEG), 0.0),
        StateSpec('beta', 'relative pitch', 'rad', 'deg', 1 / DEG, _grid(-20, 20, 5, DEG), 0.0),
        StateSpec('gamma', 'relative roll', 'rad', 'deg', 1 / DEG, _grid(-50, 50, 10, DEG), 0.0),
    )
}

#: Labels of the two layout dimensions of ``relative_states`` (the estimator's topic and
#: its ground truth in bags): ``value,std`` (size 2), then the state names with their
#: units (size 7).
RELATIVE_STATES_LABELS = ('value,std',
                          ','.join(f'{name}[{STATE_SPECS[name].unit}]' for name in STATES))


@dataclass(frozen=True)
class RelativeState:
    """The leader's state relative to the follower, SI units (m, rad, Hz, rad x4)."""

    d: float = STATE_SPECS['d'].nominal
    A: float = STATE_SPECS['A'].nominal
    f: float = STATE_SPECS['f'].nominal
    phi: float = STATE_SPECS['phi'].nominal
    alpha: float = STATE_SPECS['alpha'].nominal
    beta: float = STATE_SPECS['beta'].nominal
    gamma: float = STATE_SPECS['gamma'].nominal

    def as_array(self):
        """Return the seven values in ``STATES`` order."""
        return np.array([getattr(self, name) for name in STATES], dtype=float)

    @classmethod
    def from_array(cls, values):
        """Build from seven values in ``STATES`` order."""
        return cls(**{name: float(v) for name, v in zip(STATES, values)})

    def replace(self, **changes):
        """Return a copy with some states changed (unknown names raise ``TypeError``)."""
        values = {field.name: getattr(self, field.name) for field in fields(self)}
        unknown = set(changes) - set(values)
        if unknown:
            raise TypeError(f'unknown state(s) {sorted(unknown)}; known: {list(STATES)}')
        values.update(changes)
        return RelativeState(**values)


NOMINAL = RelativeState()

#: How far a true state may sit from its nominal value, as a share of its study grid's
#: span, and still count as held there: a rig's set points, rounded on the way.
NOMINAL_TOLERANCE = 1e-3


def off_nominal(state, values):
    """
    Return where ``values`` (SI) of ``state`` leave its nominal value.

    By more than :data:`NOMINAL_TOLERANCE` of the span of the state's study grid.
    """
    spec = STATE_SPECS[state]
    return (np.abs(np.asarray(values, dtype=float) - spec.nominal)
            > NOMINAL_TOLERANCE * (max(spec.grid) - min(spec.grid)))


def state_from_assignments(items, base=NOMINAL):
    """
    Return ``base`` with the states of ``NAME=VALUE`` strings changed (SI units).

    What the ``--state`` options of ``virtual_stm32`` and ``lateral-line record`` take;
    a name not in ``STATES`` or a value that is not a number is a ``ValueError``.
    """
    changes = {}
    for item in items:
        name, sep, value = item.partition('=')
        if not sep or name not in STATES:
            raise ValueError(f'--state wants NAME=VALUE with NAME in {list(STATES)}, '
                             f'got {item!r}')
        try:
            changes[name] = float(value)
        except ValueError:
            raise ValueError(f'--state {item!r}: {value!r} is not a number') from None
    return base.replace(**changes)
