"""The repositioning plans written ahead of time: ``build/<model>/reposition.npz``.

``hexopt level --reposition`` chooses the hips that level the measured slope with the
repositioning NLP (:mod:`hexopt.levelling.reposition`, CasADi). The robot's install has no
CasADi, so the codegen step solves that NLP over a grid and writes the answers here; the robot
reads them with NumPy alone (``numpy.load``, no pickles)::

    yaw              (n_yaw,)            rad, headings from uphill, uniform over [0, 2π)
    inclination      (n_incl,)           rad, slopes 0, Δ, 2Δ, ... up to the steepest heading's
    margin_hips      (n_yaw, n_incl, 6)  the "margin" plan (RepositionNlp.solve_margin) at each
                                         grid point, at min(inclination, steepest − 0.1°)
    margin_ok        (n_yaw, n_incl)     IPOPT succeeded there
    knee_margin      (n_yaw, n_incl)     its knee margin, rad
    steepest_hips    (n_yaw, 6)          the "steepest" plan (RepositionNlp.solve) per heading
    max_inclination  (n_yaw,)            its slope, rad
    steepest_ok      (n_yaw,)
    model_sha256, format                 the model file's SHA-256 and :data:`FORMAT`

Every plan is solved from the model's stance (the pose the robot stands in before it steps).

The plans are not interpolated: a heading's best hips can jump between neighbouring headings
(at 90° from uphill the middle legs swing from one hip limit to the other), and a blend of two
plans levels neither slope. :func:`choose_hips` takes the nearest grid points instead and keeps
the first whose hips level the measured slope with the hips fixed (the closed form:
:func:`levels`); see docs/solver.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from hexopt.errors import RuntimeLibraryError
from hexopt.levelling.closed_form import solve_levelling_closed_form
from hexopt.robot import kinematics as kin
from hexopt.robot import tilt

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: The table's format; a table of another format is refused (rebuild).
FORMAT = 1
#: The table's file name in the build directory.
FILE_NAME = "reposition.npz"
#: Grid spacing the codegen step uses, rad (docs/solver.md: the plans barely change across a
#: cell: the chosen hips' knee margin is the live NLP's to 0.01° except next to 90° from uphill,
#: where the hips jump, up to 0.5° short).
YAW_STEP = math.radians(5.0)
INCLINATION_STEP = math.radians(1.0)
#: As :data:`hexopt.stepping.reposition_run.BELOW_STEEPEST_RAD`: a slope beyond a heading's
#: steepest is planned this far below it (rad).
BELOW_STEEPEST = math.radians(0.1)
#: A measured slope no hips of the nearby entries level is still planned (with the hips that
#: level the steepest slope) when it is at most this far beyond their reach, rad: the slope's
#: measurement error before the steps (0.3° on the as-built twin); beyond it, refused.
BEYOND_REACH = math.radians(1.0)
#: Residual tilt under which a slope counts as levelled, rad (as the fixed-hip envelope's).
LEVELLED_TILT = math.radians(0.01)


@dataclass(frozen=True)
class PlanTable:
    """The plans of one model over a (heading × inclination) grid (module doc; rad)."""

    model_sha256: str
    yaw: np.ndarray
    inclination: np.ndarray
    margin_hips: np.ndarray
    margin_ok: np.ndarray
    knee_margin: np.ndarray
    steepest_hips: np.ndarray
    max_inclination: np.ndarray
    steepest_ok: np.ndarray


def compute_table(model: "Model", *, yaw_step: float = YAW_STEP, inclination_step: float = INCLINATION_STEP,
                  progress: Callable[[int, int], None] | None = None) -> PlanTable:
    """Solve the repositioning NLP over the grid (CasADi; the codegen step calls this).

    Parameters
    ----------
    model : Model
    yaw_step, inclination_step : float
        Grid spacing, rad (the yaw grid covers [0, 2π) in whole steps).
    progress : callable, optional
        ``progress(done, total)`` after each heading.
    """
    from hexopt.levelling.reposition import RepositionNlp  # CasADi: the build machine only

    nlp = RepositionNlp(model)
    knees, hips = model.stance()
    yaws = np.arange(int(round(2 * math.pi / yaw_step))) * yaw_step
    steep = [nlp.solve(float(y), knees, hips) for y in yaws]
    top = max(s.max_inclination for s in steep)
    incls = np.arange(int(math.ceil(top / inclination_step)) + 1) * inclination_step
    m_hips = np.zeros((len(yaws), len(incls), len(model.leg_names)))
    m_ok, m_margin = np.zeros(m_hips.shape[:2], bool), np.zeros(m_hips.shape[:2])
    for j, (y, s) in enumerate(zip(yaws, steep)):
        cap = s.max_inclination - BELOW_STEEPEST
        for i, incl in enumerate(incls):
            if i and incls[i - 1] >= cap:  # planned at the cap already
                m_hips[j, i], m_ok[j, i], m_margin[j, i] = m_hips[j, i - 1], m_ok[j, i - 1], m_margin[j, i - 1]
                continue
            r = nlp.solve_margin(float(y), float(min(incl, cap)), knees, hips)
            m_hips[j, i], m_ok[j, i], m_margin[j, i] = r.hips, r.status == "Solve_Succeeded", r.knee_margin
        if progress is not None:
            progress(j + 1, len(yaws))
    return PlanTable(model_sha256=model.sha256, yaw=yaws, inclination=incls, margin_hips=m_hips,
                     margin_ok=m_ok, knee_margin=m_margin,
                     steepest_hips=np.array([s.hips for s in steep]),
                     max_inclination=np.array([s.max_inclination for s in steep]),
                     steepest_ok=np.array([s.status == "Solve_Succeeded" for s in steep]))


def write_table(table: PlanTable, path: str | Path) -> Path:
    """Write ``table`` as an ``.npz`` (no pickled objects); returns the path."""
    path = Path(path)
    arrays = {f.name: np.asarray(getattr(table, f.name)) for f in fields(table)}
    arrays["model_sha256"] = np.array(table.model_sha256)
    with open(path, "wb") as fh:  # np.savez on a name would append ".npz"
        np.savez(fh, format=np.array(FORMAT), **arrays)
    return path


def read_table(path: str | Path, model: "Model") -> PlanTable:
    """The table at ``path``, checked against ``model``.

    Raises
    ------
    hexopt.RuntimeLibraryError
        Missing, unreadable, of another format, or made from another model file (stale): one
        line naming the file and saying to rebuild.
    """
    path = Path(path)
    remedy = (f"rebuild it: `python -m hexopt.codegen {model.path} -o {path.parent}` (or `make solver`; "
              f"on the robot: copy {path.parent} from the build machine)")
    return read_npz_table(path, model, PlanTable, FORMAT, None, remedy, "hips")


def read_npz_table(path: Path, model: "Model", table_cls, fmt: int, problem: str | None, remedy: str,
                   what: str):
    """A table written ahead of time by the codegen step (``np.savez``: a ``format``, with
    ``problem`` the legs' kind it is for, and each field of the dataclass ``table_cls``, the
    first the format), checked as the robot must before it acts on it: present, readable, this
    format (and kind), every field there, made from ``model``'s file (its sha256). ``what`` the
    table's plans, named in the stale line ("hips", "feet").

    Raises
    ------
    hexopt.RuntimeLibraryError
        One line naming the file, what is wrong and ``remedy``.
    """
    if not path.is_file():
        raise RuntimeLibraryError(f"hexopt level --reposition: {path} is missing; {remedy}")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise RuntimeLibraryError(f"{path} is unreadable ({exc}); {remedy}") from None
    got, kind = data.get("format"), data.get("problem")
    if (got is None or got.shape != () or int(got) != fmt
            or (problem is not None and (kind is None or str(kind) != problem))):
        legs = "" if problem is None else f" for {None if kind is None else str(kind)!r} legs"
        reads = f"{fmt}" if problem is None else f"{fmt} for {problem!r}"
        raise RuntimeLibraryError(f"{path} has format {None if got is None else got.tolist()!r}{legs}, this "
                                  f"hexopt reads {reads}; {remedy}")
    names = [f.name for f in fields(table_cls)]
    missing = [n for n in names if n not in data]
    if missing:
        raise RuntimeLibraryError(f"{path} lacks {', '.join(missing)}; {remedy}")
    stamp = str(data["model_sha256"])
    if stamp != model.sha256:
        raise RuntimeLibraryError(f"{path} was made from another model file (sha256 {stamp[:12]}...) "
                                  f"than {model.path} (sha256 {model.sha256[:12]}...): its {what} would "
                                  f"level another robot; {remedy}")
    return table_cls(**{n: data[n] for n in names[1:]}, model_sha256=stamp)


def levels(model: "Model", knees, hips, inclination: float, yaw: float) -> bool:
    """Whether the robot with these hips (rad) and knees levels a slope of ``inclination`` at
    ``yaw`` (rad) with the hips fixed: the closed form reaches it (a sufficient test; the
    feet's plane taken as the ground, as :func:`hexopt.levelling.envelope.levelable` does)."""
    knees, hips = np.asarray(knees, float), np.asarray(hips, float)
    n_feet, _ = tilt.fit_plane(kin.feet(model, knees, hips))
    r = solve_levelling_closed_form(model, knees, hips, tilt.up_on_slope(inclination, yaw, n_feet))
    return bool(r.reachable and r.residual_tilt < LEVELLED_TILT)


def reach(model: "Model", knees, hips, yaw: float, *, tol: float = math.radians(0.01)) -> float:
    """The steepest slope at ``yaw`` these hips level by :func:`levels` (bisection), rad."""
    lo, hi = 0.0, math.radians(45.0)
    if not levels(model, knees, hips, lo, yaw):
        return -1.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if levels(model, knees, hips, mid, yaw) else (lo, mid)
    return lo


def _nearest_yaws(table: PlanTable, yaw: float, n: int = 2) -> list[int]:
    """Indices of the ``n`` grid headings nearest ``yaw`` (rad; around the circle), nearest first."""
    d = np.abs((table.yaw - yaw + math.pi) % (2 * math.pi) - math.pi)
    return [int(j) for j in np.argsort(d, kind="stable")[:n]]


def candidates(table: PlanTable, inclination: float, yaw: float, mode: str = "margin") -> list[tuple[np.ndarray, str]]:
    """The table's hips near (inclination, yaw) (rad), nearest first, each with a label.

    ``mode`` "margin": the margin plans at the two nearest headings and the two inclinations
    around the measured one (the plan's inclination is capped below each heading's steepest),
    then the steepest plans of those headings; "steepest": the steepest plans of the three
    nearest headings. Entries where IPOPT failed are left out.
    """
    if mode not in ("margin", "steepest"):
        raise ValueError(f"mode: expected 'margin' or 'steepest', got {mode!r}")
    d_yaw = float(table.yaw[1] - table.yaw[0])
    d_incl = float(table.inclination[1] - table.inclination[0])
    out = []
    for j in _nearest_yaws(table, yaw, 2 if mode == "margin" else 3):
        dy = abs((table.yaw[j] - yaw + math.pi) % (2 * math.pi) - math.pi) / d_yaw
        label = f"yaw {math.degrees(table.yaw[j]):.1f} deg"
        if mode == "margin":
            planned = np.minimum(table.inclination, table.max_inclination[j] - BELOW_STEEPEST)
            target = min(inclination, float(table.max_inclination[j]) - BELOW_STEEPEST)
            for i in np.argsort(np.abs(planned - target), kind="stable")[:2]:
                if table.margin_ok[j, i]:
                    out.append((math.hypot(dy, abs(planned[i] - target) / d_incl), table.margin_hips[j, i],
                                f"{label}, {math.degrees(planned[i]):.2f} deg (margin)"))
        if table.steepest_ok[j]:
            out.append((dy + (10.0 if mode == "margin" else 0.0), table.steepest_hips[j],
                        f"{label} (steepest, {math.degrees(table.max_inclination[j]):.2f} deg)"))
    out.sort(key=lambda c: c[0])
    return [(np.array(h, dtype=float), label) for _, h, label in out]


@dataclass(frozen=True)
class Choice:
    """What :func:`choose_hips` chose: ``hips`` (rad) or None (refused), and why."""

    hips: np.ndarray | None
    note: str
    tried: int


def choose_hips(model: "Model", table: PlanTable, knees, inclination: float, yaw: float,
                mode: str = "margin") -> Choice:
    """The hips for a measured slope (rad): the first of :func:`candidates` that
    :func:`levels` it from ``knees``; none: the candidate of the steepest :func:`reach`, if
    the slope is at most :data:`BEYOND_REACH` beyond it (the slope as measured can be off),
    else None (refused)."""
    cands = candidates(table, inclination, yaw, mode)
    for hips, label in cands:
        if levels(model, knees, hips, inclination, yaw):
            return Choice(hips, f"table entry {label} levels it", len(cands))
    if not cands:
        return Choice(None, "no entry near that heading was solved", 0)
    reaches = [reach(model, knees, h, yaw) for h, _ in cands]
    best = int(np.argmax(reaches))
    top = math.degrees(reaches[best])
    if inclination - reaches[best] <= BEYOND_REACH:
        return Choice(cands[best][0], f"beyond the reach of every entry near it; the steepest, "
                                      f"{cands[best][1]}, levels {top:.2f} deg", len(cands))
    return Choice(None, f"none of the {len(cands)} entries near it levels it (the steepest "
                        f"reaches {top:.2f} deg)", len(cands))
