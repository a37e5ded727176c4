"""Scoring one candidate design with rod-linkage legs: does it load, does it meet what a real
leg needs, and how steep a slope does it level (docs/design-exploration.md "What a candidate is
scored on"; 3-DOF legs: :mod:`hexopt.design.serial_score`).

Figures, all of the robot in its ``[stance]`` unless said otherwise:

``envelope_min_deg``
    the fixed-hip envelope's minimum over heading (:mod:`hexopt.levelling.fast_envelope`),
    the design's headline: the steepest slope it levels at every heading;
``transmission_margin_deg``
    the least distance of the knee linkage's transmission angle from a dead point (0° or
    180°) over the whole knee range;
``assembly_reach_deg``
    how far beyond its knee limits the four-bar still assembles (up to 15°);
``crank_margin_deg``
    the crank's least angle to the line A-C over the knee range widened by the assembly
    reach (where it reaches zero the linkage changes branch);
``stance_load_fraction`` / ``lift_load_fraction``
    the most loaded knee's share of the servos' stall torque standing level on six feet, and
    with one leg lifted (the worst of the six lifts: a stepper must lift every leg), by
    :mod:`hexopt.robot.statics`; ``torque_margin`` = 1 − ``stance_load_fraction``;
``slope_load_fraction``
    the same levelled on the design's rated slope, its envelope minimum, at every heading
    (:func:`slope_load_fraction`);
``stability_margin_mm``
    the least stability margin of the levelled poses at each heading's steepest levelable
    slope (the envelope's own), and ``stance_stability_margin_mm`` standing level;
``ground_clearance_mm``
    the body box's underside above the lowest foot;
``leg_gap_mm``
    the least distance between two neighbouring legs on one side (the segments hip → foot).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass

import numpy as np

from hexopt.robot import kinematics as kin
from hexopt.robot import linkage as lk
from hexopt.robot import statics

#: Knee angles sampled over a leg's range for the transmission angle, per radian (about one a degree).
_KNEE_SAMPLES_PER_RAD = 60
#: Points along each leg segment for the leg gap (the gap is exact to ~ segment length / this).
_GAP_SAMPLES = 60
#: How far beyond each knee limit the four-bar must still assemble, deg (the default): a
#: servo's pulse limits reach past its joint limits, and a loaded knee sags beyond them (the
#: twin's servos turn up to 8° past the limits).
ASSEMBLY_MARGIN_DEG = 8.0
#: The search of how far it does, deg: step and cap.
_REACH_STEP_DEG, _REACH_CAP_DEG = 0.25, 15.0
#: Headings at which the levelled pose on the rated slope is loaded (every 30°).
RATED_HEADINGS = 12
#: The default largest share of stall a knee may carry levelled on the rated slope:
#: [assumed] a fifth of the torque kept in reserve to move the body (an S3111-class servo
#: sags by the load's share of its 6.3° proportional band, 5° at 80 %).
MAX_SLOPE_FRACTION = 0.8
#: The default least angle of the crank to the line A-C past the limits, deg [assumed]: the
#: linkage changes branch where it reaches zero, and a real one's lengths are a little off.
MIN_CRANK_DEG = 5.0
#: The default least distance of the transmission angle from a dead point, deg.
MIN_TRANSMISSION_DEG = 40.0
NEIGHBOURS = (("LF", "LM"), ("LM", "LR"), ("RF", "RM"), ("RM", "RR"))


@dataclass(frozen=True)
class Limits:
    """What a valid candidate must meet; the defaults come from the base design
    (:func:`default_limits`, :func:`hexopt.design.serial_score.default_limits`). A limit of one
    leg kind only is None on the other's: the rod linkage's transmission, assembly reach and
    crank, the serial leg's joint-limit margin at stance (deg)."""

    max_stance_fraction: float
    max_lift_fraction: float
    max_slope_fraction: float
    min_stability_margin_mm: float
    min_ground_clearance_mm: float
    min_leg_gap_mm: float
    min_transmission_deg: float | None = None
    min_assembly_reach_deg: float | None = None
    min_crank_deg: float | None = None
    min_joint_margin_deg: float | None = None

    def as_json(self) -> dict:
        return {k: round(v, 6) for k, v in asdict(self).items() if v is not None}


def transmission_margin(model) -> float:
    """Least distance (rad) of the transmission angle from a dead point over every leg's knee
    range."""
    worst = math.pi / 2
    for lo, hi in {leg.knee_limits for leg in model.legs}:  # the legs share one linkage
        for q in np.linspace(lo, hi, max(2, int((hi - lo) * _KNEE_SAMPLES_PER_RAD) + 1)):
            mu = lk.transmission_angle(model.linkage, float(q))
            worst = min(worst, mu, math.pi - mu)
    return worst


def assembly_reach(model) -> float:
    """How far (rad, up to 15°) beyond both knee limits of every leg the four-bar still
    assembles (the coupler reaches the rocker)."""
    reach = math.radians(_REACH_CAP_DEG)
    for lo, hi in {leg.knee_limits for leg in model.legs}:
        for start, sign in ((lo, -1.0), (hi, 1.0)):
            for step in np.arange(_REACH_STEP_DEG, _REACH_CAP_DEG + 1e-9, _REACH_STEP_DEG):
                if abs(lk.rocker_cos_argument(model.linkage, start + sign * math.radians(step))) > 1.0:
                    reach = min(reach, math.radians(step - _REACH_STEP_DEG))
                    break
    return reach


def crank_margin(model, reach: float) -> float:
    """Least angle (rad) between the crank A-B and the line A-C over every knee range widened
    by ``reach`` (rad) at both ends, sampled about once a degree: where it reaches zero the
    linkage changes assembly branch (eq. 14's γ)."""
    worst = math.pi / 2
    link = model.linkage
    for lo, hi in {leg.knee_limits for leg in model.legs}:
        for q in np.linspace(lo - reach, hi + reach, max(2, int((hi - lo + 2 * reach) * _KNEE_SAMPLES_PER_RAD) + 1)):
            if abs(lk.rocker_cos_argument(link, float(q))) > 1.0:
                continue  # does not assemble there: assembly_reach says so
            psi = float(lk.rocker_angle(link, float(q)))
            c = (link.D[0] + link.DC * math.cos(psi), link.D[1] + link.DC * math.sin(psi))
            b = (link.AB * math.cos(q), link.AB * math.sin(q))
            cos_g = (b[0] * c[0] + b[1] * c[1]) / (link.AB * math.hypot(*c))
            g = math.acos(max(-1.0, min(1.0, cos_g)))
            worst = min(worst, g, math.pi - g)
    return worst


def load_fractions(model, knees, hips) -> tuple[float, float]:
    """(stance, worst single lift) load fractions of the most loaded knee, standing level."""
    up = np.array([0.0, 0.0, 1.0])
    levers = statics.knee_levers(model, knees, hips, up)  # the same for every support set

    def worst(mask) -> float:
        loads = statics.support_loads(model, knees, hips, up, mask)
        return float(np.max(np.where(mask, loads * levers, -np.inf)) / model.stall_torque)

    n = len(model.legs)
    lifts = [worst(np.arange(n) != i) for i in range(n)]
    return worst(np.ones(n, dtype=bool)), float(max(lifts))


def rated_headings(n_yaw: int, headings: int = RATED_HEADINGS) -> np.ndarray:
    """Indices of the envelope's headings at which the rated slope's pose is loaded (evenly
    spread)."""
    return np.unique(np.linspace(0, n_yaw, headings, endpoint=False).astype(int))


def slope_poses(model, env, headings: int = RATED_HEADINGS, *,
                geometry=None) -> list[tuple[list[float], np.ndarray, int]]:
    """(knees, gravity-up, downhill leg) of the levelled pose on the design's rated slope —
    its envelope's minimum, the slope it levels at every heading — at :func:`rated_headings`:
    the pose the levelling NLP takes (the plane through the downhill tip at full extension,
    :class:`hexopt.levelling.fast_envelope.EnvelopeGeometry`), under the gravity-up the body
    then has; the hips at stance. ``geometry``: the stance's
    :meth:`~hexopt.levelling.fast_envelope.EnvelopeGeometry.of`, when the caller has it."""
    from hexopt.levelling.fast_envelope import EnvelopeGeometry
    from hexopt.robot import tilt

    geo = EnvelopeGeometry.of(model, *model.stance()) if geometry is None else geometry
    pick = rated_headings(len(env.yaw), headings)
    up = geo.up(np.full(len(pick), float(np.min(env.max_inclination))), env.yaw[pick])
    d = geo.downhill(up)
    normals = geo.nearest(geo.target(up), d)
    out = []
    for u, n, beta, down in zip(up, normals, geo.arm_angles(normals, d), d):
        knees = [kin.knee_from_arm_angle(model, name, float(b)) for name, b in zip(model.leg_names, beta)]
        out.append((knees, tilt.rotation_between(geo.n_feet, n) @ u, int(down)))
    return out


def slope_load_fraction(model, env, headings: int = RATED_HEADINGS, *, geometry=None) -> float:
    """The most loaded knee's share of stall (six feet) levelled on the rated slope, the
    worst of :func:`slope_poses` (``geometry`` as there). On a slope the downhill legs carry
    more of the weight; a knee near stall sags by most of its servo's proportional band and has
    no torque left to move the body."""
    hips = model.stance()[1]
    return max(float(statics.knee_loads(model, knees, hips, up).fractions.max())
               for knees, up, _ in slope_poses(model, env, headings, geometry=geometry))


def _segment_points(a, b, n: int = _GAP_SAMPLES) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a[None, :] + t * (b - a)[None, :]


def leg_gap(model, knees, hips) -> float:
    """Least distance (m) between neighbouring legs' segments hip → foot, sampled."""
    feet = kin.feet(model, knees, hips)
    index = {n: i for i, n in enumerate(model.leg_names)}
    gap = math.inf
    for a, b in NEIGHBOURS:
        pa = _segment_points(np.asarray(model.hip_position(a)), feet[index[a]])
        pb = _segment_points(np.asarray(model.hip_position(b)), feet[index[b]])
        gap = min(gap, float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2))))
    return gap


def ground_clearance(model, knees, hips) -> float:
    """Height (m) of the body box's underside above the lowest foot, standing level."""
    feet = kin.feet(model, knees, hips)
    return float(-model.body_size[2] / 2 - feet[:, 2].min())


def stance_figures(model) -> dict:
    """The figures of the module doc that need no envelope, SI units (rad, m, fractions)."""
    from hexopt.levelling.stability import stability_margin

    knees, hips = model.stance()
    stance_frac, lift_frac = load_fractions(model, knees, hips)
    return {"transmission_margin": transmission_margin(model), "assembly_reach": assembly_reach(model),
            "stance_load_fraction": stance_frac, "lift_load_fraction": lift_frac,
            "stance_stability_margin": stability_margin(model, knees, hips, (0.0, 0.0, 1.0)).margin,
            "ground_clearance": ground_clearance(model, knees, hips),
            "leg_gap": leg_gap(model, knees, hips)}


def default_limits(model) -> Limits:
    """The limits a candidate of ``model`` must meet by default: the model file's own where it
    has them (``[servos] max_knee_load_fraction``, ``[body] min_stability_margin_mm``); for a
    lift's load, the base design's own figure where it is above the file's (the reference
    robot asks 119 % of stall of a middle knee when a front leg lifts: a candidate may not be
    worse than the robot it starts from); the linkage designer's rule of a transmission angle
    within 40°–140°; and floors of 20 mm for the ground clearance and 10 mm between
    neighbouring legs."""
    f = stance_figures(model)
    return Limits(min_transmission_deg=MIN_TRANSMISSION_DEG, min_assembly_reach_deg=ASSEMBLY_MARGIN_DEG,
                  min_crank_deg=MIN_CRANK_DEG,
                  max_stance_fraction=model.max_knee_load_fraction,
                  max_lift_fraction=max(model.max_knee_load_fraction, f["lift_load_fraction"]),
                  max_slope_fraction=MAX_SLOPE_FRACTION,
                  min_stability_margin_mm=1e3 * model.min_stability_margin,
                  min_ground_clearance_mm=20.0, min_leg_gap_mm=10.0)
