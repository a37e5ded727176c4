r"""One levelling step as a constrained nonlinear program (docs/design.md §5, paper §V generalised).

Given the measured gravity-up direction ``up`` (body frame) and the current joint angles:

1. fit the current foot plane through the six tips: normal n_f;
2. target normal n_t = R n_f, where R is the smallest rotation taking ``up`` onto body z;
3. downhill leg = the tip lowest along ``up``; it goes to full extension;
4. solve, hips fixed::

       decision   x = (θ_1..θ_6, u_1, u_2, c)
       minimise   |u|²  +  Σ_i w_i (θ_i − θ_i,now)²
       subject to m(u) · p_i(θ*_i, φ_i) − c = 0      for the six legs (tips on one plane)
                  θ_min,i ≤ θ_i ≤ θ_max,i
       where      m(u) = n_t + u_1 e_1 + u_2 e_2      (e_1, e_2 ⟂ n_t: the plane normal n')
                  θ*_i = (1 − h_i) θ_i + h_i θ_ext,i  (h: one-hot downhill parameter)
                  w_i  = ε + (1 − ε) h_i

   The plane normal n' = m/|m| is written in gnomonic coordinates about n_t, so
   |u| = tan angle(n', n_t): the objective's first term is tan² of the angle, which has the
   same minimiser as angle² when the target is reachable (zero) and is monotone in the angle
   when it is not, while staying smooth (angle² = atan(|u|)² has no derivative at u = 0, where
   every reachable solution lies). The one-hot h substitutes the full-extension angle for the
   downhill knee, so one formulation serves all six downhill cases (one generated solver); the
   downhill leg's own variable then only appears in its regulariser, whose unit weight pins it
   to θ_now. ε (``EPSILON``) is a tie-break small enough that its pull on the plane stays
   below 1e-9 rad. Every knee is fixed by the plane (each tip moves on a circle that meets a
   plane once within the knee range), so the solution is unique and isolated.

The same symbolic NLP (:func:`levelling_nlp`) feeds CasADi's ``sqpmethod`` (``qrqp``), IPOPT
(:func:`solve_nlp`: the CasADi methods only) and the C code generator in ``codegen/``. Which
solver runs is chosen in one place, :func:`hexopt.solve.solve_levelling`. The closed-form
reference is :mod:`hexopt.levelling.closed_form`; the vectors' layout is
:mod:`hexopt.levelling.layout`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.errors import SolverError
from hexopt.levelling.kkt import kkt_residuals, within
from hexopt.levelling.layout import (N_G, N_LEGS, N_P, N_X, P_DOWNHILL, P_HIPS, P_KNEES_NOW,
                                     P_TARGET, X_C, X_KNEES, X_U)
from hexopt.levelling.problem import LevellingResult, effective_knees, finish, make_problem
from hexopt.robot import kinematics as kin
from hexopt.robot import linkage as lk

if TYPE_CHECKING:
    import casadi as ca

    from hexopt.robot.model import Model
else:
    class _Casadi:
        """``casadi``, imported on first use: importing this module (the benchmark, the
        layer tests) must work where CasADi is not installed."""

        def __getattr__(self, name):
            import casadi  # noqa: PLC0415

            return getattr(casadi, name)

    ca = _Casadi()

EPSILON = 1e-12
#: The methods :func:`solve_nlp` runs (CasADi); :func:`hexopt.solve.solve_levelling` has all.
NLP_METHODS = ("sqp", "ipopt")
_PLUGINS = {"sqp": "sqpmethod", "ipopt": "ipopt"}


# -- the symbolic NLP --------------------------------------------------------------------------


@dataclass(frozen=True)
class LevellingNlp:
    """The levelling NLP of one model in CasADi symbols, ready for nlpsol or codegen.

    ``x`` (9) and ``p`` (21) as :mod:`hexopt.levelling.layout` lays them out; ``g`` (6) = 0;
    ``lbx``/``ubx`` numeric bounds (u and c free). ``x0_cold`` (an expression in p) is the
    initial guess "current knees, target plane" (knees_now, u = 0, c through the downhill tip
    at full extension); ``x0_warm`` is the per-leg closed form for the target plane when every
    knee it gives is within its limits (then it is the solution and the SQP stops at
    iteration 0), else the cold start (a clamped closed form is a poor start on slopes beyond
    the envelope). ``warm_start``/``cold_start`` are the same as functions p -> x0.
    """

    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    lbx: np.ndarray
    ubx: np.ndarray
    x0_warm: ca.SX
    x0_cold: ca.SX
    warm_start: ca.Function
    cold_start: ca.Function

    def as_dict(self) -> dict:
        return {"x": self.x, "p": self.p, "f": self.f, "g": self.g}


def _plane_basis(n):
    """Two unit vectors spanning the plane ⟂ n (n within 45° of z), smooth in n."""
    ex = ca.vertcat(1.0, 0.0, 0.0)
    e1 = ex - n[0] * n
    e1 = e1 / ca.norm_2(e1)
    e2 = ca.cross(n, e1)
    return e1, e2


def _knee_turns(model: "Model", name: str) -> float:
    """2π multiple that brings eq. 15's atan2 output into leg ``name``'s knee range."""
    lo, hi = model.knee_limits(name)
    mid = (lo + hi) / 2
    beta = float(lk.arm_angle(model.linkage, mid))
    raw = float(lk.knee_from_arm(model.linkage, beta))
    return 2 * math.pi * round((mid - raw) / (2 * math.pi))


def _tip(model: "Model", i: int, knee, hip):
    leg = model.leg(model.leg_names[i])
    return kin.foot_position_expr(model.linkage, leg.side, leg.hip_position, knee, hip)


def _objective_and_constraints(model: "Model", x, p):
    """f = |u|² + Σ w_i (θ_i − θ_i,now)² and g_i = m(u)·p_i(θ*_i, φ_i) − c (six legs)."""
    knees, u, c = x[X_KNEES], x[X_U], x[X_C]
    hips, knees_now, n_t, onehot = p[P_HIPS], p[P_KNEES_NOW], p[P_TARGET], p[P_DOWNHILL]
    e1, e2 = _plane_basis(n_t)
    m = n_t + u[0] * e1 + u[1] * e2
    knees_eff = effective_knees(knees, onehot, kin.full_extension_knees(model))
    f = ca.dot(u, u)
    g = []
    for i in range(N_LEGS):
        g.append(ca.dot(m, _tip(model, i, knees_eff[i], hips[i])) - c)
        w = EPSILON + (1 - EPSILON) * onehot[i]
        f += w * (knees[i] - knees_now[i]) ** 2
    return f, ca.vertcat(*g)


def _bounds(model: "Model") -> tuple[np.ndarray, np.ndarray]:
    """Knee limits; u within ±1 (45°), c free."""
    lbx, ubx = model.limits_array("knee")
    big = 1e20
    return (np.concatenate([lbx, [-1.0, -1.0, -big]]), np.concatenate([ubx, [1.0, 1.0, big]]))


def _starts(model: "Model", p, lbx: np.ndarray, ubx: np.ndarray):
    """(x0_warm, x0_cold) as expressions in p.

    Cold: current knees, u = 0, the target plane through the downhill tip at full extension.
    Warm: each non-downhill knee where its tip circle meets that plane (the closed form) if
    all of them are within their limits, else the cold start.
    """
    hips, knees_now, n_t, onehot = p[P_HIPS], p[P_KNEES_NOW], p[P_TARGET], p[P_DOWNHILL]
    ext = kin.full_extension_knees(model)
    offset = sum(onehot[i] * ca.dot(n_t, _tip(model, i, ext[i], hips[i])) for i in range(N_LEGS))
    x0, in_range = [], 1
    link = model.linkage
    for i, name in enumerate(model.leg_names):
        leg = model.leg(name)
        centre, e_v, e_w, radius = kin.tip_circle_expr(link, leg.side, leg.hip_position, hips[i])
        beta = kin.plane_arm_angle(centre, e_v, e_w, radius, n_t, offset)
        knee = lk.knee_from_arm(link, beta) + _knee_turns(model, name)
        inside = (knee >= float(lbx[i])) * (knee <= float(ubx[i]))
        in_range = in_range * ca.fmax(onehot[i], inside)
        knee = (1 - onehot[i]) * knee + onehot[i] * knees_now[i]
        x0.append(ca.fmin(ca.fmax(knee, float(lbx[i])), float(ubx[i])))
    x_cold = ca.vertcat(knees_now, 0.0, 0.0, offset)
    x_warm = ca.if_else(in_range, ca.vertcat(*x0, 0.0, 0.0, offset), x_cold)
    return x_warm, x_cold


def levelling_nlp(model: "Model") -> LevellingNlp:
    """Build the levelling NLP of ``model`` (pure: same model, same expressions)."""
    x = ca.SX.sym("x", N_X)
    p = ca.SX.sym("p", N_P)
    f, g = _objective_and_constraints(model, x, p)
    lbx, ubx = _bounds(model)
    x_warm, x_cold = _starts(model, p, lbx, ubx)
    warm = ca.Function("levelling_warm_start", [p], [x_warm], ["p"], ["x0"])
    cold = ca.Function("levelling_cold_start", [p], [x_cold], ["p"], ["x0"])
    if g.numel() != N_G:
        raise AssertionError(f"the NLP has {g.numel()} constraints, the layout says {N_G}")
    return LevellingNlp(x=x, p=p, f=f, g=g, lbx=lbx, ubx=ubx, x0_warm=x_warm, x0_cold=x_cold,
                        warm_start=warm, cold_start=cold)


# sqpmethod + qrqp: what the generated C runs (codegen/ builds it from this dict).
# - Exact Hessian without convexification: the Lagrangian Hessian is indefinite in the knee
#   directions beyond the envelope (the knees carry only the ε regulariser, the constraint
#   curvature has either sign), and "regularize" shifted the whole Hessian, so the iterations
#   converged linearly (~20, often hitting max_iter). Unconvexified, qrqp still finds the QP's
#   KKT point (the reduced Hessian on the constraints' tangent space is positive definite
#   near the solution): 4-7 iterations.
# - tol_du 1e-11: at the warm start (the closed form) the Lagrangian gradient is the ε
#   regulariser's, ≤ 2ε·(knee range) < 2e-12, so a reachable problem stops at iteration 0.
# - calc_lam_p False: nobody reads the parameter multipliers (saves one function evaluation).
SQP_OPTIONS = {
    "qpsol": "qrqp",
    "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                      "error_on_fail": False},
    "hessian_approximation": "exact",
    "convexify_strategy": "none",
    "max_iter": 30,
    "tol_pr": 1e-13,
    "tol_du": 1e-11,
    "min_step_size": 1e-16,
    "calc_lam_p": False,
    "print_time": False,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
}
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-13,
    "ipopt.constr_viol_tol": 1e-13,
    "ipopt.max_iter": 200,
    "print_time": False,
}


class _Solvers:
    """nlpsol instances per model (building one takes ~100 ms)."""

    _cache: dict[tuple[str, str], tuple[LevellingNlp, ca.Function]] = {}

    @classmethod
    def get(cls, model: "Model", plugin: str) -> tuple[LevellingNlp, ca.Function]:
        key = (model.sha256, plugin)
        if key not in cls._cache:
            nlp = levelling_nlp(model)
            opts = SQP_OPTIONS if plugin == "sqpmethod" else IPOPT_OPTIONS
            cls._cache[key] = (nlp, ca.nlpsol(f"levelling_{plugin}", plugin, nlp.as_dict(), opts))
        return cls._cache[key]


def solve_nlp(model: "Model", knees, hips, up, method: str = "sqp", *,
              warm_start: bool = True) -> LevellingResult:
    """The levelling NLP through CasADi: ``method`` "sqp" (sqpmethod + qrqp, the algorithm the
    generated C runs) or "ipopt". Same arguments, result and errors as
    :func:`hexopt.solve.solve_levelling`, which chooses between this, the compiled solver and
    the closed form.

    Raises
    ------
    ValueError
        ``method`` is not one of :data:`NLP_METHODS`.
    hexopt.ProblemError
        Bad input (see :func:`hexopt.levelling.problem.check_inputs`).
    SolverError
        The solver failed from both starts.
    """
    if method not in NLP_METHODS:
        raise ValueError(f"method: solve_nlp runs the CasADi methods {NLP_METHODS}, got {method!r} "
                         f"(hexopt.solve_levelling runs every method)")
    problem = make_problem(model, knees, hips, up)
    nlp, solver = _Solvers.get(model, _PLUGINS[method])
    p = problem.parameters()
    t0 = time.perf_counter()
    # The first start, then the other one if the SQP stalls (beyond the envelope, where
    # several legs reach a limit at once, one start can stall where the other does not).
    for attempt, warm in enumerate((warm_start, not warm_start)):
        x0 = np.array((nlp.warm_start if warm else nlp.cold_start)(p)).ravel()
        sol = solver(x0=x0, p=p, lbx=nlp.lbx, ubx=nlp.ubx, lbg=0.0, ubg=0.0)
        stats = solver.stats()
        status = str(stats.get("return_status", "?"))
        if stats.get("success", False):
            break
        if method == "sqp" and kkt_accepts(nlp, sol, p):
            # A degenerate optimum (more active constraints than needed, as in exactly
            # symmetric poses) that sqpmethod flags although it meets the KKT conditions:
            # the same check the C wrapper makes.
            status = f"Solve_Succeeded (KKT check; sqpmethod said {status})"
            break
        if attempt == 1:
            raise SolverError(f"levelling ({method}) failed from both starts: {status}")
    elapsed = time.perf_counter() - t0
    xs = np.array(sol["x"]).ravel()
    return finish(model, problem, xs[X_KNEES], status=status, method=method,
                  iterations=int(stats.get("iter_count", 0)), solve_time=elapsed)


#: The KKT residuals (in the NLP's units: m for the constraints, the objective's for the
#: Lagrangian gradient) under which a returned point is accepted as the solution; the C
#: wrapper applies the same check (codegen/c/hexopt_level.c).
KKT_ACCEPT = {"acc_pr": 1e-10, "acc_du": 1e-8, "acc_comp": 1e-8}


def kkt_function(nlp: LevellingNlp, name: str = "levelling_kkt") -> "ca.Function":
    """(x, p, lam_x, lam_g) -> max primal violation, max |∇ₓ Lagrangian|, max complementarity
    (:func:`hexopt.levelling.kkt.kkt_residuals`; the constraints are equalities g = 0)."""
    zero = np.zeros(nlp.g.numel())
    return kkt_residuals(name, nlp.x, nlp.p, nlp.f, nlp.g, nlp.lbx, nlp.ubx, zero, zero)


_KKT_CACHE: dict[int, tuple[LevellingNlp, "ca.Function"]] = {}


def kkt_accepts(nlp: LevellingNlp, sol: dict, p) -> bool:
    """Whether the solver output ``sol`` meets :data:`KKT_ACCEPT`."""
    entry = _KKT_CACHE.get(id(nlp))
    if entry is None or entry[0] is not nlp:  # the NLP is kept alive, so its id stays its own
        entry = _KKT_CACHE[id(nlp)] = (nlp, kkt_function(nlp))
    return within(entry[1], sol, p, KKT_ACCEPT)
