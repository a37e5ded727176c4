"""Step 4b of codegen for a ``serial-3dof`` model: ``serial_reposition.npz``, where the feet
stand to level each slope, written ahead of time.

``hexopt level --reposition`` on the robot (no CasADi) picks its placement from this table
(:mod:`hexopt.levelling.serial_plan_table`); the 3-DOF repositioning NLP
(:mod:`hexopt.levelling.serial_reposition`) is solved here over the grid (36 headings and 36
inclinations of the Freenove robot: some 1,500 IPOPT solves of 10-20 ms). The manifest lists the file (``reposition_table``: name,
SHA-256, format, grid); the table carries the model file's SHA-256, its format and its leg kind
itself, which the robot checks.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

from hexopt.codegen.sources import sha256_file
from hexopt.levelling import serial_plan_table as spt

if TYPE_CHECKING:
    from hexopt.robot.model import Model


def write(model: "Model", out_dir: str | Path, **grid) -> dict:
    """Solve the grid (keywords: :func:`~hexopt.levelling.serial_plan_table.compute_table`'s
    steps), write ``out_dir/serial_reposition.npz``; returns the manifest's entry (with
    ``seconds``, the time it took)."""
    t0 = time.perf_counter()
    table = spt.compute_table(model, **grid)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    path = spt.write_table(table, Path(out_dir) / spt.FILE_NAME)
    step = (lambda a: round(math.degrees(float(a[1] - a[0])), 6) if len(a) > 1 else None)
    return {"file": path.name, "sha256": sha256_file(path), "format": spt.FORMAT, "problem": spt.PROBLEM,
            "yaw_step_deg": step(table.yaw), "inclination_step_deg": step(table.inclination),
            "shape": list(table.ok.shape), "seconds": round(time.perf_counter() - t0, 1)}


def stale_reason(build_dir: str | Path, model: "Model") -> str | None:
    """Why ``build_dir``'s table is not the one for ``model`` (None if it is)."""
    from hexopt.errors import RuntimeLibraryError

    try:
        spt.read_table(Path(build_dir) / spt.FILE_NAME, model)
    except RuntimeLibraryError as exc:
        return f"3-DOF repositioning table: {exc}".split("; rebuild")[0]
    return None
