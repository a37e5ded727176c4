r"""Refining a 3-DOF design by one NLP in CasADi (docs/design-exploration.md "3-DOF legs"):
the design's keys, the rated slope t and, at every heading of the sweep, a pose that levels the
robot on a slope of t with its feet where they stand, as variables; t maximised::

    maximise    t
    over        x (the refinable varied keys, within their --vary ranges), t, and at each
                heading ψ_j the joints q_j (6 × 3) and the body's new position d_j
    subject to  at each heading, on a slope of t at ψ_j from the stance x sets, every
                constraint of the levelling NLP with the body level
                (:func:`hexopt.levelling.serial_nlp.level_constraints`: the feet where they
                stood, each joint inside its limits, every foot pushing, each femur's and
                tibia's torque within the servos' stall fraction, the stability margin, the
                body's clearance);
                at stance, the sweep's limits: each joint at least ``min_joint_margin_deg``
                from its limits, the femurs' and tibias' torques standing and with each leg
                lifted, the ground clearance.

At a heading the envelope's edge is the steepest slope on which the levelling NLP has a
solution; asking for one at every heading on one slope t and maximising t raises the least
edge as far as the ranges and limits allow.

**The design is symbolic through the loader itself.** Each refinable key moves the fields the
NLP reads — each leg's links, mount, mount yaw, joint limits and stance — affinely (a length
copied to every leg or mirrored, degrees to radians), so the fields are
F(x) = F(x₀) + ∂F/∂x (x − x₀) with ∂F/∂x from the candidate models at x₀ ± δ, and checked
to be affine there. A key that moves anything else the NLP reads (the body's mass, centre of
mass or size, the servos' torque, the stability margin) or moves the fields other than
affinely is held at the start's value, as is a key whose neighbours do not load.

Idealisations, each checked afterwards by scoring the refined design the ordinary way (its
verdict is the one reported): the stance's feet plane is level (the slope's gravity-up is taken
about body z, where :func:`hexopt.levelling.serial_envelope.stance_up` takes it about the feet's
fitted plane; equal for the mirrored stances the keys keep); the lift loads are the
minimum-norm rule's (the scoring's unilateral rule while every foot pushes); the leg gap, and
the rated slope's loads in the levelling NLP's own pose, are not in the NLP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.design.evaluate import Problem, evaluate
from hexopt.design.optimise import best_valid
from hexopt.errors import HexoptError
from hexopt.levelling import serial_problem as sp
from hexopt.robot import serial_leg as sl
from hexopt.robot.serial_statics import joint_torques_expr, min_norm_loads_expr
from hexopt.robot.statics import robot_weight

#: Each leg's fields the NLP reads, in :func:`leg_fields` order.
FIELDS = ("coxa", "femur", "tibia", "tibia_bend", "mount_x", "mount_y", "mount_z", "mount_yaw",
          "coxa_lo", "coxa_hi", "femur_lo", "femur_hi", "tibia_lo", "tibia_hi",
          "stance_coxa", "stance_femur", "stance_tibia")
#: δ of the affine check, a share of the key's --vary range.
STEP_SHARE = 0.01
#: How far the two sides' differences may disagree and still be affine, in the fields' units
#: (m, rad): the model file's floats read back bit for bit, so only rounding remains.
AFFINE_TOL = 1e-9
#: What the NLP keeps inside each limit, so that its optimum (on the limits that bind) passes
#: the ordinary scoring: a share of each joint's range at the rated slope, and at stance rad
#: of joint margin, a relative share of the torque limits, m of clearance.
JOINT_MARGIN_SHARE = 1e-4
STANCE_MARGIN_RAD = math.radians(0.01)
TORQUE_MARGIN = 2e-3
CLEARANCE_MARGIN_M = 1e-4
#: Bounds of the body's new position at a heading, m, and of t, rad.
POSITION_BOUND = 0.5
MAX_SLOPE = math.radians(44.0)


def leg_fields(model) -> np.ndarray:
    """(6, len(FIELDS)) of ``model``'s legs (m, rad), :data:`FIELDS` order."""
    rows = []
    for leg in model.legs:
        ln = leg.links
        rows.append([ln.coxa, ln.femur, ln.tibia, ln.tibia_bend, *leg.mount_position, leg.mount_yaw,
                     *leg.coxa_limits, *leg.femur_limits, *leg.tibia_limits, *leg.stance])
    return np.array(rows, float)


def _held_fields(model) -> np.ndarray:
    """What else the NLP reads of ``model``: mass, centre of mass, body size, torque, margin."""
    return np.array([model.body_mass, *model.com, *model.body_size, model.stall_torque,
                     model.max_knee_load_fraction, model.min_stability_margin], float)


@dataclass(frozen=True)
class Linearised:
    """The legs' fields as affine functions of the refinable keys (module doc).

    Attributes
    ----------
    keys : tuple of str
        The refinable keys, in ``--vary`` order.
    x0 : numpy.ndarray
        Their start values, in the keys' units (mm, deg).
    fields0 : numpy.ndarray, (6, len(FIELDS))
        The start's fields, m and rad.
    slopes : numpy.ndarray, (len(keys), 6, len(FIELDS))
        ∂field/∂key, per unit of the key.
    held : tuple of str
        The varied keys held at their start values.
    """

    keys: tuple[str, ...]
    x0: np.ndarray
    fields0: np.ndarray
    slopes: np.ndarray
    held: tuple[str, ...]

    def fields(self, x) -> list:
        """The fields at ``x`` (floats or CasADi symbols), 6 lists of len(FIELDS)."""
        out = []
        for leg in range(self.fields0.shape[0]):
            row = []
            for f in range(self.fields0.shape[1]):
                value = float(self.fields0[leg, f])
                for k in range(len(self.keys)):
                    if self.slopes[k, leg, f] != 0.0:
                        value = value + float(self.slopes[k, leg, f]) * (x[k] - float(self.x0[k]))
                row.append(value)
            out.append(row)
        return out


def _slope(problem: Problem, values: list, i: int, f0, h0):
    """∂fields/∂(key i) per unit of the key, or None when the key is held (module doc)."""
    vary = problem.varies[i]
    step = STEP_SHARE * (vary.hi - vary.lo)
    try:
        sides = [problem.candidate_model(values[:i] + [values[i] + s] + values[i + 1:]) for s in (step, -step)]
    except HexoptError:
        return None  # a neighbour does not load
    if any(not np.allclose(_held_fields(m), h0, rtol=0.0, atol=AFFINE_TOL) for m in sides):
        return None  # it moves what the NLP holds fixed
    plus, minus = (leg_fields(m) for m in sides)
    if not np.allclose(plus - f0, f0 - minus, rtol=0.0, atol=AFFINE_TOL):
        return None  # not affine
    return (plus - minus) / (2 * step)


def linearise(problem: Problem, values, base=None) -> Linearised:
    """:class:`Linearised` about the candidate ``values`` (one per varied key); ``base``: its
    model, when the caller has it already."""
    values = [float(v) for v in values]
    base = problem.candidate_model(values) if base is None else base
    f0, h0 = leg_fields(base), _held_fields(base)
    slopes = [_slope(problem, values, i, f0, h0) for i in range(len(problem.varies))]
    kept = [i for i, d in enumerate(slopes) if d is not None]
    return Linearised(keys=tuple(problem.varies[i].key for i in kept),
                      x0=np.array([values[i] for i in kept], float), fields0=f0,
                      slopes=np.array([slopes[i] for i in kept]).reshape(len(kept), *f0.shape),
                      held=tuple(problem.varies[i].key for i, d in enumerate(slopes) if d is None))


@dataclass(frozen=True)
class _Links:
    coxa: object
    femur: object
    tibia: object
    tibia_bend: object


class _Leg:
    """A leg as the kinematics read it, its fields floats or symbols (:data:`FIELDS` order)."""

    joint_names = sl.SerialLeg.joint_names

    def __init__(self, fields):
        self.links = _Links(*fields[0:4])
        self.mount_position = tuple(fields[4:7])
        self.mount_yaw = fields[7]
        self._limits = {"coxa": tuple(fields[8:10]), "femur": tuple(fields[10:12]), "tibia": tuple(fields[12:14])}
        self.stance = tuple(fields[14:17])

    def limits(self, joint: str):
        return self._limits[joint]


class _Model:
    """The model as the levelling expressions read it, each leg's fields those of ``legs``;
    everything else (``legs`` too: the support polygon's order by the mounts' bearings) the base's."""

    def __init__(self, base, legs):
        self._base, self._legs = base, dict(zip(base.leg_names, legs))

    def __getattr__(self, name):
        return getattr(self._base, name)

    def leg(self, name: str) -> _Leg:
        return self._legs[name]


def _up_on_slope(t, yaw: float) -> list:
    """Gravity-up in the body frame on a slope t at ``yaw`` about body z
    (:func:`hexopt.robot.tilt.up_on_slope` with a level feet plane), t a symbol."""
    import casadi as ca

    return [math.cos(yaw) * ca.sin(t), -math.sin(yaw) * ca.sin(t), ca.cos(t)]


def _stance_rows(model: _Model, feet, limits, add) -> None:
    """The stance's rows (module doc) through ``add(rows, lo, hi)``."""
    margin = math.radians(limits.min_joint_margin_deg or 0.0) + STANCE_MARGIN_RAD
    for name in model.leg_names:
        leg = model.leg(name)
        for joint, q in zip(leg.joint_names, leg.stance):
            lo, hi = leg.limits(joint)
            add([q - lo, hi - q], margin, math.inf)
    up = [0.0, 0.0, 1.0]
    cols = [sl.SerialLeg.joint_names.index(j) for j in sp.TORQUE_JOINTS]
    for lifted in [None, *range(len(feet))]:
        on = [i for i in range(len(feet)) if i != lifted]
        loads = min_norm_loads_expr([feet[i] for i in on], list(model.com), up, robot_weight(model))
        share = limits.max_stance_fraction if lifted is None else limits.max_lift_fraction
        bound = (1 - TORQUE_MARGIN) * share * model.stall_torque
        for load, i in zip(loads, on):
            leg = model.leg(model.leg_names[i])
            tau = joint_torques_expr(leg, leg.stance, load, up)
            add([tau[c] / bound for c in cols], -1.0, 1.0)
    floor = 1e-3 * (limits.min_ground_clearance_mm or 0.0) + CLEARANCE_MARGIN_M
    add([-model.body_size[2] / 2 - f[2] for f in feet], floor, math.inf)


def _heading_rows(model: _Model, feet, t, yaw: float, q, d, add) -> None:
    """The levelling NLP's constraints, the body level, on a slope ``t`` at ``yaw``."""
    x = [q[i] for i in range(sp.N_Q)] + [d[k] for k in range(3)] + [0.0, 0.0, JOINT_MARGIN_SHARE]
    p = [c for f in feet for c in (f[0], f[1], f[2])] + _up_on_slope(t, yaw)
    p += [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, sum(f[2] for f in feet) / len(feet),
          sp.DEFAULT_MIN_CLEARANCE_M + CLEARANCE_MARGIN_M, 0.0, 0.0]
    from hexopt.levelling.serial_nlp import level_constraints

    g, lbg, ubg = level_constraints(model, x, p)
    for row, lo, hi in zip(g, lbg, ubg):
        add([row], lo, hi)


def build_nlp(problem: Problem, base, lin: Linearised):
    """(solver, n headings, bounds of the constraints (lbg, ubg)) of the module doc's NLP around
    ``base`` (the start's model); decision (x, t, q_0, d_0, q_1, d_1, ...)."""
    import casadi as ca

    x, t = ca.SX.sym("x", len(lin.keys)), ca.SX.sym("t")
    model = _Model(base, [_Leg(f) for f in lin.fields([x[k] for k in range(len(lin.keys))])])
    feet = [sl.foot_position(model.leg(n), model.leg(n).stance) for n in model.leg_names]
    g, lbg, ubg = [], [], []

    def add(rows, lo, hi):
        g.extend(rows)
        lbg.extend([lo] * len(rows))
        ubg.extend([hi] * len(rows))

    _stance_rows(model, feet, problem.limits, add)
    decision = [x, t]
    for j, yaw in enumerate(problem.yaws()):
        q, d = ca.SX.sym(f"q{j}", sp.N_Q), ca.SX.sym(f"d{j}", 3)
        _heading_rows(model, feet, t, float(yaw), q, d, add)
        decision += [q, d]
    nlp = {"x": ca.vertcat(*decision), "f": -t, "g": ca.vertcat(*g)}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 500, "ipopt.tol": 1e-9}
    return ca.nlpsol("serial_design", "ipopt", nlp, opts), len(problem.yaws()), (np.array(lbg), np.array(ubg))


def _start(problem: Problem, base, lin: Linearised, start: dict) -> np.ndarray:
    """The NLP's starting point: the candidate, its envelope minimum, and each heading's pose
    the levelling NLP levels there (IPOPT)."""
    from hexopt.levelling.serial_envelope import stance_up
    from hexopt.levelling.serial_nlp import solve_serial

    t0 = max(math.radians(start["envelope_min_deg"]) - math.radians(0.01), 0.0)
    parts = [lin.x0, [t0]]
    for yaw in problem.yaws():
        r = solve_serial(base, *stance_up(base, t0, float(yaw)), method="ipopt")
        parts += [r.joints.ravel(), r.body_position]
    return np.concatenate(parts)


def refine(problem: Problem, start: dict) -> dict:
    """Refine the candidate ``start`` (a scored, valid row); the refined design's row as
    :func:`hexopt.design.evaluate.evaluate` scores it, with ``start`` (its index),
    ``predicted_min_deg`` (the NLP's own figure), ``status`` and ``refined_keys``."""
    values = [start["params"][v.key] for v in problem.varies]
    base = problem.candidate_model(values)
    lin = linearise(problem, values, base)
    if not lin.keys:
        return {**start, "start": start["index"], "predicted_min_deg": start["envelope_min_deg"],
                "status": "nothing to refine", "refined_keys": []}
    solver, n_yaw, (lbg, ubg) = build_nlp(problem, base, lin)
    x0 = _start(problem, base, lin, start)
    n_k = len(lin.keys)
    bounds = {v.key: (v.lo, v.hi) for v in problem.varies}
    free = np.tile(np.concatenate([np.full(sp.N_Q, np.inf), np.full(3, POSITION_BOUND)]), n_yaw)
    lbx = np.concatenate([[bounds[k][0] for k in lin.keys], [0.0], -free])
    ubx = np.concatenate([[bounds[k][1] for k in lin.keys], [MAX_SLOPE], free])
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    z = np.asarray(sol["x"]).ravel()
    # IPOPT may relax a bound by ~1e-8 of its value: the design is kept inside its --vary range
    refined = dict(zip(lin.keys, np.clip(z[:n_k], lbx[:n_k], ubx[:n_k])))
    new_values = [float(refined.get(v.key, start["params"][v.key])) for v in problem.varies]
    row = evaluate(problem, -1, new_values)
    row.update(start=start["index"], predicted_min_deg=math.degrees(float(z[n_k])),
               status=solver.stats()["return_status"], refined_keys=list(lin.keys))
    return row


def refine_best(problem: Problem, result, k: int) -> list[dict]:
    """:func:`refine` the ``k`` valid candidates with the best feet-fixed envelope."""
    return [refine(problem, r) for r in best_valid(result, k)]
