r"""The ticks of a 3-DOF walk, pure: every tick's 18 joint angles by the closed-form inverse
(:func:`hexopt.robot.serial_leg.leg_angles_expr`) of the gait's feet
(:mod:`hexopt.walking.serial_gait`), each checked against its joint limits, its servo's pulse
limits and the servo's turn in a tick before any is returned (rad, m, s; body frame).

A plan covers whole cycles and one tick more: the period is a whole number of ticks, so the
last tick is the first's pose again and the step into it is the step from the end of one
cycle into the next — one cycle checked is the whole walk checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.robot import serial_leg as sl
from hexopt.robot.servo import servo_speed_rad_s
from hexopt.walking import serial_gait as sg
from hexopt.walking.legs import WalkPlanError

#: Share of a servo's no-load speed (``[servos] speed_s_per_60deg``) a tick's step may use:
#: the largest steps are the swinging legs', which carry nothing, but the datasheet's speed is
#: at 4.8 V with no load and a fifth is kept for the supply's sag and the leg's inertia.
SPEED_FRACTION = 0.8


class SerialGaitError(WalkPlanError):
    """A 3-DOF walk plan that would leave a joint's limits, a servo's pulse limits or a
    servo's speed, or a foot's reach; refused before anything is returned.

    Attributes
    ----------
    leg, joint : str or None
        The offending leg and joint (``joint`` None when no one joint is to blame).
    tick : int or None
        The tick, from the walk's start.
    reason : str
        ``"limits"``, ``"pulse"``, ``"reach"`` or ``"speed"``.
    """

    def __init__(self, message: str, leg: str | None = None, joint: str | None = None,
                 tick: int | None = None, reason: str = "limits"):
        super().__init__(message)
        self.leg, self.joint, self.tick, self.reason = leg, joint, tick, reason


def _in_mount_frame(leg: sl.SerialLeg, foot) -> tuple[float, float, float]:
    """The foot relative to the leg's mount: along its direction, across (CCW), up; m."""
    dx, dy, dz = (foot[k] - leg.mount_position[k] for k in range(3))
    c, s = math.cos(leg.mount_yaw), math.sin(leg.mount_yaw)
    return dx * c + dy * s, -dx * s + dy * c, dz


def leg_joints(leg: sl.SerialLeg, foot, tick: int | None = None) -> tuple[float, float, float]:
    """(coxa, femur, tibia), rad, putting ``leg``'s foot at ``foot`` (body frame, m), within
    the joint and pulse limits.

    Raises
    ------
    SerialGaitError
        Out of reach (joint ``tibia``: the knee cannot span it; ``coxa``: not in front of the
        coxa axis), or a joint outside its limits or its servo's pulse limits, naming leg,
        joint and ``tick``.
    """
    when = "" if tick is None else f" at tick {tick}"
    along, across, h = _in_mount_frame(leg, foot)
    if along <= 1e-9:
        raise SerialGaitError(f"{leg.name}.coxa{when}: the foot is not in front of the coxa axis", leg.name, "coxa", tick,
                              "reach")
    span = math.hypot(math.hypot(along, across) - leg.links.coxa, h)
    lo, hi = sl.reach_interval(leg.links)
    if not lo <= span <= hi:
        raise SerialGaitError(f"{leg.name}.tibia{when}: the foot is {span * 1e3:.1f} mm from the femur joint, "
                              f"outside the reach [{lo * 1e3:.1f}, {hi * 1e3:.1f}] mm", leg.name, "tibia", tick,
                              "reach")
    q = tuple(float(x) for x in sl.leg_angles_expr(leg.links, leg.mount_position, leg.mount_yaw,
                                                    foot, leg.knee_branch))
    for joint, angle in zip(leg.joint_names, q):
        jlo, jhi = leg.limits(joint)
        if not jlo - 1e-9 <= angle <= jhi + 1e-9:
            raise SerialGaitError(f"{leg.name}.{joint}{when}: {math.degrees(angle):.2f} deg is outside its limits "
                                  f"[{math.degrees(jlo):.2f}, {math.degrees(jhi):.2f}] deg", leg.name, joint, tick)
        servo = leg.servo(joint)
        pulse = float(servo.pulse_us(angle))
        if not servo.in_pulse_limits(pulse):
            raise SerialGaitError(f"{leg.name}.{joint}{when}: {math.degrees(angle):.2f} deg is {pulse:.0f} us, outside "
                                  f"its servo's pulse limits [{servo.min_us:.0f}, {servo.max_us:.0f}] us",
                                  leg.name, joint, tick, "pulse")
    return q


def max_tick_step(model, tick_s: float = sg.TICK_S, speed_fraction: float = SPEED_FRACTION) -> float:
    """The most a joint may turn in a tick, rad: ``speed_fraction`` of the servos' no-load
    speed (``[servos] speed_s_per_60deg``; 7.06° a 20 ms tick at 0.17 s/60°, times 0.8)."""
    return speed_fraction * servo_speed_rad_s(model.servo_speed_s_per_60deg) * tick_s


@dataclass(frozen=True)
class WalkPlan:
    """The ticks of whole cycles of a 3-DOF walk, and the one after (the first's pose again).

    Attributes
    ----------
    gait : SerialGait
    ground : Ground
    joints : numpy.ndarray, (T, 6, 3)
        Every tick's (coxa, femur, tibia) per leg, rad, ``model.leg_names`` order.
    feet : numpy.ndarray, (T, 6, 3)
        Every tick's feet, body frame, m.
    stance : numpy.ndarray, (T, 6) bool
        Which feet stand at each tick.
    body : numpy.ndarray, (T, 3)
        The body origin in W (the body frame at the start), m.
    max_step : float
        The largest joint step between two ticks, rad.
    allowed_step : float
        The most a joint may turn in a tick, rad (:func:`max_tick_step`).
    """

    gait: sg.SerialGait
    ground: sg.Ground
    joints: np.ndarray
    feet: np.ndarray
    stance: np.ndarray
    body: np.ndarray
    max_step: float
    allowed_step: float

    @property
    def feet_in_world(self) -> np.ndarray:
        """The feet in W, (T, 6, 3), m (the body only translates)."""
        return self.feet + self.body[:, None, :]


def check_tick_steps(model, joints: np.ndarray, allowed: float) -> float:
    """The largest step of ``joints`` (T, 6, 3) between ticks, rad; SerialGaitError naming the
    first leg, joint and tick whose step exceeds ``allowed`` rad."""
    steps = np.abs(np.diff(joints, axis=0))
    over = np.argwhere(steps > allowed)
    if len(over):
        k, i, j = (int(x) for x in over[0])
        leg = model.legs[i]
        raise SerialGaitError(
            f"{leg.name}.{leg.joint_names[j]} at tick {k + 1}: turns {math.degrees(steps[k, i, j]):.2f} deg in a tick, "
            f"more than the {math.degrees(allowed):.2f} deg its servo turns in one (a longer period or a shorter "
            f"stride)", leg.name, leg.joint_names[j], k + 1, "speed")
    return float(steps.max()) if steps.size else 0.0


def plan(model, gait: sg.SerialGait, grnd: sg.Ground, cycles: int = 1,
         speed_fraction: float = SPEED_FRACTION) -> WalkPlan:
    """Every tick of ``cycles`` cycles of ``gait`` on ``grnd``, and one more, checked.

    Raises
    ------
    SerialGaitError
        A tick's joint outside its limits or pulse limits, a foot out of reach, or a step
        faster than its servo (leg, joint and tick named); nothing is returned then.
    """
    if not (isinstance(cycles, int) and cycles >= 1):
        raise ValueError(f"cycles: must be a whole number >= 1, got {cycles!r}")
    n = cycles * gait.ticks_per_cycle + 1
    base = sg.neutral_feet(model, grnd)
    joints, feet = np.empty((n, len(model.legs), 3)), np.empty((n, len(model.legs), 3))
    stance = np.empty((n, len(model.legs)), bool)
    for k in range(n):
        feet[k], stance[k] = sg.feet_at(model, gait, grnd, k / gait.ticks_per_slot, base)
        joints[k] = [leg_joints(leg, foot, k) for leg, foot in zip(model.legs, feet[k])]
    allowed = max_tick_step(model, gait.tick_s, speed_fraction)
    step = check_tick_steps(model, joints, allowed)
    body = np.array([sg.body_in_world(gait, grnd, k * gait.tick_s) for k in range(n)])
    return WalkPlan(gait=gait, ground=grnd, joints=joints, feet=feet, stance=stance, body=body,
                    max_step=step, allowed_step=allowed)
