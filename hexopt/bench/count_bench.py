"""The coarse steps of PCA9685 boards against the tight band, side by side: the Freenove robot on
its two boards at 50 Hz with each joint's nearest count and with the counts chosen for the
plane (:func:`hexopt.levelling.count_choice.choose_pulses`), and on its Mini Maestro 24 (quarter
µs), the same robots and yaws in one run (docs/pca9685.md, "Coarse steps and the tight band").

``python -m hexopt.bench.count_bench [--yaws N] [--build-seeds 0,1,3] [--jobs N] [--json FILE]``:
the robot as drawn and each build seed as built and calibrated (its calibration cached as the
twin benchmark caches it; a build whose calibration is refused is left out and said so), Fig.
7's 7.6° slope, random yaws (the twin benchmark's generator), bands ±0.3° and ±0.035°. A run
that does not end in the band counts as failed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

import numpy as np

from hexopt.bench.twin_job import TwinJob, calibrate_builds, with_calibration_text

PCA9685 = "models/freenove_big_hexapod_pca9685.toml"
MAESTRO = "models/freenove_big_hexapod.toml"
#: (name, model file, count choice) of each column.
CONTROLLERS = (("PCA9685, nearest counts", PCA9685, False), ("PCA9685, counts for the plane", PCA9685, True),
               ("Maestro", MAESTRO, True))
BANDS_DEG = (0.3, 0.035)
SLOPE_DEG = 7.6
SEED = 2026


@dataclasses.dataclass(frozen=True)
class CountJob:
    """One levelling run: the twin job and whether the path ends on counts for the plane."""

    job: TwinJob
    count_choice: bool


def _run(task: CountJob) -> dict:
    from hexopt.runner import RunnerConfig
    from hexopt.sim.level_run import run_on_twin

    model, cal = task.job.load()
    cfg = RunnerConfig(tolerance=math.radians(task.job.band_deg), method=task.job.method,
                       count_choice=task.count_choice)
    run = run_on_twin(model, config=cfg, **task.job.twin_args(cal))
    s = run.summary
    return {"success": bool(s.success), "iterations": s.iterations, "true_tilt_deg": run.true_tilt_deg}


def _jobs(robots: dict, yaws) -> list:
    """Every (column, robot, band, yaw) run; ``robots``: ``{column model: [(label, build seed, path)]}``."""
    out = []
    for name, path, choice in CONTROLLERS:
        for label, bs, cal in robots[path]:
            for band in BANDS_DEG:
                for i, yaw in enumerate(yaws):
                    job = TwinJob(path, SLOPE_DEG, float(yaw), seed=i, build_seed=bs, calibration_path=cal,
                                  robot=label, band_deg=band, method="compiled")
                    out.append((name, label, band, CountJob(job, choice)))
    return out


def _robots(executor, build_seeds, warn) -> dict:
    """Per model file the robots: as drawn, and each build seed as built and calibrated."""
    from hexopt.robot.model import load_model

    keys = [(path, bs) for path in (PCA9685, MAESTRO) for bs in build_seeds]
    models = {path: load_model(path) for path in (PCA9685, MAESTRO)}
    paths = calibrate_builds(executor, [(models[path], bs) for path, bs in keys])
    out = {path: [("as drawn", None, None)] for path in models}
    for (path, bs), cal in zip(keys, paths):
        if cal.startswith("error:"):
            warn(f"{models[path].name} build seed {bs}: {cal}")
            continue
        out[path].append((f"build {bs}, calibrated", bs, cal))
    return out


def table(rows: list) -> str:
    """Success, iterations (median) and true tilt (median/max over all runs) per column, robot
    and band."""
    lines = [f"{'controller':<30} {'robot':<22} {'band':>7} {'success':>8} {'iter med':>8} {'true tilt deg med/max':>22}"]
    keys = dict.fromkeys((r["controller"], r["robot"], r["band_deg"]) for r in rows)
    for c, robot, band in keys:
        rs = [r for r in rows if (r["controller"], r["robot"], r["band_deg"]) == (c, robot, band)]
        ok = [r for r in rs if r["success"]]
        tilt = [r["true_tilt_deg"] for r in rs]
        it = f"{np.median([r['iterations'] for r in ok]):g}" if ok else "-"
        lines.append(f"{c:<30} {robot:<22} {'+-' + format(band, 'g'):>7} {len(ok) / len(rs):>8.0%} {it:>8} "
                     f"{np.median(tilt):>10.3f}/{max(tilt):.3f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    from hexopt.bench.twin_bench import parse_build_seeds
    from hexopt.sweep import add_sweep_arguments, sweep_options

    p = argparse.ArgumentParser(prog="python -m hexopt.bench.count_bench", description=__doc__.splitlines()[0])
    p.add_argument("--yaws", type=int, default=10, help="random yaws per robot and band (default 10)")
    p.add_argument("--build-seeds", default="0,1,3", help="robots as built and calibrated (default 0,1,3)")
    p.add_argument("--json", metavar="FILE", help="write every run as JSON")
    add_sweep_arguments(p, what="runs")
    args = p.parse_args(argv)
    try:
        seeds = parse_build_seeds(args.build_seeds)
    except ValueError as exc:
        print(f"error: --build-seeds: {exc}", file=sys.stderr)
        return 2
    opts = sweep_options(args)
    yaws = np.random.default_rng(SEED).uniform(-math.pi, math.pi, args.yaws)
    with opts.executor() as ex:
        robots = _robots(ex, seeds, lambda msg: print(f"  {msg}", file=sys.stderr))
        runs = _jobs(robots, yaws)
        results = ex.map(_run, with_count_text([r[3] for r in runs]), what="runs", **opts.stream_args())
    rows = [{"controller": c, "robot": robot, "band_deg": band, "yaw_deg": round(math.degrees(t.job.yaw), 3), **res}
            for (c, robot, band, t), res in zip(runs, results)]
    print(table(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"slope_deg": SLOPE_DEG, "build_seeds": seeds, "runs": rows}, f, indent=1)
        print(f"wrote {args.json}")
    return 0


def with_count_text(tasks) -> list:
    """``tasks`` with each job's calibration text inside (a worker elsewhere needs no file)."""
    jobs = with_calibration_text([t.job for t in tasks])
    return [dataclasses.replace(t, job=j) for t, j in zip(tasks, jobs)]


if __name__ == "__main__":
    sys.exit(main())
