r"""The 3-DOF closed form with the body moved, NumPy only: what the robot can level without
CasADi where the closed form about the feet's centroid cannot (docs/levelling.md, "3-DOF
legs: the decision and the path").

:func:`hexopt.levelling.serial_closed_form.closed_form_pose` turns the body about the feet's
centroid, keeping its height; where that leaves a joint's limits the NLP still moves the body
to a position from which every foot is in reach. Here that position is searched directly: for
an attitude (the body rotation R), the body origin t maximising the smallest normalised joint
margin of the six legs' closed-form inverse of Rᵀ (p_i − t) (a foot out of reach counts as a
negative margin, its miss over the leg's span) and of the body's clearance over the feet's
plane (the NLP's clearance rows), by Nelder–Mead from the centroid's position.
:func:`level_moved` answers the target attitude; :func:`most_level_moved` bisects the fraction
of the turn from the attitude now onto the target, the search at every step (the 2-DOF closed
form's most level pose along the geodesic, :func:`hexopt.levelling.closed_form.solve_levelling_closed_form`,
with the body's position searched too). The NLP's load, torque and stability constraints are
not searched: the result reports them, and :func:`broken_row` checks a pose against every row.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from hexopt.levelling import serial_problem as sp
from hexopt.robot import serial_leg as sl
from hexopt.robot import tilt

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: The first simplex's edge, m.
SIMPLEX_M = 0.01
#: The search stops when the simplex is this small, m, or after :data:`MAX_EVALUATIONS`.
SIMPLEX_TOL_M = 1e-5
MAX_EVALUATIONS = 300
#: Bisection steps on the fraction of the turn (2⁻²⁴ of it: below 1e-7 rad of a 45° turn).
STEPS = 24
#: The clearance's scale among the joints' normalised margins, m (a leg's reach, roughly: the
#: search only needs it positive; it weighs the clearance against the joints at the optimum).
CLEARANCE_SCALE_M = 0.2


def leg_margin(leg, foot) -> tuple[float, tuple]:
    """(smallest normalised margin, angles) of the closed-form inverse of ``foot`` (body frame,
    m): negative for a foot out of reach (the miss over the leg's femur-plus-tibia span) or
    beyond its joint limits."""
    m, yaw = leg.mount_position, leg.mount_yaw
    dx, dy = foot[0] - m[0], foot[1] - m[1]
    along = dx * math.cos(yaw) + dy * math.sin(yaw)
    if along <= 1e-6:
        return -1.0, ()
    across = -dx * math.sin(yaw) + dy * math.cos(yaw)
    links = leg.links
    span = math.hypot(math.copysign(math.hypot(along, across), along) - links.coxa, foot[2] - m[2])
    lo, hi = sl.reach_interval(links)
    miss = max(lo - span, span - hi, 0.0) / (links.femur + links.tibia)
    q = tuple(float(a) for a in sl.leg_angles_expr(links, m, yaw, foot, leg.knee_branch))
    margin = min(min(a - jl, jh - a) / (jh - jl) for a, (jl, jh) in zip(q, (leg.limits(j) for j in leg.joint_names)))
    return (min(margin, -miss) if miss > 0 else margin), q


def clearance_margin(model: "Model", problem: "sp.SerialProblem", R, t) -> float:
    """The body's underside over the feet's plane less the least clearance, m, over
    :data:`CLEARANCE_SCALE_M` (negative: too low), as the NLP's clearance rows."""
    corners = np.array(sp.body_corners(model)) @ R.T + t
    heights = corners @ problem.ground_normal - problem.ground_offset
    return float(heights.min() - problem.min_clearance) / CLEARANCE_SCALE_M


def pose_margin(model: "Model", problem: "sp.SerialProblem", R, t) -> tuple[float, np.ndarray]:
    """(smallest normalised margin over the six legs' joints and the body's clearance, joints
    (6, 3)) with the body at (R, t)."""
    in_body = (problem.feet - t) @ R
    worst, joints = clearance_margin(model, problem, R, t), []
    for leg, f in zip(model.legs, in_body):
        m, q = leg_margin(leg, f)
        worst = min(worst, m)
        joints.append(q if q else (math.nan,) * 3)
    return worst, np.array(joints)


def _nelder_mead(f, x0, step: float, enough: float) -> tuple[np.ndarray, float]:
    """Maximise ``f`` from ``x0`` (3,) by Nelder–Mead (standard coefficients), stopping once
    ``f`` ≥ ``enough``, the simplex is below :data:`SIMPLEX_TOL_M` or after
    :data:`MAX_EVALUATIONS`; returns (x, f(x))."""
    pts = [np.asarray(x0, float)] + [np.asarray(x0, float) + step * e for e in np.eye(3)]
    vals = [f(p) for p in pts]
    evals = 4
    while evals < MAX_EVALUATIONS:
        order = np.argsort(vals)[::-1]
        pts, vals = [pts[i] for i in order], [vals[i] for i in order]
        if vals[0] >= enough or max(np.linalg.norm(p - pts[0]) for p in pts[1:]) < SIMPLEX_TOL_M:
            break
        centre = np.mean(pts[:-1], axis=0)
        xr = centre + (centre - pts[-1])
        fr = f(xr)
        evals += 1
        if fr > vals[0]:
            xe = centre + 2.0 * (centre - pts[-1])
            fe = f(xe)
            evals += 1
            pts[-1], vals[-1] = (xe, fe) if fe > fr else (xr, fr)
        elif fr > vals[-2]:
            pts[-1], vals[-1] = xr, fr
        else:
            xc = centre + 0.5 * (pts[-1] - centre)
            fc = f(xc)
            evals += 1
            if fc > vals[-1]:
                pts[-1], vals[-1] = xc, fc
            else:
                pts = [pts[0]] + [pts[0] + 0.5 * (p - pts[0]) for p in pts[1:]]
                vals = [vals[0]] + [f(p) for p in pts[1:]]
                evals += 3
    best = int(np.argmax(vals))
    return pts[best], vals[best]


def _search(model: "Model", problem: "sp.SerialProblem", v, enough: float):
    """(margin, joints, R, t) of the best body position found for the attitude reading ``v``."""
    R = tilt.rotation_between(v, problem.up)  # the new body's axes in W: v onto u
    centroid = problem.feet.mean(axis=0)
    t, margin = _nelder_mead(lambda x: pose_margin(model, problem, R, x)[0],
                             centroid - R @ centroid, SIMPLEX_M, enough)
    return margin, pose_margin(model, problem, R, t)[1], R, t


def _decision(problem: "sp.SerialProblem", v, joints, t) -> np.ndarray:
    """The NLP's decision vector of a pose: ``joints`` (6, 3), the body at ``t`` with the
    attitude reading ``v`` (s left 0)."""
    x = np.zeros(sp.N_X)
    x[sp.X_Q], x[sp.X_T] = np.asarray(joints).ravel(), t
    x[sp.X_W] = sp.gnomonic(problem.target_up, v)
    return x


def _result(model: "Model", problem: "sp.SerialProblem", v, joints, t, status: str):
    return sp.finish(model, problem, _decision(problem, v, joints, t), solver_status=status, method="closed_form")


def level_moved(model: "Model", problem: "sp.SerialProblem"):
    """The target attitude with the body moved to the position of the largest smallest margin
    found, or None when none found keeps every joint inside its limits."""
    margin, joints, _, t = _search(model, problem, problem.target_up, math.inf)
    if margin < 0:
        return None
    return _result(model, problem, problem.target_up, joints, t, "closed form, the body moved")


def _most_level_search(model: "Model", problem: "sp.SerialProblem"):
    """(fraction of the turn, reading v, joints, t) of :func:`most_level_moved`."""
    turn = tilt.rotation_vector(problem.up, problem.target_up)
    lo, hi = 0.0, 1.0
    v_lo = problem.up
    best = (problem.joints_now, np.zeros(3))
    for _ in range(STEPS):
        mid = 0.5 * (lo + hi)
        v = tilt.from_rotation_vector(mid * turn) @ problem.up
        margin, joints, _, t = _search(model, problem, v, 0.0)
        if margin >= 0:
            lo, v_lo, best = mid, v, (joints, t)
        else:
            hi = mid
    return lo, v_lo, best[0], best[1]


def most_level_moved(model: "Model", problem: "sp.SerialProblem"):
    """The most level attitude along the geodesic from the attitude now for which a body
    position keeps every joint inside its limits (bisection, :data:`STEPS`), at that position."""
    lo, v, joints, t = _most_level_search(model, problem)
    return _result(model, problem, v, joints, t,
                   f"closed form along the geodesic, the body moved ({lo:.4f} of the turn)")


def most_level_decision(model: "Model", problem: "sp.SerialProblem") -> np.ndarray:
    """:func:`most_level_moved`'s pose as the NLP's decision vector, s its smallest margin
    (:func:`pose_margin`, clipped at 0): a start inside every joint limit, on the feet, near
    the most level attitude (the SQP's most-level phase starts there)."""
    _, v, joints, t = _most_level_search(model, problem)
    x = _decision(problem, v, joints, t)
    x[sp.X_S] = max(pose_margin(model, problem, tilt.rotation_between(v, problem.up), t)[0], 0.0)
    return x


#: Slack of :func:`broken_row`'s checks, in each row's own unit (m, or a fraction): the
#: search's poses are exact to rounding, so this only absorbs that.
ROW_SLACK = 1e-9


def broken_row(model: "Model", problem: "sp.SerialProblem", result) -> str | None:
    """The first row of the levelling NLP (:func:`hexopt.levelling.serial_problem.level_blocks`:
    the feet where they stand, joint limits, loads, femur and tibia torques, stability margin,
    clearance) that ``result`` (a :class:`~hexopt.levelling.serial_problem.SerialLevellingResult`
    of this search) breaks, in words naming the leg and joint or the figure; None when it meets
    them all. The search maximises the joints' and the clearance's margins but not the others:
    a pose it finds must pass this before it is commanded."""
    x = np.zeros(sp.N_X)
    x[sp.X_Q], x[sp.X_T] = result.joints.ravel(), result.body_position
    x[sp.X_W] = sp.gnomonic(problem.target_up, result.achieved_up)
    for name, rows, lo, hi in sp.level_blocks(model, x, problem.parameters(0.0, 0.0)):
        for i, g in enumerate(float(v) for v in rows):
            if g < lo - ROW_SLACK or g > hi + ROW_SLACK:
                return _row_words(model, problem, name, i, g)
    return None


def _row_words(model: "Model", problem: "sp.SerialProblem", block: str, i: int, g: float) -> str:
    """What row ``i`` of :func:`~hexopt.levelling.serial_problem.level_blocks`' ``block``, at
    value ``g``, says is wrong."""
    legs = model.leg_names
    if block == "feet":
        return f"moves {legs[i // 3]}'s foot {1000 * abs(g):.2f} mm from where it stands"
    if block == "margins":
        return (f"leaves {legs[i // 6]}.{model.joint_names[i % 6 // 2]} {-100 * g:.1f} % of its range "
                f"outside its limits")
    if block == "loads":
        return f"pulls {legs[i]}'s foot ({g:.2f} of its even share of the weight)"
    if block == "torques":
        limit = sp.torque_limit(model)
        joint = sp.TORQUE_JOINTS[i % len(sp.TORQUE_JOINTS)]
        return (f"loads {legs[i // len(sp.TORQUE_JOINTS)]}.{joint} with {abs(g) * limit:.2f} N·m "
                f"(at most {limit:.2f})")
    if block == "stability":
        return (f"leaves a stability margin of {1000 * g:.1f} mm (at least "
                f"{1000 * model.min_stability_margin:.1f})")
    return (f"holds the body {1000 * (g + problem.min_clearance):.1f} mm over the feet's plane (at least "
            f"{1000 * problem.min_clearance:.1f})")


def closed_form_moved(model: "Model", problem: "sp.SerialProblem"):
    """:func:`level_moved`, else :func:`most_level_moved`: the NumPy answer where the closed
    form about the centroid leaves the limits."""
    return level_moved(model, problem) or most_level_moved(model, problem)
