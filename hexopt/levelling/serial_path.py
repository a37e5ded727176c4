r"""The host-side path of a 3-DOF robot from one pose to the next with its feet where they stand
(docs/levelling.md, "3-DOF legs: the decision and the path"). NumPy only, pure.

A 3-DOF solve (:mod:`hexopt.levelling.serial_nlp`) moves the body, not the feet: its answer is
the new body pose (R, t) in the frame W of the body now and the joints that keep every foot at
its place p_i for that pose. Sent as one target per servo, the eighteen servos would each run
to their own target at their own pace, and in between the feet would be dragged over the
ground. So the body's own path is interpolated instead — the rotation along its geodesic
(R(s) = exp(s log R), axis-angle), the position linearly (t(s) = s t) — and at each step every
leg's joints come from the closed-form inverse of its foot in the body frame of that step,
R(s)ᵀ (p_i − t(s)) (:func:`hexopt.robot.serial_leg.leg_angles`). Every step of the path keeps
every foot where it stood to the inverse's rounding; between two steps the joints move at most
``max_joint_step`` each.

:func:`body_path` refuses (before anything moves) a path whose step leaves a joint's limits
(:class:`~hexopt.errors.UnreachableError`) or, given ``check``, its pulse limits (the servo
map's :class:`~hexopt.servo.errors.ServoLimitError`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

import numpy as np

from hexopt.robot import serial_leg as sl
from hexopt.robot import tilt

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: Most a joint turns between two steps of a path, rad (1°: 10 µs on the Freenove servos, two
#: dead bands, so every step moves its servo; between steps linear joint motion keeps the feet
#: to a few µm at this step, the test measures it).
MAX_JOINT_STEP_RAD = math.radians(1.0)
#: The joints at the path's end must agree with the solver's to this, rad: the inverse of a
#: foot the solver kept to 1e-8 m.
END_TOLERANCE_RAD = 1e-6
#: A path never has more steps than this (a 45° turn at 1° per joint step needs < 100).
MAX_STEPS = 2000


def feet_of(model: "Model", joints) -> np.ndarray:
    """The six feet, body frame, m, (6, 3), of ``joints`` (6, 3) rad (forward kinematics)."""
    q = np.asarray(joints, float).reshape(len(model.leg_names), -1)
    return np.array([np.asarray(sl.foot_position(model.leg(n), row), float)
                     for n, row in zip(model.leg_names, q)])


def pose_at(model: "Model", feet, rotation_vector, position, s: float) -> np.ndarray:
    """The joints (6, 3), rad, that keep ``feet`` (W, m) with the body a fraction ``s`` of the
    way along its path to (exp(``rotation_vector``), ``position``); UnreachableError naming the
    leg and joint when a foot is out of reach or a joint out of its limits there."""
    R = tilt.from_rotation_vector(s * np.asarray(rotation_vector, float))
    t = s * np.asarray(position, float)
    in_body = (np.asarray(feet, float) - t) @ R  # R(s)ᵀ (p − t(s)), row by row
    return np.array([sl.leg_angles(model.leg(n), f) for n, f in zip(model.leg_names, in_body)])


def body_path(model: "Model", joints_now, rotation, position, *, upto: float = 1.0,
              joints_end=None, max_joint_step: float = MAX_JOINT_STEP_RAD,
              check: Callable | None = None) -> list:
    """The poses to send, in turn, to move the body from where it stands to the pose
    (``rotation``, ``position``) with every foot where it stands (module doc).

    Parameters
    ----------
    model : Model
        A ``serial-3dof`` model.
    joints_now : array_like, (6, 3)
        The joints held now, rad (the feet are their forward kinematics).
    rotation : array_like, (3, 3)
        The new body's axes in the body frame now (a solve's ``body_rotation``).
    position : array_like, (3,)
        The new body origin in the body frame now, m (``body_position``).
    upto : float
        Go this fraction of the way, in (0, 1] (a damped correction).
    joints_end : array_like, (6, 3), optional
        The solver's joints at the end (``upto`` = 1 only): the last pose is exactly these,
        after checking they keep the feet (to :data:`END_TOLERANCE_RAD`).
    max_joint_step : float
        Most a joint moves between two poses, rad.
    check : callable, optional
        ``check(joints)`` on every pose, (6, 3) rad: raises for a pose that must not be sent
        (the servo map's pulse limits).

    Returns
    -------
    list of numpy.ndarray
        The poses, (6, 3) rad each, the start excluded, the end included.

    Raises
    ------
    ValueError
        ``upto`` outside (0, 1], or ``joints_end`` given with ``upto`` < 1 or not keeping the feet.
    hexopt.errors.UnreachableError
        A pose along the path leaves a joint's limits or a foot's reach (leg and joint named).
    """
    if not 0.0 < upto <= 1.0:
        raise ValueError(f"upto: must lie in (0, 1], got {upto!r}")
    q0 = np.asarray(joints_now, float).reshape(len(model.leg_names), -1)
    feet = feet_of(model, q0)
    v = tilt.rotation_vector_of(rotation) * upto
    t = np.asarray(position, float) * upto
    steps = 1
    while True:
        poses = [pose_at(model, feet, v, t, k / steps) for k in range(1, steps + 1)]
        moves = np.abs(np.diff(np.concatenate([[q0], poses]), axis=0))
        if float(moves.max()) <= max_joint_step or steps >= MAX_STEPS:
            break
        steps = min(MAX_STEPS, max(steps + 1, math.ceil(steps * float(moves.max()) / max_joint_step)))
    if joints_end is not None:
        if upto != 1.0:
            raise ValueError("joints_end: only for the whole path (upto = 1)")
        end = np.asarray(joints_end, float).reshape(q0.shape)
        miss = float(np.max(np.abs(end - poses[-1])))
        if miss > END_TOLERANCE_RAD:
            raise ValueError(f"joints_end: {math.degrees(miss):.2e} deg from the joints that keep the feet "
                             f"at that body pose: not the same pose")
        poses[-1] = end.copy()
    if check is not None:
        for pose in poses:
            check(pose)
    return poses
