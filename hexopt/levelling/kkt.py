"""The KKT residuals of a levelling NLP as one CasADi function, written once for the 2-DOF
NLP (:func:`hexopt.levelling.nlp.kkt_function`), the 3-DOF one (:mod:`hexopt.levelling.serial_nlp`)
and the 3-DOF level phase generated to C (``codegen/serial_generate.py``): a point a solver
stopped at is judged by the same three numbers everywhere."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import casadi as ca


def kkt_residuals(name: str, x, p, f, g, lbx, ubx, lbg, ubg, extra_violation=()) -> "ca.Function":
    """(x, p, lam_x, lam_g) -> (max primal violation, max |∇ₓ Lagrangian|, max complementarity).

    ``x``, ``p``, ``f``, ``g``: the NLP's symbols; ``lbx`` … ``ubg``: its numeric bounds (±inf
    allowed); ``extra_violation``: expressions whose absolute values count as violation too (the
    reduced 3-DOF phase's feet residuals). CasADi's sign convention: lam > 0 at an active upper
    bound, < 0 at an active lower one. Complementarity is lam times the distance to the bound it
    pushes against, capped at 1, so an infinite bound cannot turn a rounding-size multiplier
    into a large product.
    """
    import casadi as ca

    lam_x = ca.SX.sym("lam_x", x.numel())
    lam_g = ca.SX.sym("lam_g", g.numel())
    lbx, ubx, lbg, ubg = (ca.DM(v) for v in (lbx, ubx, lbg, ubg))
    grad = ca.gradient(f + ca.dot(lam_g, g), x) + lam_x
    viol = ca.vertcat(ca.fmax(lbx - x, 0), ca.fmax(x - ubx, 0), ca.fmax(lbg - g, 0), ca.fmax(g - ubg, 0),
                      *(ca.fabs(e) for e in extra_violation))

    def comp(lam, v, lo, hi):
        return (ca.fmax(lam, 0) * ca.fmin(ca.fmax(hi - v, 0), 1)
                + ca.fmax(-lam, 0) * ca.fmin(ca.fmax(v - lo, 0), 1))

    comps = ca.vertcat(comp(lam_x, x, lbx, ubx), comp(lam_g, g, lbg, ubg))
    return ca.Function(name, [x, p, lam_x, lam_g], [ca.mmax(viol), ca.norm_inf(grad), ca.mmax(comps)],
                       ["x", "p", "lam_x", "lam_g"], ["pr_inf", "du_inf", "comp_inf"])


def within(kkt: "ca.Function", sol: dict, p, accept: dict) -> bool:
    """Whether the solver output ``sol`` (its ``x``, ``lam_x``, ``lam_g``) meets ``accept``
    (``acc_pr``, ``acc_du``, ``acc_comp``) by ``kkt`` (:func:`kkt_residuals`)."""
    pr, du, comp = (float(v) for v in kkt(sol["x"], p, sol["lam_x"], sol["lam_g"]))
    return pr <= accept["acc_pr"] and du <= accept["acc_du"] and comp <= accept["acc_comp"]
