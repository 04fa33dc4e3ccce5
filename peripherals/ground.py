"""Where the height sensors' beams meet the flat ground (z = 0), from the vehicle's true pose.

Both sensors sit at the body origin looking along the body's down axis (-z_b). With Z-Y-X
Euler angles (thesis eq. A.3-A.6) the down axis makes the angle alpha with the vertical where
cos(alpha) = cos(phi) cos(theta) (the (3,3) element of the rotation matrix; thesis ch. 7.2
"multiply by the cosine of the roll angle and by the cosine of the pitch angle").
"""

from __future__ import annotations

import math

from peripherals.bus import VehicleTruth


def down_axis_cos(truth: VehicleTruth) -> float:
    """cos of the angle between the body's down axis and the earth's down direction."""
    return math.cos(truth.roll_rad) * math.cos(truth.pitch_rad)


def axis_range_m(truth: VehicleTruth) -> float:
    """Distance along the down axis to the ground (IR: a narrow beam): z / (cos phi cos theta).
    inf when the axis does not point at the ground; 0 when the body origin is at or below it."""
    h = truth.z_m
    if h <= 0.0:
        return 0.0
    c = down_axis_cos(truth)
    return h / c if c > 1e-9 else math.inf


def beam_range_m(truth: VehicleTruth, half_angle_rad: float) -> float:
    """Distance to the nearest ground point inside a cone of the given half angle around the
    down axis (SONAR: the first echo). If the vertical lies inside the cone the nearest point is
    straight below (h); otherwise it lies on the cone's edge nearest the vertical,
    at h / cos(alpha - half_angle). inf when the whole cone misses the ground."""
    h = truth.z_m
    if h <= 0.0:
        return 0.0
    alpha = math.acos(max(-1.0, min(1.0, down_axis_cos(truth))))
    off = alpha - half_angle_rad
    if off <= 0.0:
        return h
    if off >= math.pi / 2:
        return math.inf
    return h / math.cos(off)
