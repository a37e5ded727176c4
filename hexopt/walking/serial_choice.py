r"""Which gait a 3-DOF robot walks, from its statics (N, N·m, m; body frame, level body).

For a pattern (:data:`hexopt.walking.serial_gait.PATTERNS`, fastest first) every slot is
sampled over its whole length (:data:`SAMPLES_PER_SLOT` instants, both ends included): at each
instant the standing feet are where the gait puts them on the ground, every leg's joints are
the closed-form inverse of its foot, and

* the body's weight (``[body] mass_kg`` × g) is shared over the standing feet by the
  minimum-norm rule (:func:`hexopt.robot.serial_statics.min_norm_loads_expr`, the rule of the
  3-DOF levelling problem's :func:`~hexopt.levelling.serial_problem.loads_expr`), each push
  along gravity-up (the body level: body z);
* each standing leg's femur and tibia hold τ = J(q)ᵀ f
  (:func:`~hexopt.robot.serial_statics.joint_torques_expr`), which must stay within
  :data:`TORQUE_MARGIN` of :func:`~hexopt.levelling.serial_problem.torque_limit`
  (``max_knee_load_fraction`` × ``stall_torque_Nm``);
* the centre of mass's vertical keeps ``[body] min_stability_margin_mm`` inside the standing
  feet's polygon (:func:`hexopt.levelling.stability.support_margin`).

The choice is the first pattern that passes both. It is quasi-static: the swing's own
accelerations and the legs' masses swinging are left out (the margin is kept for them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.levelling.serial_problem import TORQUE_JOINTS, torque_limit
from hexopt.levelling.stability import support_margin
from hexopt.robot.serial_statics import joint_torques_expr, min_norm_loads_expr
from hexopt.robot.statics import robot_weight
from hexopt.robot.tilt import Z
from hexopt.walking import serial_gait as sg
from hexopt.walking.serial_plan import SerialGaitError, leg_joints

#: The share of the torque limit a gait's most loaded femur or tibia may use: 20 % kept for
#: what the statics leave out (the swing's accelerations, a leg's own mass, the load moving
#: between feet as one lands a tick late).
TORQUE_MARGIN = 0.8
#: Instants sampled per slot, both ends included.
SAMPLES_PER_SLOT = 17


@dataclass(frozen=True)
class GaitStatics:
    """A pattern's worst instant on a ground.

    Attributes
    ----------
    pattern : str
    fraction : float
        The largest |τ| of a standing femur or tibia over the cycle, as a fraction of
        ``stall_torque_Nm`` (NaN when a foot is out of reach).
    allowed : float
        The largest the fraction may be: ``max_knee_load_fraction`` × :data:`TORQUE_MARGIN`.
    leg, joint : str
        Where the fraction is largest.
    margin : float
        The smallest stability margin over the cycle, m.
    min_margin : float
        ``[body] min_stability_margin``, m.
    problem : str or None
        Why a foot cannot be where the gait puts it (then the pattern fails), else None.
    """

    pattern: str
    fraction: float
    allowed: float
    leg: str
    joint: str
    margin: float
    min_margin: float
    problem: str | None = None

    @property
    def torque_ok(self) -> bool:
        return self.problem is None and self.fraction <= self.allowed

    @property
    def stable(self) -> bool:
        return self.problem is None and self.margin >= self.min_margin

    @property
    def ok(self) -> bool:
        return self.torque_ok and self.stable

    def describe(self) -> str:
        """One line: the worst torque and margin, and whether they pass."""
        if self.problem is not None:
            return f"{self.pattern}: {self.problem}"
        verdict = "ok" if self.ok else ("over the torque limit" if not self.torque_ok else "too near tipping")
        return (f"{self.pattern}: worst {self.leg}.{self.joint} {self.fraction * 100:.1f} % of stall "
                f"(allowed {self.allowed * 100:.0f} %), stability margin {self.margin * 1e3:.1f} mm "
                f"(min {self.min_margin * 1e3:.0f} mm): {verdict}")


def instant_statics(model, feet: np.ndarray, stance: np.ndarray, joints: np.ndarray):
    """(torques (6, 3) N·m, zero for a swinging leg; stability margin m) of the body level
    with ``feet`` (6, 3, body frame, m) at ``joints`` (6, 3, rad), the ``stance`` feet down."""
    idx = [i for i in range(len(model.legs)) if stance[i]]
    com = np.asarray(model.com, float)
    loads = min_norm_loads_expr([feet[i] for i in idx], com, Z, robot_weight(model))
    torques = np.zeros((len(model.legs), 3))
    for i, load in zip(idx, loads):
        torques[i] = joint_torques_expr(model.legs[i], joints[i], float(load), Z)
    margin = support_margin(feet[idx], com, Z, [model.leg_names[i] for i in idx]).margin
    return torques, margin


def gait_statics(model, gait: sg.SerialGait, grnd: sg.Ground, samples: int = SAMPLES_PER_SLOT) -> GaitStatics:
    """The worst torque and stability margin of ``gait`` on ``grnd`` (module doc)."""
    cols = [model.legs[0].joint_names.index(j) for j in TORQUE_JOINTS]
    allowed = model.max_knee_load_fraction * TORQUE_MARGIN
    worst, where, margin = -1.0, ("", ""), math.inf
    base = sg.neutral_feet(model, grnd)
    for slot in range(gait.pattern.slots):
        for s in np.linspace(0.0, 1.0 - 1e-9, samples):
            feet, stance = sg.feet_at(model, gait, grnd, slot + float(s), base)
            try:
                joints = np.array([leg_joints(leg, f) for leg, f in zip(model.legs, feet)])
            except SerialGaitError as e:
                return GaitStatics(gait.pattern.name, math.nan, allowed, e.leg or "", e.joint or "", math.nan,
                                   model.min_stability_margin, problem=str(e))
            torques, m = instant_statics(model, feet, stance, joints)
            margin = min(margin, m)
            frac = np.abs(torques[:, cols]) / model.stall_torque
            i, j = np.unravel_index(int(np.argmax(frac)), frac.shape)
            if frac[i, j] > worst:
                worst, where = float(frac[i, j]), (model.leg_names[i], TORQUE_JOINTS[j])
    return GaitStatics(gait.pattern.name, worst, allowed, where[0], where[1], margin, model.min_stability_margin)


@dataclass(frozen=True)
class GaitChoice:
    """The gait chosen and every pattern's statics.

    Attributes
    ----------
    chosen : GaitPattern or None
        The first pattern whose statics pass (None: none does).
    statics : tuple of GaitStatics
        Every pattern's, fastest first.
    """

    chosen: sg.GaitPattern | None
    statics: tuple

    def describe(self) -> str:
        """Which gait and why, one line per pattern."""
        head = (f"gait: {self.chosen.name}" if self.chosen is not None
                else f"gait: none of {', '.join(s.pattern for s in self.statics)} is within the servos")
        return "\n".join([head] + [f"  {s.describe()}" for s in self.statics])


def choose(model, stride_m: float, grnd: sg.Ground, step_height_m: float | None = None,
           patterns=sg.PATTERNS) -> GaitChoice:
    """The fastest of ``patterns`` whose statics pass with strides of ``stride_m`` on ``grnd``
    (every pattern is evaluated, so the report says how far each is from the limit)."""
    height = sg.default_step_height(model) if step_height_m is None else step_height_m
    found = tuple(gait_statics(model, sg.SerialGait(p, stride_m, 1, height), grnd) for p in patterns)
    chosen = next((p for p, s in zip(patterns, found) if s.ok), None)
    return GaitChoice(chosen, found)


def check_loaded_steps(model, walk) -> float:
    """The largest share of its loaded turn any standing femur or tibia takes in a tick of
    ``walk`` (a :class:`~hexopt.walking.serial_plan.WalkPlan`); SerialGaitError (reason
    ``"speed"``) naming leg, joint and tick where it exceeds 1.

    A servo holding τ turns at most ω₀ (1 − |τ| / τ_stall) (the straight torque–speed line of a
    DC motor, ω₀ the no-load speed): a standing femur at 80 % of stall has a fifth of its
    no-load speed, while the plan's own check (:func:`~hexopt.walking.serial_plan.check_tick_steps`)
    takes every joint at no load. The torque is the one at the tick the step ends on.
    """
    cols = [model.legs[0].joint_names.index(j) for j in TORQUE_JOINTS]
    worst = 0.0
    for k in range(1, len(walk.joints)):
        stance = walk.stance[k] & walk.stance[k - 1]
        torques, _ = instant_statics(model, walk.feet[k], walk.stance[k], walk.joints[k])
        for i in np.flatnonzero(stance):
            for j in cols:
                room = walk.allowed_step * max(0.0, 1.0 - abs(torques[i, j]) / model.stall_torque)
                step = abs(walk.joints[k, i, j] - walk.joints[k - 1, i, j])
                share = math.inf if room <= 0 else step / room
                if share > 1.0:
                    leg = model.legs[i]
                    raise SerialGaitError(
                        f"{leg.name}.{leg.joint_names[j]} at tick {k}: turns {math.degrees(step):.2f} deg in a tick "
                        f"holding {abs(torques[i, j]):.2f} N.m, more than the {math.degrees(room):.2f} deg its servo "
                        f"turns in one under that load (a longer period or a shorter stride)",
                        leg.name, leg.joint_names[j], k, "speed")
                worst = max(worst, share)
    return worst
