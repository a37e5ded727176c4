r"""Joint angles of a walking robot: each leg's closed form on the ground plane (m, rad, body
frame).

The body is to stay level, so the ground, a plane fixed in the world, is a fixed plane in the
body frame: ``n · p = c`` (``n`` unit, out of the ground; ``c`` the body's height over it along
``n``, negative: the ground is below). A foot in stance must stay on it; a swinging foot goes
``lift`` above it and comes back. With two joints a leg has exactly the freedom for that:

* the **hip** φ puts the foot where the gait wants it *along the walking direction* ``u`` (the
  body's heading, unit in x-y): the foot's horizontal offset from its hip is ``ρ (-s sin φ,
  s cos φ)`` (s = +1 left, −1 right, ρ > 0 the horizontal reach), so its coordinate along
  ``u = (cos h, sin h)`` is ``a = −s ρ sin(φ − h)`` and ``φ = h + asin(−a / (s ρ))``;
* the **knee** puts the tip on the plane at that hip: the tip circle meets the plane
  (:func:`hexopt.stepping.geometry.knee_at_height`, the levelling's per-leg closed form).

What a two-joint leg cannot do: keep the foot's coordinate *across* ``u``. That is ``s ρ
cos(φ − h)``, ρ nearly constant (≈ 5 mm of reach per radian of knee against ≈ 75 mm of height),
so a stance foot follows an arc round its hip instead of the straight line the body's motion
asks for: across the stride it drifts by ``ρ (1 − cos(φ − h))`` — 3.2 mm for ρ = 54 mm at
±20° — and the feet slip against each other by about that much every stride. Centring every
leg's sweep on φ = h (the foot square to the walking direction) keeps that drift smallest; the
sweep's centre is therefore ``h`` for all six legs, and ``|h|`` is limited by the hip limits
(:func:`sweep_centre`).

The ρ of the current knee is used, two passes (ρ changes with the knee by ≈ 5 mm/rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.errors import HexoptError
from hexopt.robot import kinematics as kin
from hexopt.stepping.geometry import knee_at_height

if TYPE_CHECKING:
    from hexopt.robot.model import Model


class WalkPlanError(HexoptError, ValueError):
    """A walk the legs cannot make (a heading beyond the hips, a slope beyond the knees); the
    message says which leg and limit. An expected fault (one ``error:`` line from the CLI)."""


def sweep_centre(model: "Model", heading: float, amplitude: float) -> float:
    """The hip angle (rad) every leg's stride is centred on for walking at ``heading`` (rad,
    from the body's x, counter-clockwise): ``heading`` wrapped into (−π/2, π/2] (walking
    backwards sweeps the same hips the other way).

    Raises
    ------
    WalkPlanError
        The stride (centre ± ``amplitude``) leaves a hip's limits.
    """
    centre = math.remainder(heading, math.pi)
    for leg in model.legs:
        lo, hi = leg.hip_limits
        if centre - amplitude < lo - 1e-12 or centre + amplitude > hi + 1e-12:
            raise WalkPlanError(
                f"heading {math.degrees(heading):.1f} deg: {leg.name}'s hip would sweep "
                f"{math.degrees(centre - amplitude):.1f}..{math.degrees(centre + amplitude):.1f} deg, "
                f"outside its limits {math.degrees(lo):.0f}..{math.degrees(hi):.0f} deg (a hip-and-knee "
                f"leg walks square to its hips: at most "
                f"{math.degrees(min(hi, -lo) - amplitude):.1f} deg off forward or backward at this stride)")
    return centre


def direction(heading: float) -> float:
    """+1 when walking at ``heading`` moves the feet's sweep forward through increasing hip
    angles on the left (|heading| ≤ 90°), −1 for backwards."""
    return 1.0 if abs(math.remainder(heading, 2 * math.pi)) <= math.pi / 2 + 1e-12 else -1.0


def reach(model: "Model", name: str, knee: float) -> float:
    """Horizontal distance from leg ``name``'s hip axis to its tip, m (> 0)."""
    leg = model.leg(name)
    tip = np.asarray(kin.foot_position(model, name, float(knee), 0.0), float)
    return float(abs(tip[1] - leg.hip_position[1]))


def hip_for_along(model: "Model", name: str, knee: float, heading: float, along: float) -> float:
    """Hip angle (rad) that puts leg ``name``'s foot ``along`` m ahead of its sweep's centre
    along the walking direction ``heading`` (rad), with the reach of ``knee``."""
    side = model.leg(name).side
    centre = math.remainder(heading, math.pi)
    sign = direction(heading)
    x = -sign * along / (side * reach(model, name, knee))
    return centre + math.asin(min(max(x, -1.0), 1.0))


@dataclass(frozen=True)
class Plane:
    """The ground in the body frame: ``normal · p = offset`` (m), ``normal`` unit."""

    normal: np.ndarray
    offset: float

    def lifted(self, height: float) -> "Plane":
        return Plane(self.normal, self.offset + float(height))


def leg_pose(model: "Model", name: str, heading: float, along: float, plane: Plane,
             knee_guess: float) -> tuple[float, float, bool]:
    """(knee, hip, reachable) putting leg ``name``'s foot ``along`` m ahead of its sweep's
    centre on ``plane``: two passes of hip from the reach, knee from the plane."""
    knee, ok = float(knee_guess), True
    for _ in range(2):
        hip = hip_for_along(model, name, knee, heading, along)
        knee, ok = knee_at_height(model, name, hip, plane.normal, plane.offset)
    return knee, hip, ok


def height_window(model: "Model", normal, centre: float, amplitude: float, lift: float,
                  margin: float, samples: int = 9) -> tuple[float, float]:
    """The body heights over the ground (plane offsets ``c``, m) at which every leg, over its
    whole sweep (centre ± ``amplitude``, rad), can stand on the plane with ``margin`` (m) of tip
    travel left below, and lift ``lift`` (m) above it with ``margin`` left above: ``(lo, hi)``,
    lo > hi when there is none."""
    n = np.asarray(normal, float)
    lo, hi = -math.inf, math.inf
    for leg in model.legs:
        k_lo, k_hi = leg.knee_limits
        for phi in np.linspace(centre - amplitude, centre + amplitude, samples):
            h = [float(np.asarray(kin.foot_position(model, leg.name, k, float(phi)), float) @ n)
                 for k in (k_lo, k_hi)]
            lo = max(lo, min(h) + margin)
            hi = min(hi, max(h) - margin - lift)
    return lo, hi


def level_ground_normal(inclination: float, yaw: float) -> np.ndarray:
    """The ground's normal in the body frame of a level body standing on a plane slope of
    ``inclination`` at ``yaw`` (heading from uphill, CCW; rad): the convention of
    :func:`hexopt.robot.tilt.up_on_slope`."""
    from hexopt.robot import tilt

    up = tilt.up_on_slope(inclination, yaw)  # gravity-up with the feet's plane as body z
    return tilt.rotation_between(up, tilt.Z) @ tilt.Z


def steepest_walkable(model: "Model", yaw: float, lift: float, *, amplitude: float = math.radians(20.0),
                      margin: float = 0.002, heading: float = 0.0, tol: float = 1e-4) -> float:
    """The steepest plane slope (rad) on which the body can walk level at ``yaw`` (rad): the
    height window (:func:`height_window`) still leaves ``lift`` (m) for a swing over the whole
    stride. Bisection to ``tol`` rad, between flat and 30°. The knees' stroke is all it
    considers (the knee loads and the stability margin are the walk's own checks)."""
    centre = sweep_centre(model, heading, amplitude)

    def room(incl: float) -> float:
        lo, hi = height_window(model, level_ground_normal(incl, yaw), centre, amplitude, 0.0, margin)
        return hi - lo

    a, b = 0.0, math.radians(30.0)
    if room(a) < lift:
        return 0.0
    while b - a > tol:
        c = 0.5 * (a + b)
        a, b = (c, b) if room(c) >= lift else (a, c)
    return a
