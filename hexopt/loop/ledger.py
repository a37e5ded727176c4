"""The pose ledger: what the servo controller should be outputting — the joint angles last
commanded or read back, and the pulse on every channel — and the comparison with what the
controller reports (:meth:`PoseLedger.moved`), which the re-sync acts on."""

from __future__ import annotations

import math

import numpy as np

from hexopt.errors import HexoptError
from hexopt.robot.servo import QUARTERS_PER_US

#: Slack on the joint limits for a pose read back from the controller, rad: quarter-µs rounding
#: and the dead-band compensation's aim (half a 5 µs dead band ~ 0.25 deg at 573 us/rad).
READBACK_SLACK_RAD = math.radians(0.5)

#: A joint channel whose read-back differs from the pulse last sent (or read) by more than
#: this, once the servos stopped, changed behind the loop's back, µs. A Maestro ends a move
#: exactly on its target (speed-limited moves land on the quarter-µs), so this only has to
#: cover rounding; ~0.1 deg of joint at 573 us/rad.
RESYNC_TOLERANCE_US = 1.0


class PoseLedger:
    """The pose the servos should hold.

    Parameters
    ----------
    model : Model
    servo_map : ServoMap
    knees, hips : (6,) arrays, optional
        The pose at the start, rad (rod-linkage legs).
    joints : (6, n) array, optional
        The pose at the start of any leg kind, rad (:attr:`q`), instead of ``knees``/``hips``.

    Attributes
    ----------
    knees, hips : (6,) arrays
        Joint angles, rad, ``model.leg_names`` order (rod-linkage legs; views of :attr:`joints`).
    held_us : dict or None
        ``{channel: µs}`` the controller should be outputting; None before anything was sent
        or read.
    version : int
        Bumped whenever a pose read back replaces the ledger's (:meth:`adopt`): a prediction
        made before it no longer holds.
    """

    def __init__(self, model, servo_map, knees=None, hips=None, *, joints=None):
        self.model, self.servo_map = model, servo_map
        #: ``{joint: (6,) array}``, rad, every joint of the legs (:attr:`ServoMap.joint_names`).
        self.joints = {}
        if joints is not None:
            self.q = joints
        else:
            self.knees = np.array(knees, dtype=float)
            self.hips = np.array(hips, dtype=float)
        self.held_us = None
        self.version = 0
        #: Half the controller's pulse step, µs, added to :data:`RESYNC_TOLERANCE_US`: a PCA9685
        #: reads back whole counts (4.88 µs at 50 Hz), not the quarter-µs sent; 0 for a Maestro.
        self.readback_slack_us = 0.0
        #: Called with the pulses of every adopted pose (the dead-band approach's start).
        self.listeners = []

    @property
    def knees(self) -> np.ndarray:
        """The knees, (6,) rad (rod-linkage legs)."""
        return self.joints["knee"]

    @knees.setter
    def knees(self, value) -> None:
        self.joints["knee"] = value

    @property
    def hips(self) -> np.ndarray:
        """The hips, (6,) rad (rod-linkage legs)."""
        return self.joints["hip"]

    @hips.setter
    def hips(self, value) -> None:
        self.joints["hip"] = value

    @property
    def q(self) -> np.ndarray:
        """Every joint as a (6, n) array, rad, legs in ``model.leg_names`` order, each leg's
        joints in ``model.joint_names`` order (a 3-DOF leg's coxa, femur, tibia)."""
        return np.column_stack([self.joints[j] for j in self.model.joint_names])

    @q.setter
    def q(self, value) -> None:
        q = np.array(value, dtype=float).reshape(len(self.model.leg_names), -1)
        self.joints = {j: q[:, k].copy() for k, j in enumerate(self.model.joint_names)}

    def logged(self) -> tuple[np.ndarray, np.ndarray]:
        """(knees, hips) for the log's knee and hip columns: NaN for legs of another kind (the
        log's columns are the rod-linkage leg's; a 3-DOF run's joints are in its events)."""
        if "knee" in self.joints:
            return self.knees, self.hips
        nan = np.full(len(self.model.leg_names), math.nan)
        return nan, nan

    def logged_joints(self):
        """The log's :class:`~hexopt.record.JointRow` for the joints beyond the knee and hip
        columns (a 3-DOF leg's coxa, femur, tibia): the angles held and each channel's pulse
        held (NaN before one was sent or read); None for rod-linkage legs, whose knee and hip
        columns say it all."""
        from hexopt.record import KNEE_HIP, JointRow

        names = [j for j in self.joints if j not in KNEE_HIP]
        if not names:
            return None
        held = self.held_us or {}
        pulses = {j: np.full(len(self.model.leg_names), math.nan) for j in names}
        for joint, leg, cal, _ in self.servo_map.joints:
            if joint in pulses:
                pulses[joint][leg] = held.get(cal.channel, math.nan)
        return JointRow(angles={j: self.joints[j].copy() for j in names}, pulses=pulses)

    def channel_names(self) -> dict:
        """``{channel: joint name}`` of every joint channel."""
        return {cal.channel: cal.name for _, _, cal, _ in self.servo_map.joints}

    def set_pose(self, knees, hips) -> None:
        """The servos were commanded to ``knees``, ``hips`` (rad)."""
        self.knees, self.hips = np.asarray(knees, float), np.asarray(hips, float)

    def set_q(self, q) -> None:
        """The servos were commanded to ``q``, (6, n) rad (:attr:`q`)."""
        self.q = q

    def sent(self, targets: dict) -> None:
        """``{channel: quarter-µs}`` was sent."""
        self.held_us = {**(self.held_us or {}), **{ch: q / QUARTERS_PER_US for ch, q in targets.items()}}

    def moved(self, pulses: dict) -> list:
        """The channels whose reported pulse (µs) is more than :data:`RESYNC_TOLERANCE_US` (plus
        :attr:`readback_slack_us`) off what the ledger holds (a ledger that holds nothing yet
        takes ``pulses``)."""
        if self.held_us is None:
            self.held_us = pulses
        tol = RESYNC_TOLERANCE_US + self.readback_slack_us
        return [ch for ch, us in pulses.items() if abs(us - self.held_us[ch]) > tol]

    def adopt(self, pulses: dict) -> str:
        """Believe a pose read back (µs per channel): joint angles from it, listeners told, the
        version bumped. Returns what changed, for the log.

        Raises
        ------
        HexoptError
            A channel sends no pulse, or a joint is outside its limits (:meth:`pose_from`).
        """
        joints = self.joints_from(pulses)
        names = self.channel_names()
        detail = ", ".join(f"{names[ch]} (channel {ch}) {self.held_us[ch]:.2f} -> {pulses[ch]:.2f} us"
                           for ch in self.moved(pulses))
        self.joints, self.held_us = joints, pulses
        for listener in self.listeners:
            listener(pulses)
        self.version += 1
        return detail

    def joints_from(self, pulses: dict) -> dict:
        """``{joint: (6,) array}`` for pulses (µs per channel), every joint inside its limits
        (:meth:`pose_from` for rod-linkage legs, the same checks for any other kind).

        Raises
        ------
        HexoptError
            A channel sends no pulse, or a joint is outside its limits: the message names it.
        """
        if set(self.servo_map.joint_names) == {"knee", "hip"}:
            knees, hips = self.pose_from(pulses)
            return {"hip": hips, "knee": knees}
        self._check_pulsing(pulses)
        out = self.servo_map.angles_from_pulses(pulses)
        for kind, i, cal, (lo, hi) in self.servo_map.joints:
            v = out[kind][i]
            if not lo - READBACK_SLACK_RAD <= v <= hi + READBACK_SLACK_RAD:
                raise HexoptError(f"{self.model.leg_names[i]}.{kind} is at {math.degrees(v):.2f} deg, outside "
                                  f"its limits [{math.degrees(lo):.2f}, {math.degrees(hi):.2f}] deg: "
                                  f"command a stance first")
            out[kind][i] = min(max(v, lo), hi)
        return out

    def _check_pulsing(self, pulses: dict) -> None:
        """HexoptError naming the first joint channel that sends no pulse."""
        for _, _, cal, _ in self.servo_map.joints:
            if pulses[cal.channel] <= 0:
                raise HexoptError(f"{cal.name}: Maestro channel {cal.channel} sends no pulse; command a "
                                  f"stance first (hexopt servo --channel {cal.channel} --us ...)")

    def pose_from(self, pulses: dict):
        """(knees, hips) for pulses (µs per channel), each joint inside its limits (a read-back
        slack of :data:`READBACK_SLACK_RAD` is clamped away).

        Raises
        ------
        HexoptError
            A channel sends no pulse, or a joint is outside its limits: the message names it.
        """
        self._check_pulsing(pulses)
        knees, hips = self.servo_map.pose_from_pulses(pulses)
        for joint, values, lims in (("knee", knees, "knee_limits"), ("hip", hips, "hip_limits")):
            for i, (name, v) in enumerate(zip(self.model.leg_names, values)):
                lo, hi = getattr(self.model, lims)(name)
                if not lo - READBACK_SLACK_RAD <= v <= hi + READBACK_SLACK_RAD:
                    raise HexoptError(f"{name}.{joint} is at {math.degrees(v):.2f} deg, outside its "
                                      f"limits [{math.degrees(lo):.2f}, {math.degrees(hi):.2f}] deg: "
                                      f"command a stance first")
                values[i] = min(max(v, lo), hi)
        return knees, hips
