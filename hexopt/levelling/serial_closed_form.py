r"""The closed-form reference of the 3-DOF levelling problem, and the NLP's warm start
(docs/design.md §5.1). NumPy only.

The body turns by the smallest rotation taking its target gravity-up onto the measured one —
about the feet's centroid, so the centroid keeps its place in the body frame (the body keeps
its height over the feet) — and each foot's joints come from the closed-form inverse
(:func:`hexopt.robot.serial_leg.leg_angles`). When every leg's angles lie inside their limits
that pose keeps the feet where they stand at the target attitude: a feasible point of the
levelling NLP for its feet, attitude and limits (the torque, stability and clearance
constraints are the NLP's to meet), and the reference its solution is tested against.

:func:`closed_form_pose` is the checked one, on floats; :func:`closed_form_expr` is the same
pose written once for floats and CasADi symbols (:mod:`hexopt.robot.symbolic`), the six legs'
inverse unchecked, from the NLP's parameter vector: the generated C's warm start and its
closed-form reference (:mod:`hexopt.codegen.serial_generate`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.errors import UnreachableError
from hexopt.levelling import serial_problem as sp
from hexopt.levelling.serial_reach import closed_form_moved
from hexopt.robot import serial_leg as sl
from hexopt.robot import symbolic as ca
from hexopt.robot import tilt

if TYPE_CHECKING:
    from hexopt.robot.model import Model


@dataclass(frozen=True)
class ClosedFormPose:
    """The closed-form pose at the target attitude (frame W: the body frame at the call).

    Attributes
    ----------
    joints : numpy.ndarray, (6, 3)
        rad; NaN for a leg whose foot is out of its reach or whose angles leave its limits.
    rotation : numpy.ndarray, (3, 3)
        The new body's axes in W.
    position : numpy.ndarray, (3,)
        The new body origin in W, m.
    feasible : bool
        Every leg's angles inside its limits.
    reason : str
        Why not, the first failing leg's message ("" when feasible).
    min_margin : float
        Smallest normalised joint-limit margin (NaN when not feasible).
    """

    joints: np.ndarray
    rotation: np.ndarray
    position: np.ndarray
    feasible: bool
    reason: str
    min_margin: float

    def decision(self) -> np.ndarray:
        """As the NLP's decision vector (w = 0: the target attitude; s: the margin, clipped)."""
        x = np.zeros(sp.N_X)
        x[sp.X_Q] = self.joints.ravel()
        x[sp.X_T] = self.position
        x[sp.X_S] = min(max(self.min_margin, 0.0), 0.5)
        return x


def closed_form_pose(model: "Model", problem: "sp.SerialProblem") -> ClosedFormPose:
    """The closed-form pose of ``problem`` (module doc)."""
    rotation = tilt.rotation_between(problem.target_up, problem.up)
    centroid = problem.feet.mean(axis=0)
    position = centroid - rotation @ centroid
    feet_body = (problem.feet - position) @ rotation  # Rᵀ (p − t), row by row
    joints = np.full((sp.N_LEGS, sp.N_JOINTS), np.nan)
    reasons = []
    for i, name in enumerate(model.leg_names):
        try:
            joints[i] = sl.leg_angles(model.leg(name), feet_body[i])
        except UnreachableError as exc:
            reasons.append(str(exc))
    feasible = not reasons
    margin = float("nan")
    if feasible:
        x = np.zeros(sp.N_X)
        x[sp.X_Q] = joints.ravel()
        pose = sp.pose_expr(model, x, problem.parameters(0.0, 0.0))
        margin = float(min(sp.margins_expr(model, pose)))
    return ClosedFormPose(joints=joints, rotation=rotation, position=position, feasible=feasible,
                          reason=reasons[0] if reasons else "", min_margin=margin)


#: A closed-form pose is feasible when its angles reproduce every foot to this (m) and lie
#: inside their limits to this (rad): :func:`hexopt.robot.serial_leg.leg_angles`' own slack.
FEASIBLE_TOL = 1e-9


def closed_form_expr(model: "Model", p) -> tuple[list, object]:
    """The closed-form pose from the NLP's parameter vector ``p`` (floats or symbols).

    Parameters
    ----------
    model : Model
        A ``serial-3dof`` model.
    p : sequence, (N_P,)
        :meth:`hexopt.levelling.serial_problem.SerialProblem.parameters` (the feet in W, m;
        up and target up; the weights are not read).

    Returns
    -------
    x0 : list, (N_X,)
        The decision vector (q rad, t m, w = 0, s the smallest normalised margin clipped to
        [0, 0.5]), as :meth:`ClosedFormPose.decision`.
    violation : float or symbol
        The largest miss of a foot by its angles (m; a foot out of reach gets the nearest
        angles) or excess of an angle over its limits (rad): the pose is feasible when it is at
        most :data:`FEASIBLE_TOL`, as :attr:`ClosedFormPose.feasible`.
    """
    feet = [[p[3 * i + k] for k in range(3)] for i in range(sp.N_LEGS)]
    centroid = [sum(f[k] for f in feet) / sp.N_LEGS for k in range(3)]
    turned = sp.rotate_minimal([p[sp.P_TARGET.start + k] for k in range(3)],
                               [p[sp.P_UP.start + k] for k in range(3)], centroid)
    position = [centroid[k] - turned[k] for k in range(3)]
    q, violation = legs_inverse_expr(model, p, position)
    x = [*q, *position, 0.0, 0.0, 0.0]
    pose = sp.pose_expr(model, x, p)
    margin = 0.5
    for m in sp.margins_expr(model, pose):
        margin = ca.fmin(margin, m)
    x[sp.X_S] = ca.fmax(margin, 0.0)
    return x, violation


def legs_inverse_expr(model: "Model", p, position) -> tuple[list, object]:
    """Every leg's closed-form inverse with the body at the target attitude and its origin at
    ``position`` (floats or symbols).

    Parameters
    ----------
    model : Model
        A ``serial-3dof`` model.
    p : sequence, (N_P,)
        The NLP's parameter vector (the feet in W, m; up and target up).
    position : sequence of 3
        The new body origin in W, m.

    Returns
    -------
    q : list, (18,)
        rad, leg by leg in (coxa, femur, tibia) order, each leg in its own knee branch.
    violation : float or symbol
        As :func:`closed_form_expr`'s: the largest miss of a foot (m) or excess over a limit
        (rad).
    """
    up, target = [p[sp.P_UP.start + k] for k in range(3)], [p[sp.P_TARGET.start + k] for k in range(3)]
    q, violation = [], 0.0
    for i, name in enumerate(model.leg_names):
        leg = model.leg(name)
        foot = sp.rotate_minimal(up, target, [p[3 * i + k] - position[k] for k in range(3)])  # Rᵀ (p − t)
        angles = sl.leg_angles_expr(leg.links, leg.mount_position, leg.mount_yaw, foot, leg.knee_branch)
        back = sl.foot_position(leg, angles)
        for k in range(3):
            violation = ca.fmax(violation, ca.fmax(back[k] - foot[k], foot[k] - back[k]))
        for joint, a in zip(leg.joint_names, angles):
            lo, hi = leg.limits(joint)
            violation = ca.fmax(violation, ca.fmax(lo - a, a - hi))
        q.extend(angles)
    return q, violation


def solve_serial_closed_form(model: "Model", joints, up, target_up=None, *,
                             min_clearance: float = sp.DEFAULT_MIN_CLEARANCE_M) -> "sp.SerialLevellingResult":
    """The closed form as a solver, NumPy only: :func:`closed_form_pose` at the target where it
    lies inside the limits and the body's clearance, else the body moved to where it does, else
    the most level such attitude (:func:`hexopt.levelling.serial_reach.closed_form_moved`). The
    same arguments, result and input errors as :func:`hexopt.levelling.serial_nlp.solve_serial`;
    ``method="closed_form"``. Neither checks the NLP's torque or stability constraints: the
    result reports them (``stability_margin``, ``torques``) for the caller to check."""
    problem = sp.make_problem(model, joints, up, target_up, min_clearance=min_clearance)
    cf = closed_form_pose(model, problem)
    if cf.feasible:
        result = sp.finish(model, problem, cf.decision(), solver_status="closed form", method="closed_form")
        if result.clearance >= problem.min_clearance - 1e-9:
            return result
    return closed_form_moved(model, problem)

