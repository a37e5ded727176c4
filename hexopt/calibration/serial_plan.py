"""The planned calibration poses of a robot with 3-DOF serial legs: the feet where the stance
puts them, the body moved over them — raised, lowered, tilted and shifted — and then each leg
lifted in turn off the ground (:data:`LIFTED_POSES`).

With three joints a leg keeps its foot where it stands while the body moves, so every pose of
the plan has the six feet at the stance's places (nothing slips, and a robot without errors
stands on all six) and the body at a planned pose over them: the joints of each leg from the
closed-form inverse (:func:`hexopt.robot.serial_leg.leg_angles`). What makes each kind of
parameter visible: a femur or tibia offset raises its foot by the joint's lever on the foot's
height, ∂z/∂θ, which the body's height and position change from leg to leg (lower the body and
every femur's lever shortens while every tibia's lengthens; shift it and the levers of the legs
it moves towards change the other way from those it moves away from), while the level
reference is the same in every pose; a gain needs the joint to turn from its neutral by a
different amount in different poses, which the tilts give; a lifted leg takes its foot out of
the plane, which then shows the other five feet's height errors without it. The whole plan runs at two headings
180° apart on the same spot (the reversal), which cancels the floor's slope, after the stand's
reversal (:mod:`hexopt.calibration.procedure`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.errors import UnreachableError
from hexopt.levelling.serial_path import feet_of
from hexopt.robot import serial_leg as sl
from hexopt.robot.serial_leg import stance_joints
from hexopt.robot import tilt

#: The planned body poses over the stance's feet: (tilt about body x, about body y, in units of
#: :data:`TILT`; shift along body x, y, z in units of :data:`SHIFT_M`). Level at the stance
#: height and :data:`SHIFT_M` above and below it; tilted at the stance height (the gains);
#: shifted along x and y (the levers of the two sides of the body change apart). Sized for the
#: reference robot's MG996R servos, which carry the body on its six feet in every one of them.
BODY_POSES = ((0, 0, 0, 0, 0), (1, 0, 0, 0, 0), (-1, 0, 0, 0, 0), (0, 1, 0, 0, 0), (0, -1, 0, 0, 0),
              (1, 1, 0, 0, 0), (-1, -1, 0, 0, 0), (1, -1, 0, 0, 0), (-1, 1, 0, 0, 0),
              (0, 0, 0, 0, 1), (0, 0, 0, 0, -1), (0, 0, 1, 0, 0), (0, 0, -1, 0, 0),
              (0, 0, 0, 1, 0), (0, 0, 0, -1, 0))
#: The body poses at which each leg in turn is lifted off the ground by :data:`LIFT_M` (the other
#: five carry the body, as three do in the tripod gait): the plane then goes through the other
#: five feet, so each foot's own height error shows by itself, at three stance heights (the
#: femur's and the tibia's levers differ): the femurs' offsets to about 0.7° instead of 1.2°
#: (1σ, the fit's covariance on the reference robot).
LIFTED_POSES = ((0, 0, 0, 0, 0), (0, 0, 0, 0, 1), (0, 0, 0, 0, -1))
#: The lifted poses on a robot whose PCA9685 clocks the fit must find: none. Measured on the
#: Freenove PCA9685 twin (docs/calibration.md, "3-DOF legs on PCA9685 boards"): with them the
#: clocks came out up to 4 % off (build 0: 1.030 / 1.050 against 1.049 / 1.011), without them
#: within 0.5 % — the clock turns every coxa on its board by up to 9°, the body's moves then
#: drag the feet, and five feet carrying the body weigh that strain differently.
CLOCK_LIFTED_POSES = ()
#: How far a lifted foot is raised, m.
LIFT_M = 0.03
#: How far each foot is raised to re-seat it after a body move, m: clear of
#: the floor with the other five feet's sag and the floor's unevenness.
RESEAT_M = 0.01
#: Tilt unit, rad (the rod-linkage plan's: :data:`hexopt.calibration.plan.TILT`).
TILT = math.radians(1.5)
#: Shift unit, m: 15 mm moves the reference robot's femur levers on the foot's height by about
#: a tenth and its tibias' by a half, inside every joint's limits.
SHIFT_M = 0.015
#: The body is approached from this far below each pose (every femur and tibia then arrives
#: from the same side: gear backlash ends on the same flank each time), m.
APPROACH_M = 0.003


@dataclass(frozen=True)
class SerialPose:
    """One planned pose: the commanded (coxa, femur, tibia) per leg (6, 3) rad; the body's
    rotation (3, 3) and origin (3,) m in the stance's body frame; the tilt it was planned with.
    Every foot stands (``support``)."""

    joints: np.ndarray
    rotation: np.ndarray
    position: np.ndarray
    tilt_xy: tuple[float, float]
    #: The leg (index) lifted :data:`LIFT_M` off the ground in this pose, None: all six stand.
    lifted: int | None = None

    @property
    def support(self) -> tuple[bool, ...]:
        return tuple(i != self.lifted for i in range(len(self.joints)))

    @property
    def is_level_reference(self) -> bool:
        """A level pose on six feet (no tilt, no sideways shift): measured longer."""
        return self.lifted is None and self.tilt_xy == (0.0, 0.0) and not np.any(self.position[:2])


def joints_at(model, feet, rotation, position) -> np.ndarray:
    """The joints (6, 3) rad keeping ``feet`` (stance body frame, m) with the body at
    (``rotation``, ``position``) in that frame; UnreachableError naming the leg and joint."""
    in_body = (np.asarray(feet, float) - np.asarray(position, float)) @ np.asarray(rotation, float)
    return np.array([sl.leg_angles(model.leg(n), f) for n, f in zip(model.leg_names, in_body)])


def body_pose(tx: float, ty: float, dx: float, dy: float, dz: float,
              tilt_rad: float = TILT, shift_m: float = SHIFT_M):
    """(rotation, position) of one :data:`BODY_POSES` entry: the body's z tilted by
    ``tx · tilt`` about body x and ``ty · tilt`` about body y (as the rod-linkage plan's foot
    planes, the other way round), its origin shifted."""
    rotation = tilt.from_rotation_vector(np.array([tx * tilt_rad, ty * tilt_rad, 0.0]))
    return rotation, np.array([dx, dy, dz], float) * shift_m


def lifted(model, joints, leg: int, height: float) -> np.ndarray:
    """``joints`` (6, 3) rad with leg ``leg``'s foot raised by ``height`` m along body z
    (UnreachableError naming the leg and joint)."""
    out = np.array(joints, float)
    name = model.leg_names[leg]
    foot = feet_of(model, out)[leg] + [0.0, 0.0, height]
    out[leg] = sl.leg_angles(model.leg(name), foot)
    return out


def lift_path(model, joints, leg: int, height: float, max_joint_step: float) -> list:
    """The poses (6, 3) rad that raise (``height`` > 0) or lower leg ``leg``'s foot straight
    along body z by ``height`` m, no joint moving more than ``max_joint_step`` rad between two,
    the last at the full height; the other legs as in ``joints``."""
    end = lifted(model, joints, leg, height)
    n = max(1, int(np.ceil(np.abs(end - np.asarray(joints, float)).max() / max_joint_step)))
    return [lifted(model, joints, leg, height * k / n) for k in range(1, n + 1)]


def plan(model, *, poses=BODY_POSES, lifted_poses=LIFTED_POSES, tilt_rad: float = TILT,
         shift_m: float = SHIFT_M) -> list[SerialPose]:
    """The poses of one heading over the stance's feet: :data:`BODY_POSES` on six feet, then
    each leg lifted in turn at each of :data:`LIFTED_POSES`. A pose some joint of ``model``
    cannot take (its limits, or the pulse limits of ``model``'s servo tables, which the
    procedure may have shrunk by a PCA9685 clock's tolerance) is left out."""
    out = _six_feet(model, poses, tilt_rad, shift_m)
    for pose in _six_feet(model, lifted_poses, tilt_rad, shift_m):
        for leg in range(len(model.legs)):
            try:
                q = lifted(model, pose.joints, leg, LIFT_M)
            except UnreachableError:
                continue
            if within_limits(model, q):
                out.append(SerialPose(q, pose.rotation, pose.position, pose.tilt_xy, lifted=leg))
    return out


def _six_feet(model, poses, tilt_rad: float, shift_m: float) -> list[SerialPose]:
    """The body poses ``poses`` on all six feet, those ``model`` can take."""
    feet = feet_of(model, stance_joints(model))
    out = []
    for tx, ty, dx, dy, dz in poses:
        rotation, position = body_pose(tx, ty, dx, dy, dz, tilt_rad, shift_m)
        try:
            q = joints_at(model, feet, rotation, position)
            below = joints_at(model, feet, rotation, position - [0.0, 0.0, APPROACH_M])
        except UnreachableError:
            continue
        if within_limits(model, q) and within_limits(model, below):
            out.append(SerialPose(q, rotation, position, (tx * tilt_rad, ty * tilt_rad)))
    return out


def within_limits(model, joints) -> bool:
    """Every joint of ``joints`` (6, 3) rad inside its limits and its servo's pulse limits."""
    for leg, q in zip(model.legs, np.asarray(joints, float)):
        for name, angle in zip(leg.joint_names, q):
            lo, hi = leg.limits(name)
            servo = leg.servo(name)
            if not (lo <= angle <= hi and servo.in_pulse_limits(float(servo.pulse_us(angle)))):
                return False
    return True
