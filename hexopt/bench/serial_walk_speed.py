"""``python -m hexopt.bench.serial_walk_speed [MODEL]``: the fastest 3-DOF walk on the flat and
on a slope (docs/walking.md, "The 3-DOF gait"): per ground, the gait the statics choose, its
stride and timing, speed, and every pattern's worst torque; no timing, a few seconds.

Exit 0 with the table; 2 with one ``error:`` line for a model that cannot be read or is not a
``serial-3dof`` one, or a bad option.
"""

from __future__ import annotations

import argparse
import math
import sys

from hexopt.errors import HexoptError
from hexopt.robot.leg_kinds import SERIAL_3DOF
from hexopt.robot.model import load_model
from hexopt.walking import serial_gait as sg
from hexopt.walking.serial_speed import fastest

DEFAULT_MODEL = "models/freenove_big_hexapod.toml"
#: (label, inclination deg, yaw deg: the walking direction from uphill).
GROUNDS = (("flat", 0.0, 0.0), ("5 deg up", 5.0, 0.0), ("5 deg across", 5.0, 90.0), ("5 deg down", 5.0, 180.0))


def report(model, inclination_deg: float, yaw_deg: float, step_height_m: float | None) -> list[str]:
    """The lines of one ground's result."""
    grnd = sg.ground(model, math.radians(inclination_deg), math.radians(yaw_deg))
    best, _ = fastest(model, grnd, step_height_m=step_height_m)
    if best is None:
        return ["  no stride walks here"]
    g = best.gait
    lines = [f"  {g.pattern.name}: stride {g.stride_m * 1e3:.0f} mm, slot {g.ticks_per_slot} ticks "
             f"({g.swing_s:.2f} s), period {g.period_s:.2f} s, step height {g.step_height_m * 1e3:.1f} mm: "
             f"{g.speed_m_s * 1e2:.2f} cm/s"]
    lines += ["  " + line for line in best.choice.describe().splitlines()]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hexopt.bench.serial_walk_speed", description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default=DEFAULT_MODEL, help=f"a serial-3dof model file (default {DEFAULT_MODEL})")
    ap.add_argument("--step-height-mm", type=float, default=None,
                    help="peak lift of a swinging foot (default: half the stance's clearance)")
    args = ap.parse_args(argv)
    try:
        model = load_model(args.model)
        if model.leg_kind != SERIAL_3DOF:
            raise HexoptError(f"{args.model}: not a serial-3dof model (legs kind {model.leg_kind})")
        height = None if args.step_height_mm is None else args.step_height_mm * 1e-3
        if height is not None and not (math.isfinite(height) and height > 0):
            raise HexoptError(f"--step-height-mm: must be a positive number, got {args.step_height_mm!r}")
        for label, incl, yaw in GROUNDS:
            print(f"{label}:")
            print("\n".join(report(model, incl, yaw, height)))
    except (HexoptError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
