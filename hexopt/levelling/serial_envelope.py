r"""The 3-DOF envelope: for each heading on a plain slope, the steepest inclination the levelling
NLP (:mod:`hexopt.levelling.serial_nlp`) levels with the feet where they stand, from the
model's ``[stance]`` (docs/design.md §5.1).

Up for (inclination, yaw) is :func:`hexopt.robot.tilt.up_on_slope` with the stance's foot
plane on the ground, as the 2-DOF envelope (§7) has it. Bisection on the inclination, which
assumes levelability is monotonic in it at a fixed heading (a steeper slope turns the body
further about the same horizontal axis). What binds at the edge is read off the most level
pose just beyond it: the joint nearest its limit, or the constraint at its bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterable, TextIO

import numpy as np

from hexopt.levelling import serial_problem as sp
from hexopt.levelling.envelope import Envelope
from hexopt.levelling.serial_nlp import solve_serial
from hexopt.robot import serial_leg as sl
from hexopt.robot import tilt

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: Bisection interval and resolution, rad.
MAX_INCLINATION = math.radians(44.0)
RESOLUTION = math.radians(0.01)


#: ``solve(model, joints, up) -> SerialLevellingResult``: how a slope is judged levelable
#: (:func:`hexopt.levelling.serial_nlp.solve_serial` with IPOPT by default; the CLI passes the
#: compiled level phase with IPOPT behind it).
Solve = Callable[["Model", np.ndarray, np.ndarray], "sp.SerialLevellingResult"]


@dataclass(frozen=True)
class SerialEnvelopeRow:
    """One heading: yaw and steepest levelled inclination, rad; what binds just beyond it; the
    stability margin of the levelled pose at the edge, m (NaN: nothing levelled)."""

    yaw: float
    max_inclination: float
    binding: str
    stability_margin: float = float("nan")


def stance_up(model: "Model", inclination: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(joints (6, 3) rad, gravity-up in the body frame) of the robot in its ``[stance]`` on a
    plain slope of ``inclination`` at ``yaw`` (rad): what each bisection step solves."""
    joints = sl.stance_joints(model)
    feet = np.array([sl.foot_position(model.leg(n), q) for n, q in zip(model.leg_names, joints)])
    return joints, tilt.up_on_slope(inclination, yaw, tilt.fit_plane(feet)[0])


def _binding(model: "Model", r) -> str:
    """The constraint at its bound in the most level pose ``r``: a joint at a limit first."""
    for name, qs in zip(model.leg_names, r.joints):
        for joint, q in zip(model.joint_names, qs):
            lo, hi = model.leg(name).limits(joint)
            if min(q - lo, hi - q) / (hi - lo) < 1e-6:
                return f"{name} {joint} at {'lower' if q - lo < hi - q else 'upper'} limit"
    if r.stability_margin - model.min_stability_margin < 1e-6:
        return "stability margin"
    return "body clearance" if r.clearance < sp.DEFAULT_MIN_CLEARANCE_M + 1e-6 else "torque"


def _ipopt(model: "Model", joints, up) -> "sp.SerialLevellingResult":
    return solve_serial(model, joints, up, method="ipopt")


def envelope_row(model: "Model", yaw: float, solve: Solve | None = None) -> SerialEnvelopeRow:
    """The steepest inclination levelled at ``yaw`` (rad, from uphill, CCW), by bisection."""
    solve = solve or _ipopt

    def levels(incl):
        joints, up = stance_up(model, incl, yaw)
        return solve(model, joints, up)

    lo, hi = 0.0, MAX_INCLINATION
    top = levels(hi)
    if top.reachable:
        return SerialEnvelopeRow(yaw, hi, f"none below {math.degrees(hi):.0f} deg", top.stability_margin)
    kept = levels(lo)
    while hi - lo > RESOLUTION:
        mid = (lo + hi) / 2
        r = levels(mid)
        if r.reachable:
            lo, kept = mid, r
        else:
            hi = mid
    margin = kept.stability_margin if kept.reachable else float("nan")
    return SerialEnvelopeRow(yaw, lo, _binding(model, levels(hi)), margin)


def serial_envelope(model: "Model", yaws: Iterable[float], solve: Solve | None = None,
                    progress: Callable[[int, int], None] | None = None) -> list[SerialEnvelopeRow]:
    """:func:`envelope_row` at each yaw (rad); ``progress(done, total)`` after each."""
    yaws = [float(y) for y in yaws]
    rows = []
    for k, yaw in enumerate(yaws):
        rows.append(envelope_row(model, yaw, solve))
        if progress is not None:
            progress(k + 1, len(yaws))
    return rows


def as_envelope(rows: list[SerialEnvelopeRow]) -> Envelope:
    """The rows as a :class:`hexopt.levelling.envelope.Envelope` (what ``hexopt envelope`` prints,
    plots and writes for either leg kind): the binding leg and what binds of it split."""
    legs, limits = [], []
    for row in rows:
        leg, _, rest = row.binding.partition(" ")
        is_leg = rest.endswith("limit")
        legs.append(leg if is_leg else "")
        limits.append(rest if is_leg else row.binding)
    return Envelope(yaw=np.array([r.yaw for r in rows]), max_inclination=np.array([r.max_inclination for r in rows]),
                    binding_leg=tuple(legs), binding_limit=tuple(limits),
                    stability_margin=np.array([r.stability_margin for r in rows]))


def print_serial_envelope(model: "Model", n_yaws: int = 12, file: TextIO | None = None,
                          solve: Solve | None = None, rows: list[SerialEnvelopeRow] | None = None) -> None:
    """Print the envelope, one heading a line (degrees): ``rows``, or computed at ``n_yaws``
    headings evenly around the circle."""
    if rows is None:
        rows = serial_envelope(model, [2 * math.pi * k / n_yaws for k in range(n_yaws)], solve)
    print(f"{model.name}: steepest slope levelled with the feet where they stand", file=file)
    for row in rows:
        print(f"  yaw {math.degrees(row.yaw):6.1f} deg  {math.degrees(row.max_inclination):6.2f} deg  "
              f"(beyond: {row.binding})", file=file)
