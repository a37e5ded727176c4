"""The planned calibration poses: every tip on one plane, level at three stance heights or tilted.

Every pose puts the six commanded tips on one plane (so a robot without errors stands on all
six feet and does not rock), with the plane tilted by ``tilt`` about body x and y and passing
at a height between full extension and full retraction. Level poses at several stance
heights separate the IMU's level reference from the body's own tilt over its feet: a knee
offset tilts the body in proportion to the linkage's tip-height slope dh/dθ and the servos'
sag in proportion to (dh/dθ)², both of which change over the stroke, while the reference does
not. The tilted poses make the knee gains observable: each
knee turns by a different amount from its neutral. The whole plan is run at two headings 180°
apart on the same spot (the reversal), which cancels the floor's slope.

Every pose keeps the torque it asks of each stance knee, predicted from the model's statics,
linkage and servos' stall torque, where the fit's linear compliance describes the servos
(:func:`hexopt.calibration.knee_load.within_limits`: no knee that could be pushed to stall
where its lever grows as it gives way). A level plane outside is moved towards mid-stroke until
it is inside; any other plane is left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.calibration import knee_load as kl
from hexopt.robot import kinematics as kin

#: The planned foot planes: (height as a fraction of the stroke from full extension (0) to full
#: retraction (1), tilt about body x and y in units of :data:`TILT`, a leg to lift or None).
#: Level planes near both ends of the stroke and mid-stroke, where the tip-height slope dh/dθ
#: differs most (43, 74 and 62 mm/rad on the reference linkage: the level reference separates
#: from the knee offsets), and tilted ones at mid-stroke (each knee turns by a different amount
#: from its neutral: the gains). Every leg stays on the ground: lifting one leaves five servos
#: carrying the body, which the reference robot's standard servos cannot (on the as-built twin
#: the other knees sag by up to 40°) — so the middle pair's offsets moving together and the
#: alternating "warp" of the six gains stay unobserved, and are reported as such.
#: (Measured on the as-built twin, ten level heights over the whole stroke and ±2.5° tilts
#: did worse: near full extension the knees' sag is far from linear in the load — dh/dθ
#: changes by a quarter over the 2–4° the servos give — and the fit's residual doubled.)
PLANES = ((0.5, 0, 0, None), (0.5, 1, 0, None), (0.5, -1, 0, None), (0.5, 0, 1, None),
          (0.5, 0, -1, None), (0.5, 1, 1, None), (0.5, -1, -1, None), (0.5, 1, -1, None),
          (0.5, -1, 1, None), (0.02, 0, 0, None), (0.98, 0, 0, None))
#: Five-legged planes: they make the warp and the middle pair observable on a robot whose
#: servos can carry the body on five legs (``plan(model, planes=PLANES + FIVE_LEGGED)``).
FIVE_LEGGED = ((0.3, 0, 0, "LM"), (0.3, 0, 0, "RM"), (0.6, 0, 0, "LM"), (0.6, 0, 0, "RM"),
               (0.3, 0, 0, "LF"), (0.3, 0, 0, "RR"))
#: Tilt unit of the planned foot planes, rad.
TILT = math.radians(1.5)
#: Headings of the reversal, rad.
HEADINGS = (0.0, math.pi)
#: Step by which a level plane whose knees would be loaded beyond
#: :func:`~hexopt.calibration.knee_load.within_limits` is moved towards mid-stroke (fraction of
#: the stroke).
HEIGHT_STEP = 0.01


@dataclass(frozen=True)
class Pose:
    """One planned pose: knees and hips (6,) rad, which height/tilt it is, and which legs stand
    on the ground (the others are lifted to full retraction)."""

    knees: np.ndarray
    hips: np.ndarray
    height_fraction: float
    tilt_xy: tuple[float, float]
    support: tuple[bool, ...]
    #: The most loaded stance knee's predicted equal-share torque over stall
    #: (:func:`hexopt.calibration.knee_load.within_limits`; NaN where not predicted).
    knee_load: float = math.nan
    #: Whether the pose keeps its knees within :func:`~hexopt.calibration.knee_load.within_limits`.
    within_load: bool = True

    @property
    def is_level_reference(self) -> bool:
        """A level pose on all six feet: the ones that carry the level reference (measured
        longer)."""
        return self.tilt_xy == (0.0, 0.0) and all(self.support)


def knees_on_plane(model, hips, normal, height: float, lifted: str | None = None) -> np.ndarray:
    """Knees (6,) putting every tip on the plane ``normal · p = −height · normal_z`` (through
    the point ``height`` m below the body origin on body z).

    Raises
    ------
    ValueError
        A leg cannot reach the plane within its knee limits (the message names it).
    """
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    offset = -height * normal[2]
    knees = np.empty(len(model.leg_names))
    for i, name in enumerate(model.leg_names):
        if name == lifted:
            knees[i] = kin.full_retraction_knee(model, name)
            continue
        centre, e_v, e_w, radius = kin.tip_circle(model, name, hips[i])
        beta = float(kin.plane_arm_angle(centre, e_v, e_w, radius, normal, offset))
        knee = kin.knee_from_arm_angle(model, name, beta)
        lo, hi = model.knee_limits(name)
        tip = kin.foot_position(model, name, knee, hips[i])
        if not (lo <= knee <= hi) or abs(float(normal @ tip) - offset) > 1e-9:
            raise ValueError(f"calibration plan: leg {name} cannot reach the plane at "
                             f"{height * 1e3:.1f} mm (knee {math.degrees(knee):.1f} deg, limits "
                             f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg)")
        knees[i] = knee
    return knees


def _pose(model, hips, lowest, highest, hip_z, plane, tilt):
    """The :class:`Pose` on ``plane`` (a :data:`PLANES` entry) with its predicted knee load, or
    None where some leg cannot reach it."""
    frac, tx, ty, lifted = plane
    height = -(hip_z + lowest + frac * (highest - lowest))
    normal = np.array([math.tan(tx * tilt), math.tan(ty * tilt), 1.0])
    try:
        knees = knees_on_plane(model, hips, normal, height, lifted)
    except ValueError:
        return None
    support = tuple(name != lifted for name in model.leg_names)
    ok, load = kl.within_limits(model, knees, hips, kl.plane_up(tx * tilt, ty * tilt), support)
    return Pose(knees, hips.copy(), frac, (tx * tilt, ty * tilt), support, load, ok)


def _within_load(model, hips, lowest, highest, hip_z, plane, tilt):
    """The pose on ``plane``, or — for a level plane on all six feet whose knees it would load
    beyond :func:`hexopt.calibration.knee_load.within_limits` — on the nearest level plane
    towards mid-stroke (by :data:`HEIGHT_STEP`) within them; None where there is none (or some
    leg cannot reach it)."""
    pose = _pose(model, hips, lowest, highest, hip_z, plane, tilt)
    frac, tx, ty, lifted = plane
    if pose is None or pose.within_load:
        return pose
    if (tx, ty, lifted) != (0, 0, None):
        return None
    step = HEIGHT_STEP if frac < 0.5 else -HEIGHT_STEP
    for k in range(1, int(abs(0.5 - frac) / HEIGHT_STEP) + 1):
        pose = _pose(model, hips, lowest, highest, hip_z, (round(frac + k * step, 6), 0, 0, None), tilt)
        if pose is not None and pose.within_load:
            return pose
    return None


def plan(model, *, planes=PLANES, tilt: float = TILT, knee_load: bool = True) -> list[Pose]:
    """The poses of one heading (:data:`PLANES`), hips at the model's stance. A plane some leg
    cannot reach is left out (a model with a shorter stroke gets fewer poses), and so is one
    whose knees the model's servos could not hold as the fit models them
    (:func:`hexopt.calibration.knee_load.within_limits`) — a level one is moved towards
    mid-stroke until they can (:func:`_within_load`: a model with weaker servos or longer
    levers gets its extreme heights nearer mid-stroke). ``knee_load`` False: every plane as
    given (for studying the plan)."""
    _, hips = model.stance()
    ext, ret = zip(*(kin.tip_height_interval(model, n) for n in model.leg_names))
    lowest, highest = max(ext), min(ret)  # heights every leg reaches (negative: below the hip)
    hip_z = float(np.mean([model.hip_position(n)[2] for n in model.leg_names]))
    poses = []
    for plane in planes:
        pose = (_within_load if knee_load else _pose)(model, hips, lowest, highest, hip_z, plane, tilt)
        if pose is not None:
            poses.append(pose)
    if knee_load and planes and not poses:
        raise _overloaded(model, hips, lowest, highest, hip_z, tilt)
    return poses


def _overloaded(model, hips, lowest, highest, hip_z, tilt):
    """The error for a model whose knees cannot hold any planned pose: its mid-stroke level
    pose's predicted knee load against the limit (:mod:`hexopt.calibration.knee_load`)."""
    from hexopt.calibration.estimate import CalibrationError

    pose = _pose(model, hips, lowest, highest, hip_z, (0.5, 0, 0, None), tilt)
    load = ("" if pose is None else
            f"its knees would carry {100 * pose.knee_load:.0f} % of their stall torque at mid-stroke, ")
    return CalibrationError(f"calibration plan: no pose the servos of {model.path} hold as the fit models them: "
                            f"{load}at most {100 * kl.MAX_KNEE_LOAD_FRACTION:.0f} % allowed "
                            f"([servos] stall_torque_Nm, [body] mass_kg)")
