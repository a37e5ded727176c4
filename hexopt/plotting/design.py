"""The plot of a design sweep (``hexopt design --plot``): the candidates' envelope minimum
against their torque margin with the Pareto front, and the best designs' envelopes over heading
beside the base design's."""

from __future__ import annotations


import numpy as np
from matplotlib.figure import Figure


def draw_front(ax, result, envelope: str = "fixed-hip") -> None:
    """The candidates' envelope minimum against their torque margin, the front and the base
    (``envelope``: which envelope, for the axis: ``"fixed-feet"`` for 3-DOF legs)."""
    rows = result.rows
    ok = [r for r in rows if r.get("valid")]
    bad = [r for r in rows if not r.get("valid") and "envelope_min_deg" in r]
    if bad:
        ax.scatter([100 * r["torque_margin"] for r in bad], [r["envelope_min_deg"] for r in bad],
                   s=6, c="0.8", label=f"violates a limit ({len(bad)})")
    if ok:
        ax.scatter([100 * r["torque_margin"] for r in ok], [r["envelope_min_deg"] for r in ok],
                   s=8, c="tab:blue", alpha=0.5, label=f"valid ({len(ok)})")
    front = sorted((rows[i] for i in result.front), key=lambda r: r["torque_margin"])
    if front:
        ax.plot([100 * r["torque_margin"] for r in front], [r["envelope_min_deg"] for r in front],
                "o", mfc="none", c="tab:red", label="Pareto front (3 objectives)")
    b = result.base
    ax.plot([100 * b["torque_margin"]], [b["envelope_min_deg"]], "k*", ms=12, label="base design")
    ax.set_xlabel("torque margin at stance (% of stall left)")
    ax.set_ylabel(f"{envelope} envelope minimum (deg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def draw_envelopes(ax, problem, result, refined=(), n_best: int = 3) -> None:
    """The ``n_best`` valid designs' envelopes (and the refined ones) over heading beside the base's."""
    yaw = np.degrees(problem.yaws())
    ax.plot(yaw, result.base["envelope_deg"], "k-", lw=2, label=f"base ({result.base['envelope_min_deg']:.2f} deg)")
    ranked = sorted((r for r in result.rows if r.get("valid")), key=lambda r: -r["envelope_min_deg"])[:n_best]
    for r in ranked:
        ax.plot(yaw, r["envelope_deg"], "-", label=f"#{r['index']} ({r['envelope_min_deg']:.2f} deg)")
    for r in refined:
        if r.get("valid"):
            ax.plot(yaw, r["envelope_deg"], "--", label=f"optimised from #{r['start']} ({r['envelope_min_deg']:.2f} deg)")
    ax.set_xlabel("heading from uphill (deg)")
    ax.set_ylabel("steepest levelable slope (deg)")
    ax.set_xlim(0, 360)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def plot_design(problem, result, path: str, refined=()) -> None:
    """Write the two panels of the module doc to ``path`` (PNG)."""
    fig = Figure(figsize=(12, 5), dpi=110)
    a, b = fig.subplots(1, 2)
    draw_front(a, result, "fixed-feet" if problem.leg_kind == "serial-3dof" else "fixed-hip")
    draw_envelopes(b, problem, result, list(refined))
    from pathlib import Path
    import textwrap

    keys = ", ".join(v.key for v in problem.varies)
    title = f"hexopt design {Path(problem.base_path).name}: {len(result.rows)} candidates over {keys}"
    fig.suptitle("\n".join(textwrap.wrap(title, 150)), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)

