"""The rest pose: where a run starts when the servo controller cannot say what its servos hold.

A Maestro reports the pulse on every channel from its first second (Get Position), so the loop
starts from the pose it reads back. A PCA9685 started cold has every output off: nothing tells
where a servo stands, and the loop refuses to start without a pose
(:meth:`hexopt.loop.commander.Commander.start`). :func:`start_at_rest` gives it one: the model's
``[stance]``, commanded as the first command, before the loop starts; the loop then reads the
pose back from the boards' registers as from a Maestro.

"Slowly": a channel whose pulse reads back (a board adopted as a previous run left it) is ramped
from there to the stance by the host at the loop's speed limit
(:data:`hexopt.robot.servo.SERVO_SPEED_LIMIT`, 2000 µs/s) in frame-long steps; a channel that
was off cannot be ramped (there is no start to ramp from): its first pulse is the stance's, and
the servo goes there at its own speed. The driver starts every output of a board at one STOP
once the whole pose is written, so no leg moves alone. Put the robot down in (or near) its
stance before a cold start.
"""

from __future__ import annotations

from hexopt.loop.commander import ramp
from hexopt.robot.servo import SERVO_SPEED_LIMIT

#: Wait after the rest pose's last step before the loop starts, s: a servo crosses its whole
#: range (~90°) in about 0.3 s at 0.19 s/60°; the loop then waits for the body to be still.
REST_WAIT_S = 0.5
#: One step of the host's ramp to the rest pose, s (one 50 Hz frame).
REST_STEP_S = 0.02


def needs_rest_pose(servo) -> bool:
    """Whether ``servo`` started with outputs it cannot report (a PCA9685 board started cold:
    its ``warm`` is False); a Maestro, or boards adopted as they ran, report their pose."""
    warm = getattr(servo, "warm", None)
    return warm is not None and not all(warm)


def start_at_rest(servo, servo_map, model, sleep, *, speed: int = SERVO_SPEED_LIMIT):
    """Command ``model``'s stance through ``servo`` when :func:`needs_rest_pose` (limits checked
    first: :meth:`hexopt.servo.ServoMap.targets` raises and sends nothing), ramped where a pulse
    reads back, then wait :data:`REST_WAIT_S` with ``sleep``.

    Returns
    -------
    str or None
        One line saying what was done, for the user; None when nothing was sent.
    """
    if not needs_rest_pose(servo):
        return None
    # every joint's stance by name: a rod-linkage leg's hip and knee, a 3-DOF leg's three
    stance = {j: [leg.stance_angle(j) for leg in model.legs] for j in model.joint_names}
    targets = servo_map.targets(joints=stance)
    held = {ch: us for ch in targets if (us := servo.get_position_us(ch)) > 0}
    steps = ramp(held, targets, speed, REST_STEP_S)
    for k, step in enumerate(steps):
        if k:
            sleep(REST_STEP_S)
        servo.set_targets(step)
    sleep(REST_WAIT_S)
    cold = [i for i, w in enumerate(servo.warm) if not w]
    return (f"rest pose: PCA9685 board(s) {', '.join(map(str, cold))} started with every output off "
            f"(nothing to read back): commanded the model's stance first"
            + (f", ramped from the {len(held)} pulse(s) read back" if held else "")
            + "; levelling starts from it")
