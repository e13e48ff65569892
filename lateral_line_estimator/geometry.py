"""
The follower's body and where its nine pressure sensors sit on it.

The body is an ellipsoid (the boxfish-like follower, about 40 x 14.1 x 13.2 cm). Body
axes: x forward (towards the nose), y left, z up, origin at the body centre, metres.
The simulator and the estimator's hydrostatic compensation use the same object, so the
heights the compensation removes are the heights the simulator put in.
"""

from dataclasses import dataclass

from lateral_line_estimator.layout import SENSORS
import numpy as np
from scipy.special import elliprd


@dataclass(frozen=True)
class BodyGeometry:
    """
    Ellipsoidal body with a nose sensor and two flank rows of four sensors.

    ``semi_axes_m``: (a, b, c) half-length, half-width and half-height in m.
    ``flank_stations_m``: body x of the flank sensors front to back (PL1/PR1 first), m.
    ``flank_height_m``: body z of the flank sensors (0 = mid-height), m.
    ``pivot_x_m``: body x of the point on the body axis that keeps its place when the
    body turns, m: in the flume the vertical holding rod the follower hangs from, a
    quarter of the body length ahead of the centre. The simulator turns the body about
    it, and the hydrostatic compensation measures the sensors' heights from it: turned
    about its centre instead, a 10 deg pitch would raise the whole body by 17 mm, 170 Pa
    on every sensor that the compensation would miss.
    """

    semi_axes_m: tuple = (0.20, 0.0705, 0.066)
    flank_stations_m: tuple = (0.15, 0.08, 0.0, -0.08)
    flank_height_m: float = 0.0
    pivot_x_m: float = 0.1

    def __post_init__(self):
        object.__setattr__(self, 'semi_axes_m', tuple(float(v) for v in self.semi_axes_m))
        object.__setattr__(self, 'flank_stations_m',
                           tuple(float(v) for v in self.flank_stations_m))
        if len(self.semi_axes_m) != 3 or min(self.semi_axes_m) <= 0:
            raise ValueError(f'semi_axes_m must be three positive lengths, got {self.semi_axes_m}')
        if 2 * len(self.flank_stations_m) + 1 != len(SENSORS):
            raise ValueError(f'need {(len(SENSORS) - 1) // 2} flank stations, '
                             f'got {len(self.flank_stations_m)}')
        a, _, c = self.semi_axes_m
        if not -a < self.pivot_x_m < a:
            raise ValueError(f'pivot_x_m={self.pivot_x_m} m is not inside the body '
                             f'(|x| < {a} m)')
        for station in self.flank_stations_m:
            if (station / a) ** 2 + (self.flank_height_m / c) ** 2 >= 1.0:
                raise ValueError(f'flank station x={station} m, z={self.flank_height_m} m '
                                 'is not on the flank of the ellipsoid')

    @property
    def length_m(self):
        """Return the body length (nose to tail), m."""
        return 2.0 * self.semi_axes_m[0]

    def sensor_positions(self):
        """Return the (9, 3) sensor positions in body axes, m, in ``layout.SENSORS`` order."""
        a, b, c = self.semi_axes_m
        z = self.flank_height_m
        stations = np.asarray(self.flank_stations_m)
        half_width = b * np.sqrt(1.0 - (stations / a) ** 2 - (z / c) ** 2)
        left = np.column_stack([stations, half_width, np.full_like(stations, z)])
        right = left * np.array([1.0, -1.0, 1.0])
        return np.vstack([[a, 0.0, 0.0], left, right])

    @property
    def pivot_m(self):
        """Return the pivot (3,) in body axes, m."""
        return np.array([self.pivot_x_m, 0.0, 0.0])

    def sensor_normals(self):
        """Return the (9, 3) unit outward surface normals at the sensors, body axes."""
        gradient = self.sensor_positions() / np.square(self.semi_axes_m)
        return gradient / np.linalg.norm(gradient, axis=1, keepdims=True)

    def added_mass_factors(self):
        """
        Return the potential-flow surface-velocity factors (G_x, G_y, G_z).

        In a uniform stream along a principal axis i, the surface velocity of an
        ellipsoid is the tangential part of ``G_i`` times that stream, with
        ``G_i = 1 / (1 - N_i)`` and ``N_i`` the ellipsoid's depolarisation factor
        (Carlson's symmetric integral R_D; a sphere gives 1.5 on every axis).
        """
        a, b, c = self.semi_axes_m
        squares = np.square([a, b, c])
        factors = []
        for axis in range(3):
            others = np.delete(squares, axis)
            depolarisation = a * b * c / 3.0 * elliprd(others[0], others[1], squares[axis])
            factors.append(1.0 / (1.0 - depolarisation))
        return np.array(factors)


DEFAULT_GEOMETRY = BodyGeometry()
