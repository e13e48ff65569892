"""
The pitching fin's reverse Karman street: shedding, convection and induced velocity.

The fin pitches about its leading edge at the flume origin, ``theta = phi + A sin(psi)``
with the phase ``psi`` advancing at ``2 pi f``. One vortex leaves the trailing edge at
each extreme of the stroke (``psi = pi/2 + k pi``), positive (counter-clockwise seen
from above) at the +y extreme, so the two rows induce a downstream jet on the street's
axis: the thrust wake of a swimming leader. Each vortex is a vertical segment of the
fin's span with a Lamb-Oseen core that grows with age; it convects in a straight line
set when it was shed, is pushed out to the body's envelope where it would pass through
the body, and loses strength with the distance travelled past the body's front.
"""

import math

import numpy as np

#: Columns of the vortex table.
_T_SHED, _X0, _Y0, _GAMMA, _VX, _VY = range(6)

#: Time step (s) of the finite difference that gives a pushed vortex's velocity.
_VELOCITY_STEP_S = 1e-3


def circulation(state, config):
    """Return the magnitude (m^2/s) of the circulation shed per half-stroke (0 at A = 0)."""
    chord = config.fin_chord_m
    omega = 2.0 * math.pi * state.f
    speed = math.hypot(config.flow_speed_mps, config.heave_velocity_factor * chord * omega)
    return config.circulation_coefficient * chord * abs(state.A) * speed


def convection_speed(state, config):
    """
    Return the street's convection speed ``U_c`` (m/s).

    ``U_c = U + Gamma / (2 lambda) tanh(pi b / lambda)`` with the spacing ``lambda =
    U_c / f`` (solved by fixed-point iteration) and the row separation
    ``b = 2 c sin(A) cos(phi)``: the reverse street pushes itself downstream.
    """
    speed = config.flow_speed_mps
    if state.f <= 0:
        return speed
    strength = circulation(state, config)
    rows = 2.0 * config.fin_chord_m * abs(math.sin(state.A)) * math.cos(state.phi)
    for _ in range(8):
        spacing = speed / state.f
        speed = config.flow_speed_mps + strength / (2.0 * spacing) * math.tanh(
            math.pi * rows / spacing)
    return speed


def span_factor(radius_sq, z_low, z_high):
    """
    Return the finite-span Biot-Savart factor of a vertical segment (1 for infinite).

    ``radius_sq`` is the squared horizontal distance (m^2); ``z_low``/``z_high`` the
    segment's ends relative to the evaluation height (m).
    """
    return 0.5 * (z_high / np.sqrt(radius_sq + z_high ** 2)
                  - z_low / np.sqrt(radius_sq + z_low ** 2))


class VortexStreet:
    """
    The wake's state, continued across calls: fin phase and the table of live vortices.

    ``initial_phase_rad`` is the fin phase at time 0 (a flume session starts at an
    arbitrary point of the stroke).
    """

    def __init__(self, config, initial_phase_rad=0.0, start_time_s=0.0):
        self._config = config
        self._anchor_time = start_time_s
        self._anchor_phase = float(initial_phase_rad)
        self._frequency = None
        self._shed_until = start_time_s
        self._vortices = np.empty((0, 6))

    def _phase(self, time_s):
        return self._anchor_phase + 2.0 * math.pi * self._frequency * (time_s - self._anchor_time)

    def _set_frequency(self, frequency_hz):
        if frequency_hz != self._frequency:
            if self._frequency is not None:
                # Keep the phase continuous where the previous call stopped.
                self._anchor_phase = self._phase(self._shed_until)
                self._anchor_time = self._shed_until
            self._frequency = frequency_hz

    def advance_to(self, end_time_s, state, flow_on):
        """
        Shed the vortices of the stroke extremes up to ``end_time_s`` (s) and drop old ones.

        With the flow off the fin is stopped: nothing is shed and the wake is cleared.
        Vortices past ``wake_length_m`` downstream are dropped.
        """
        self._set_frequency(float(state.f))
        start = self._shed_until
        self._shed_until = end_time_s
        if not flow_on:
            self._vortices = np.empty((0, 6))
            return
        self._drop_departed(start)
        strength = circulation(state, self._config)
        if strength == 0.0 or self._frequency <= 0.0:
            return
        first = math.floor((self._phase(start) - math.pi / 2) / math.pi) + 1
        last = math.floor((self._phase(end_time_s) - math.pi / 2) / math.pi)
        if last < first:
            return
        k = np.arange(first, last + 1)
        extremes = math.pi / 2 + k * math.pi
        times = self._anchor_time + (extremes - self._anchor_phase) / (
            2.0 * math.pi * self._frequency)
        sign = np.where(k % 2 == 0, 1.0, -1.0)
        pitch = state.phi + sign * state.A
        chord = self._config.fin_chord_m
        speed = convection_speed(state, self._config)
        heading = self._config.street_deflection_ratio * state.phi
        table = np.column_stack([
            times, chord * np.cos(pitch), chord * np.sin(pitch), sign * strength,
            np.full_like(times, speed * math.cos(heading)),
            np.full_like(times, speed * math.sin(heading))])
        self._vortices = np.vstack([self._vortices, table])

    def _drop_departed(self, time_s):
        age = time_s - self._vortices[:, _T_SHED]
        x = self._vortices[:, _X0] + self._vortices[:, _VX] * age
        self._vortices = self._vortices[x <= self._config.wake_length_m]

    def _positions(self, age, body, overlap):
        """
        Return the vortices' (x, y, squared core radius, strength factor) at ``age`` (n, m).

        The body deflects and destroys vortices (``BodyPose.deflect``) in proportion to
        how much of the span meets its height; strength also decays with the distance
        travelled past the body's front (shielding).
        """
        table = self._vortices
        config = self._config
        core_sq = config.core_radius_m ** 2 + 4.0 * config.eddy_viscosity_m2ps * np.maximum(age, 0)
        x_free = table[:, _X0] + table[:, _VX] * age
        y_free = table[:, _Y0] + table[:, _VY] * age
        x, y, survival = body.deflect(table[:, _X0], table[:, _Y0], table[:, _VX], table[:, _VY],
                                      age, config.core_radius_m)
        past_front = np.maximum(x_free - body.front_x_m, 0.0)
        factor = (1.0 - overlap * (1.0 - survival)) * np.exp(
            -overlap * past_front / config.shielding_length_m)
        return x_free + overlap * (x - x_free), y_free + overlap * (y - y_free), core_sq, factor

    def induced(self, times_s, points_m, body):
        """
        Return the wake's velocity (n, p, 2) m/s and ``dphi/dt`` (n, p) m^2/s^2 at points.

        ``points_m`` is (p, 3) in the flume frame (fixed during the call: the body holds
        its posture). ``dphi/dt`` at a fixed point is ``-sum_k V_k . u_k`` for vortices
        moving at ``V_k``; unsteady Bernoulli turns it into pressure.
        """
        times_s = np.asarray(times_s, dtype=float)
        count, n_points = len(times_s), len(points_m)
        velocity = np.zeros((count, n_points, 2))
        dphi_dt = np.zeros((count, n_points))
        if not len(self._vortices):
            return velocity, dphi_dt
        config = self._config
        age = times_s[:, None] - self._vortices[None, :, _T_SHED]
        overlap = body.vertical_overlap(config.fin_span_m)
        x, y, core_sq, shielding = self._positions(age, body, overlap)
        x_next, y_next, _, _ = self._positions(age + _VELOCITY_STEP_S, body, overlap)
        x_free = self._vortices[:, _X0] + self._vortices[:, _VX] * age
        speed_x = (x_next - x) / _VELOCITY_STEP_S
        speed_y = (y_next - y) / _VELOCITY_STEP_S
        alive = (age >= 0.0) & (x_free <= config.wake_length_m)
        strength = np.where(alive, self._vortices[None, :, _GAMMA] * shielding, 0.0)

        dx = points_m[None, None, :, 0] - x[:, :, None]
        dy = points_m[None, None, :, 1] - y[:, :, None]
        radius_sq = np.maximum(dx ** 2 + dy ** 2, 1e-12)
        half_span = config.fin_span_m / 2.0
        heights = points_m[:, 2]
        factor = span_factor(radius_sq, -half_span - heights, half_span - heights)
        lamb_oseen = -np.expm1(-radius_sq / core_sq[:, :, None]) / (2.0 * math.pi * radius_sq)
        gain = strength[:, :, None] * lamb_oseen * factor
        u = -gain * dy
        v = gain * dx
        velocity[..., 0] = u.sum(axis=1)
        velocity[..., 1] = v.sum(axis=1)
        dphi_dt[:] = -(speed_x[:, :, None] * u + speed_y[:, :, None] * v).sum(axis=1)
        return velocity, dphi_dt
