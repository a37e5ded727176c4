"""How far the first correction turned the body: the figure that decides whether a run ends in
one iteration.

A run reaches the band in one iteration when its first command takes the body from the tilt it
stands at (7.6° on the benchmark's slope) to within the band (±0.3°: 4 % of it). So what
counts is how much of the first tilt the first command took away, read by the IMU before and
after it in the run's own frame (the level reference's error is common to both readings and
cancels): along the first tilt, the fraction turned (1: all of it; 0.95: 5 % short; 1.05: 5 %
past level), and across it, what the command left sideways. Over a population the median says
whether the robot's model is biased (a load model that overstates the sag turns the body short
on every robot), the spread how far each robot's calibration is from its truth.

Read by the twin benchmark (:mod:`hexopt.bench.twin_bench`) from the run's log rows, through
:class:`FirstMove`, a :class:`hexopt.record.RunLog` sink; nothing of the twin's truth enters.
"""

from __future__ import annotations

import math

import numpy as np


def first_turn(before, after) -> tuple[float, float] | None:
    """The first correction's turn from the tilt read before it and after it.

    Parameters
    ----------
    before, after : (float, float)
        Paper roll and pitch the IMU read before the first command and after it, rad.

    Returns
    -------
    (float, float) or None
        ``(fraction, across)``: the fraction of ``before`` the command took away along it
        (1 − after·before / |before|²), and what it left across it, rad (positive
        counter-clockwise from ``before`` in the roll-pitch plane); None when ``before`` is
        level (nothing to turn).
    """
    a, b = np.asarray(before, float), np.asarray(after, float)
    n = math.hypot(*a)
    if n == 0.0:
        return None
    return 1.0 - float(a @ b) / n ** 2, float(a[0] * b[1] - a[1] * b[0]) / n


class FirstMove:
    """A :class:`hexopt.record.RunLog` sink that keeps the tilt read before the run's first
    command and the one read after it (``measure`` rows, paper roll and pitch, rad).

    A joint probe between the two (a ``probe`` row: the joints moved for another reason) leaves
    the figure out, as does a run that ends before its first command is measured.
    """

    def __init__(self):
        self.before = self.after = None
        self._last = None
        self._state = "before"  # → "moving" once the first command is sent → "done"

    def write(self, t, roll, pitch, iteration, knees, hips, event, detail="", sample=None, joints=None) -> None:
        if event == "measure":
            if self._state == "moving":
                self.after, self._state = (roll, pitch), "done"
            self._last = (roll, pitch)
        elif event == "command" and self._state == "before" and self._last is not None:
            self.before, self._state = self._last, "moving"
        elif event == "probe" and self._state != "done":
            self.before, self._state = None, "done"

    def close(self) -> None:
        pass

    def figures(self) -> dict:
        """``first_turn`` (the fraction, :func:`first_turn`) and ``first_turn_across_deg``
        (deg) of the run's row, each None when the run has no such figure."""
        turn = None if self.before is None or self.after is None else first_turn(self.before, self.after)
        if turn is None:
            return {"first_turn": None, "first_turn_across_deg": None}
        return {"first_turn": turn[0], "first_turn_across_deg": math.degrees(turn[1])}


def summarise(rows: list[dict]) -> dict:
    """The first correction over ``rows`` (every run with the figure, successful or not):
    ``first_turn_runs``, ``first_turn_median``, ``first_turn_p05``, ``first_turn_p95`` and
    ``first_turn_across_deg_rms`` (None without any run)."""
    turns = np.array([r["first_turn"] for r in rows if r.get("first_turn") is not None], float)
    across = np.array([r["first_turn_across_deg"] for r in rows if r.get("first_turn") is not None], float)
    if turns.size == 0:
        return {"first_turn_runs": 0, "first_turn_median": None, "first_turn_p05": None,
                "first_turn_p95": None, "first_turn_across_deg_rms": None}
    p05, p95 = np.percentile(turns, [5, 95])
    return {"first_turn_runs": int(turns.size), "first_turn_median": float(np.median(turns)),
            "first_turn_p05": float(p05), "first_turn_p95": float(p95),
            "first_turn_across_deg_rms": float(np.sqrt(np.mean(across ** 2)))}


def format_table(robots: dict) -> str:
    """The first correction's lines of the twin benchmark's table (``robots``: its result's
    ``robots``), or "" when no run has the figure."""
    rows = [(robot, band, b) for robot, r in robots.items() for band, b in r["bands"].items()
            if b.get("first_turn_runs")]
    if not rows:
        return ""
    width = max(9, *(len(r) for r, _, _ in rows))
    lines = ["first correction (from the IMU before and after it; 1 = the whole first tilt taken away):",
             f"{'robot':>{width}} {'band':>8} {'runs':>5} {'turned med (p5-p95)':>22} {'across rms deg':>15}"]
    for robot, band, b in rows:
        turned = f"{b['first_turn_median']:.3f} ({b['first_turn_p05']:.3f}-{b['first_turn_p95']:.3f})"
        lines.append(f"{robot:>{width}} {'+-' + band:>8} {b['first_turn_runs']:>5} {turned:>22} "
                     f"{b['first_turn_across_deg_rms']:>15.3f}")
    return "\n".join(lines)
