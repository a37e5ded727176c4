"""Polar plot of the reachable slope envelope (``hexopt envelope --plot``)."""

from __future__ import annotations

import math

from matplotlib.figure import Figure
import numpy as np


def draw_envelope(ax, env, label: str = "max levelable inclination", marks=(),
                  binding: bool = True) -> None:
    """Draw ``env`` (a :class:`hexopt.levelling.envelope.Envelope`) on a polar ``ax`` in degrees.

    ``marks``: iterable of (label, yaw rad, inclination rad) points to mark (experiments);
    ``binding``: mark which leg's limit binds at each yaw.
    """
    order = np.argsort(env.yaw)
    yaw = np.append(env.yaw[order], env.yaw[order][0] + 2 * math.pi)
    inc = np.degrees(np.append(env.max_inclination[order], env.max_inclination[order][0]))
    ax.plot(yaw, inc, "-", lw=2, label=label)
    ax.fill(yaw, inc, alpha=0.15)
    legs = np.array(env.binding_leg)[order]
    for leg in sorted(set(legs) - {""}) if binding else ():  # "": no leg binds (body clearance)
        sel = legs == leg
        ax.scatter(env.yaw[order][sel], np.degrees(env.max_inclination[order][sel]), s=12, label=f"{leg} binds")
    for text, y, i in marks:
        ax.plot([y], [math.degrees(i)], "k*", ms=10)
        ax.annotate(text, (y, math.degrees(i)), textcoords="offset points", xytext=(6, 4), fontsize=8)
    ax.set_theta_zero_location("N")  # yaw 0 (facing uphill) at the top
    ax.set_theta_direction(1)        # counter-clockwise, as yaw
    ax.set_rlabel_position(200)


def plot_envelope(env, path: str, title: str = "", marks=(), beside=(), label: str | None = None) -> None:
    """Write the polar envelope plot to ``path``; ``beside``: (envelope, label) pairs drawn
    with it (the envelope with the hips free, :mod:`hexopt.levelling.reposition`, or with the
    feet repositioned, :mod:`hexopt.levelling.serial_reposition`); ``label`` that of ``env``
    (default "hips fixed" when there is one beside it)."""
    fig = Figure(figsize=(7, 7))
    ax = fig.add_subplot(projection="polar")
    if label is None:
        label = "hips fixed" if beside else "max levelable inclination"
    draw_envelope(ax, env, label=label, marks=marks)
    for other, label in beside:
        draw_envelope(ax, other, label=label, binding=False)
    ax.set_title(title or "reachable slope envelope: max levelable inclination (deg) vs yaw")
    ax.legend(loc="lower left", bbox_to_anchor=(-0.12, -0.12), fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
