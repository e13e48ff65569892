"""
The time-mean jet of the fin's thrust wake: a streamwise velocity excess of finite size.

A fin that makes thrust leaves a momentum excess behind it. Behind a finite-span,
low-aspect-ratio pitching plate the shed vorticity forms linked vortex loops (top, bottom
and trailing-edge vortices, Buchholz & Smits 2006) that induce a mean jet on the street's
axis, narrower than the span (the loops' tip vortices pull the wake together towards
mid-span) and about as wide as the two rows of vortices. The prescribed street of
vertical segments (``sim.wake``) carries the unsteady part; this module adds the mean
excess, which raises the total head of the fluid the follower meets: the nose's
stagnation pressure is ``rho/2 (U + u_jet)^2`` rather than ``rho/2 U^2``.

Model (flume frame, SI): on the axis that leaves the fin's mean trailing edge
``(c cos phi, c sin phi)`` along the street's heading ``street_deflection_ratio * phi``,

``u_jet = k V_te exp(-s / L) exp(-n^2 / (2 s_y^2)) exp(-(z - z_j)^2 / (2 s_z^2))``

with ``V_te = 2 pi f c sin(A)`` the trailing edge's peak lateral speed, ``k =
jet_velocity_ratio``, ``s`` the distance along the axis past the trailing edge (none
upstream of it), ``n`` the lateral distance from the axis, ``L`` the decay length,
``jet_decay_wavelengths`` street wavelengths ``U_c / f`` (the vortex loops that carry
the excess reorganise and spread within a few wavelengths, so a faster-beating fin's jet
fades sooner),
``s_y`` half the row separation combined with the vortex core radius, ``s_z =
jet_vertical_sigma_m`` and ``z_j = jet_centre_height_m`` (the fin is held at its top by a
rod: the rod's own wake, a momentum deficit, sits on the jet's upper half and the free
tip is at the bottom, so the jet's centre lies below the fin's mid-span).
"""

import math

from lateral_line_estimator.sim.wake import convection_speed
import numpy as np


def jet_peak_mps(state, config):
    """Return the jet's centreline excess at the trailing edge, ``k 2 pi f c sin A`` (m/s)."""
    return (config.jet_velocity_ratio * 2.0 * math.pi * state.f * config.fin_chord_m
            * abs(math.sin(state.A)))


def jet_velocity(points_m, state, config):
    """
    Return the jet's time-mean velocity (p, 2) m/s (flume x, y) at (p, 3) flume points.

    Zero at A = 0 or f = 0 and upstream of the trailing edge; the mirror image
    (phi -> -phi, y -> -y) gives the mirrored field.
    """
    points_m = np.asarray(points_m, dtype=float)
    velocity = np.zeros((len(points_m), 2))
    peak = jet_peak_mps(state, config)
    if peak == 0.0:
        return velocity
    chord = config.fin_chord_m
    heading = config.street_deflection_ratio * state.phi
    cos_h, sin_h = math.cos(heading), math.sin(heading)
    dx = points_m[:, 0] - chord * math.cos(state.phi)
    dy = points_m[:, 1] - chord * math.sin(state.phi)
    along = dx * cos_h + dy * sin_h
    across = -dx * sin_h + dy * cos_h
    half_rows = chord * abs(math.sin(state.A)) * math.cos(state.phi)
    lateral_sq = half_rows ** 2 + config.core_radius_m ** 2
    vertical = points_m[:, 2] - config.jet_centre_height_m
    decay_m = config.jet_decay_wavelengths * convection_speed(state, config) / state.f
    speed = peak * np.where(along > 0.0, np.exp(-np.maximum(along, 0.0) / decay_m), 0.0)
    speed = speed * np.exp(-across ** 2 / (2.0 * lateral_sq)
                           - vertical ** 2 / (2.0 * config.jet_vertical_sigma_m ** 2))
    velocity[:, 0] = speed * cos_h
    velocity[:, 1] = speed * sin_h
    return velocity
