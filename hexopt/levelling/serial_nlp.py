r"""Levelling a robot with 3-DOF serial legs as one nonlinear program (docs/design.md §5.1).

With three joints a foot can stay where it stands while the body turns and moves, so the
feet are fixed and the body's pose is the unknown (frames and the decision vector x = (q, t,
w, s): :mod:`hexopt.levelling.serial_problem`)::

    maximise     s  (− a |w|²  − ε Σ ((q − mid) / range)²)
    subject to   foot_i(q_i) = R(w)ᵀ (p_i − t)                  18   the feet stay (no slip)
                 (q − lo) / range ≥ s,  (hi − q) / range ≥ s     36   s: the smallest margin
                 lo ≤ q ≤ hi                                          joint limits, the branch
                 F_i(t, w) ≥ 0                                    6   loads the rule can give
                 |τ_femur|, |τ_tibia| ≤ fraction · stall          12   statics, J(q)ᵀ f
                 d_k(t, w) ≥ min_stability_margin                 6   the support polygon
                 h_c(t, w) ≥ min_clearance                        4   the body's underside

One NLP, two phases told apart by the bounds on w and the weights (a, b) in p:

- **level** (w fixed at 0, a = 0, b = 1): the target attitude, the body's position free,
  the smallest normalised margin maximised; started from the closed form
  (:mod:`hexopt.levelling.serial_closed_form`) when that lies inside the limits;
- **most level** (|w_k| ≤ 1, a = 1, b = :data:`MARGIN_TIE`): the attitude nearest the target
  within every constraint, from the pose held now (which meets the feet constraints exactly;
  sqpmethod: from the NumPy search's most level pose, with its own solver,
  :data:`SQP_FREE_OPTIONS`); run when the level phase is not started or fails. A residual
  below :data:`RETRY_TILT`, or a run that stopped short, re-runs the level phase from there (a
  pose the closed form's rotation about the centroid could not reach may be reachable with
  the body moved); otherwise the result is "beyond reach".

A point a solver stops at without calling it a success is accepted when it meets every
constraint and the KKT conditions with the solver's multipliers (:data:`KKT_ACCEPT`).

The tie-break ε (:data:`~hexopt.levelling.serial_problem.REGULARISER`) makes the max-min's
solution unique: with one margin binding, the body position keeps free directions.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.errors import SolverError
from hexopt.levelling import serial_problem as sp
from hexopt.levelling.kkt import kkt_residuals, within
from hexopt.levelling.serial_problem import level_constraints  # noqa: F401 - the NLP's rows, public here too
from hexopt.levelling.serial_closed_form import closed_form_pose
from hexopt.levelling.serial_reach import most_level_decision

if TYPE_CHECKING:
    import casadi as ca

    from hexopt.robot.model import Model
else:
    class _Casadi:
        """``casadi``, imported on first use (as :mod:`hexopt.levelling.nlp`)."""

        def __getattr__(self, name):
            import casadi  # noqa: PLC0415

            return getattr(casadi, name)

    ca = _Casadi()

#: The CasADi methods :func:`solve_serial` runs.
SERIAL_METHODS = ("ipopt", "sqp")
_PLUGINS = {"sqp": "sqpmethod", "ipopt": "ipopt"}
#: The margin's weight in the most-level phase: a tie-break under the tilt.
MARGIN_TIE = 1e-6
#: A most-level residual below this (rad) is tried again as level.
RETRY_TILT = 1e-3
#: Largest constraint violation of a point accepted as a solution (m, or normalised).
ACCEPT_VIOLATION = 1e-8
#: A point the solver did not call a success is accepted when its KKT residuals
#: (:func:`hexopt.levelling.kkt.kkt_residuals`) are within these: the constraints as
#: :data:`ACCEPT_VIOLATION`, the Lagrangian's gradient and the complementarity in the
#: objective's units (the margin s and the attitude w are O(1)). The C of the level phase
#: accepts its SQP's answer by the same (codegen/serial_generate.py).
KKT_ACCEPT = {"acc_pr": ACCEPT_VIOLATION, "acc_du": 1e-6, "acc_comp": 1e-6}
#: Body translation bound, m (the legs reach far less; keeps the variable bounded).
_T_BOUND = 0.5


@dataclass(frozen=True)
class SerialNlp:
    """The 3-DOF levelling NLP of one model in CasADi symbols: ``x`` (24), ``p`` (31),
    ``g`` (82) with ``lbg``/``ubg``, the bounds of both phases (``lbx_level``/``ubx_level``
    fix w at 0; ``lbx_free``/``ubx_free`` free it)."""

    x: "ca.SX"
    p: "ca.SX"
    f: "ca.SX"
    g: "ca.SX"
    lbg: np.ndarray
    ubg: np.ndarray
    lbx_level: np.ndarray
    ubx_level: np.ndarray
    lbx_free: np.ndarray
    ubx_free: np.ndarray

    def as_dict(self) -> dict:
        return {"x": self.x, "p": self.p, "f": self.f, "g": self.g}


def _bounds(model: "Model") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lbx_level, ubx_level, lbx_free, ubx_free)."""
    lo = [model.leg(n).limits(j)[0] for n in model.leg_names for j in model.joint_names]
    hi = [model.leg(n).limits(j)[1] for n in model.leg_names for j in model.joint_names]
    lbx = np.concatenate([lo, [-_T_BOUND] * 3, [0.0, 0.0], [0.0]])
    ubx = np.concatenate([hi, [_T_BOUND] * 3, [0.0, 0.0], [0.5]])
    lbf, ubf = lbx.copy(), ubx.copy()
    lbf[sp.X_W], ubf[sp.X_W] = -1.0, 1.0
    return lbx, ubx, lbf, ubf


def serial_levelling_nlp(model: "Model") -> SerialNlp:
    """Build the 3-DOF levelling NLP of ``model`` (pure: same model, same expressions)."""
    x = ca.SX.sym("x", sp.N_X)
    p = ca.SX.sym("p", sp.N_P)
    pose = sp.pose_expr(model, x, p)
    w = x[sp.X_W]
    f = (p[sp.P_TILT_WEIGHT] * ca.dot(w, w) - p[sp.P_MARGIN_WEIGHT] * x[sp.X_S]
         + sp.REGULARISER * sp.regulariser_expr(model, pose))
    g, lbg, ubg = level_constraints(model, x, p)
    bounds = _bounds(model)
    return SerialNlp(ca.SX(x), p, f, ca.vertcat(*g), np.array(lbg), np.array(ubg), *bounds)


#: The reduced level phase's decision x_r = (t (3), s): with w = 0 the joints are a function of
#: the body position (every leg's closed-form inverse of its foot seen from the body at t).
XR_T, XR_S, N_XR = slice(0, 3), 3, 4


@dataclass(frozen=True)
class ReducedLevelNlp:
    """The level phase with the joints eliminated (design §5.1, "the compiled level phase"):
    ``x`` (4: t, s), ``p`` (31) as :class:`SerialNlp`'s; ``g`` every constraint but the feet's
    (which the inverse meets by construction wherever a foot is within reach), ``full`` the
    24-entry decision vector of x and ``feet`` its 18 feet residuals (m; zero but where the
    law of cosines was clamped: a foot beyond reach)."""

    x: "ca.SX"
    p: "ca.SX"
    f: "ca.SX"
    g: "ca.SX"
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    full: "ca.SX"
    feet: "ca.SX"

    def as_dict(self) -> dict:
        return {"x": self.x, "p": self.p, "f": self.f, "g": self.g}


def reduced_level_nlp(model: "Model") -> ReducedLevelNlp:
    """The level phase of :func:`serial_levelling_nlp` over x_r = (t, s) alone: the same
    objective (its weights from p) and constraints, q = the closed-form inverse at t in each
    leg's knee branch (:func:`hexopt.levelling.serial_closed_form.legs_inverse_expr`). Its
    solution is the full NLP's level-phase solution in that branch; the joint limits are held
    by the margins (≥ s ≥ 0)."""
    from hexopt.levelling.serial_closed_form import legs_inverse_expr  # noqa: PLC0415

    xr = ca.SX.sym("x", N_XR)
    p = ca.SX.sym("p", sp.N_P)
    t = [xr[XR_T.start + k] for k in range(3)]
    q, _violation = legs_inverse_expr(model, [p[i] for i in range(sp.N_P)], t)
    full = ca.vertcat(*q, *t, 0.0, 0.0, xr[XR_S])
    pose = sp.pose_expr(model, full, p)
    f = -p[sp.P_MARGIN_WEIGHT] * xr[XR_S] + sp.REGULARISER * sp.regulariser_expr(model, pose)
    g, lbg, ubg = level_constraints(model, full, p)
    lbx, ubx, _, _ = _bounds(model)
    keep = np.r_[np.arange(sp.X_T.start, sp.X_T.stop), sp.X_S]
    return ReducedLevelNlp(x=xr, p=p, f=f, g=ca.vertcat(*g[sp.N_Q:]), lbg=np.array(lbg[sp.N_Q:]),
                           ubg=np.array(ubg[sp.N_Q:]), lbx=lbx[keep], ubx=ubx[keep], full=full,
                           feet=ca.vertcat(*g[:sp.N_Q]))


# IPOPT: tight tolerances so the feet stay put to 1e-10 m; mu_strategy adaptive converges
# in fewer iterations on the max-min's many inequalities.
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-10,
    "ipopt.constr_viol_tol": 1e-10,
    "ipopt.max_iter": 300,
    "ipopt.mu_strategy": "adaptive",
    "print_time": False,
}
# sqpmethod + qrqp as the 2-DOF NLP runs it (the algorithm a generated C would run); the
# Hessian is regularised here: the max-min's Lagrangian is indefinite away from the solution.
# Measured: it levels wherever the level phase starts from a closed form inside the limits, and
# agrees with IPOPT there. Its most-level phase runs apart (SQP_FREE_OPTIONS).
SQP_OPTIONS = {
    "qpsol": "qrqp",
    "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                      "error_on_fail": False},
    "hessian_approximation": "exact",
    "convexify_strategy": "regularize",
    "max_iter": 100,
    "tol_pr": 1e-10,
    "tol_du": 1e-9,
    "min_step_size": 1e-16,
    "calc_lam_p": False,
    "print_time": False,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
}

# The most-level phase's sqpmethod: a limited-memory (BFGS) Hessian, positive definite where
# the exact one, regularised, leaves Search_Direction_Becomes_Too_Small, started from the NumPy
# search's most level pose (serial_reach.most_level_decision) rather than the pose held now.
# Measured on the Freenove stance, 20-40 deg x 6 headings: from the pose held now with the
# exact Hessian 6 of 30 solves ended "success", with both changes 24, every one within 1e-5
# deg of IPOPT's residual; the other six were reachable slopes whose most-level run stopped
# short within 0.11 deg of level, which the level phase from there then levels (_phases; one,
# 20 deg at 60 deg, only with the KKT acceptance, KKT_ACCEPT).
SQP_FREE_OPTIONS = {**SQP_OPTIONS, "hessian_approximation": "limited-memory", "max_iter": 300}


class _Solvers:
    """nlpsol instances per model and plugin (building one takes a few hundred ms); the last
    :attr:`KEEP` only, the oldest dropped first: a design sweep's worker builds one per
    candidate and never returns to an old one."""

    _cache: dict[tuple[str, str], tuple[SerialNlp, "ca.Function", "ca.Function", dict]] = {}
    KEEP = 8

    @classmethod
    def get(cls, model: "Model", plugin: str, free: bool = False):
        """(nlp, solver, g, {level phase?: its KKT residuals}) of ``plugin``; ``free``: sqpmethod's
        most-level phase's own (:data:`SQP_FREE_OPTIONS`; IPOPT runs both phases with one)."""
        free = free and plugin == "sqpmethod"
        key = (model.sha256, plugin + ("-free" if free else ""))
        if key not in cls._cache:
            while len(cls._cache) >= cls.KEEP:
                cls._cache.pop(next(iter(cls._cache)))
            nlp = serial_levelling_nlp(model)
            opts = IPOPT_OPTIONS if plugin == "ipopt" else SQP_FREE_OPTIONS if free else SQP_OPTIONS
            solver = ca.nlpsol(f"serial_levelling_{plugin}", plugin, nlp.as_dict(), opts)
            g = ca.Function("serial_levelling_g", [nlp.x, nlp.p], [nlp.g])
            kkt = {level: kkt_residuals(f"serial_levelling_kkt_{'level' if level else 'free'}", nlp.x, nlp.p,
                                        nlp.f, nlp.g, *_phase_bounds(nlp, level), nlp.lbg, nlp.ubg)
                   for level in (True, False)}
            cls._cache[key] = (nlp, solver, g, kkt)
        return cls._cache[key]


@dataclass(frozen=True)
class _Run:
    """One phase's outcome."""

    x: np.ndarray
    ok: bool
    status: str
    iterations: int


def _violation(nlp: SerialNlp, g_fn, x: np.ndarray, p: np.ndarray, lbx, ubx) -> float:
    """Largest violation of the bounds and constraints at ``x``."""
    g = np.array(g_fn(x, p)).ravel()
    return float(max(np.max(lbx - x), np.max(x - ubx), np.max(nlp.lbg - g), np.max(g - nlp.ubg), 0.0))


def _phase_bounds(nlp: SerialNlp, level: bool) -> tuple[np.ndarray, np.ndarray]:
    """(lbx, ubx) of the level phase (w fixed at 0) or the most-level one."""
    return (nlp.lbx_level, nlp.ubx_level) if level else (nlp.lbx_free, nlp.ubx_free)


def _run(entry, problem: "sp.SerialProblem", x0: np.ndarray, level: bool) -> _Run:
    """Solve one phase from ``x0``: level (w = 0, maximise s) or most level."""
    nlp, solver, g_fn, kkt = entry
    lbx, ubx = _phase_bounds(nlp, level)
    p = problem.parameters(0.0, 1.0) if level else problem.parameters(1.0, MARGIN_TIE)
    x0 = np.clip(x0, lbx, ubx)
    sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    stats = solver.stats()
    x = np.array(sol["x"]).ravel()
    status = str(stats.get("return_status", "?"))
    # Accept on the solver's word and on the point itself (a "success" must keep the feet);
    # a point the solver stopped at short of its own test (sqpmethod's step vanishing under
    # its regularised Hessian) when it meets the constraints and the KKT conditions.
    ok = _violation(nlp, g_fn, x, p, lbx, ubx) <= ACCEPT_VIOLATION
    if ok and not stats.get("success", False):
        ok = within(kkt[level], sol, p, KKT_ACCEPT)
        status += " (KKT check passed)" if ok else ""
    return _Run(x=x, ok=ok, status=status, iterations=int(stats.get("iter_count", 0)))


def _pose_now(problem: "sp.SerialProblem") -> np.ndarray:
    """The pose held now as a decision vector: t = 0, R = I (v = u), s its smallest margin."""
    x = np.zeros(sp.N_X)
    x[sp.X_Q] = problem.joints_now.ravel()
    x[sp.X_W] = sp.gnomonic(problem.target_up, problem.up)
    return x


def _level(entries, problem: "sp.SerialProblem", x0: np.ndarray, runs: list) -> _Run | None:
    """The level phase from ``x0`` with each distinct solver of ``entries`` in turn (sqpmethod:
    the exact Hessian, then the limited-memory one), appending each run to ``runs``; the first
    accepted run, or None."""
    level_entry, free_entry = entries
    for entry in (level_entry,) if free_entry is level_entry else entries:
        runs.append(_run(entry, problem, x0, level=True))
        if runs[-1].ok:
            return runs[-1]
    return None


def _phases(entries, model: "Model", problem: "sp.SerialProblem") -> tuple[_Run, int]:
    """The level phase from the closed form, else the most-level one (module doc); returns the
    run kept and the iterations of every run. ``entries``: the level phase's and the
    most-level phase's solvers (:meth:`_Solvers.get`); the most-level phase starts from the
    pose held now, or for sqpmethod from the NumPy search's most level pose."""
    level_entry, free_entry = entries
    cf = closed_form_pose(model, problem)
    runs: list = []
    kept = _level(entries, problem, cf.decision(), runs) if cf.feasible else None
    if kept is not None:
        return kept, sum(r.iterations for r in runs)
    start = most_level_decision(model, problem) if free_entry is not level_entry else _pose_now(problem)
    free = _run(free_entry, problem, start, level=False)
    runs.append(free)
    kept = free if free.ok else None
    if not free.ok or math.atan(float(np.linalg.norm(free.x[sp.X_W]))) < RETRY_TILT:
        # near level, or stopped short: the level phase from there (a failed most-level run's
        # point is on the feet and near its answer; where the target is reachable, the level
        # phase from it levels)
        x0 = free.x.copy()
        x0[sp.X_W] = 0.0
        kept = _level(entries, problem, x0, runs) or kept
    if kept is None:
        raise SolverError(f"3-DOF levelling failed: the most level phase ended with {free.status} "
                          f"(closed form: {cf.reason or 'inside the limits'})")
    return kept, sum(r.iterations for r in runs)


def solve_serial(model: "Model", joints, up, target_up=None, method: str = "ipopt", *,
                 min_clearance: float = sp.DEFAULT_MIN_CLEARANCE_M) -> "sp.SerialLevellingResult":
    """Level a 3-DOF robot with its feet where they stand (module doc).

    Parameters
    ----------
    model : Model
        A ``serial-3dof`` model.
    joints : array_like, (6, 3) or (18,)
        The joints held now, rad, ``model.leg_names`` order, (coxa, femur, tibia) per leg.
    up : array_like, (3,)
        Gravity-up measured in the body frame (any length).
    target_up : array_like, (3,), optional
        The gravity-up to read after the move (a commanded attitude, body frame); default
        body z.
    method : str
        ``"ipopt"`` (the default) or ``"sqp"`` (CasADi's sqpmethod with qrqp, its most-level
        phase with a limited-memory Hessian: see SQP_OPTIONS, SQP_FREE_OPTIONS).
    min_clearance : float
        Least height of the body's underside above the feet's plane, m.

    Returns
    -------
    SerialLevellingResult
        ``status`` "levelled", or "beyond reach" with the most level attitude and its residual.

    Raises
    ------
    ValueError
        ``method`` unknown.
    hexopt.levelling.serial_problem.SerialInputError
        Bad input, naming the leg and joint (or the argument).
    hexopt.robot.leg_kinds.LegKindError
        ``model`` is not a 3-DOF one.
    SolverError
        No phase found a point within the constraints.
    """
    if method not in SERIAL_METHODS:
        raise ValueError(f"method: expected one of {SERIAL_METHODS}, got {method!r}")
    problem = sp.make_problem(model, joints, up, target_up, min_clearance=min_clearance)
    entries = (_Solvers.get(model, _PLUGINS[method]), _Solvers.get(model, _PLUGINS[method], free=True))
    t0 = time.perf_counter()
    run, iterations = _phases(entries, model, problem)
    elapsed = time.perf_counter() - t0
    return sp.finish(model, problem, run.x, solver_status=run.status, method=method,
                     iterations=iterations, solve_time=elapsed)
