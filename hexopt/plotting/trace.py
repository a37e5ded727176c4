"""Levelling trace plots (``hexopt plot run.csv``): pitch and roll against time with the band
and the iterations marked, like the paper's Figs. 7–8."""

from __future__ import annotations

import csv
import re

from matplotlib.figure import Figure
import numpy as np

from hexopt.errors import HexoptError


def _rows(path):
    """The rows of a run log, CSV (``--log``) or MCAP (``--mcap``, by its magic bytes), as
    dicts of str with at least ``t_s, roll_deg, pitch_deg, event, detail``."""
    with open(path, "rb") as f:
        magic = f.read(8)
    if magic.startswith(b"\x89MCAP"):
        from hexopt.record_mcap import read_rows

        yield from read_rows(path)
        return
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = {"t_s", "roll_deg", "pitch_deg", "event"} - set(reader.fieldnames or [])
        if missing:
            raise HexoptError(f"{path}: not a hexopt run log (missing columns {sorted(missing)})")
        yield from reader


def read_log(path) -> dict:
    """Read a run log (CSV or MCAP): sample arrays (t, roll, pitch in deg), events, the still
    measurements the decisions were made on ((t, roll, pitch) in s and deg) and the band (deg)."""
    t, roll, pitch, events, measures = [], [], [], [], []
    band = None
    try:
        for row in _rows(path):
            if row["event"] == "sample":
                t.append(float(row["t_s"]))
                roll.append(float(row["roll_deg"]))
                pitch.append(float(row["pitch_deg"]))
            else:
                events.append((float(row["t_s"]), row["event"], row.get("detail", "")))
                if row["event"] == "measure":
                    measures.append((float(row["t_s"]), float(row["roll_deg"]), float(row["pitch_deg"])))
                m = re.search(r"band \+-([0-9.]+) deg", row.get("detail", ""))
                if m and band is None:
                    band = float(m.group(1))
    except OSError as exc:
        raise HexoptError(f"{path}: cannot read the log: {exc.strerror}") from None
    return {"t": np.array(t), "roll": np.array(roll), "pitch": np.array(pitch),
            "events": events, "measures": np.array(measures).reshape(-1, 3), "band": band}


def draw_trace(axes, log, title: str = "") -> None:
    """Draw pitch (axes[0]) and roll (axes[1]) of a run log read by :func:`read_log`."""
    start = next((t for t, e, _ in log["events"] if e == "levelling"), log["t"][0] if len(log["t"]) else 0.0)
    t = log["t"] - start
    m = log["measures"]
    for ax, key, col, label in ((axes[0], "pitch", 2, "Pitch θ (°)"), (axes[1], "roll", 1, "Roll φ (°)")):
        ax.plot(t, log[key], lw=1.2, label="fused attitude")
        ax.plot(m[:, 0] - start, m[:, col], "ko", ms=4, label="still measurement (decides)")
        if log["band"]:
            ax.axhspan(-log["band"], log["band"], color="green", alpha=0.15, label=f"±{log['band']:g}° band")
        for te, e, _ in log["events"]:
            if e == "command":
                ax.axvline(te - start, color="C3", ls="--", lw=0.8)
            if e == "done":
                ax.axvline(te - start, color="green", lw=1.0)
        ax.set_xlabel("Time t (s, from the start of levelling)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].plot([], [], "C3--", lw=0.8, label="servo command (iteration)")
    axes[0].legend(fontsize=8, loc="best")
    if title:
        axes[0].figure.suptitle(title)


def read_walk(path) -> dict:
    """The walking part of a ``hexopt walk --log`` CSV: per sample while walking, ``t`` (s),
    ``distance`` (m from the walk's first sample: the body's true horizontal path on the twin's
    logs, which carry ``body_x_m``/``body_y_m``, else the gait's ``odometry_m``), ``roll`` and
    ``pitch`` (deg, the fused attitude), ``swing`` (the leg in the air)."""
    t, dist, roll, pitch, swing = [], [], [], [], []
    start = None
    try:
        for row in _rows(path):
            if row["event"] != "sample" or row.get("gait_phase") != "walk":
                continue
            if row.get("body_x_m"):
                p = np.array([float(row["body_x_m"]), float(row["body_y_m"])])
                start = p if start is None else start
                d = float(np.hypot(*(p - start)))
            else:
                d = float(row.get("odometry_m") or "nan")
            t.append(float(row["t_s"]))
            dist.append(d)
            roll.append(float(row["roll_deg"]))
            pitch.append(float(row["pitch_deg"]))
            swing.append(row.get("swing_leg", ""))
    except OSError as exc:
        raise HexoptError(f"{path}: cannot read the log: {exc.strerror}") from None
    return {"t": np.array(t), "distance": np.array(dist), "roll": np.array(roll),
            "pitch": np.array(pitch), "swing": swing}


def _is_walk_log(path) -> bool:
    with open(path, "rb") as f:
        head = f.readline()
    return b"gait_phase" in head


def draw_walk(axes, walk, title: str = "") -> None:
    """Pitch (axes[0]) and roll (axes[1]) against distance, of :func:`read_walk`'s data."""
    for ax, key, label in ((axes[0], "pitch", "Pitch θ (°)"), (axes[1], "roll", "Roll φ (°)")):
        ax.plot(walk["distance"], walk[key], lw=0.8)
        ax.set_xlabel("Distance walked (m)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if title:
        axes[0].figure.suptitle(title)


def plot_walk(csv_path, out_path, title: str = "") -> None:
    """Write roll and pitch against distance of a ``hexopt walk`` log to ``out_path``."""
    walk = read_walk(csv_path)
    if not len(walk["t"]):
        raise HexoptError(f"{csv_path}: the log has no samples while walking")
    fig = Figure(figsize=(11, 4))
    draw_walk(fig.subplots(1, 2), walk, title)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)


def plot_trace(csv_path, out_path, title: str = "") -> None:
    """Write the two-panel trace plot of ``csv_path`` to ``out_path`` (a ``hexopt walk`` log:
    :func:`plot_walk`, roll and pitch against distance)."""
    try:
        if _is_walk_log(csv_path):
            return plot_walk(csv_path, out_path, title)
    except OSError as exc:
        raise HexoptError(f"{csv_path}: cannot read the log: {exc.strerror}") from None
    log = read_log(csv_path)
    if not len(log["t"]):
        raise HexoptError(f"{csv_path}: the log has no samples")
    fig = Figure(figsize=(11, 4))
    axes = fig.subplots(1, 2)
    draw_trace(axes, log, title)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
