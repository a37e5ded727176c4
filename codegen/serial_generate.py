"""Step 2-3 of codegen for a ``serial-3dof`` model: the level phase of the 3-DOF levelling
NLP, and the six legs' closed-form IK, as C.

Everything is built from :func:`hexopt.levelling.serial_nlp.reduced_level_nlp` (the level
phase of :func:`~hexopt.levelling.serial_nlp.serial_levelling_nlp` with the joints
eliminated), its :data:`~hexopt.levelling.serial_nlp.SQP_OPTIONS` and
:func:`hexopt.levelling.serial_closed_form.closed_form_expr` (no second copy of the
formulation); the names are :mod:`hexopt.compiled.serial_abi`'s:

======================  ==============================================================
``serial_solver``       ``nlpsol`` sqpmethod + qrqp over x_r = (t, s):
                        (x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0) -> (x, f, g, lam_x, lam_g, lam_p)
``serial_closed_form``  p -> (x0, violation): the warm start (full x) and the closed-form reference
``serial_bounds``       () -> (lbx, ubx, lbg, ubg): the reduced level phase's
``serial_kkt``          (x_r, p, lam_x, lam_g) -> (pr_inf, du_inf, comp_inf), the feet included
``serial_tolerances``   () -> (feasible_tol, acc_pr, acc_du, acc_comp)
``serial_expand``       (x_r, p) -> x_full: the joints of the six legs' inverse at t
======================  ==============================================================

Why the reduced form: with the attitude fixed at the target, the feet's 18 equality
constraints pin the 18 joints to the body position (one knee branch per leg), so the level
phase is an NLP in four unknowns. sqpmethod's QPs then have 4 variables instead of 24 and no
equality rows, which is what takes the compiled call from milliseconds to tens of µs (the
figures: docs/benchmarks.md); its solution is the full NLP's in the same branch, which the
tests check against IPOPT on the full form.

Only the level phase is generated: sqpmethod mostly stalls on the most-level phase (see
``SQP_OPTIONS``), so the C says "not levelled" where the closed form leaves the limits or the
SQP's answer fails the KKT check, and the caller runs the most-level phase with IPOPT
(:func:`hexopt.compiled.serial_runtime.solve_serial_compiled`).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from hexopt.codegen.generate import C_REAL, Generated
from hexopt.compiled import serial_abi as abi
from hexopt.levelling import serial_problem as sp
from hexopt.levelling.kkt import kkt_residuals
from hexopt.levelling.serial_closed_form import FEASIBLE_TOL, closed_form_expr
from hexopt.levelling.serial_nlp import KKT_ACCEPT, SQP_OPTIONS, ReducedLevelNlp, reduced_level_nlp

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: The C wrapper's acceptance of the SQP's answer: the constraints as ``solve_serial``
#: accepts them (m, or normalised), the Lagrangian's gradient and the complementarity in the
#: objective's units (the margin s, 0 … 0.5).
TOLERANCES = {"feasible_tol": FEASIBLE_TOL, **KKT_ACCEPT}
#: The QP solver of the generated SQP: DAQP, a dense dual active-set method (vendored,
#: codegen/c/third_party/daqp). The reduced level phase's QPs are dense (4 variables, every
#: constraint touching the body position): a dense factorisation of a 4 × 4 Hessian suits
#: them, where qrqp refactorises a sparse KKT matrix of every variable and row on each
#: active-set change.
QPSOL = "daqp"


def solver_options(precision: str = "double") -> dict:
    """sqpmethod options: :data:`hexopt.levelling.serial_nlp.SQP_OPTIONS` with the QP solved
    by :data:`QPSOL` (double precision only)."""
    if precision != "double":
        raise ValueError(f"precision: the 3-DOF solver is generated in double precision only, got {precision!r}")
    opts = copy.deepcopy(SQP_OPTIONS)
    opts["qpsol"] = QPSOL
    opts["qpsol_options"] = {"error_on_fail": False}
    return opts


def kkt_function(nlp: ReducedLevelNlp) -> ca.Function:
    """(x, p, lam_x, lam_g) -> max violation of the reduced level phase's bounds and
    constraints and of the feet's residuals (m: a foot beyond reach, where the law of cosines
    was clamped), max |∇ₓ Lagrangian|, max complementarity
    (:func:`hexopt.levelling.kkt.kkt_residuals`)."""
    return kkt_residuals(abi.KKT, nlp.x, nlp.p, nlp.f, nlp.g, nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg,
                         extra_violation=(nlp.feet,))


def closed_form_function(model: "Model") -> ca.Function:
    """p -> (x0, violation): :func:`closed_form_expr` as a CasADi function."""
    p = ca.SX.sym("p", sp.N_P)
    x0, violation = closed_form_expr(model, [p[i] for i in range(sp.N_P)])
    return ca.Function(abi.CLOSED_FORM, [p], [ca.vertcat(*x0), violation], ["p"], ["x0", "violation"])


def build_functions(model: "Model", precision: str = "double") -> Generated:
    """The functions of ``model``'s 3-DOF solver (:data:`hexopt.compiled.serial_abi.FUNCTIONS`):
    the level phase over x_r = (t, s) (:func:`hexopt.levelling.serial_nlp.reduced_level_nlp`)
    and its expansion into the full decision vector."""
    opts = solver_options(precision)
    nlp = reduced_level_nlp(model)
    solver = ca.nlpsol(abi.SOLVER, "sqpmethod", nlp.as_dict(), opts)
    bounds = ca.Function(abi.BOUNDS, [], [ca.DM(v) for v in (nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg)],
                         [], ["lbx", "ubx", "lbg", "ubg"])
    tolerances = ca.Function(abi.TOLERANCES, [], [ca.DM(TOLERANCES[n]) for n in abi.TOLERANCE_FIELDS], [],
                             list(abi.TOLERANCE_FIELDS))
    expand = ca.Function(abi.EXPAND, [nlp.x, nlp.p], [nlp.full], ["x", "p"], ["x_full"])
    funcs = (solver, closed_form_function(model), bounds, kkt_function(nlp), tolerances, expand)
    got = tuple(f.name() for f in funcs)
    if got != abi.FUNCTIONS:  # the names the C wrapper and the runtime look up
        raise AssertionError(f"generated function names {got} differ from {abi.FUNCTIONS}")
    if not np.all(np.isfinite(nlp.lbx)) or not np.all(np.isfinite(nlp.ubx)):
        raise AssertionError("the level phase's bounds on x must be finite (the KKT check caps them)")
    return Generated(functions=funcs, solver_options=opts, tolerances=dict(TOLERANCES), precision=precision,
                     reachable_tol=sp.REACHABLE_TOL)


def write_c(generated: Generated, out_dir: Path) -> tuple[Path, Path]:
    """Write every function into ``serial_gen.c`` and its header in ``out_dir`` (libm only)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator(f"{abi.GENERATED_BASENAME}.c",
                          {"with_header": True, "casadi_real": C_REAL[generated.precision], "verbose": False})
    for f in generated.functions:
        cg.add(f)
    cg.generate(str(out_dir) + "/")
    return out_dir / f"{abi.GENERATED_BASENAME}.c", out_dir / f"{abi.GENERATED_BASENAME}.h"
