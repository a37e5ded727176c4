r"""Leg kinematics in the body frame: the paper's eqs. 3–9 (forward) and 10–15 (inverse).

Frames and point names::

    Body frame (REP-103), seen from above          One LEFT leg's planar (v, w) frame, seen
    origin at the centre of the six hip frames:    from the rear (see hexopt.robot.linkage):

              x (forward)                                  w
              ^                                            ^     D      hip axis
      LF o----+----o RF   hips 177 mm apart                |     |\      :  (v = 30 mm)
         |    |    |      left-right, 272 mm         F_____|_____| C     :
      LM o    +----o RM   front-rear (eqs. 16, 18)    |    |    /        o  hip frame origin
         |  z up   |  -> -y (right)                   |    A---B         :  (w = 40 mm)
      LR o---------o RR                             G_|____E------------>  v (body's right)
                                                     \ 5°
      y (left) points to the LF/LM/LR side            H  tip

    The hip angle φ turns a leg about its hip's vertical axis, positive counter-clockwise
    seen from above (about body +z) for every leg; φ = 0 points the leg straight out sideways.
    The knee angle θ is the servo-horn angle of the planar linkage (eq. 3).

    Tip of a leg (eq. 9, and its mirror image eq. 17 for right legs), with (v_H, w_H) the
    planar tip, (a_v, a_w) = hip_offset, s = +1 for left and -1 for right legs:

        r   = v_H - a_v                   (signed horizontal reach, < 0: outboard)
        tip = hip + (s r sin φ,  -s r cos φ,  w_H - a_w)

    so a right leg at (θ, -φ) is the mirror image (y -> -y) of a left leg at (θ, φ).

Units: metres and radians. The ``*_expr`` functions are pure functions of their arguments and
evaluate through one code path on floats and on CasADi ``SX``/``MX``; the public functions
check their inputs and raise :class:`hexopt.UnreachableError` for tips a leg cannot reach.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from hexopt.robot import linkage as lk
from hexopt.robot import symbolic as ca
from hexopt.errors import UnreachableError

if TYPE_CHECKING:
    from hexopt.robot.model import Model


def foot_position_expr(link: lk.Linkage, side: int, hip_position, knee, hip):
    """Tip of a leg in the body frame, (3,) m; floats or CasADi symbols (eqs. 3–9, 17).

    Parameters
    ----------
    link : Linkage
        The model's linkage (left-leg frame).
    side : int
        +1 for a left leg, -1 for a right leg.
    hip_position : sequence of 3 float
        Origin of the leg's hip frame in the body frame, m.
    knee, hip : float or casadi.SX or casadi.MX
        Knee angle θ and hip angle φ, rad.
    """
    v, w = lk.tip(link, knee)
    return planar_tip_in_body_expr(link, side, hip_position, v, w, hip)


def planar_tip_in_body_expr(link: lk.Linkage, side: int, hip_position, v, w, hip):
    """The planar tip (v, w) (m, the leg's frame) in the body frame at hip angle φ = ``hip``
    (rad), (3,) m (eq. 9, 17); floats or CasADi symbols."""
    r = v - link.hip_offset[0]
    return ca.vec3(hip_position[0] + side * r * ca.sin(hip),
                 hip_position[1] - side * r * ca.cos(hip),
                 hip_position[2] + w - link.hip_offset[1])


def leg_angles_expr(link: lk.Linkage, side: int, hip_position, tip):
    """(knee, hip) in rad that reproduce ``tip``'s height and along-body (x) coordinate.

    Eqs. 10–15, unwrapped and unchecked; floats or CasADi symbols.
    """
    w = tip[2] - hip_position[2] + link.hip_offset[1]
    beta = lk.arm_from_height(link, w)
    knee = lk.knee_from_arm(link, beta)
    v = lk.tip_from_arm(link, beta)[0]
    r = v - link.hip_offset[0]
    hip = ca.asin((tip[0] - hip_position[0]) / (side * r))
    return knee, hip


def foot_position(model: "Model", name: str, knee: float, hip: float) -> np.ndarray:
    """Tip of leg ``name`` in the body frame, (3,) m, for knee θ and hip φ (rad).

    Works on CasADi symbols too (returns a column expression).
    """
    leg = model.leg(name)
    return foot_position_expr(model.linkage, leg.side, leg.hip_position, knee, hip)


def leg_angles(model: "Model", name: str, tip) -> tuple[float, float]:
    """Knee and hip angles (rad) putting leg ``name``'s tip at ``tip``'s height and x.

    A 2-DOF leg reaches a curve of lateral positions for each height, so only the tip's
    height (body z) and along-body coordinate (body x) are matched; the lateral coordinate
    follows (the paper's inverse kinematics, eqs. 10–15).

    Raises
    ------
    UnreachableError
        The height is outside the reachable interval, or the angles leave the leg's limits.
    """
    leg = model.leg(name)
    link = model.linkage
    tip = np.asarray(tip, dtype=float)
    if tip.shape != (3,) or not np.all(np.isfinite(tip)):
        raise ValueError(f"{name}: tip must be a finite (3,) vector in metres, got {tip!r}")
    lo, hi = tip_height_interval(model, name)
    height = tip[2] - leg.hip_position[2]
    tol = 1e-12
    if not lo - tol <= height <= hi + tol:
        raise UnreachableError(
            f"{name}: tip height {height * 1e3:.2f} mm below the hip frame is outside the "
            f"reachable interval [{lo * 1e3:.2f}, {hi * 1e3:.2f}] mm")
    height = min(max(height, lo), hi)
    w = height + link.hip_offset[1]
    beta = float(lk.arm_from_height(link, w))
    knee = lk.wrap_near(float(lk.knee_from_arm(link, beta)), sum(leg.knee_limits) / 2)
    r = float(lk.tip_from_arm(link, beta)[0]) - link.hip_offset[0]
    s = (tip[0] - leg.hip_position[0]) / (leg.side * r)
    if abs(s) > 1.0:
        raise UnreachableError(
            f"{name}: tip x {tip[0] * 1e3:.2f} mm is {abs(tip[0] - leg.hip_position[0]) * 1e3:.2f} mm "
            f"from the hip, beyond the leg's reach {abs(r) * 1e3:.2f} mm at that height")
    hip = math.asin(s)
    klo, khi = leg.knee_limits
    if not klo - 1e-9 <= knee <= khi + 1e-9:
        raise UnreachableError(f"{name}: knee angle {math.degrees(knee):.2f} deg for that height is outside "
                               f"the knee limits [{math.degrees(klo):.2f}, {math.degrees(khi):.2f}] deg")
    knee = min(max(knee, klo), khi)
    hlo, hhi = leg.hip_limits
    if not hlo - 1e-12 <= hip <= hhi + 1e-12:
        raise UnreachableError(
            f"{name}: hip angle {math.degrees(hip):.2f} deg needed for tip x "
            f"{tip[0] * 1e3:.2f} mm is outside the hip limits "
            f"[{math.degrees(hlo):.2f}, {math.degrees(hhi):.2f}] deg")
    return knee, hip


def tip_height(model: "Model", name: str, knee):
    """Tip height of leg ``name`` below its hip frame origin (body z, m) at knee θ (rad)."""
    return lk.tip(model.linkage, knee)[1] - model.linkage.hip_offset[1]


def full_extension_knee(model: "Model", name: str) -> float:
    """The knee angle (rad) that puts leg ``name``'s tip lowest: one of its knee limits.

    The model loader checks that the tip height is monotonic over the knee range, so the
    lowest tip is at a limit.
    """
    lo, hi = model.knee_limits(name)
    return lo if float(tip_height(model, name, lo)) <= float(tip_height(model, name, hi)) else hi


def full_retraction_knee(model: "Model", name: str) -> float:
    """The knee limit (rad) that puts leg ``name``'s tip highest (the other end of
    :func:`full_extension_knee`)."""
    lo, hi = model.knee_limits(name)
    return hi if full_extension_knee(model, name) == lo else lo


@functools.lru_cache(maxsize=16)
def full_extension_knees(model: "Model") -> tuple[float, ...]:
    """:func:`full_extension_knee` of every leg, in ``model.leg_names`` order (rad); computed
    once per model (every levelling solve needs them)."""
    return tuple(full_extension_knee(model, n) for n in model.leg_names)


def tip_height_interval(model: "Model", name: str) -> tuple[float, float]:
    """Reachable tip heights (y_ext, y_ret) of leg ``name``, m relative to its hip frame
    origin along body z (negative: below). y_ext is full extension."""
    lo, hi = model.knee_limits(name)
    a, b = float(tip_height(model, name, lo)), float(tip_height(model, name, hi))
    return (a, b) if a <= b else (b, a)


def tip_circle(model: "Model", name: str, hip: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The circle leg ``name``'s tip moves on as the knee turns, hip fixed at φ (rad).

    Returns ``(centre, e_v, e_w, radius)``: tip = centre + radius (cos β e_v + sin β e_w),
    where β is the parallelogram arm angle (eq. 7) and e_v, e_w are the body-frame images of
    the leg's v and w axes. Body frame, m.
    """
    leg = model.leg(name)
    return tip_circle_expr(model.linkage, leg.side, leg.hip_position, hip)


def tip_circle_expr(link: lk.Linkage, side: int, hip_position, hip):
    """:func:`tip_circle` of one leg from its parts; floats or CasADi symbols for ``hip``."""
    e_v = ca.vec3(side * ca.sin(hip), -side * ca.cos(hip), 0.0)
    e_w = np.array([0.0, 0.0, 1.0])
    cv, cw = link.tip_circle_centre
    along_v, along_w = cv - link.hip_offset[0], cw - link.hip_offset[1]
    centre = ca.vec3(hip_position[0] + along_v * e_v[0], hip_position[1] + along_v * e_v[1],
                     hip_position[2] + along_w)
    return centre, e_v, e_w, link.EG


def plane_arm_angle(centre, e_v, e_w, radius, normal, offset):
    """Arm angle β where a tip circle meets the plane normal·p = offset (the outboard, β ≈ π,
    solution). Floats or CasADi symbols.

    The tip is centre + radius (cos β e_v + sin β e_w), so the condition reads
    a cos β + b sin β = k = ρ sin(β + α), α = atan2(a, b), ρ = √(a² + b²), and the solution
    near β = π is β = π − asin(k/ρ) − α (eq. 10 generalised to a tilted plane). The asin
    argument is clamped to [-1, 1]: outside it the plane is out of reach and β is the
    closest point.
    """
    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    a = radius * dot(normal, e_v)
    b = radius * dot(normal, e_w)
    k = offset - dot(normal, centre)
    rho = ca.sqrt(a * a + b * b)
    s = ca.fmin(ca.fmax(k / rho, -1.0), 1.0)
    return math.pi - ca.asin(s) - ca.atan2(a, b)


@functools.lru_cache(maxsize=64)
def arm_angle_range(model: "Model", name: str) -> tuple[float, float]:
    """Parallelogram arm angles β (rad, in (π/2, 3π/2)) at leg ``name``'s two knee limits,
    sorted: the arm range that the knee limits allow."""
    lo, hi = model.knee_limits(name)
    a, b = (float(lk.arm_angle(model.linkage, q)) % (2 * math.pi) for q in (lo, hi))
    return (a, b) if a <= b else (b, a)


def knee_from_arm_angle(model: "Model", name: str, beta: float) -> float:
    """Knee angle (rad) of leg ``name`` whose parallelogram arm is at β (rad), wrapped into
    the neighbourhood of the knee limits."""
    lo, hi = model.knee_limits(name)
    return lk.wrap_near(float(lk.knee_from_arm(model.linkage, beta)), (lo + hi) / 2)


def feet(model: "Model", knees, hips) -> np.ndarray:
    """All six tips, (6, 3) m in the body frame, for knees and hips (6,) rad."""
    return np.array([foot_position(model, n, float(k), float(h))
                     for n, k, h in zip(model.leg_names, knees, hips)])
