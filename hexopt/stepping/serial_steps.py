r"""The steps of a 3-DOF robot's repositioning, planned before anything moves (docs/stepping.md,
"`hexopt level --reposition` on a 3-DOF robot"). NumPy only, pure.

While a foot is in the air the five others hold the body, tilted as it stands on the slope
(gravity-up ``up`` in the body frame). :func:`lift_figures` gives what that lift asks of them:
the minimum-norm loads of the five feet along ``up``
(:func:`hexopt.robot.serial_statics.min_norm_loads_expr`, the levelling NLP's rule), the
torques J(q)ᵀ f of their femurs and tibias (:func:`~hexopt.robot.serial_statics.joint_torques_expr`)
as a fraction of the servos' stall, and the stability margin of their support polygon under
``up`` (:func:`hexopt.levelling.stability.support_margin`). :func:`plan_order` chooses the order
of the lifts over every order (a dynamic programme over the subsets of legs already moved: what
a lift asks depends only on which feet stand where): the one whose most loaded joint is least,
every lift's margin at least ``[body] min_stability_margin`` and every torque within
``[servos] max_knee_load_fraction`` of stall, or the typed error of the lift that blocks every
order. :func:`swing_path` gives a swing's joints tick by tick: along the line from where the foot
stands to where it goes, lifted along the ground's normal, every tick's joints inside their
limits (UnreachableError naming leg and joint) and no joint turning more than ``max_step``
between ticks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.levelling.serial_problem import TORQUE_JOINTS, robot_weight, torque_limit
from hexopt.levelling.stability import StabilityError, support_margin
from hexopt.robot import serial_leg as sl
from hexopt.robot.serial_statics import joint_torques_expr, min_norm_loads_expr
from hexopt.robot.statics import KneeLoadError

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: A swing's peak lift along the ground's normal, m ([assumed]: twice the 2-DOF step's 15 mm, the
#: 3-DOF tibia tip being a point that catches on the ground it slides over).
STEP_HEIGHT_M = 0.030
#: Most a joint turns between two ticks of a swing, rad (1°: as a body path's step).
MAX_TICK_STEP_RAD = math.radians(1.0)
#: A swing has at least this many ticks, and at most MAX_TICKS.
MIN_TICKS, MAX_TICKS = 15, 2000


@dataclass(frozen=True)
class LiftFigures:
    """What lifting ``leg`` asks of the five standing legs: the largest |τ| of a standing femur
    or tibia as a fraction of stall, where (``at``: "LEG.joint"), and their stability margin, m."""

    leg: str
    fraction: float
    at: str
    margin: float


def lift_figures(model: "Model", feet, joints, up, lifted: int) -> LiftFigures:
    """:class:`LiftFigures` of lifting leg index ``lifted`` with the feet at ``feet`` (6, 3, m)
    and the joints at ``joints`` (6, 3, rad), body frame, under gravity-up ``up``."""
    feet, joints = np.asarray(feet, float), np.asarray(joints, float)
    up = np.asarray(up, float) / np.linalg.norm(up)
    idx = [i for i in range(len(model.legs)) if i != lifted]
    loads = min_norm_loads_expr([feet[i] for i in idx], model.com, up, robot_weight(model))
    cols = [model.joint_names.index(j) for j in TORQUE_JOINTS]
    worst, at = -1.0, ""
    for i, load in zip(idx, loads):
        tau = np.abs(np.asarray(joint_torques_expr(model.legs[i], joints[i], float(load), up), float))
        k = int(np.argmax(tau[cols]))
        if tau[cols[k]] / model.stall_torque > worst:
            worst, at = float(tau[cols[k]] / model.stall_torque), f"{model.leg_names[i]}.{TORQUE_JOINTS[k]}"
    margin = support_margin(feet[idx], model.com, up, [model.leg_names[i] for i in idx]).margin
    return LiftFigures(model.leg_names[lifted], worst, at, float(margin))


def lift_error(model: "Model", f: LiftFigures):
    """The typed error refusing the lift ``f``, or None when it is within the margin and the
    torque limit."""
    if f.margin < model.min_stability_margin:
        return StabilityError(f"lifting {f.leg} to reposition it refused: the stability margin of the other "
                              f"five feet would be {1e3 * f.margin:.1f} mm, under the minimum "
                              f"{1e3 * model.min_stability_margin:g} mm ([body] min_stability_margin_mm)")
    if f.fraction * model.stall_torque > torque_limit(model) + 1e-12:
        return KneeLoadError(f"lifting {f.leg} to reposition it refused: {f.at} would hold "
                             f"{100 * f.fraction:.0f} % of stall ({f.fraction * model.stall_torque:.3f} N·m), "
                             f"over [servos] max_knee_load_fraction {100 * model.max_knee_load_fraction:.0f} % "
                             f"of stall_torque_Nm")
    return None


def _state(mask: int, legs, now, target):
    out = np.array(now, float, copy=True)
    for k, i in enumerate(legs):
        if mask >> k & 1:
            out[i] = target[i]
    return out


def plan_order(model: "Model", feet_now, feet_target, joints_now, joints_target, up, legs):
    """The order to lift ``legs`` (indices) in (module doc).

    Returns
    -------
    (order, worst, least) : (list of str, float, float)
        Leg names; the most loaded standing joint over the lifts, fraction of stall; the least
        stability margin, m.

    Raises
    ------
    StabilityError, KneeLoadError
        No order keeps every lift within the margin and the torque limit (the error of the
        first lift that blocks the best of them).
    """
    legs = list(legs)
    best = {0: (0.0, math.inf, [])}  # mask -> (worst fraction, least margin, order)
    blocked = None
    for mask in range(1 << len(legs)):
        if mask not in best:
            continue
        worst, least, order = best[mask]
        feet, joints = _state(mask, legs, feet_now, feet_target), _state(mask, legs, joints_now, joints_target)
        for k, i in enumerate(legs):
            if mask >> k & 1:
                continue
            f = lift_figures(model, feet, joints, up, i)
            err = lift_error(model, f)
            if err is not None:
                blocked = blocked or err
                continue
            cand = (max(worst, f.fraction), min(least, f.margin), order + [model.leg_names[i]])
            old = best.get(mask | 1 << k)
            if old is None or (cand[0], -cand[1]) < (old[0], -old[1]):
                best[mask | 1 << k] = cand
    full = (1 << len(legs)) - 1
    if full not in best:
        raise blocked
    worst, least, order = best[full]
    return order, worst, least


def swing_path(leg: "sl.SerialLeg", start, end, normal, q_start, *, height: float = STEP_HEIGHT_M,
               max_step: float = MAX_TICK_STEP_RAD) -> np.ndarray:
    """The joints (ticks, 3), rad, of ``leg``'s swing from foot ``start`` to ``end`` (body
    frame, m): a smooth step along the line, lifted ``height`` · 64 s³(1 − s)³ along the unit
    ``normal``, in the fewest ticks (at least :data:`MIN_TICKS`) whose joints turn at most
    ``max_step`` from ``q_start`` (3,) and from tick to tick.

    Raises
    ------
    hexopt.errors.UnreachableError
        A tick's foot out of the leg's reach or a joint out of its limits (leg and joint named).
    """
    start, end, normal = (np.asarray(v, float) for v in (start, end, normal))
    ticks = MIN_TICKS
    while True:
        s = np.arange(1, ticks + 1) / ticks
        feet = (start + np.outer(3 * s**2 - 2 * s**3, end - start)
                + np.outer(height * 64.0 * s**3 * (1 - s) ** 3, normal))
        path = np.array([sl.leg_angles(leg, f) for f in feet])
        turn = float(np.abs(np.diff(np.vstack([q_start, path]), axis=0)).max())
        if turn <= max_step or ticks >= MAX_TICKS:
            return path
        ticks = min(MAX_TICKS, max(ticks + 1, math.ceil(ticks * turn / max_step)))
