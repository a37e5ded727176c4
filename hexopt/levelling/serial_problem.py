r"""Levelling a robot with 3-DOF serial legs: the problem, its expressions and its result
(docs/design.md §5.1). NumPy and :mod:`hexopt.robot.symbolic` only; CasADi is imported by
:mod:`hexopt.levelling.serial_nlp`, which builds the NLP from these expressions.

**Frames.** W is the body frame at the call (m): the feet stand at p_i = foot_i(q_now,i) in W
and stay there (no slip). The body's new pose is (R, t): R maps the new body frame's vectors
into W, t is the new body origin in W. Gravity-up u is measured in W (the body frame now).

**Attitude, yaw.** The new body reads gravity-up v = Rᵀ u in its own frame. v is written in
gnomonic coordinates w about the target t_up (body z when levelling)::

    v(w) = (t_up + w_1 e_1 + w_2 e_2) / |…|          e_1, e_2 ⟂ t_up, |w| = tan ∠(v, t_up)
    R(w) = the smallest rotation taking v onto u     (Rodrigues, axis v × u)

The axis v × u is perpendicular to u: the body turns about a horizontal axis only, which is
what "its yaw unchanged" means here (no turn about gravity). w = 0 is the target attitude.

**Decision** x = (q (18), t (3), w (2), s (1)): the joints leg by leg (``model.leg_names``
order, each in coxa, femur, tibia order), the body position, its attitude, and the smallest
normalised joint-limit margin (the epigraph variable). Layout in the ``X_*``/``P_*`` slices.

Everything below is written once on 3-vectors of floats or CasADi symbols: the NLP's
constraints and the result's figures are the same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.errors import ProblemError
from hexopt.levelling.problem import MAX_TILT, MIN_UP_NORM
from hexopt.robot import serial_leg as sl
from hexopt.robot import symbolic as ca
from hexopt.robot import tilt
from hexopt.robot.leg_kinds import SERIAL_3DOF, LegKindError
from hexopt.robot.serial_statics import (cross3, dot3, joint_torques_expr, min_norm_loads_expr,
                                         plane_axes_expr)
from hexopt.robot.statics import robot_weight

if TYPE_CHECKING:
    from hexopt.robot.model import Model

N_LEGS, N_JOINTS = 6, 3
N_Q = N_LEGS * N_JOINTS
X_Q, X_T, X_W, X_S = slice(0, 18), slice(18, 21), slice(21, 23), 23
N_X = 24
P_FEET, P_UP, P_TARGET, P_GROUND_N, P_GROUND_D = (slice(0, 18), slice(18, 21), slice(21, 24),
                                                  slice(24, 27), 27)
P_CLEARANCE, P_TILT_WEIGHT, P_MARGIN_WEIGHT = 28, 29, 30
N_P = 31
#: The joints whose torque is bounded (the coxa turns about gravity and carries none of the
#: weight when level: the brief's "femur and tibia torques").
TORQUE_JOINTS = ("femur", "tibia")
#: [assumed] Least height of the body's underside above the feet's plane, m (the model file
#: has no key for it yet): the body box's lowest corner, along the ground's normal.
DEFAULT_MIN_CLEARANCE_M = 0.02
#: Weight of the tie-break Σ ((q − mid) / range)² that makes the max-min unique (when only
#: one joint's margin binds, the body position has free directions left): small enough that
#: it changes the smallest margin by < 1e-7.
REGULARISER = 1e-8
#: A result is reachable when the tilt left from the target is below this, rad (as 2-DOF).
REACHABLE_TOL = 1e-7


class SerialInputError(ProblemError):
    """A bad input to the 3-DOF levelling problem; :attr:`leg` and :attr:`joint` name the
    offending joint when it is one (else None)."""

    def __init__(self, message: str, leg: str | None = None, joint: str | None = None):
        super().__init__(message)
        self.leg, self.joint = leg, joint


# -- the problem in numbers ------------------------------------------------------------------


@dataclass(frozen=True)
class SerialProblem:
    """A validated 3-DOF levelling problem (m, rad; frame W = the body frame at the call).

    Attributes
    ----------
    joints_now : numpy.ndarray, (6, 3)
        The joints held now, rad.
    up : numpy.ndarray, (3,)
        Unit gravity-up in W.
    target_up : numpy.ndarray, (3,)
        Unit gravity-up the body should read after the move, body frame (z: level).
    feet : numpy.ndarray, (6, 3)
        The feet where they stand, W, m.
    ground_normal : numpy.ndarray, (3,)
        Unit normal of the least-squares plane through the feet, W (z ≥ 0).
    ground_offset : float
        ground_normal · p on that plane, m.
    min_clearance : float
        Least height of the body's underside above that plane, m.
    """

    joints_now: np.ndarray
    up: np.ndarray
    target_up: np.ndarray
    feet: np.ndarray
    ground_normal: np.ndarray
    ground_offset: float
    min_clearance: float

    def parameters(self, tilt_weight: float, margin_weight: float) -> np.ndarray:
        """The NLP's parameter vector p, with the objective's two weights."""
        p = np.empty(N_P)
        p[P_FEET] = self.feet.ravel()
        p[P_UP], p[P_TARGET] = self.up, self.target_up
        p[P_GROUND_N], p[P_GROUND_D] = self.ground_normal, self.ground_offset
        p[P_CLEARANCE] = self.min_clearance
        p[P_TILT_WEIGHT], p[P_MARGIN_WEIGHT] = tilt_weight, margin_weight
        return p


def _unit_direction(value, what: str) -> np.ndarray:
    """``value`` as a unit (3,) vector within :data:`MAX_TILT` of body z, or SerialInputError."""
    v = np.asarray(value, dtype=float)
    if v.shape != (3,):
        raise SerialInputError(f"{what}: expected a (3,) vector, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise SerialInputError(f"{what}: not finite: {v}")
    scale = float(np.max(np.abs(v)))  # scaled first, so a huge finite vector cannot overflow
    if scale == 0 or scale * float(np.linalg.norm(v / scale)) < MIN_UP_NORM:
        raise SerialInputError(f"{what}: zero vector")
    v = (v / scale) / np.linalg.norm(v / scale)
    angle = tilt.angle_between(v, tilt.Z)
    if angle > MAX_TILT:
        raise SerialInputError(f"{what}: {math.degrees(angle):.1f} deg from the body's z axis, more "
                               f"than {math.degrees(MAX_TILT):.0f} deg"
                               + (": the robot has fallen" if what == "up" else ""))
    return v


def check_joints(model: "Model", joints) -> np.ndarray:
    """The joints held now as a (6, 3) array, rad; SerialInputError naming the leg and joint of
    a value that is not finite or outside its limits (to 1e-9 rad), or the shape."""
    if getattr(model, "leg_kind", None) != SERIAL_3DOF:
        raise LegKindError(f"{getattr(model, 'leg_kind', '?')} legs: the 3-DOF levelling NLP needs "
                           f"{SERIAL_3DOF} legs ({model.path})")
    q = np.asarray(joints, dtype=float)
    if q.shape not in ((N_LEGS, N_JOINTS), (N_Q,)):
        raise SerialInputError(f"joints: expected shape ({N_LEGS}, {N_JOINTS}) or ({N_Q},), one "
                               f"(coxa, femur, tibia) per leg {model.leg_names}, got shape {q.shape}")
    q = q.reshape(N_LEGS, N_JOINTS)
    for name, row in zip(model.leg_names, q):
        leg = model.leg(name)
        for joint, v in zip(leg.joint_names, row):
            lo, hi = leg.limits(joint)
            if not math.isfinite(v):
                raise SerialInputError(f"joints: {name} {joint} is not finite ({v})", name, joint)
            if not lo - 1e-9 <= v <= hi + 1e-9:
                raise SerialInputError(f"joints: {name} {joint} = {math.degrees(v):.3f} deg is outside "
                                       f"its limits [{math.degrees(lo):.3f}, {math.degrees(hi):.3f}] deg",
                                       name, joint)
    return q


def make_problem(model: "Model", joints, up, target_up=None, *,
                 min_clearance: float = DEFAULT_MIN_CLEARANCE_M) -> SerialProblem:
    """Validate the inputs (:func:`check_joints`; ``up`` and ``target_up`` finite, non-zero,
    within 45° of body z) and set the problem up.

    Parameters
    ----------
    joints : array_like, (6, 3) or (18,)
        The joints held now, rad.
    up : array_like, (3,)
        Gravity-up measured in the body frame (any length).
    target_up : array_like, (3,), optional
        The gravity-up the body should read after the move (a commanded attitude), body frame;
        default body z (level).
    min_clearance : float
        m, default :data:`DEFAULT_MIN_CLEARANCE_M`.
    """
    q = check_joints(model, joints)
    u = _unit_direction(up, "up")
    target = tilt.Z.copy() if target_up is None else _unit_direction(target_up, "target_up")
    if not (math.isfinite(min_clearance)):
        raise SerialInputError(f"min_clearance: not finite ({min_clearance})")
    feet = np.array([np.asarray(sl.foot_position(model.leg(n), row)) for n, row in zip(model.leg_names, q)])
    normal, offset = tilt.fit_plane(feet)
    return SerialProblem(joints_now=q, up=u, target_up=target, feet=feet, ground_normal=normal,
                         ground_offset=offset, min_clearance=float(min_clearance))


# -- the expressions, floats or symbols ------------------------------------------------------


def rotate_minimal(a, b, y) -> list:
    """R y, R the smallest rotation taking the unit vector ``a`` onto the unit vector ``b``
    (Rodrigues: R = I + [k]× + [k]×² / (1 + a·b), k = a × b; a·b > −1)."""
    k = cross3(a, b)
    ky = cross3(k, y)
    kky = cross3(k, ky)
    c = dot3(a, b)
    return [y[i] + ky[i] + kky[i] / (1 + c) for i in range(3)]


def attitude_expr(target, w) -> list:
    """v(w): the body-frame gravity-up at gnomonic coordinates ``w`` (2) about ``target``."""
    e1, e2 = plane_axes_expr(target)
    m = [target[k] + w[0] * e1[k] + w[1] * e2[k] for k in range(3)]
    norm = ca.sqrt(dot3(m, m))
    return [mk / norm for mk in m]


def gnomonic(target, v) -> np.ndarray:
    """The inverse of :func:`attitude_expr` on floats: w with v(w) ∥ v."""
    e1, e2 = plane_axes_expr(target)
    return np.array([dot3(v, e1), dot3(v, e2)]) / dot3(v, target)


def _vec(p, sl_or_i):
    """A 3-vector of p's entries (floats or symbols) from a slice."""
    return [p[i] for i in range(sl_or_i.start, sl_or_i.stop)]


def support_cycle(model: "Model") -> tuple[int, ...]:
    """The legs in counter-clockwise order around the body (seen from above), by their mounts'
    bearing: the support polygon's vertices when every foot is on its hull."""
    bearing = [math.atan2(leg.mount_position[1], leg.mount_position[0]) for leg in model.legs]
    return tuple(int(i) for i in np.argsort(bearing))


@dataclass(frozen=True)
class Pose:
    """The body pose and figures of a decision vector (floats or symbols); lists of scalars."""

    q: list          # 6 × (coxa, femur, tibia), rad
    t: list          # body origin in W, m
    v: list          # gravity-up in the new body frame
    u: list          # gravity-up in W
    feet: list       # 6 feet in W, m
    com: list        # centre of mass in W, m


def pose_expr(model: "Model", x, p) -> Pose:
    """Unpack x and p into a :class:`Pose` (the body's attitude from w, the com in W)."""
    q = [[x[3 * i + j] for j in range(N_JOINTS)] for i in range(N_LEGS)]
    t = [x[X_T.start + k] for k in range(3)]
    u = _vec(p, P_UP)
    v = attitude_expr(_vec(p, P_TARGET), [x[X_W.start], x[X_W.start + 1]])
    feet = [[p[3 * i + k] for k in range(3)] for i in range(N_LEGS)]
    com = [c + tk for c, tk in zip(rotate_minimal(v, u, list(model.com)), t)]
    return Pose(q=q, t=t, v=v, u=u, feet=feet, com=com)


def feet_residual_expr(model: "Model", pose: Pose) -> list:
    """foot_i(q_i) − Rᵀ (p_i − t), 18 entries, m: zero when every foot stays where it stood."""
    out = []
    for i, name in enumerate(model.leg_names):
        foot = sl.foot_position(model.leg(name), pose.q[i])
        rel = [pose.feet[i][k] - pose.t[k] for k in range(3)]
        target = rotate_minimal(pose.u, pose.v, rel)
        out.extend(foot[k] - target[k] for k in range(3))
    return out


def margins_expr(model: "Model", pose: Pose) -> list:
    """((q − lo) / range, (hi − q) / range) of every joint, 36 entries (≥ 0 inside the limits)."""
    out = []
    for i, name in enumerate(model.leg_names):
        leg = model.leg(name)
        for j, joint in enumerate(leg.joint_names):
            lo, hi = leg.limits(joint)
            out.extend(((pose.q[i][j] - lo) / (hi - lo), (hi - pose.q[i][j]) / (hi - lo)))
    return out


def loads_expr(model: "Model", pose: Pose) -> list:
    """The six feet's loads along gravity-up, N (:func:`min_norm_loads_expr` in W)."""
    return min_norm_loads_expr(pose.feet, pose.com, pose.u, robot_weight(model))


def torques_expr(model: "Model", pose: Pose, loads) -> list:
    """Joint torques J(q)ᵀ f of every leg, 6 × 3, N·m (f: the load along gravity-up)."""
    return [joint_torques_expr(model.leg(name), pose.q[i], loads[i], pose.v)
            for i, name in enumerate(model.leg_names)]


def stability_expr(model: "Model", pose: Pose) -> list:
    """Signed distance of the centre of mass's vertical to each edge of the polygon of the
    feet in :func:`support_cycle` order, m (positive inside): 6 entries. Equal to
    :func:`hexopt.levelling.stability.support_margin`'s per-edge distances when every foot is
    on the hull; a foot inside the hull makes its two edges stricter than the hull's (safe)."""
    order = support_cycle(model)
    u, c = pose.u, pose.com
    out = []
    for k, i in enumerate(order):
        a, b = pose.feet[i], pose.feet[order[(k + 1) % len(order)]]
        ab = [b[m] - a[m] for m in range(3)]
        ac = [c[m] - a[m] for m in range(3)]
        along = dot3(ab, u)
        flat = [ab[m] - along * u[m] for m in range(3)]
        out.append(dot3(u, cross3(ab, ac)) / ca.sqrt(dot3(flat, flat)))
    return out


def level_blocks(model: "Model", x, p) -> list[tuple[str, list, float, float]]:
    """Every constraint of a levelling solve, for decision ``x`` and parameters ``p`` (floats
    or symbols), as ``(name, rows, lower, upper)`` blocks in the NLP's order: ``feet`` (the
    feet where they stand, m), ``margins`` (each joint's two normalised limit margins less
    ``s``), ``loads`` (each foot's, over the even share of the weight), ``torques`` (each
    femur's and tibia's over :func:`torque_limit`), ``stability`` (m) and ``clearance`` (m over
    the least). One definition for the NLP (:func:`level_constraints`) and for the NumPy
    search's check (:func:`hexopt.levelling.serial_reach.broken_row`)."""
    pose = pose_expr(model, x, p)
    s = x[X_S]
    loads = loads_expr(model, pose)
    torques = torques_expr(model, pose, loads)
    limit = torque_limit(model)
    share = robot_weight(model) / N_LEGS  # loads scaled by the even share: O(1) rows
    cols = [model.joint_names.index(j) for j in TORQUE_JOINTS]
    return [
        ("feet", feet_residual_expr(model, pose), 0.0, 0.0),
        ("margins", [m - s for m in margins_expr(model, pose)], 0.0, math.inf),
        ("loads", [f / share for f in loads], 0.0, math.inf),
        ("torques", [tau[j] / limit for tau in torques for j in cols], -1.0, 1.0),
        ("stability", stability_expr(model, pose), model.min_stability_margin, math.inf),
        ("clearance", [h - p[P_CLEARANCE] for h in clearance_expr(model, pose, p)], 0.0, math.inf),
    ]


def level_constraints(model: "Model", x, p) -> tuple[list, list, list]:
    """(g, lbg, ubg) as lists: :func:`level_blocks` end to end (the design refinement of
    :mod:`hexopt.design.serial_optimise` builds them on a symbolic design)."""
    g, lbg, ubg = [], [], []
    for _, rows, lo, hi in level_blocks(model, x, p):
        g.extend(rows)
        lbg.extend([lo] * len(rows))
        ubg.extend([hi] * len(rows))
    return g, lbg, ubg


def body_corners(model: "Model") -> list:
    """The four corners of the body box's underside, body frame, m (the box centred on the
    body origin, ``[body] size_mm``)."""
    sx, sy, sz = (s / 2 for s in model.body_size)
    return [[ex * sx, ey * sy, -sz] for ex in (1, -1) for ey in (1, -1)]


def clearance_expr(model: "Model", pose: Pose, p) -> list:
    """Height of each underside corner above the feet's plane, along its normal, m (4)."""
    n = _vec(p, P_GROUND_N)
    out = []
    for corner in body_corners(model):
        world = [a + b for a, b in zip(rotate_minimal(pose.v, pose.u, corner), pose.t)]
        out.append(dot3(n, world) - p[P_GROUND_D])
    return out


def regulariser_expr(model: "Model", pose: Pose):
    """Σ ((q − mid) / range)² over the 18 joints: the tie-break of the max-min."""
    total = 0
    for i, name in enumerate(model.leg_names):
        leg = model.leg(name)
        for j, joint in enumerate(leg.joint_names):
            lo, hi = leg.limits(joint)
            total = total + ((pose.q[i][j] - (lo + hi) / 2) / (hi - lo)) ** 2
    return total


def torque_limit(model: "Model") -> float:
    """The largest |torque| a femur or tibia may hold, N·m: ``[servos] max_knee_load_fraction``
    of ``stall_torque_Nm`` (the servos' stall fraction)."""
    return model.max_knee_load_fraction * model.stall_torque


# -- the result ------------------------------------------------------------------------------


@dataclass(frozen=True)
class SerialLevellingResult:
    """Outcome of one 3-DOF levelling solve. Angles in rad, lengths in m; frame W is the body
    frame at the call; legs in ``model.leg_names`` order, joints in :attr:`joint_names` order.

    Attributes
    ----------
    joints : numpy.ndarray, (6, 3)
        The joint angles to command, rad.
    body_rotation : numpy.ndarray, (3, 3)
        The new body's axes in W (columns): a W vector is ``body_rotation @ b`` of a body one.
    body_position : numpy.ndarray, (3,)
        The new body origin in W, m.
    target_up, achieved_up : numpy.ndarray, (3,)
        The commanded and the resulting gravity-up, new body frame (z: level).
    residual_tilt : float
        ∠(achieved_up, target_up), rad.
    reachable : bool
        ``residual_tilt`` < :data:`REACHABLE_TOL`; when False the pose is the most level one
        within every constraint ("beyond reach").
    min_margin : float
        The smallest joint-limit margin, each normalised by its joint's range (0 … 0.5).
    status : str
        ``"levelled"`` or ``"beyond reach"``.
    solver_status : str
        The solver's own return status (of the last phase run).
    method : str
    iterations : int
        Solver iterations, every phase summed.
    solve_time : float
        s, wall clock of the solver calls alone.
    feet : numpy.ndarray, (6, 3)
        The feet where they stand (and stay), W, m.
    loads : numpy.ndarray, (6,)
        Each foot's load along gravity-up, N.
    torques : numpy.ndarray, (6, 3)
        J(q)ᵀ f per joint, N·m.
    stability_margin : float
        Smallest distance of the centre of mass's vertical to an edge of the feet's polygon, m.
    clearance : float
        Lowest underside corner's height above the feet's plane, m.
    note : str
        What stood between the solver and a command, for the log (the loop's notes; "").
    """

    joints: np.ndarray
    body_rotation: np.ndarray
    body_position: np.ndarray
    target_up: np.ndarray
    achieved_up: np.ndarray
    residual_tilt: float
    reachable: bool
    min_margin: float
    status: str
    solver_status: str
    method: str
    iterations: int
    solve_time: float
    feet: np.ndarray
    loads: np.ndarray
    torques: np.ndarray
    stability_margin: float
    clearance: float
    leg_names: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = sl.SerialLeg.joint_names
    note: str = ""


def finish(model: "Model", problem: SerialProblem, x, *, solver_status: str, method: str,
           iterations: int = 0, solve_time: float = 0.0) -> SerialLevellingResult:
    """The result of decision vector ``x`` (floats), every figure from the NLP's expressions."""
    x = np.asarray(x, dtype=float)
    p = problem.parameters(0.0, 0.0)
    pose = pose_expr(model, x, p)
    rotation = np.column_stack([rotate_minimal(pose.v, pose.u, e) for e in np.eye(3)])
    achieved = np.asarray(pose.v, dtype=float)
    residual = tilt.angle_between(achieved, problem.target_up)
    loads = np.array(loads_expr(model, pose), dtype=float)
    reachable = residual < REACHABLE_TOL
    return SerialLevellingResult(
        joints=x[X_Q].reshape(N_LEGS, N_JOINTS).copy(), body_rotation=rotation,
        body_position=x[X_T].copy(), target_up=problem.target_up.copy(), achieved_up=achieved,
        residual_tilt=residual, reachable=reachable, min_margin=float(min(margins_expr(model, pose))),
        status="levelled" if reachable else "beyond reach", solver_status=solver_status,
        method=method, iterations=iterations, solve_time=solve_time, feet=problem.feet.copy(),
        loads=loads, torques=np.array(torques_expr(model, pose, loads), dtype=float),
        stability_margin=float(min(stability_expr(model, pose))),
        clearance=float(min(clearance_expr(model, pose, p))), leg_names=model.leg_names)
