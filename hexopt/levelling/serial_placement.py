r"""Where a 3-DOF robot's feet stand on the ground it stands on now, for a placement chosen in the
levelled body frame (:mod:`hexopt.levelling.serial_reposition`: frame L, z up), and whether the
feet put there let the body level with them fixed (docs/stepping.md, "`hexopt level
--reposition` on a 3-DOF robot"). NumPy only, pure.

The repositioning NLP gives the six feet in L, the body at L's origin and level. The robot
stands in frame B, tilted on its legs; gravity-up in B is ``up``. The level body is B turned by
the smallest rotation taking ``up`` onto z (the closed form's and the leveller's turn), so a
vector of L is ``R v`` in B with ``R = rotation_between(z, up)``. :func:`on_ground` turns the
placement into B by R, puts each foot onto the plane of the feet now (along its normal: the
placement was solved for the measured slope, whose plane that is) and then slides the six
together along the plane by the shift that leaves the most joint travel *in the tilted pose
the robot stands in while it steps* (a grid of :data:`SHIFT_STEP_M` over ±:data:`SHIFT_RANGE_M`,
then millimetres): the placement fixes where the feet stand relative to each other, and a
common shift only moves where the level body will stand over them, which the levelling's own
body position chooses again. Without the shift a downhill-facing foot the level body reaches is
out of reach of the tilted one (33.5° at yaw 0: the uphill front feet 201 mm from their femur
joints, 200 mm is the reach).

:func:`levels` is the check a placement must pass: the robot with its feet there levels the
slope with them fixed, by the closed form with the body moved
(:func:`hexopt.levelling.serial_closed_form.closed_form_pose`, else
:func:`hexopt.levelling.serial_reach.level_moved`), the centre of mass at least ``[body]
min_stability_margin`` inside the feet's polygon.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.levelling import serial_problem as sp
from hexopt.levelling.serial_closed_form import closed_form_pose
from hexopt.levelling.serial_path import feet_of
from hexopt.levelling.serial_reach import leg_margin, level_moved
from hexopt.levelling.stability import plane_axes
from hexopt.robot import tilt

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: The common in-plane shift of a placement is searched over ±this, m, first on a grid of
#: SHIFT_STEP_M, then of 1 mm around the best (60 mm: a third of a leg's reach; the feet at
#: 33.5° need 25 mm).
SHIFT_RANGE_M = 0.060
SHIFT_STEP_M = 0.005
SHIFT_FINE_M = 0.001


@dataclass(frozen=True)
class Placement:
    """Where the feet go, in the body frame now (B), m, (6, 3); their joints there (rad,
    (6, 3)); the smallest normalised joint margin of those joints (negative: a foot out of reach
    even with the best shift); the shift along the ground, m (3,)."""

    feet: np.ndarray
    joints: np.ndarray | None
    margin: float
    shift: np.ndarray


def reach_margin(model: "Model", feet) -> tuple[float, np.ndarray | None]:
    """(smallest normalised joint margin over the six legs, joints (6, 3) rad or None) of the
    closed-form inverse of ``feet`` (6, 3), body frame, m: negative when a foot is out of reach
    or a joint beyond its limits (:func:`hexopt.levelling.serial_reach.leg_margin`)."""
    worst, joints = np.inf, []
    for leg, f in zip(model.legs, np.asarray(feet, float)):
        m, q = leg_margin(leg, f)
        worst = min(worst, m)
        joints.append(q)
    return float(worst), (np.array(joints, float) if worst >= 0 else None)


def _best_shift(model: "Model", feet: np.ndarray, axes, centre, span: float, step: float):
    """(margin, shift) of the best common shift ``centre + a e1 + b e2`` over the grid of
    ``step`` within ±``span`` (the smallest shift wins a tie)."""
    e1, e2 = axes
    ks = np.arange(-round(span / step), round(span / step) + 1) * step
    grid = sorted(itertools.product(ks, ks), key=lambda ab: ab[0] ** 2 + ab[1] ** 2)
    best = (-np.inf, centre)
    for a, b in grid:
        shift = centre + a * e1 + b * e2
        m, _ = reach_margin(model, feet + shift)
        if m > best[0] + 1e-12:
            best = (m, shift)
    return best


def on_ground(model: "Model", feet_level, up, joints_now) -> Placement:
    """The placement ``feet_level`` (6, 3; frame L, m) on the ground the robot stands on now
    (module doc).

    Parameters
    ----------
    model : Model
        A ``serial-3dof`` model.
    feet_level : array_like, (6, 3)
        The feet in the levelled body frame, m (a :class:`RepositionedStance`'s ``feet``).
    up : array_like, (3,)
        Gravity-up measured in the body frame now.
    joints_now : array_like, (6, 3)
        The joints held now, rad: their feet's plane is the ground.

    Returns
    -------
    Placement
        ``joints`` None (and ``margin`` < 0) when no shift within ±:data:`SHIFT_RANGE_M` puts
        every foot within its leg's reach and limits.
    """
    n, c = tilt.fit_plane(feet_of(model, joints_now))
    R = tilt.rotation_between(tilt.Z, np.asarray(up, float))
    p = np.asarray(feet_level, float) @ R.T
    p = p + (c - p @ n)[:, None] * n  # onto the ground's plane, along its normal
    e1, e2, _ = plane_axes(n)
    margin, shift = _best_shift(model, p, (e1, e2), np.zeros(3), SHIFT_RANGE_M, SHIFT_STEP_M)
    margin, shift = _best_shift(model, p, (e1, e2), shift, SHIFT_STEP_M, SHIFT_FINE_M)
    feet = p + shift
    margin, joints = reach_margin(model, feet)
    return Placement(feet=feet, joints=joints, margin=margin, shift=shift)


def levels(model: "Model", joints, up) -> tuple[bool, str]:
    """Whether the robot at ``joints`` (6, 3, rad) levels, feet fixed, under ``up`` (body
    frame): (verdict, one line of why) — the closed form reaches level, about the feet's
    centroid or with the body moved (the first two answers of
    :func:`hexopt.levelling.serial_closed_form.solve_serial_closed_form`; its third, the most
    level pose, is not searched: a verdict needs none), with the stability margin above the
    model's minimum."""
    problem = sp.make_problem(model, joints, up)
    cf = closed_form_pose(model, problem)
    r = None
    if cf.feasible:
        r = sp.finish(model, problem, cf.decision(), solver_status="closed form", method="closed_form")
        r = r if r.clearance >= problem.min_clearance - 1e-9 else None
    r = r or level_moved(model, problem)
    if r is None or not r.reachable:
        return False, "the feet there do not let the body level"
    if r.stability_margin < model.min_stability_margin:
        return False, (f"levelled on them, the stability margin is {1e3 * r.stability_margin:.1f} mm, "
                       f"under {1e3 * model.min_stability_margin:g} mm")
    return True, (f"levels with joint margin {100 * r.min_margin:.1f} % and stability margin "
                  f"{1e3 * r.stability_margin:.0f} mm")
