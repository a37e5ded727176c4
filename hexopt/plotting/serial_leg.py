"""Drawing of a 3-DOF robot's legs (``hexopt plot-leg`` on a ``serial-3dof`` model): the first
leg in its vertical plane (coxa, femur, tibia) at several femur angles with the feet its femur
and tibia limits reach, the body from above with every leg at the stance and its coxa's range,
and the reach each leg has (docs/model-file.md, "3-DOF legs")."""

from __future__ import annotations

import math

import matplotlib
from matplotlib.figure import Figure
import numpy as np

from hexopt.levelling.serial_path import feet_of
from hexopt.robot import serial_leg as sl


def _planar(leg, femur: float, tibia: float) -> np.ndarray:
    """The mount, femur joint, knee and foot in the leg's plane (r from the coxa axis, h up), mm."""
    L = leg.links
    a_t = femur - tibia - L.tibia_bend
    knee = (L.coxa + L.femur * math.cos(femur), L.femur * math.sin(femur))
    foot = (knee[0] + L.tibia * math.cos(a_t), knee[1] + L.tibia * math.sin(a_t))
    return np.array([(0.0, 0.0), (L.coxa, 0.0), knee, foot]) * 1e3


def draw_side(ax, leg, n_poses: int = 5) -> None:
    """``leg`` in its vertical plane: the feet its femur and tibia limits reach (grey), the
    stance (black) and ``n_poses`` femur angles over its limits at the stance's tibia."""
    (flo, fhi), (tlo, thi) = leg.femur_limits, leg.tibia_limits
    reach = np.array([_planar(leg, f, t)[-1] for f in np.linspace(flo, fhi, 60) for t in np.linspace(tlo, thi, 60)])
    ax.plot(reach[:, 0], reach[:, 1], ".", color="0.85", ms=2, label="feet within the femur and tibia limits")
    cmap = matplotlib.colormaps["viridis"]
    _, femur0, tibia0 = leg.stance
    for j, f in enumerate(np.linspace(flo, fhi, n_poses)):
        p = _planar(leg, float(f), tibia0)
        ax.plot(p[:, 0], p[:, 1], "-o", color=cmap(j / max(1, n_poses - 1)), ms=3, lw=1.3,
                label=f"femur {math.degrees(f):.0f}°")
    p = _planar(leg, femur0, tibia0)
    ax.plot(p[:, 0], p[:, 1], "k-o", lw=2.5, ms=4, label=f"stance ({math.degrees(femur0):.0f}°, {math.degrees(tibia0):.0f}°)")
    for name, q in zip(("mount", "femur joint", "knee", "foot"), p):
        ax.annotate(name, q, textcoords="offset points", xytext=(4, 3), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("r (mm, out from the coxa axis)")
    ax.set_ylabel("h (mm, up from the mount)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3)


def draw_top(ax, model) -> None:
    """The body from above: each leg at the stance, mount to foot, and its coxa's range."""
    q = sl.stance_joints(model)
    feet = feet_of(model, q) * 1e3
    for leg, foot, row in zip(model.legs, feet, q):
        m = np.array(leg.mount_position) * 1e3
        ax.plot([m[0], foot[0]], [m[1], foot[1]], "k-", lw=1.5)
        ax.plot(*foot[:2], "ko", ms=4)
        ax.annotate(leg.name, foot[:2], textcoords="offset points", xytext=(4, 3), fontsize=8)
        r = math.hypot(foot[0] - m[0], foot[1] - m[1])
        yaws = leg.mount_yaw + np.linspace(*leg.coxa_limits, 30)
        ax.plot(m[0] + r * np.cos(yaws), m[1] + r * np.sin(yaws), "C0-", lw=1)
    ax.plot(*(np.array([leg.mount_position for leg in model.legs]) * 1e3)[:, :2].T, "s", color="C1", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm, forward)")
    ax.set_ylabel("y (mm, left)")
    ax.set_title("from above: the stance, mounts (squares) and each coxa's range (arcs)")
    ax.grid(alpha=0.3)


def plot_serial_legs(model, path: str, n_poses: int = 5) -> None:
    """Write the figure: the first leg's side view and the body from above."""
    fig = Figure(figsize=(12, 5.5))
    ax1, ax2 = fig.subplots(1, 2)
    draw_side(ax1, model.legs[0], n_poses)
    ax1.set_title(f"{model.name}: leg {model.legs[0].name} in its vertical plane")
    draw_top(ax2, model)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def serial_reach_report(model) -> str:
    """Text: per leg the femur-to-foot span its links allow, and the stance's foot (body
    frame) with its height below the mount."""
    lines = [f"{model.name}: 3-DOF legs, femur joint to foot between the straight and the folded leg"]
    q = sl.stance_joints(model)
    feet = feet_of(model, q)
    for leg, foot in zip(model.legs, feet):
        lo, hi = sl.reach_interval(leg.links)
        lines.append(f"  {leg.name}: span [{lo * 1e3:6.1f}, {hi * 1e3:6.1f}] mm; stance foot "
                     f"({foot[0] * 1e3:6.1f}, {foot[1] * 1e3:6.1f}, {foot[2] * 1e3:6.1f}) mm, "
                     f"{(leg.mount_position[2] - foot[2]) * 1e3:5.1f} mm below its mount")
    return "\n".join(lines)
