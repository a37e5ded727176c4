r"""The 3-DOF envelope with the feet repositioned: for each heading on a plain slope, the
steepest inclination at which some placement of the six feet on the ground lets the body
stand level within every constraint of the levelling NLP (docs/levelling.md, "The 3-DOF
envelope"; docs/design.md §5.1).

A 3-DOF leg can put its foot anywhere in a volume, so "repositioning" is choosing where each
foot stands on the slope — the robot steps there before levelling — and then levelling with
the feet fixed there (:mod:`hexopt.levelling.serial_nlp`). With the body level at the end,
the two steps are one feasibility problem in the **levelled body frame** L (z up, x forward;
m, rad)::

    maximise    s  (− ε Σ ((q − mid) / range)²)
    over        q (18), d, s
    subject to  n(θ, yaw) · foot_i(q_i) = d                 6   every foot on the slope's plane
                (q − lo) / range ≥ s ≥ 0                    36   the joint limits, with margin s
                F_i ≥ 0                                      6   loads the rule can give
                |τ_femur|, |τ_tibia| ≤ fraction · stall     12   statics, J(q)ᵀ f
                d_k ≥ min_stability_margin                   6   the support polygon
                h_c ≥ min_clearance                          4   the body's underside
                |foot_a − foot_b|² ≥ spacing²                6   neighbouring feet apart

``n(θ, yaw)`` is :func:`hexopt.levelling.reposition.slope_normal_levelled` (the 2-DOF "hips
free" NLP's normal, the same heading convention as :func:`hexopt.robot.tilt.up_on_slope`),
``d`` the plane's offset (how high the body stands over the ground: free). The loads,
torques, support-polygon distances and clearances are :mod:`hexopt.levelling.serial_problem`'s
expressions with the feet at foot_i(q_i) in L, the body at the origin of L and level (t = 0,
w = 0, gravity-up z): one code path, floats for the result and the checks, CasADi symbols
for the NLP. The feet-stay rows of the levelling NLP vanish (the feet are where the joints
put them). The slope is **levelable** when IPOPT finds a point within every constraint
(violation ≤ :data:`~hexopt.levelling.serial_nlp.ACCEPT_VIOLATION`); the margin s makes the
answer the placement with the most joint travel left, a well-posed point at every feasible
slope. Per heading the edge is found as :mod:`hexopt.levelling.serial_envelope` finds it, by
bisection, after a march up from a known-levelable slope in 1° steps (:func:`reposition_row`:
an infeasible solve far beyond the edge costs ten feasible ones near it), each solve
warm-started from the last levelled placement.

Neighbouring feet are those consecutive in :func:`~hexopt.levelling.serial_problem.support_cycle`
(the front and rear pairs included); the coxa limits already keep the legs' directions apart
(the model file), the spacing keeps the feet themselves apart where a leg reaches out and its
neighbour folds in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterable, TextIO

import numpy as np

from hexopt.levelling import serial_problem as sp
from hexopt.levelling.envelope import Envelope
from hexopt.levelling.reposition import slope_normal_levelled
from hexopt.levelling.serial_envelope import MAX_INCLINATION, RESOLUTION
from hexopt.levelling.serial_nlp import ACCEPT_VIOLATION, IPOPT_OPTIONS, ca
from hexopt.robot import serial_leg as sl
from hexopt.robot.serial_statics import dot3

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: [assumed] Least distance between neighbouring feet, m: an MG996R tibia's tip is about
#: 25 mm across where it meets the ground, twice that.
DEFAULT_FOOT_SPACING = 0.050
#: Decision x = (q (18), d, s); parameters p = (inclination, yaw, min clearance, spacing).
RX_Q, RX_D, RX_S, N_RX = slice(0, 18), 18, 19, 20
RP_INCL, RP_YAW, RP_CLEARANCE, RP_SPACING, N_RP = 0, 1, 2, 3, 4
#: The plane offset's bound, m (the feet are well within 0.5 m of the body).
_D_BOUND = 0.5
#: IPOPT as the levelling NLP runs it, fewer iterations: a slope beyond the edge ends in
#: Infeasible_Problem_Detected within ~50, and the bisection's one far beyond it (44 deg) would
#: otherwise spend 300 twice.
REPOSITION_IPOPT = {**IPOPT_OPTIONS, "ipopt.max_iter": 150}
#: A constraint whose slack (normalised as its row) is below this at the edge is reported
#: as binding.
BIND_TOL = 1e-3


def neighbour_pairs(model: "Model") -> list[tuple[int, int]]:
    """Consecutive legs around the body (:func:`~hexopt.levelling.serial_problem.support_cycle`),
    every pair once: the feet the spacing keeps apart."""
    order = sp.support_cycle(model)
    return [(order[k], order[(k + 1) % len(order)]) for k in range(len(order))]


def standing_pose(model: "Model", x, prm) -> tuple["sp.Pose", list, list]:
    """The level body standing on the feet of decision ``x`` (floats or symbols), as
    :func:`hexopt.levelling.serial_problem.pose_expr` sees it: its (Pose, p, normal), p the
    levelling problem's parameter vector with the feet at foot_i(q_i) and the ground's plane
    the slope's at offset d, frame L."""
    q = [x[i] for i in range(RX_Q.start, RX_Q.stop)]
    feet = [sl.foot_position(model.leg(n), q[3 * i:3 * i + 3]) for i, n in enumerate(model.leg_names)]
    normal = list(slope_normal_levelled(prm[RP_INCL], prm[RP_YAW]))
    p = [f[k] for f in feet for k in range(3)] + [0.0, 0.0, 1.0] * 2 + normal + [x[RX_D], prm[RP_CLEARANCE], 0.0, 0.0]
    full = q + [0.0] * 5 + [x[RX_S]]
    return sp.pose_expr(model, full, p), p, normal


def constraint_blocks(model: "Model", x, prm) -> list[tuple[str, list, float, float]]:
    """(name, rows, lower, upper) of the module doc's constraints, in its order, each row
    scaled to O(1) (loads by the even share, torques by the limit, spacings by the spacing²)."""
    pose, p, normal = standing_pose(model, x, prm)
    loads = sp.loads_expr(model, pose)
    torques = sp.torques_expr(model, pose, loads)
    limit = sp.torque_limit(model)
    share = sp.robot_weight(model) / sp.N_LEGS
    cols = [model.joint_names.index(j) for j in sp.TORQUE_JOINTS]
    gap = []
    for a, b in neighbour_pairs(model):
        diff = [pose.feet[a][k] - pose.feet[b][k] for k in range(3)]
        gap.append(dot3(diff, diff) / prm[RP_SPACING] ** 2)
    return [
        ("plane", [dot3(normal, f) - x[RX_D] for f in pose.feet], 0.0, 0.0),
        ("margin", [m - x[RX_S] for m in sp.margins_expr(model, pose)], 0.0, math.inf),
        ("load", [f / share for f in loads], 0.0, math.inf),
        ("torque", [tau[j] / limit for tau in torques for j in cols], -1.0, 1.0),
        ("stability", list(sp.stability_expr(model, pose)), model.min_stability_margin, math.inf),
        ("clearance", [h - p[sp.P_CLEARANCE] for h in sp.clearance_expr(model, pose, p)], 0.0, math.inf),
        ("spacing", gap, 1.0, math.inf),
    ]


@dataclass(frozen=True)
class SerialRepositionNlp:
    """The NLP of the module doc in CasADi symbols, with its bounds and an IPOPT solver."""

    solver: "ca.Function"
    g: "ca.Function"
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray


def build_nlp(model: "Model") -> SerialRepositionNlp:
    """Build the repositioning NLP of ``model`` (pure: a few hundred ms; cached by
    :func:`nlp_for`)."""
    x = ca.SX.sym("x", N_RX)
    p = ca.SX.sym("p", N_RP)
    xs, ps = [x[i] for i in range(N_RX)], [p[i] for i in range(N_RP)]
    pose, _, _ = standing_pose(model, xs, ps)
    blocks = constraint_blocks(model, xs, ps)
    g = ca.vertcat(*[r for _, rows, _, _ in blocks for r in rows])
    lbg = np.concatenate([[lo] * len(rows) for _, rows, lo, _ in blocks])
    ubg = np.concatenate([[hi] * len(rows) for _, rows, _, hi in blocks])
    f = -x[RX_S] + sp.REGULARISER * sp.regulariser_expr(model, pose)
    lo = [model.leg(n).limits(j)[0] for n in model.leg_names for j in model.joint_names]
    hi = [model.leg(n).limits(j)[1] for n in model.leg_names for j in model.joint_names]
    solver = ca.nlpsol("serial_reposition", "ipopt", {"x": x, "p": p, "f": f, "g": g}, REPOSITION_IPOPT)
    return SerialRepositionNlp(solver=solver, g=ca.Function("serial_reposition_g", [x, p], [g]),
                               lbg=lbg, ubg=ubg, lbx=np.array(lo + [-_D_BOUND, 0.0]),
                               ubx=np.array(hi + [_D_BOUND, 0.5]))


_CACHE: dict[str, SerialRepositionNlp] = {}


def nlp_for(model: "Model") -> SerialRepositionNlp:
    """:func:`build_nlp` of ``model``, built once per model (by its sha256)."""
    if model.sha256 not in _CACHE:
        _CACHE[model.sha256] = build_nlp(model)
    return _CACHE[model.sha256]


@dataclass(frozen=True)
class RepositionedStance:
    """Where the feet stand to level at (inclination, yaw), and the level body's figures.
    Frame L: the levelled body frame (z up), m, rad, N, N·m; legs in ``model.leg_names`` order.

    Attributes
    ----------
    levelled : bool
        IPOPT found a point within every constraint (the slope is levelable).
    joints : numpy.ndarray, (6, 3)
        (coxa, femur, tibia) per leg, rad.
    feet : numpy.ndarray, (6, 3)
        The feet in L, m: where the robot steps to.
    ground_normal : numpy.ndarray, (3,)
        The slope's unit normal in L; ``ground_offset`` its plane's offset n · p, m.
    min_margin : float
        The smallest normalised joint-limit margin.
    loads, torques, stability_margin, clearance, min_spacing
        N per foot; N·m per joint; m; m; the closest neighbouring feet, m.
    status : str
        IPOPT's return status.
    """

    inclination: float
    yaw: float
    levelled: bool
    joints: np.ndarray
    feet: np.ndarray
    ground_normal: np.ndarray
    ground_offset: float
    min_margin: float
    loads: np.ndarray
    torques: np.ndarray
    stability_margin: float
    clearance: float
    min_spacing: float
    status: str
    x: np.ndarray


def params(inclination: float, yaw: float, *, min_clearance: float = sp.DEFAULT_MIN_CLEARANCE_M,
           spacing: float = DEFAULT_FOOT_SPACING) -> np.ndarray:
    """The NLP's parameter vector."""
    return np.array([inclination, yaw, min_clearance, spacing], dtype=float)


def stance_start(model: "Model", prm) -> np.ndarray:
    """The decision vector of the model's ``[stance]``, d its feet's mean offset on the slope."""
    q = sl.stance_joints(model).ravel()
    x = np.concatenate([q, [0.0, 0.0]])
    pose, _, normal = standing_pose(model, list(x), list(prm))
    x[RX_D] = float(np.mean([dot3(normal, f) for f in pose.feet]))
    return x


def stance_of(model: "Model", x, prm, status: str, levelled: bool) -> RepositionedStance:
    """The figures of decision ``x`` (floats), from the NLP's own expressions."""
    x, prm = [float(v) for v in x], [float(v) for v in prm]
    pose, p, normal = standing_pose(model, x, prm)
    loads = sp.loads_expr(model, pose)
    feet = np.array(pose.feet, dtype=float)
    return RepositionedStance(
        inclination=prm[RP_INCL], yaw=prm[RP_YAW], levelled=levelled,
        joints=np.array(x[RX_Q.start:RX_Q.stop]).reshape(sp.N_LEGS, 3), feet=feet,
        ground_normal=np.array(normal, dtype=float), ground_offset=x[RX_D],
        min_margin=float(min(sp.margins_expr(model, pose))), loads=np.array(loads, dtype=float),
        torques=np.array(sp.torques_expr(model, pose, loads), dtype=float),
        stability_margin=float(min(sp.stability_expr(model, pose))),
        clearance=float(min(sp.clearance_expr(model, pose, p))),
        min_spacing=float(min(np.linalg.norm(feet[a] - feet[b]) for a, b in neighbour_pairs(model))),
        status=status, x=np.array(x))


def _violation(nlp: SerialRepositionNlp, x: np.ndarray, prm: np.ndarray) -> float:
    g = np.array(nlp.g(x, prm)).ravel()
    return float(max(np.max(nlp.lbx - x), np.max(x - nlp.ubx), np.max(nlp.lbg - g),
                     np.max(g - nlp.ubg), 0.0))


def solve_stance(model: "Model", inclination: float, yaw: float, x0=None, *,
                 min_clearance: float = sp.DEFAULT_MIN_CLEARANCE_M,
                 spacing: float = DEFAULT_FOOT_SPACING) -> RepositionedStance:
    """Where to put the feet to stand level on a slope of ``inclination`` at heading ``yaw``
    (rad, from uphill, CCW from above): the module doc's NLP from ``x0`` (a decision vector,
    default the stance), then from the stance when ``x0`` was given and IPOPT ended without a
    verdict (not at a point within the constraints, nor Infeasible_Problem_Detected).

    Returns
    -------
    RepositionedStance
        ``levelled`` False: no placement found (the figures are IPOPT's last point).
    """
    nlp = nlp_for(model)
    prm = params(inclination, yaw, min_clearance=min_clearance, spacing=spacing)
    starts = [stance_start(model, prm)] if x0 is None else [np.asarray(x0, float), stance_start(model, prm)]
    for start in starts:
        sol = nlp.solver(x0=np.clip(start, nlp.lbx, nlp.ubx), p=prm, lbx=nlp.lbx, ubx=nlp.ubx,
                         lbg=nlp.lbg, ubg=nlp.ubg)
        stats = nlp.solver.stats()
        x = np.array(sol["x"]).ravel()
        ok = bool(stats.get("success", False)) and _violation(nlp, x, prm) <= ACCEPT_VIOLATION
        if ok or stats.get("return_status") == "Infeasible_Problem_Detected":
            break
    return stance_of(model, x, prm, str(stats.get("return_status", "?")), ok)


def binding(model: "Model", st: RepositionedStance, spacing: float = DEFAULT_FOOT_SPACING,
            min_clearance: float = sp.DEFAULT_MIN_CLEARANCE_M) -> str:
    """What is at its bound in the placement ``st`` at the edge ("; "-joined): the joints at a
    limit (the margin s within :data:`BIND_TOL` of 0), then torque, stability margin, body
    clearance and foot spacing within it; the nearest of them when none is."""
    slack = {}
    for name, qs in zip(model.leg_names, st.joints):
        for joint, q in zip(model.joint_names, qs):
            lo, hi = model.leg(name).limits(joint)
            m = min(q - lo, hi - q) / (hi - lo)
            end = "lower" if q - lo < hi - q else "upper"
            slack[f"{name} {joint} at {end} limit"] = m
    cols = [model.joint_names.index(j) for j in sp.TORQUE_JOINTS]
    slack["torque"] = 1.0 - float(np.max(np.abs(st.torques[:, cols]))) / sp.torque_limit(model)
    slack["stability margin"] = (st.stability_margin - model.min_stability_margin) / model.min_stability_margin
    slack["body clearance"] = (st.clearance - min_clearance) / min_clearance
    slack["foot spacing"] = (st.min_spacing - spacing) / spacing
    found = [k for k, v in slack.items() if v < BIND_TOL]
    return "; ".join(found) if found else f"nearest: {min(slack, key=slack.get)}"


@dataclass(frozen=True)
class RepositionedRow:
    """One heading: the steepest levelled inclination (rad), what binds there, and the
    placement at the edge (None: nothing levelled, not even a flat floor)."""

    yaw: float
    max_inclination: float
    binding: str
    stance: RepositionedStance | None


#: The march's step, rad: feasible solves warm-started a step apart take ~15 iterations, an
#: infeasible one far beyond the edge up to the iteration limit, so the edge is approached from
#: below and bisected within one step.
MARCH_STEP = math.radians(1.0)


def reposition_row(model: "Model", yaw: float, below: float | None = None, **kw) -> RepositionedRow:
    """The steepest inclination at ``yaw`` (rad) with the feet repositioned: up from ``below``
    (rad: an inclination known to level, e.g. the fixed-feet edge; checked, else 0) by
    :data:`MARCH_STEP` while it levels, each solve warm-started from the last placement, then
    bisection in the last step to :data:`~hexopt.levelling.serial_envelope.RESOLUTION`, at most
    :data:`~hexopt.levelling.serial_envelope.MAX_INCLINATION` (levelability assumed monotonic
    in the inclination, as :mod:`hexopt.levelling.serial_envelope` does); keywords to
    :func:`solve_stance`."""
    kept = solve_stance(model, 0.0, yaw, **kw)
    if not kept.levelled:
        return RepositionedRow(yaw, 0.0, "nothing levels on a flat floor", None)
    lo = 0.0
    if below is not None and 0.0 < below <= MAX_INCLINATION:
        r = solve_stance(model, below, yaw, kept.x, **kw)
        lo, kept = (below, r) if r.levelled else (lo, kept)
    hi = lo
    while hi < MAX_INCLINATION:
        hi = min(hi + MARCH_STEP, MAX_INCLINATION)
        r = solve_stance(model, hi, yaw, kept.x, **kw)
        if not r.levelled:
            break
        lo, kept = hi, r
    else:
        return RepositionedRow(yaw, lo, f"none below {math.degrees(MAX_INCLINATION):.0f} deg", kept)
    while hi - lo > RESOLUTION:
        mid = (lo + hi) / 2
        r = solve_stance(model, mid, yaw, kept.x, **kw)
        if r.levelled:
            lo, kept = mid, r
        else:
            hi = mid
    spacing = kw.get("spacing", DEFAULT_FOOT_SPACING)
    clearance = kw.get("min_clearance", sp.DEFAULT_MIN_CLEARANCE_M)
    return RepositionedRow(yaw, lo, binding(model, kept, spacing, clearance), kept)


def reposition_envelope(model: "Model", yaws: Iterable[float], *, below=None,
                        progress: Callable[[int, int], None] | None = None, **kw) -> list[RepositionedRow]:
    """:func:`reposition_row` at each yaw (rad), from ``below[k]`` (rad, e.g. the fixed-feet
    envelope at the same yaws) when given; ``progress(done, total)`` after each."""
    yaws = [float(y) for y in yaws]
    rows = []
    for k, yaw in enumerate(yaws):
        rows.append(reposition_row(model, yaw, None if below is None else float(below[k]), **kw))
        if progress is not None:
            progress(k + 1, len(yaws))
    return rows


def as_envelope(model: "Model", rows: list[RepositionedRow]) -> Envelope:
    """The rows as an :class:`~hexopt.levelling.envelope.Envelope` (the plot's and the JSON's
    form): the legs with a joint at a limit, what binds, the stability margin at the edge."""
    legs = [",".join(sorted({b.split()[0] for b in r.binding.split("; ") if b.endswith(" limit")
                             and b.split()[0] in model.leg_names})) for r in rows]
    return Envelope(yaw=np.array([r.yaw for r in rows]), max_inclination=np.array([r.max_inclination for r in rows]),
                    binding_leg=tuple(legs), binding_limit=tuple(r.binding for r in rows),
                    stability_margin=np.array([r.stance.stability_margin if r.stance else math.nan for r in rows]))


def as_json(model: "Model", rows: list[RepositionedRow]) -> dict:
    """What ``hexopt envelope --reposition --json`` writes under "reposition" for a 3-DOF
    model: the envelope's keys, and per heading the feet (mm, frame L) and joints (deg)."""
    out = as_envelope(model, rows).as_json()
    out["feet_mm"] = [None if r.stance is None else np.round(1e3 * r.stance.feet, 3).tolist() for r in rows]
    out["joints_deg"] = [None if r.stance is None else np.round(np.degrees(r.stance.joints), 4).tolist()
                         for r in rows]
    out["frame"] = "levelled body (z up, x forward); legs in the model's order: " + ", ".join(model.leg_names)
    return out


def print_beside(model: "Model", fixed, moved: list[RepositionedRow], file: TextIO | None = None) -> None:
    """Print both envelopes a heading a line (degrees): ``fixed`` the
    :class:`~hexopt.levelling.serial_envelope.SerialEnvelopeRow` list at the same yaws."""
    print(f"{model.name}: feet where they stand | feet repositioned (what binds there)", file=file)
    for a, b in zip(fixed, moved):
        print(f"  yaw {math.degrees(b.yaw):6.1f} deg  {math.degrees(a.max_inclination):6.2f} deg | "
              f"{math.degrees(b.max_inclination):6.2f} deg  ({b.binding})", file=file)
