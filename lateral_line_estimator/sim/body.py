"""
The follower in the flume: its pose, the flume's stream, and the pressure on its skin.

Pose: the follower faces upstream (body x = flume -x at rest), its nose ``nose_gap_m``
behind the fin's trailing edge, centred at height ``-d`` (the leader is ``d`` above
it), rotated about its centre by ``R = Rz(alpha) Ry(beta) Rx(gamma)``.

Pressure: potential flow around the ellipsoid (surface velocity = tangential part of
``G * U_b``), unsteady Bernoulli with the moving vortices' ``dphi/dt``, blended on the
lee side to a separated base pressure at large cross-flow angles.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy.spatial.transform import Rotation


def free_stream_mps(height_m, config):
    """
    Return the flume's stream speed (m/s) at flume height ``height_m`` (m, 0 = fin mid-span).

    Open-channel power-law profile ``U (h / h_fin)^(1/7)``, ``h`` the height above the
    bed, equal to ``flow_speed_mps`` at the fin.
    """
    above_bed = config.fin_height_above_bed_m + np.asarray(height_m, dtype=float)
    ratio = np.maximum(above_bed, 1e-3) / config.fin_height_above_bed_m
    return config.flow_speed_mps * ratio ** config.profile_exponent


@dataclass(frozen=True)
class BodyPose:
    """
    Where the follower is: centre (3,) m and rotation (3, 3) body-to-flume.

    ``semi_axes_m`` are the ellipsoid's; ``heading_rad`` is the body x axis's angle in
    the flume's horizontal plane (pi when facing upstream).
    """

    centre_m: np.ndarray
    rotation: np.ndarray
    heading_rad: float
    semi_axes_m: tuple

    @classmethod
    def from_state(cls, state, config):
        """Return the pose the relative ``state`` (SI) puts the follower in."""
        a = config.geometry.semi_axes_m[0]
        centre = np.array([config.fin_chord_m + config.nose_gap_m + a, 0.0, -state.d])
        heading = math.pi + state.alpha
        rotation = Rotation.from_euler('ZYX', [heading, state.beta, state.gamma]).as_matrix()
        # The holding rod's axis: a point on the body axis that stays put while it turns.
        pivot_body = config.geometry.pivot_m
        at_rest = Rotation.from_euler('Z', math.pi).as_matrix()
        centre = centre + at_rest @ pivot_body - rotation @ pivot_body
        return cls(centre, rotation, heading, config.geometry.semi_axes_m)

    def to_flume(self, body_points_m):
        """Map (p, 3) body-frame points (m) into the flume frame."""
        return self.centre_m + np.asarray(body_points_m) @ self.rotation.T

    def to_body(self, flume_vectors):
        """Rotate flume-frame vectors (..., 3) into body axes."""
        return np.asarray(flume_vectors) @ self.rotation

    @property
    def front_x_m(self):
        """Return the flume x of the body's most upstream point (of its horizontal section)."""
        a, b, _ = self.semi_axes_m
        reach = math.hypot(a * math.cos(self.heading_rad), b * math.sin(self.heading_rad))
        return float(self.centre_m[0] - reach)

    def vertical_overlap(self, span_m):
        """
        Return the fraction (0..1) of the fin's span that meets the body's height.

        The wake's segments span ``[-span/2, span/2]``; the body spans its centre height
        plus or minus its half-height. With no overlap the street passes above or below.
        """
        half_height = self.semi_axes_m[2]
        low = max(-span_m / 2.0, self.centre_m[2] - half_height)
        high = min(span_m / 2.0, self.centre_m[2] + half_height)
        return max(high - low, 0.0) / min(span_m, 2.0 * half_height)

    def deflect(self, x0, y0, vx, vy, age, standoff_m):
        """
        Carry straight vortex paths round the body; return (x, y, survival).

        A vortex shed at (``x0``, ``y0``) m convecting at (``vx``, ``vy``) m/s would be
        at ``x0 + vx age`` after ``age`` s (arrays broadcast together). Where that point
        lies inside the envelope (the body's horizontal section grown by ``standoff_m``:
        a core cannot come closer than about its own radius), the vortex is moved across
        the body axis onto the envelope, on the side where its path entered it, keeping
        its place along the body. A path that would cross the axis inside the body
        loses its strength on the way (``survival`` falls from 1 to 0 between the axis
        and the far side): the vortex is destroyed on the body, so it never jumps.
        """
        a, b, _ = self.semi_axes_m
        reach, half_width = a + standoff_m, b + standoff_m
        cos_h, sin_h = math.cos(self.heading_rad), math.sin(self.heading_rad)

        def along_across(dx, dy):
            return dx * cos_h + dy * sin_h, -dx * sin_h + dy * cos_h

        along0, across0 = along_across(x0 - self.centre_m[0], y0 - self.centre_m[1])
        speed_along, speed_across = along_across(vx, vy)
        # Where the straight path meets the envelope: a quadratic in age.
        quad = (speed_along / reach) ** 2 + (speed_across / half_width) ** 2
        half_lin = along0 * speed_along / reach ** 2 + across0 * speed_across / half_width ** 2
        const = (along0 / reach) ** 2 + (across0 / half_width) ** 2 - 1.0
        discriminant = half_lin ** 2 - quad * const
        meets = discriminant > 0.0
        root = np.sqrt(np.where(meets, discriminant, 0.0))
        quad = np.maximum(quad, 1e-300)
        entry_side = np.where(across0 + speed_across * (-half_lin - root) / quad < 0.0, -1.0, 1.0)
        exit_age = (-half_lin + root) / quad
        exit_side = np.where(across0 + speed_across * exit_age < 0.0, -1.0, 1.0)

        along = along0 + speed_along * age
        across = across0 + speed_across * age
        envelope = half_width * np.sqrt(np.clip(1.0 - (along / reach) ** 2, 0.0, 1.0))
        inside = meets & (np.abs(across) < envelope)
        depth = entry_side * across / np.maximum(envelope, 1e-12)
        survival = np.where(inside, _smoothstep(depth + 1.0), 1.0)
        destroyed = meets & (age >= exit_age) & (exit_side != entry_side)
        survival = np.where(destroyed, 0.0, survival)
        across = np.where(inside, entry_side * envelope, across)
        return (self.centre_m[0] + along * cos_h - across * sin_h,
                self.centre_m[1] + along * sin_h + across * cos_h, survival)


def nose_arc_lengths(geometry, steps=400):
    """
    Return (9,) distances (m) along the skin from the nose to each sensor.

    Measured along the ellipse of the body's section at each sensor's height (the nose
    itself is 0): the path a surface streamline from the stagnation point takes.
    """
    a, b, c = geometry.semi_axes_m
    positions = geometry.sensor_positions()
    lengths = np.zeros(len(positions))
    for index, (x, y, z) in enumerate(positions):
        scale = math.sqrt(max(1.0 - (z / c) ** 2, 0.0))
        end = math.atan2(abs(y) / (b * scale), x / (a * scale))
        t = np.linspace(0.0, end, steps)
        speed = scale * np.hypot(a * np.sin(t), b * np.cos(t))
        lengths[index] = float(np.sum((speed[1:] + speed[:-1]) / 2.0 * np.diff(t)))
    return lengths


def _smoothstep(fraction):
    fraction = np.clip(fraction, 0.0, 1.0)
    return fraction * fraction * (3.0 - 2.0 * fraction)


def separation_weight(free_stream_body, normals, config):
    """
    Return the per-sensor weight (p,) of the separated-flow pressure.

    ``free_stream_body`` (p, 3) is the stream (no wake) at each sensor in body axes. The
    lee side of the cross-flow separates once the cross-flow angle passes
    ``separation_onset_rad``, fully at ``separation_full_rad``; the windward side and
    the nose stay attached. A sensor counts fully as lee once the cosine between its
    normal and the cross-flow reaches ``lee_full_cosine``, and partly below that.
    """
    cross = free_stream_body.copy()
    cross[:, 0] = 0.0
    cross_speed = np.linalg.norm(cross, axis=1)
    angle = np.arctan2(cross_speed, np.abs(free_stream_body[:, 0]))
    onset = (angle - config.separation_onset_rad) / (
        config.separation_full_rad - config.separation_onset_rad)
    leeward = np.einsum('pk,pk->p', normals, cross) / np.maximum(cross_speed, 1e-12)
    edge = config.lee_onset_cosine
    return _smoothstep(onset) * np.clip((leeward - edge) / (config.lee_full_cosine - edge),
                                        0.0, 1.0)


def surface_pressure(inflow_body, free_speed, dphi_dt, normals, factors, separated, config):
    """
    Return the flow pressure (n, p) Pa at the sensors relative to the undisturbed stream.

    ``inflow_body`` (n, p, 3) m/s is the local inflow in body axes (stream + wake);
    ``free_speed`` (p,) the undisturbed stream at each sensor's height; ``dphi_dt``
    (n, p) the wake's potential rate; ``factors`` the added-mass factors G;
    ``separated`` (p,) the separation weights. Attached:
    ``p = rho/2 (U^2 - |q|^2) - rho dphi/dt``; separated: ``|q|^2`` replaced by
    ``|U_b|^2 (1 - Cp_base)``.
    """
    rho = config.water_density_kgpm3
    scaled = inflow_body * factors
    normal_part = np.einsum('npk,pk->np', scaled, normals)
    surface_sq = np.einsum('npk,npk->np', scaled, scaled) - normal_part ** 2
    inflow_sq = np.einsum('npk,npk->np', inflow_body, inflow_body)
    separated_sq = inflow_sq * (1.0 - config.separated_pressure_coefficient)
    speed_sq = (1.0 - separated) * surface_sq + separated * separated_sq
    return 0.5 * rho * (free_speed ** 2 - speed_sq) - rho * dphi_dt
