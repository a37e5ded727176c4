"""``python -m hexopt.bench.serial_walk_speed [MODEL] [--twin]``: the fastest 3-DOF walk on the
flat and on a slope (docs/walking.md, "The 3-DOF gait"): per ground, the gait the statics
choose, its stride and timing, speed, and every pattern's worst torque (about 20 s); with
``--twin`` each fastest walk is also played open loop on the MuJoCo twin, as drawn and as
built (build seed 0), four cycles: the distance it walked against the plan's and the body's
tilt (about 10 s more).

Exit 0 with the table; 2 with one ``error:`` line for a model that cannot be read or is not a
``serial-3dof`` one, or a bad option.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from hexopt.errors import HexoptError
from hexopt.robot.leg_kinds import SERIAL_3DOF
from hexopt.robot.model import load_model
from hexopt.walking import serial_gait as sg
from hexopt.walking.serial_plan import plan
from hexopt.walking.serial_speed import fastest

DEFAULT_MODEL = "models/freenove_big_hexapod.toml"
#: (label, inclination deg, yaw deg: the walking direction from uphill).
GROUNDS = (("flat", 0.0, 0.0), ("5 deg up", 5.0, 0.0), ("5 deg across", 5.0, 90.0), ("5 deg down", 5.0, 180.0))


#: Cycles the twin walks (after a second standing at the plan's first pose).
TWIN_CYCLES = 4


def play_on_twin(model, walk, build_seed: int | None) -> str:
    """One line: ``walk`` (a WalkPlan) sent tick by tick through the Maestro driver to the
    twin on its ground (as drawn, or as built from ``build_seed``), open loop (no IMU trim)."""
    from hexopt.servo import Maestro, ServoMap  # noqa: PLC0415 - the twin only with --twin
    from hexopt.sim.as_built import draw  # noqa: PLC0415
    from hexopt.sim.twin import MAESTRO_REPLY_TIMEOUT_S, Twin  # noqa: PLC0415

    g, grnd, smap = walk.gait, walk.ground, ServoMap(model)
    names = model.legs[0].joint_names
    build = None if build_seed is None else draw(model, build_seed)
    with Twin(model, inclination=grnd.inclination, yaw=grnd.yaw - grnd.heading, seed=1,
              stance=walk.joints[0], build=build) as tw, \
            Maestro(tw.maestro_port, timeout=MAESTRO_REPLY_TIMEOUT_S) as maestro:
        tw.settle(1.0)
        start, tilt = tw.body_position().copy(), []
        for q in walk.joints[1:]:
            maestro.set_targets(smap.targets(joints={j: q[:, k] for k, j in enumerate(names)}))
            tw.clock.advance(g.tick_s)
            tilt.append(math.degrees(tw.body_tilt()))
        moved = float(np.linalg.norm(tw.body_position() - start))
        touched = tw.body_touches_ground() or bool(tw.links_touching_ground())
    span = (len(walk.joints) - 1) * g.tick_s
    what = "as drawn" if build_seed is None else f"as built (build {build_seed})"
    return (f"twin {what}: {moved / span * 1e2:.2f} cm/s ({moved / (g.speed_m_s * span) * 100:.0f} % of the plan's), "
            f"body tilt max {max(tilt):.2f} deg, mean {float(np.mean(tilt)):.2f} deg"
            f"{', a link or the body touched the ground' if touched else ''}")


def report(model, inclination_deg: float, yaw_deg: float, step_height_m: float | None,
           twin: bool = False) -> list[str]:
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
    if twin:
        walk = plan(model, g, grnd, cycles=TWIN_CYCLES)
        lines += [f"  {play_on_twin(model, walk, seed)}" for seed in (None, 0)]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hexopt.bench.serial_walk_speed", description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default=DEFAULT_MODEL, help=f"a serial-3dof model file (default {DEFAULT_MODEL})")
    ap.add_argument("--step-height-mm", type=float, default=None,
                    help="peak lift of a swinging foot (default: half the stance's clearance)")
    ap.add_argument("--twin", action="store_true", help="also play each fastest walk on the MuJoCo twin")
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
            print("\n".join(report(model, incl, yaw, height, args.twin)))
    except (HexoptError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
