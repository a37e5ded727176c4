"""``hexopt imu --model M --ground [--port /dev/ttyACM0]``: the slope under the feet, live.

Each line of ``hexopt imu`` gains the ground estimate (:mod:`hexopt.levelling.ground`) and the
stability margin (:mod:`hexopt.levelling.stability`) from gravity-up — the accelerometer
averaged over the stillness window, through the model's IMU mounting — and the pose the legs
hold: with ``--port``, read from the Maestro (Get Position on every joint's channel, through
the model's servo calibrations, :meth:`hexopt.servo.ServoMap.angles_from_pulses`) on every line;
without it, the model's ``[stance]``. For 3-DOF legs the ground is the plane of the feet
under gravity-up, the margin their support polygon's. ``--calibration FILE`` corrects both as ``hexopt level
--calibration`` does (the knee servos, the IMU level reference); the printed roll and pitch stay
the raw sensor's. Robot path: NumPy and pyserial only.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from hexopt.errors import HexoptError


class GroundPoseError(HexoptError):
    """The pose read from the Maestro cannot be used (a channel sends no pulse, a joint is
    outside its limits): the message names the joint and the channel."""


def maestro_pose_reader(model, maestro) -> Callable[[], tuple]:
    """A ``read() -> pose`` that asks the Maestro for the pose on each call: ``(knees, hips)``
    (rad), or for 3-DOF legs ``(joints,)`` (6, 3) rad (:func:`ground_text` takes either).

    Raises (from ``read``)
    ----------------------
    GroundPoseError
        A joint's channel sends no pulse, or its angle is outside the joint's limits by more
        than the runner's read-back slack (:data:`hexopt.runner.READBACK_SLACK_RAD`).
    hexopt.servo.MaestroError
        The Maestro does not answer.
    """
    from hexopt.runner import READBACK_SLACK_RAD
    from hexopt.servo import ServoMap

    servo_map = ServoMap.from_model(model)

    def read():
        pulses = {cal.channel: maestro.get_position_us(cal.channel) for _, _, cal, _ in servo_map.joints}
        for _, _, cal, _ in servo_map.joints:
            if pulses[cal.channel] <= 0:
                raise GroundPoseError(f"{cal.name}: Maestro channel {cal.channel} sends no pulse: "
                                      f"the leg's angle is unknown (command a stance first)")
        angles = servo_map.angles_from_pulses(pulses)
        for joint, values in angles.items():
            for leg, v in zip(model.legs, values):
                lo, hi = leg.limits(joint)
                if not lo - READBACK_SLACK_RAD <= v <= hi + READBACK_SLACK_RAD:
                    raise GroundPoseError(
                        f"{leg.name}.{joint} (Maestro channel {leg.servo(joint).channel}) is at "
                        f"{math.degrees(v):.2f} deg, outside its limits [{math.degrees(lo):.2f}, "
                        f"{math.degrees(hi):.2f}] deg")
        return pose_of(model, angles)

    return read


def pose_of(model, angles: dict) -> tuple:
    """``{joint: (6,) rad}`` as :func:`ground_text`'s pose: ``(knees, hips)``, or ``(joints,)``
    (6, 3) in each leg's joint order for 3-DOF legs."""
    if _serial(model):
        return (np.column_stack([angles[j] for j in model.legs[0].joint_names]),)
    return angles["knee"], angles["hip"]


def stance_pose(model) -> tuple:
    """The model's ``[stance]`` as :func:`ground_text`'s pose."""
    if _serial(model):
        from hexopt.robot.serial_leg import stance_joints

        return (stance_joints(model),)
    return model.stance()


def _serial(model) -> bool:
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    return getattr(model, "leg_kind", None) == SERIAL_3DOF


def calibrated(model, path):
    """``(model', C, sag)``: the model with the calibration's knee servos (and shrunk limits),
    the (3, 3) rotation in IMU axes its level reference applies to every accelerometer vector,
    and the feet's sag under load (None in a file without ``[load]``) — exactly what
    ``hexopt level --calibration`` uses (:meth:`Calibration.apply`,
    :meth:`Calibration.imu_correction`, :meth:`Calibration.sag`).

    Raises
    ------
    hexopt.calibration.file.CalibrationFileError
        Unreadable, malformed, or made for another model file.
    """
    from hexopt.calibration.file import read

    cal = read(path, model)
    return cal.apply(model)[0], cal.imu_correction(model), cal.sag()


def ground_text(model, pose: tuple, up_body, sag=None) -> str:
    """`` ground 7.61 deg  yaw -57.6 deg  margin 139.0 mm`` for one line (yaw ``--`` on flat
    ground); ``pose`` ``(knees, hips)``, or ``(joints,)`` for 3-DOF legs (the ground from the
    plane of their feet: :func:`hexopt.levelling.stability.serial_standing_figures`)."""
    from hexopt.levelling.stability import serial_standing_figures, standing_figures

    if len(pose) == 1:
        inc, yaw, margin = serial_standing_figures(model, pose[0], up_body)
    else:
        inc, yaw, margin = standing_figures(model, *pose, up_body, sag=sag)
    if inc is None:
        return "  ground ?"
    yaw_text = "    --" if yaw is None else f"{yaw:+6.1f}"
    return f"  ground {inc:5.2f} deg  yaw {yaw_text} deg  margin {margin:6.1f} mm"
