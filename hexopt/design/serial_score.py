"""Scoring one candidate with 3-DOF serial legs (``[legs] kind = "serial-3dof"``;
docs/design-exploration.md "3-DOF legs"). The same figures as the rod linkage's
(:mod:`hexopt.design.score`) where they apply, all of the robot in its ``[stance]`` unless said
otherwise:

``envelope_min_deg``
    the envelope with the feet where they stand (:mod:`hexopt.levelling.serial_envelope`: per
    heading, bisection with the levelling NLP), its minimum over heading;
``joint_margin_deg``
    the least distance of a stance joint (coxa, femur or tibia) from one of its limits: what
    the legs keep to move the body over the feet (this kind's own figure);
``stance_load_fraction`` / ``lift_load_fraction``
    the most loaded femur's or tibia's torque, J(q)ᵀ f (:mod:`hexopt.robot.serial_statics`),
    as a share of the servos' stall torque, standing level on six feet, and with one leg
    lifted (the worst of the six lifts), the loads by :func:`hexopt.robot.statics.vertical_loads`;
    ``torque_margin`` = 1 − ``stance_load_fraction``;
``slope_load_fraction``
    the same in the levelling NLP's pose on the design's rated slope (its envelope minimum) at
    every 30° of heading;
``stability_margin_mm``
    the least stability margin of the envelope's levelled poses at each heading's edge, and
    ``stance_stability_margin_mm`` standing level;
``ground_clearance_mm``
    the body box's underside above the lowest foot;
``leg_gap_mm``
    the least distance between two neighbouring legs on one side (each leg's chain mount →
    femur joint → knee → foot).

The coxa's torque is not scored: a foot's load along gravity-up turns a coxa only on a slope,
and the levelling NLP bounds the femurs' and tibias' alone (``serial_problem.TORQUE_JOINTS``).
"""

from __future__ import annotations

import math

import numpy as np

from hexopt.design.score import MAX_SLOPE_FRACTION, NEIGHBOURS, Limits, rated_headings
from hexopt.levelling import serial_problem as sp
from hexopt.levelling.serial_path import feet_of
from hexopt.robot import statics
from hexopt.robot.serial_leg import stance_joints
from hexopt.robot.serial_statics import joint_torques_expr

#: The default least distance of a stance joint from its limits, deg [assumed]: the twin's
#: joints as built sit a few degrees off their nominal angles (offsets, play), and a stance at
#: a limit has no way to move the body that way.
MIN_JOINT_MARGIN_DEG = 5.0
#: Points along each of a leg's three segments for the leg gap.
_GAP_SAMPLES = 20
#: The row keys of a 3-DOF candidate's CSV line, in order (``envelope_deg`` per heading is in
#: the JSON only), as :data:`hexopt.cli.design.CSV_FIGURES` but the linkage's three.
FIGURES = ("valid", "envelope_min_deg", "envelope_mean_deg", "envelope_min_yaw_deg", "binding", "torque_margin",
           "stance_load_fraction", "lift_load_fraction", "slope_load_fraction", "stability_margin_mm",
           "stance_stability_margin_mm", "joint_margin_deg", "ground_clearance_mm", "leg_gap_mm",
           "reposition_min_deg")
_UP = np.array([0.0, 0.0, 1.0])


def joint_margin(model, joints) -> float:
    """Least distance (rad) of any joint of ``joints`` (6, 3) from one of its limits."""
    worst = math.inf
    for name, qs in zip(model.leg_names, joints):
        leg = model.leg(name)
        for joint, q in zip(leg.joint_names, qs):
            lo, hi = leg.limits(joint)
            worst = min(worst, q - lo, hi - q)
    return float(worst)


def torque_fraction(model, joints, up, torques) -> float:
    """The largest |τ| of a femur or tibia in ``torques`` (6, 3) N·m, as a share of stall."""
    cols = [model.joint_names.index(j) for j in sp.TORQUE_JOINTS]
    return float(np.max(np.abs(np.asarray(torques, float)[:, cols])) / model.stall_torque)


def support_torques(model, joints, up, mask) -> np.ndarray:
    """Each leg's joint torques J(q)ᵀ f (6, 3) N·m with the feet of ``mask`` on the ground
    (the others' zero), their loads along ``up`` (body frame) by the unilateral rule."""
    feet = feet_of(model, joints)
    loads = np.zeros(len(joints))
    loads[mask] = statics.vertical_loads(feet[mask], model.com, up, statics.robot_weight(model))
    unit = np.asarray(up, float) / np.linalg.norm(up)
    return np.array([joint_torques_expr(model.leg(n), q, float(f), unit)
                     for n, q, f in zip(model.leg_names, joints, loads)], dtype=float)


def load_fractions(model, joints) -> tuple[float, float]:
    """(six feet, worst single lift) femur/tibia load fractions standing level at ``joints``."""
    n = len(joints)
    six = torque_fraction(model, joints, _UP, support_torques(model, joints, _UP, np.ones(n, bool)))
    lifts = [torque_fraction(model, joints, _UP, support_torques(model, joints, _UP, np.arange(n) != i))
             for i in range(n)]
    return six, max(lifts)


def leg_chain(leg, q) -> np.ndarray:
    """The joints of ``leg`` at ``q`` (coxa, femur, tibia rad) and its foot, body frame, (4, 3)
    m: the mount, the femur joint, the knee, the foot (as :func:`hexopt.robot.serial_leg.foot_position`)."""
    coxa, femur, tibia = q
    yaw = leg.mount_yaw + coxa
    along = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    mount = np.asarray(leg.mount_position, float)
    hip = mount + leg.links.coxa * along
    knee = hip + leg.links.femur * (math.cos(femur) * along + np.array([0.0, 0.0, math.sin(femur)]))
    a_t = femur - tibia - leg.links.tibia_bend
    foot = knee + leg.links.tibia * (math.cos(a_t) * along + np.array([0.0, 0.0, math.sin(a_t)]))
    return np.array([mount, hip, knee, foot])


def _chain_points(chain: np.ndarray) -> np.ndarray:
    t = np.linspace(0.0, 1.0, _GAP_SAMPLES)[:, None]
    return np.concatenate([a[None, :] + t * (b - a)[None, :] for a, b in zip(chain[:-1], chain[1:])])


def leg_gap(model, joints) -> float:
    """Least distance (m) between neighbouring legs' chains (:func:`leg_chain`), sampled."""
    index = {n: i for i, n in enumerate(model.leg_names)}
    gap = math.inf
    for a, b in NEIGHBOURS:
        pa = _chain_points(leg_chain(model.leg(a), joints[index[a]]))
        pb = _chain_points(leg_chain(model.leg(b), joints[index[b]]))
        gap = min(gap, float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2))))
    return gap


def slope_load_fraction(model, rows, solve=None) -> float:
    """The largest femur/tibia share of stall in the levelling NLP's poses on the rated slope
    (the least of ``rows``' edges, :class:`~hexopt.levelling.serial_envelope.SerialEnvelopeRow`)
    at :func:`~hexopt.design.score.rated_headings`; ``solve`` as
    :func:`~hexopt.levelling.serial_envelope.serial_envelope`'s (default IPOPT)."""
    from hexopt.levelling.serial_envelope import stance_up
    from hexopt.levelling.serial_nlp import solve_serial

    solve = solve or (lambda m, q, u: solve_serial(m, q, u, method="ipopt"))
    rated = min(r.max_inclination for r in rows)
    worst = 0.0
    for k in rated_headings(len(rows)):
        r = solve(model, *stance_up(model, rated, rows[k].yaw))
        worst = max(worst, torque_fraction(model, r.joints, r.achieved_up, r.torques))
    return worst


def stance_figures(model) -> dict:
    """The figures of the module doc that need no envelope, SI units (rad, m, fractions)."""
    from hexopt.levelling.stability import support_margin

    joints = stance_joints(model)
    feet = feet_of(model, joints)
    six, lift = load_fractions(model, joints)
    return {"joint_margin": joint_margin(model, joints), "stance_load_fraction": six, "lift_load_fraction": lift,
            "stance_stability_margin": support_margin(feet, model.com, _UP, model.leg_names).margin,
            "ground_clearance": float(-model.body_size[2] / 2 - feet[:, 2].min()),
            "leg_gap": leg_gap(model, joints)}


def figures(model, yaws) -> dict:
    """A 3-DOF candidate's row figures (module doc; deg, mm, fractions) and ``envelope_deg``
    per heading of ``yaws`` (rad)."""
    from hexopt.levelling.serial_envelope import serial_envelope

    f = stance_figures(model)
    rows = serial_envelope(model, yaws)
    edge = np.array([r.max_inclination for r in rows])
    j = int(np.argmin(edge))
    margins = np.array([r.stability_margin for r in rows])
    return {"envelope_min_deg": math.degrees(float(edge[j])),
            "envelope_mean_deg": math.degrees(float(np.mean(edge))),
            "envelope_min_yaw_deg": math.degrees(rows[j].yaw),
            "binding": rows[j].binding,
            "torque_margin": 1.0 - f["stance_load_fraction"],
            "stance_load_fraction": f["stance_load_fraction"],
            "lift_load_fraction": f["lift_load_fraction"],
            "slope_load_fraction": slope_load_fraction(model, rows),
            "stability_margin_mm": 1e3 * float(np.min(margins)),  # NaN where a heading levels nothing
            "stance_stability_margin_mm": 1e3 * f["stance_stability_margin"],
            "joint_margin_deg": math.degrees(f["joint_margin"]),
            "ground_clearance_mm": 1e3 * f["ground_clearance"],
            "leg_gap_mm": 1e3 * f["leg_gap"],
            "envelope_deg": [round(math.degrees(float(x)), 4) for x in edge]}


def default_limits(model) -> Limits:
    """The limits a 3-DOF candidate of ``model`` must meet by default: the rod linkage's rules
    where they apply (:func:`hexopt.design.score.default_limits`: the file's torque share and
    stability margin, a lift no worse than the base design's, 20 mm of ground clearance, 10 mm
    between neighbouring legs, 0.8 of stall on the rated slope) and
    :data:`MIN_JOINT_MARGIN_DEG` at stance."""
    f = stance_figures(model)
    return Limits(max_stance_fraction=model.max_knee_load_fraction,
                  max_lift_fraction=max(model.max_knee_load_fraction, f["lift_load_fraction"]),
                  max_slope_fraction=MAX_SLOPE_FRACTION,
                  min_stability_margin_mm=1e3 * model.min_stability_margin,
                  min_ground_clearance_mm=20.0, min_leg_gap_mm=10.0,
                  min_joint_margin_deg=MIN_JOINT_MARGIN_DEG)
