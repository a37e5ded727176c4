r"""Refining a design by one NLP in CasADi: the design's keys and every heading's envelope edge
as variables, the smallest edge maximised (docs/design-exploration.md "Refinement").

The fixed-hip envelope in closed form (:mod:`hexopt.levelling.fast_envelope`): at heading ψ_j
a slope of inclination α_j is levelable exactly when one plane normal to the slope's
gravity-up n_j = n(α_j, ψ_j) lies on or above every leg's fully extended tip and on or below
every fully retracted tip. With the plane's offset c_j a variable too, that is smooth in the
design x and in α_j::

    maximise    t
    over        x (the varied keys, within their --vary ranges), α_j, c_j, t
    subject to  n_j · p_i^ext(x) ≤ c_j ≤ n_j · p_i^ret(x)      every leg i, heading j
                α_j ≥ t                                          every heading j
                at nine knee angles across the range, the transmission angle at least the
                limit's from a dead point and every arm angle inside (90° + 20°, 270° − 20°)
                (the fast envelope's monotonicity); at nine across the range widened by the
                assembly reach (the twin's servos turn past the limits), what the loader
                checks there: the four-bar assembles on one branch, 20° from a dead point;
                the stance knee's torque standing on six feet, and with each leg lifted (the
                minimum-norm loads of :mod:`hexopt.robot.statics`), within the limits;
                the poses levelled on the rated slope t at every 30° of heading (each leg's
                knee a variable, its tip on the plane through the downhill tip at full
                extension, within its limits) with their knee torques within the limit;
                the body's clearance above the feet at stance.

Idealisations, each checked afterwards by scoring the refined design the ordinary way
(:func:`hexopt.design.evaluate.evaluate`, whose verdict is the one reported): the stance's
feet plane is level (a design symmetric left to right and front to back, as the varied keys
keep it); the lift loads are the unilateral statics' only while every foot pushes (true for
a centre of mass inside the five feet); the downhill leg of each rated-slope pose is the
starting design's; one assembly branch is kept by holding the crank ``min_crank_deg`` + 0.5° off
the line A-C at the sampled knees; the stability margin and
the leg gap are not in the NLP. The refinement varies the linkage's lengths (AB, BC, DC with its bend, EG = FD, GH), E,
the foot's lean, the knee limits and the stance knee; any other varied key is held at the
starting candidate's value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.design.evaluate import Problem, evaluate
from hexopt.robot import kinematics as kin
from hexopt.robot import linkage as lk
from hexopt.robot.statics import G

#: The keys the NLP can vary, with their scale to SI (mm → m, deg → rad).
REFINABLE = {"linkage.AB_mm": 1e-3, "linkage.BC_mm": 1e-3, "linkage.DC_mm": 1e-3, "linkage.EG_mm": 1e-3,
             "linkage.GH_mm": 1e-3, "linkage.E_mm[0]": 1e-3, "linkage.E_mm[1]": 1e-3,
             "linkage.foot_angle_deg": math.pi / 180, "legs.knee_limits_deg[0]": math.pi / 180,
             "legs.knee_limits_deg[1]": math.pi / 180, "stance.knee_deg": math.pi / 180}
#: The loader's least transmission angle from a dead point (past the limits too), with 1° kept.
LOADER_TRANSMISSION = math.radians(21.0)
#: What the NLP keeps above the crank's limit (``min_crank_deg``), deg.
CRANK_MARGIN_DEG = 0.5
#: The arm angle's least distance from 90° and 270° (the fast envelope's monotone range).
ARM_MARGIN = math.radians(20.0)
#: Knee angles sampled across the range for the linkage's constraints.
KNEE_SAMPLES = 9
#: What the NLP keeps inside each limit, so that its optimum (on the limits it binds) passes
#: the ordinary scoring, which samples the knee range finer and rounds nothing: degrees of
#: transmission angle, a relative share of the torque limits, mm of clearance.
TRANSMISSION_MARGIN_DEG = 0.5
TORQUE_MARGIN = 2e-3
CLEARANCE_MARGIN_MM = 0.1
#: How far the NLP path's envelope may differ from the fast one at a heading, deg (the NLP
#: path bisects to 0.005°).
NLP_AGREEMENT_DEG = 0.01


@dataclass
class SymbolicLinkage:
    """A :class:`~hexopt.robot.linkage.Linkage` whose lengths may be CasADi expressions (the
    rocker's bend is fixed by the ties, so it stays a float)."""

    AB: object
    BC: object
    DC: object
    IC: object
    ID: object
    FD: object
    EG: object
    GH: object
    D: tuple
    E: tuple
    foot_angle: object
    hip_offset: tuple
    rocker_branch: float
    crank_branch: float
    bend: float

    @property
    def tip_circle_centre(self):
        import casadi as ca

        return (self.E[0] - self.GH * ca.sin(self.foot_angle), self.E[1] - self.GH * ca.cos(self.foot_angle))


def _symbolic_design(model, keys, x):
    """(linkage, knee limits (lo, hi), stance knee) with the refinable keys replaced by the
    symbols ``x`` (in SI units); the rest as ``model`` has them."""
    import casadi as ca

    base = model.linkage
    v = {k: x[i] for i, k in enumerate(keys)}
    get = lambda key, value: v.get(key, value)  # noqa: E731
    dc = get("linkage.DC_mm", base.DC)
    eg = get("linkage.EG_mm", base.EG)
    e = (get("linkage.E_mm[0]", base.E[0]), get("linkage.E_mm[1]", base.E[1]))
    lean = get("linkage.foot_angle_deg", base.foot_angle)
    de = math.dist(base.D, base.E)
    d = (e[0] + de * ca.sin(lean), e[1] + de * ca.cos(lean)) if ({"linkage.E_mm[0]", "linkage.E_mm[1]",
                                                                   "linkage.foot_angle_deg"} & set(v)) else base.D
    link = SymbolicLinkage(AB=get("linkage.AB_mm", base.AB), BC=get("linkage.BC_mm", base.BC), DC=dc,
                           IC=dc * math.sin(base.bend), ID=dc * math.cos(base.bend), FD=eg, EG=eg,
                           GH=get("linkage.GH_mm", base.GH), D=d, E=e, foot_angle=lean, hip_offset=base.hip_offset,
                           rocker_branch=base.rocker_branch, crank_branch=base.crank_branch, bend=base.bend)
    lo, hi = model.legs[0].knee_limits
    limits = (get("legs.knee_limits_deg[0]", lo), get("legs.knee_limits_deg[1]", hi))
    return link, limits, get("stance.knee_deg", model.legs[0].stance_knee)


def target_normal(inclination, yaw):
    """The feet plane's normal, body frame, that puts the body level on a slope (a level
    stance's feet plane turned by the smallest rotation taking the gravity-up
    :func:`hexopt.robot.tilt.up_on_slope` onto z: the fast envelope's target); floats or
    CasADi symbols."""
    import casadi as ca

    return ca.vertcat(-ca.cos(yaw) * ca.sin(inclination), ca.sin(yaw) * ca.sin(inclination), ca.cos(inclination))


def _four_bar(link, q):
    """(assembly's acos argument, cos of the transmission angle, cos of the crank's angle to
    A-C, cos of the arm angle β) at knee ``q``: the linkage's figures the constraints bound."""
    import casadi as ca

    vb, wb = link.AB * ca.cos(q), link.AB * ca.sin(q)
    p2 = (vb - link.D[0]) ** 2 + (wb - link.D[1]) ** 2
    cos_arg = (link.DC ** 2 + p2 - link.BC ** 2) / (2 * link.DC * ca.sqrt(p2))
    psi = lk.rocker_angle(link, q)
    cv, cw = link.D[0] + link.DC * ca.cos(psi), link.D[1] + link.DC * ca.sin(psi)
    cos_mu = -((vb - cv) * ca.cos(psi) + (wb - cw) * ca.sin(psi)) / link.BC
    ac2 = cv ** 2 + cw ** 2
    cos_gamma = (link.BC ** 2 - link.AB ** 2 - ac2) / (-2 * link.AB * ca.sqrt(ac2))
    return cos_arg, cos_mu, cos_gamma, ca.cos(psi - link.bend)


def _linkage_constraints(link, limits, min_transmission: float, reach_deg: float, min_crank: float) -> list:
    """g ≤ 0 rows at knee angles sampled across the knee range — the transmission angle at
    least ``min_transmission`` (rad) from a dead point, the arm inside its monotone range —
    and across the range widened by ``reach_deg`` at both ends, what the loader checks there
    (:func:`hexopt.robot.model.check_widened_knee_range`): the four-bar assembles (away from
    flat), on one branch (the crank off the line A-C, eq. 14's γ), the transmission angle 20°
    from a dead point, the arm outboard."""
    rows = []
    reach = math.radians(reach_deg)
    for f in np.linspace(0.0, 1.0, KNEE_SAMPLES):
        _, cos_mu, _, cos_beta = _four_bar(link, limits[0] + f * (limits[1] - limits[0]))
        rows += [cos_mu ** 2 - math.cos(min_transmission) ** 2, cos_beta + math.sin(ARM_MARGIN)]
        q = limits[0] - reach + f * (limits[1] - limits[0] + 2 * reach)
        cos_arg, cos_mu, cos_gamma, cos_beta = _four_bar(link, q)
        rows += [cos_arg ** 2 - 0.98 ** 2, cos_gamma ** 2 - math.cos(min_crank) ** 2,
                 cos_mu ** 2 - math.cos(LOADER_TRANSMISSION) ** 2, cos_beta + math.sin(math.radians(2.0))]
    return rows


def _loads(feet_xy, com_xy, weight):
    """The minimum-norm foot loads (:func:`hexopt.robot.statics.vertical_loads` while all push)."""
    import casadi as ca

    a = ca.vertcat(*[ca.horzcat(1, p[0] - com_xy[0], p[1] - com_xy[1]) for p in feet_xy]).T
    return a.T @ ca.solve(a @ a.T, ca.DM([weight, 0.0, 0.0]))


def _torque_constraints(model, link, stance_knee, limits_obj) -> list:
    """g ≤ 0 rows: the most loaded knee's share of stall standing and with each leg lifted,
    and the body's clearance above the feet."""
    import casadi as ca

    knee = ca.SX.sym("q")
    rows, feet, levers = [], [], []
    hips = model.stance()[1]
    for leg, hip in zip(model.legs, hips):
        tip = kin.foot_position_expr(link, leg.side, leg.hip_position, knee, float(hip))
        p, dp = (ca.substitute(e, knee, stance_knee) for e in (tip, ca.jacobian(tip[2], knee)))
        feet.append(p)
        levers.append(ca.fabs(dp))
    weight = model.body_mass * G
    com = model.com
    stall = model.stall_torque
    for lifted in [None, *range(len(feet))]:
        on = [i for i in range(len(feet)) if i != lifted]
        loads = _loads([feet[i] for i in on], com, weight)
        bound = (1 - TORQUE_MARGIN) * (limits_obj.max_stance_fraction if lifted is None else limits_obj.max_lift_fraction)
        rows += [loads[k] * levers[i] / stall - bound for k, i in enumerate(on)]
    clearance = 1e-3 * (limits_obj.min_ground_clearance_mm + CLEARANCE_MARGIN_MM)
    rows += [clearance + model.body_size[2] / 2 + p[2] for p in feet]
    return rows


def _slope_constraints(model, link, limits, ext, t, yaws, pick, downhill, limits_obj):
    """(inequality rows, equality rows, knee variables): at the headings ``pick``, the pose
    levelled on the rated slope t (the plane through the downhill leg's tip at full
    extension, the downhill legs as at the start), each leg's knee on it within its limits,
    and the knee torques (six feet, the body level) within ``max_slope_fraction`` of stall."""
    import casadi as ca

    hips = model.stance()[1]
    q = ca.SX.sym("q_slope", len(model.legs), len(pick))
    g, h = [], []
    bound = (1 - TORQUE_MARGIN) * limits_obj.max_slope_fraction
    for col, (j, d) in enumerate(zip(pick, downhill)):
        n = target_normal(t, float(yaws[j]))
        leg_d = model.legs[d]
        c = ca.dot(n, kin.foot_position_expr(link, leg_d.side, leg_d.hip_position, ext, float(hips[d])))
        feet, levers = [], []
        for i, (leg, hip) in enumerate(zip(model.legs, hips)):
            tip = kin.foot_position_expr(link, leg.side, leg.hip_position, q[i, col], float(hip))
            h.append(ca.dot(n, tip) - c)
            g += [limits[0] - q[i, col], q[i, col] - limits[1]]
            feet.append(tip)
            levers.append(ca.fabs(ca.jacobian(tip[2], q[i, col])))
        loads = _loads(feet, model.com, model.body_mass * G)
        g += [loads[i] * levers[i] / model.stall_torque - bound for i in range(len(feet))]
    return g, h, q


def build_nlp(problem: Problem, model, keys: list[str], downhill):
    """The refinement NLP of the module doc around ``model``: (solver, n headings, the rated-slope
    headings) with the decision vector (x in the keys' own units, α, c, t, the rated-slope poses' knees)
    and its constraints g ≤ 0 then h = 0."""
    import casadi as ca

    from hexopt.design.score import rated_headings

    x = ca.SX.sym("x", len(keys))
    link, limits, stance_knee = _symbolic_design(model, keys, [x[i] * REFINABLE[k] for i, k in enumerate(keys)])
    lo_is_ext = kin.full_extension_knee(model, model.leg_names[0]) == model.legs[0].knee_limits[0]
    ext, ret = (limits[0], limits[1]) if lo_is_ext else (limits[1], limits[0])
    yaws = problem.yaws()
    alpha, c, t = ca.SX.sym("alpha", len(yaws)), ca.SX.sym("c", len(yaws)), ca.SX.sym("t")
    hips = model.stance()[1]
    tips = [(kin.foot_position_expr(link, leg.side, leg.hip_position, ext, float(h)),
             kin.foot_position_expr(link, leg.side, leg.hip_position, ret, float(h))) for leg, h in zip(model.legs, hips)]
    g = []
    for j, yaw in enumerate(yaws):
        n = target_normal(alpha[j], float(yaw))
        for p_ext, p_ret in tips:
            g += [ca.dot(n, p_ext) - c[j], c[j] - ca.dot(n, p_ret)]
        g.append(t - alpha[j])
    g += _linkage_constraints(link, limits, math.radians(problem.limits.min_transmission_deg + TRANSMISSION_MARGIN_DEG),
                              problem.limits.min_assembly_reach_deg + 0.5,
                              math.radians(problem.limits.min_crank_deg + CRANK_MARGIN_DEG))
    g += _torque_constraints(model, link, stance_knee, problem.limits)
    pick = rated_headings(len(yaws))
    g_slope, h, q = _slope_constraints(model, link, limits, ext, t, yaws, pick, downhill, problem.limits)
    g += g_slope
    z = ca.vertcat(x, alpha, c, t, ca.vec(q))
    nlp = {"x": z, "f": -t, "g": ca.vertcat(*g, *h)}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 500, "ipopt.tol": 1e-9}
    return ca.nlpsol("design", "ipopt", nlp, opts), len(yaws), pick, (len(g), len(h))


def _start(problem: Problem, model, start: dict, keys) -> tuple[np.ndarray, list[int]]:
    """The NLP's starting point — the candidate, its envelope per heading, each heading's
    plane through the downhill tip at full extension, its poses on the rated slope's knees —
    and those poses' downhill legs."""
    from hexopt.design.evaluate import envelope_of
    from hexopt.design.score import slope_poses
    from hexopt.levelling.fast_envelope import EnvelopeGeometry

    yaws = problem.yaws()
    knees, hips = model.stance()
    geo = EnvelopeGeometry.of(model, knees, hips)  # the envelope's and the rated slope's poses
    env = envelope_of(model, yaws, geo)
    p_ext = kin.feet(model, kin.full_extension_knees(model), hips)
    normals = np.array([np.asarray(target_normal(a, y)).ravel() for a, y in zip(env.max_inclination, yaws)])
    c0 = np.max(normals @ p_ext.T, axis=1)
    poses = slope_poses(model, env, geometry=geo)
    q0 = np.array([k for k, _, _ in poses]).T  # (legs, headings), column-major like ca.vec
    x0 = np.concatenate([[start["params"][k] for k in keys], env.max_inclination, c0,
                         [env.max_inclination.min()], q0.ravel(order="F")])
    return x0, [d for _, _, d in poses]


def refine(problem: Problem, start: dict) -> dict:
    """Refine the candidate ``start`` (a scored, valid row); the refined design's row as
    :func:`hexopt.design.evaluate.evaluate` scores it, with ``start`` (its index),
    ``predicted_min_deg`` (the NLP's own figure), ``status`` and ``refined_keys``."""
    values = [start["params"][v.key] for v in problem.varies]
    model = problem.candidate_model(values)
    keys = [v.key for v in problem.varies if v.key in REFINABLE]
    if not keys:
        return {**start, "start": start["index"], "predicted_min_deg": start["envelope_min_deg"],
                "status": "nothing to refine", "refined_keys": []}
    x0, downhill = _start(problem, model, start, keys)
    solver, n_yaw, pick, (n_g, n_h) = build_nlp(problem, model, keys, downhill)
    n_q = len(x0) - len(keys) - 2 * n_yaw - 1
    bounds = {v.key: (v.lo, v.hi) for v in problem.varies}
    lbx = np.concatenate([[bounds[k][0] for k in keys], np.zeros(n_yaw), np.full(n_yaw + 1 + n_q, -np.inf)])
    ubx = np.concatenate([[bounds[k][1] for k in keys], np.full(n_yaw, 0.6), np.full(n_yaw + 1 + n_q, np.inf)])
    lbg = np.concatenate([np.full(n_g, -np.inf), np.zeros(n_h)])
    ubg = np.zeros(n_g + n_h)
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    z = np.asarray(sol["x"]).ravel()
    refined = dict(zip(keys, z[:len(keys)]))
    new_values = [float(refined.get(v.key, start["params"][v.key])) for v in problem.varies]
    row = evaluate(problem, -1, new_values)
    row.update(start=start["index"], predicted_min_deg=math.degrees(float(z[len(keys) + 2 * n_yaw])),
               status=solver.stats()["return_status"], refined_keys=keys)
    if "envelope_min_deg" in row:
        verify_by_nlp(problem, row, new_values)
    return row


def verify_by_nlp(problem: Problem, row: dict, values) -> None:
    """Score the refined design's envelope once more by the NLP path
    (:func:`hexopt.levelling.envelope.envelope`, bisection with the levelling NLP: seconds),
    into ``envelope_nlp_min_deg``; a design whose two envelopes differ by more than
    :data:`NLP_AGREEMENT_DEG` at a heading is not valid (the fast envelope's premises fail
    there)."""
    from hexopt.levelling.envelope import envelope

    nlp = np.degrees(envelope(problem.candidate_model(values), problem.yaws()).max_inclination)
    row["envelope_nlp_min_deg"] = float(np.min(nlp))
    worst = float(np.max(np.abs(nlp - np.asarray(row["envelope_deg"]))))
    if worst > NLP_AGREEMENT_DEG:
        row["reasons"].append(f"the NLP envelope differs from the fast one by {worst:.3f} deg")
        row["valid"] = False


def best_valid(result, k: int) -> list[dict]:
    """The ``k`` valid rows of ``result`` with the best envelope minimum, best first (what
    ``--optimise K`` refines, on either leg kind)."""
    return sorted((r for r in result.rows if r.get("valid")), key=lambda r: -r["envelope_min_deg"])[:k]


def refine_best(problem: Problem, result, k: int) -> list[dict]:
    """:func:`refine` the ``k`` valid candidates with the best fixed-hip envelope."""
    return [refine(problem, r) for r in best_valid(result, k)]
