"""The 3-DOF repositioning plans written ahead of time: ``build/<model>/serial_reposition.npz``.

``hexopt level --reposition`` on a ``serial-3dof`` robot chooses where the feet stand with the
repositioning NLP (:mod:`hexopt.levelling.serial_reposition`, CasADi). The robot's install has
no CasADi, so the codegen step solves that NLP over a grid of headings and inclinations and
writes the placements here; the robot reads them with NumPy alone (``numpy.load``, no
pickles)::

    yaw              (n_yaw,)              rad, headings from uphill, uniform over [0, 2π)
    inclination      (n_incl,)             rad, slopes 0, Δ, 2Δ, ... up to the steepest heading's edge
    planned          (n_yaw, n_incl)       the inclination the entry was solved at:
                                           min(inclination, edge − 0.1°)
    feet             (n_yaw, n_incl, 6, 3) the feet, levelled body frame L (z up), m
    joints           (n_yaw, n_incl, 6, 3) their joints at the level pose, rad
    joint_margin     (n_yaw, n_incl)       the smallest normalised joint margin there
    ok               (n_yaw, n_incl)       IPOPT found a point within every constraint
    max_inclination  (n_yaw,)              the heading's edge with the feet repositioned, rad
    model_sha256, format, problem          the model file's SHA-256, :data:`FORMAT`, "serial-3dof"

Per heading the grid is marched up from a flat floor, each solve warm-started from the last,
and the edge bisected to 0.01° where the march first fails (as
:func:`hexopt.levelling.serial_reposition.reposition_row` finds it); grid points beyond the edge
hold the placement at 0.1° below it. As the 2-DOF table (:mod:`hexopt.levelling.plan_table`),
entries are never blended: :func:`choose_feet` takes the nearest, puts each onto the ground the
robot stands on (:func:`hexopt.levelling.serial_placement.on_ground`) and keeps the first whose
feet level the measured slope with them fixed (:func:`~hexopt.levelling.serial_placement.levels`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from hexopt.levelling.plan_table import read_npz_table
from hexopt.levelling.serial_placement import Placement, levels, on_ground

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: The table's format; a table of another format is refused (rebuild).
FORMAT = 1
#: The table's file name in the build directory, and the leg kind it is for.
FILE_NAME = "serial_reposition.npz"
PROBLEM = "serial-3dof"
#: Grid spacing the codegen step uses, rad. 10° of heading (half the 2-DOF table's 5°, half its
#: build time): at 20 random slopes within 1.5° of the Freenove robot's repositioned edge, the
#: placement chosen from the 10° grid levelled every one by IPOPT with the feet fixed, as the 5°
#: grid's did (docs/stepping.md).
YAW_STEP = math.radians(10.0)
INCLINATION_STEP = math.radians(1.0)
#: Beyond a heading's edge the placement is the one this far below it, rad (as the 2-DOF
#: table's: a little joint travel left for the slope's measurement error).
BELOW_EDGE = math.radians(0.1)
#: The edge's resolution, rad (the envelope's).
EDGE_RESOLUTION = math.radians(0.01)
#: How many grid headings and inclinations around the measured slope :func:`candidates` tries.
NEAR_YAWS, NEAR_INCLINATIONS = 2, 3


@dataclass(frozen=True)
class FeetTable:
    """The placements of one model over a (heading × inclination) grid (module doc; rad, m)."""

    model_sha256: str
    yaw: np.ndarray
    inclination: np.ndarray
    planned: np.ndarray
    feet: np.ndarray
    joints: np.ndarray
    joint_margin: np.ndarray
    ok: np.ndarray
    max_inclination: np.ndarray


def heading_plans(model: "Model", yaw: float, step: float = INCLINATION_STEP):
    """(the levelled placements at 0, step, 2 step, ... below the edge, the edge in rad, the
    placement at the edge less :data:`BELOW_EDGE`) at ``yaw`` (rad): the module doc's march
    (CasADi)."""
    from hexopt.levelling.serial_envelope import MAX_INCLINATION
    from hexopt.levelling.serial_reposition import solve_stance

    found, kept, incl = [], None, 0.0
    while incl <= MAX_INCLINATION + 1e-12:
        r = solve_stance(model, incl, yaw, None if kept is None else kept.x)
        if not r.levelled:
            break
        found.append(r)
        kept, incl = r, incl + step
    if kept is None:
        return [], -1.0, None
    lo, hi = kept.inclination, min(incl, MAX_INCLINATION)
    while hi - lo > EDGE_RESOLUTION:
        mid = 0.5 * (lo + hi)
        r = solve_stance(model, mid, yaw, kept.x)
        lo, hi, kept = (mid, hi, r) if r.levelled else (lo, mid, kept)
    capped = solve_stance(model, max(lo - BELOW_EDGE, 0.0), yaw, kept.x)
    return found, lo, (capped if capped.levelled else kept)


def compute_table(model: "Model", *, yaw_step: float = YAW_STEP, inclination_step: float = INCLINATION_STEP,
                  progress: Callable[[int, int], None] | None = None) -> FeetTable:
    """Solve the repositioning NLP over the grid (CasADi; the codegen step calls this).

    Parameters
    ----------
    model : Model
        A ``serial-3dof`` model.
    yaw_step, inclination_step : float
        Grid spacing, rad (the yaw grid covers [0, 2π) in whole steps).
    progress : callable, optional
        ``progress(done, total)`` after each heading.
    """
    yaws = np.arange(int(round(2 * math.pi / yaw_step))) * yaw_step
    rows = []
    for j, y in enumerate(yaws):
        rows.append(heading_plans(model, float(y), inclination_step))
        if progress is not None:
            progress(j + 1, len(yaws))
    edges = np.array([edge for _, edge, _ in rows])
    incls = np.arange(int(math.ceil(max(edges.max(), 0.0) / inclination_step)) + 1) * inclination_step
    shape = (len(yaws), len(incls))
    feet, joints = np.zeros(shape + (6, 3)), np.zeros(shape + (6, 3))
    planned, margin, ok = np.zeros(shape), np.zeros(shape), np.zeros(shape, bool)
    for j, (found, edge, capped) in enumerate(rows):
        for i, incl in enumerate(incls):
            st = found[i] if i < len(found) and incl <= edge - BELOW_EDGE else capped
            if st is None:
                continue
            feet[j, i], joints[j, i] = st.feet, st.joints
            planned[j, i], margin[j, i], ok[j, i] = st.inclination, st.min_margin, True
    return FeetTable(model_sha256=model.sha256, yaw=yaws, inclination=incls, planned=planned, feet=feet,
                     joints=joints, joint_margin=margin, ok=ok, max_inclination=edges)


def write_table(table: FeetTable, path: str | Path) -> Path:
    """Write ``table`` as an ``.npz`` (no pickled objects); returns the path."""
    path = Path(path)
    arrays = {f.name: np.asarray(getattr(table, f.name)) for f in fields(table)}
    arrays["model_sha256"] = np.array(table.model_sha256)
    with open(path, "wb") as fh:  # np.savez on a name would append ".npz"
        np.savez(fh, format=np.array(FORMAT), problem=np.array(PROBLEM), **arrays)
    return path


def read_table(path: str | Path, model: "Model") -> FeetTable:
    """The table at ``path``, checked against ``model``.

    Raises
    ------
    hexopt.RuntimeLibraryError
        Missing, unreadable, of another format or leg kind, or made from another model file
        (stale): one line naming the file and saying to rebuild.
    """
    path = Path(path)
    remedy = (f"rebuild it: `python -m hexopt.codegen {model.path} -o {path.parent}` (on the robot: "
              f"copy {path.parent} from the build machine)")
    return read_npz_table(path, model, FeetTable, FORMAT, PROBLEM, remedy, "feet")


def candidates(table: FeetTable, inclination: float, yaw: float) -> list[tuple[np.ndarray, str]]:
    """The table's placements near (inclination, yaw) (rad), nearest first, each with a label:
    the :data:`NEAR_INCLINATIONS` planned inclinations nearest the measured one (capped below
    each heading's edge) at each of the :data:`NEAR_YAWS` nearest headings, by distance in grid
    cells. Entries where IPOPT failed are left out; duplicates (the capped entries) once."""
    d_yaw = float(table.yaw[1] - table.yaw[0]) if len(table.yaw) > 1 else 2 * math.pi
    d_incl = float(table.inclination[1] - table.inclination[0]) if len(table.inclination) > 1 else 1.0
    off = np.abs((table.yaw - yaw + math.pi) % (2 * math.pi) - math.pi)
    out, seen = [], set()
    for j in np.argsort(off, kind="stable")[:NEAR_YAWS]:
        target = min(inclination, float(table.max_inclination[j]) - BELOW_EDGE)
        for i in np.argsort(np.abs(table.planned[j] - target), kind="stable")[:NEAR_INCLINATIONS]:
            key = (int(j), round(float(table.planned[j, i]), 9))
            if not table.ok[j, i] or key in seen:
                continue
            seen.add(key)
            cost = math.hypot(off[j] / d_yaw, abs(table.planned[j, i] - target) / d_incl)
            out.append((cost, table.feet[j, i], f"yaw {math.degrees(table.yaw[j]):.1f} deg, "
                                                f"{math.degrees(table.planned[j, i]):.2f} deg"))
    out.sort(key=lambda c: c[0])
    return [(np.array(f, dtype=float), label) for _, f, label in out]


@dataclass(frozen=True)
class FeetChoice:
    """What :func:`choose_feet` chose: the placement (None: refused), and why."""

    placement: Placement | None
    note: str
    tried: int


def choose_feet(model: "Model", table: FeetTable, joints, up, inclination: float, yaw: float) -> FeetChoice:
    """The placement for a measured slope (rad) from the robot at ``joints`` (6, 3, rad) under
    ``up`` (body frame): the first of :func:`candidates` whose feet, put on the ground
    (:func:`~hexopt.levelling.serial_placement.on_ground`), every leg reaches now and that
    :func:`~hexopt.levelling.serial_placement.levels`; None when none does (refused)."""
    cands = candidates(table, inclination, yaw)
    why = []
    for feet, label in cands:
        p = on_ground(model, feet, up, joints)
        if p.joints is None:
            why.append(f"{label}: a foot out of reach from the tilted body")
            continue
        ok, reason = levels(model, p.joints, up)
        if ok:
            return FeetChoice(p, f"table entry {label} {reason}", len(cands))
        why.append(f"{label}: {reason}")
    if not cands:
        return FeetChoice(None, "no entry near that heading was solved", 0)
    return FeetChoice(None, f"none of the {len(cands)} entries near it levels it ({'; '.join(why[:2])})",
                      len(cands))
