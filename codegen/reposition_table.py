"""Step 4b of codegen: ``reposition.npz``, the repositioning plans written ahead of time.

``hexopt level --reposition`` on the robot (no CasADi) picks its hips from this table
(:mod:`hexopt.levelling.plan_table`); the repositioning NLP is solved here over the grid. The
manifest lists the file (``reposition_table``: name, SHA-256, format, grid); the table carries
the model file's SHA-256 and its format itself, which the robot checks. Rod-linkage models
(the repositioning NLP is 2-DOF; a 3-DOF model's table: :mod:`hexopt.codegen.serial_reposition_table`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

from hexopt.codegen.sources import sha256_file
from hexopt.levelling import plan_table as pt

if TYPE_CHECKING:
    from hexopt.robot.model import Model


def write(model: "Model", out_dir: str | Path) -> dict:
    """Solve the grid, write ``out_dir/reposition.npz``; returns the manifest's entry (with
    ``seconds``, the time it took)."""
    t0 = time.perf_counter()
    table = pt.compute_table(model)
    path = pt.write_table(table, Path(out_dir) / pt.FILE_NAME)
    return {"file": path.name, "sha256": sha256_file(path), "format": pt.FORMAT,
            "yaw_step_deg": round(math.degrees(float(table.yaw[1] - table.yaw[0])), 6),
            "inclination_step_deg": round(math.degrees(float(table.inclination[1] - table.inclination[0])), 6),
            "shape": list(table.margin_hips.shape[:2]),
            "seconds": round(time.perf_counter() - t0, 1)}


def stale_reason(build_dir: str | Path, model: "Model") -> str | None:
    """Why ``build_dir``'s table is not the one for ``model`` (None if it is)."""
    from hexopt.errors import RuntimeLibraryError

    try:
        pt.read_table(Path(build_dir) / pt.FILE_NAME, model)
    except RuntimeLibraryError as exc:
        return f"repositioning table: {exc}".split("; rebuild")[0]
    return None
