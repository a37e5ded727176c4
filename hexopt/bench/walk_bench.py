"""The walking benchmark and its targets: ``hexopt walk-bench`` / ``make bench-walk``.

Cases, each a 1 m walk (``--distance``) on the twin behind the real drivers::

    up, across, down   5° plane slope at yaw 0, 90, 180 (heading 0: forward)
    ramp               0.3 m flat, 0.2 m of transition, then 5° (up: yaw 0)
    ramp across        the same walked across the slope (yaw 90): the transition is a twist
    7.6 up/across/down the paper's slope: how far it gets and what stops it
    7.6 yaw 45         ... and at the diagonal, beyond the walking envelope (below)
    S3111 flat, 5 up   the paper's own servos (models/paper_hexapod.toml) on flat ground and 5°

on the robot as built with its calibration (build seed 0, the calibration cached like the
levelling benchmark's: :func:`hexopt.bench.twin_job.calibration_path`) and as drawn. The targets
(:data:`TARGETS`): speed ≥ 1.5 cm/s, true tilt rms ≤ 0.5° and max ≤ 1.5°, never falling, foot
slip ≤ 5 mm per stride (median over every stance). Figures, not tests: nothing asserts.

**Other models, side by side** (``--model FILE``, repeatable, either leg kind): the cases
but the S3111 ones (which are their own model's) walked on each model instead of
:data:`WALK_MODEL`, every walk of every model one sweep (:mod:`hexopt.sweep`), each model
calibrated once (build seed 0, cached); each model's table, then one table of all of them side
by side (:mod:`hexopt.bench.walk_sides`: speed, true tilt, slip, tick cost). 3-DOF legs walk on
one plane, so the ramp cases are not walked on them (the table says so). JSON: one ``--model``
the default run's document; several ``{"targets", "models": {name: document}, "side_by_side"}``.

**The walking envelope.** The steepest slope the body can walk level on, per yaw, from the
knees' stroke alone (:func:`hexopt.walking.legs.steepest_walkable`: the height window leaves
the full 12 mm lift, or the least 5 mm clearance), printed after a rod-linkage model's table.

**The control loop's cost.** Every tick of every run records its wall time from the IMU
samples in hand to the last Set Target written (the trim, the gait, each leg's closed form,
the limits, the serial write to the pty: everything the Python runner does per tick except
waiting for the IMU's next samples, which on a robot is the 50 Hz pacing itself and on the
twin is the physics). The table gives its median, 99th percentile and maximum over all ticks,
and the share of the 20 ms period that leaves (on a robot add the I²C reads, ~0.6 ms for two
14-byte bursts at 400 kHz).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from dataclasses import dataclass, field

import numpy as np

from hexopt.bench.twin_job import AS_DRAWN, CALIBRATED, TwinJob, calibrate_builds, with_calibration_text
from hexopt.sweep import add_sweep_arguments, sweep_options

#: The walking targets on the twin.
TARGETS = {"speed_m_s": 0.015, "true_tilt_rms_deg": 0.5, "true_tilt_max_deg": 1.5,
           "foot_slip_median_mm": 5.0}
WALK_MODEL = "models/paper_hexapod_hs645mg.toml"
S3111_MODEL = "models/paper_hexapod.toml"
#: (name, model, slope deg, yaw deg, terrain)
CASES = (("up", WALK_MODEL, 5.0, 0.0, None), ("across", WALK_MODEL, 5.0, 90.0, None),
         ("down", WALK_MODEL, 5.0, 180.0, None), ("ramp", WALK_MODEL, 5.0, 0.0, "ramp"),
         ("ramp across", WALK_MODEL, 5.0, 90.0, "ramp"),
         ("7.6 up", WALK_MODEL, 7.6, 0.0, None), ("7.6 across", WALK_MODEL, 7.6, 90.0, None),
         ("7.6 down", WALK_MODEL, 7.6, 180.0, None), ("7.6 yaw 45", WALK_MODEL, 7.6, 45.0, None),
         ("S3111 flat", S3111_MODEL, 0.0, 0.0, None),
         ("S3111 5 up", S3111_MODEL, 5.0, 0.0, None))
#: The 20 ms period of the 50 Hz loop, ms.
PERIOD_MS = 20.0


def walk_job(case: tuple, robot: str, calibration_path, distance_m: float, model_path: str | None = None) -> TwinJob:
    """The :class:`~hexopt.bench.twin_job.TwinJob` of one :data:`CASES` entry on ``robot``
    (the robot as built: build seed 0), on ``model_path`` (default: the case's own model)."""
    name, own_model, slope, yaw, terrain = case
    return TwinJob(model_path or own_model, slope, math.radians(yaw), build_seed=None if robot == AS_DRAWN else 0,
                   calibration_path=calibration_path, robot=robot, case=name, terrain=terrain,
                   distance_m=distance_m)


def walk_run(job: TwinJob) -> dict:
    """One walk (a sweep's task)."""
    from hexopt.sim.walk_run import walk_on_twin
    from hexopt.walking.walker import WalkConfig

    model, cal = job.load()
    name, _, slope, yaw, terrain = next(c for c in CASES if c[0] == job.case)
    w = walk_on_twin(model, walk=WalkConfig(distance_m=job.distance_m), terrain=terrain, **job.twin_args(cal))
    s = w.summary
    out = {k: getattr(s, k) for k in ("outcome", "message", "distance_m", "odometry_m", "speed_m_s",
                                      "true_tilt_rms_deg", "true_tilt_max_deg", "roll_rms_deg",
                                      "pitch_rms_deg", "tilt_max_deg", "fell", "foot_slip_median_mm",
                                      "max_foot_slip_mm", "body_height_mm", "lift_mm")}
    out.update(case=name, robot=job.robot, model=model.name, slope_deg=slope, yaw_deg=yaw,
               terrain=terrain or "plane", wall_s=w.wall_s, tick_ms=list(s.tick_ms))
    return out


def passes(row: dict) -> bool:
    """Every target of :data:`TARGETS` met, walked the distance, not fallen."""
    if row["outcome"] != "done" or row["fell"]:
        return False
    get = (lambda k: row.get(k) if row.get(k) is not None else math.inf)
    return (row["speed_m_s"] >= TARGETS["speed_m_s"] and get("true_tilt_rms_deg") <= TARGETS["true_tilt_rms_deg"]
            and get("true_tilt_max_deg") <= TARGETS["true_tilt_max_deg"]
            and get("foot_slip_median_mm") <= TARGETS["foot_slip_median_mm"])


def tick_figures(rows) -> dict:
    """Median, 99th percentile and max of every tick's cost over ``rows``, ms."""
    ticks = sorted(t for r in rows for t in r["tick_ms"])
    if not ticks:
        return {}
    p99 = ticks[min(len(ticks) - 1, int(0.99 * len(ticks)))]
    return {"ticks": len(ticks), "median_ms": statistics.median(ticks), "p99_ms": p99, "max_ms": ticks[-1],
            "over_period": sum(1 for t in ticks if t > PERIOD_MS),
            "period_ms": PERIOD_MS, "median_share_of_period": statistics.median(ticks) / PERIOD_MS}


def walking_envelope(model_path: str = WALK_MODEL, step_deg: float = 15.0) -> dict:
    """``{yaw deg: (steepest with the full lift, with the least clearance) deg}`` over 0..180°
    (the envelope is symmetric about the fall line)."""
    from hexopt.robot.model import load_model
    from hexopt.stepping.step import StepConfig
    from hexopt.walking import legs
    from hexopt.walking.walker import WalkConfig

    model, w = load_model(model_path), WalkConfig()
    out = {}
    for yaw in np.arange(0.0, 180.0 + 1e-9, step_deg):
        out[float(yaw)] = tuple(math.degrees(legs.steepest_walkable(model, math.radians(yaw), lift,
                                                                    amplitude=w.amplitude, margin=w.knee_margin_m))
                                for lift in (w.lift_m, StepConfig().min_clearance_m))
    return out


def format_envelope(env: dict) -> str:
    yaws = list(env)
    return "\n".join(["walking envelope (steepest level walk, deg):",
                      "  yaw (deg)       " + " ".join(f"{y:>5.0f}" for y in yaws),
                      "  12 mm lift      " + " ".join(f"{env[y][0]:>5.2f}" for y in yaws),
                      "  5 mm clearance  " + " ".join(f"{env[y][1]:>5.2f}" for y in yaws)])


def format_table(rows) -> str:
    f = (lambda v, fmt: "-" if v is None else fmt.format(v))
    head = (f"{'case':<12} {'robot':<20} {'outcome':<8} {'dist m':>6} {'cm/s':>5} {'tilt rms':>8} "
            f"{'tilt max':>8} {'slip med':>8} {'slip max':>8} {'fell':>4} pass")
    out = [head, "-" * len(head)]
    for r in rows:
        out.append(f"{r['case']:<12} {r['robot']:<20} {r['outcome']:<8} {r['distance_m']:>6.3f} "
                   f"{100 * r['speed_m_s']:>5.2f} {f(r['true_tilt_rms_deg'], '{:>8.2f}')} "
                   f"{f(r['true_tilt_max_deg'], '{:>8.2f}')} {f(r['foot_slip_median_mm'], '{:>8.2f}')} "
                   f"{f(r['max_foot_slip_mm'], '{:>8.2f}')} {'yes' if r['fell'] else 'no':>4} "
                   f"{'yes' if passes(r) else 'no'}")
        if r["outcome"] != "done":
            out.append(f"{'':<12} -> {r['message'][:150]}")
    t = tick_figures(rows)
    if t:
        out.append(f"tick cost (Python runner, {t['ticks']} ticks): median {t['median_ms']:.2f} ms, p99 "
                   f"{t['p99_ms']:.2f} ms, max {t['max_ms']:.2f} ms of the {PERIOD_MS:g} ms period "
                   f"({100 * t['median_share_of_period']:.1f} % at the median; {t['over_period']} over it)")
    return "\n".join(out)


def add_walk_bench_parser(sub) -> None:
    p = sub.add_parser("walk-bench", help="walking benchmark on the twin: the walking targets and the tick cost",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--distance", type=float, default=1.0, metavar="M", help="each walk, m (default 1)")
    p.add_argument("--robots", default="calibrated,drawn",
                   help="comma list of calibrated (as built, build seed 0, its calibration) and drawn")
    p.add_argument("--cases", default=None,
                   help="comma list of the cases to run (default all; with --model every case but "
                        "the S3111 ones, which are their own model's)")
    p.add_argument("--model", action="append", default=None, metavar="FILE",
                   help=f"walk the cases on this model instead of {WALK_MODEL} (either leg kind); repeat "
                        "it to walk several models in the same sweep, side by side")
    p.add_argument("--json", metavar="FILE", help="write every row here")
    add_sweep_arguments(p, what="walks")
    p.set_defaults(func=run)


@dataclass(frozen=True)
class Plan:
    """What one ``walk-bench`` run walks: ``robots``; ``walks`` as (case, model path) pairs;
    ``models`` ``{model path: (name, leg kind)}`` of the ``--model`` files in order (empty:
    the cases' own models); ``not_run`` ``{model name: {case: why}}``: cases a leg kind does
    not walk."""

    robots: list
    walks: list
    models: dict = field(default_factory=dict)
    not_run: dict = field(default_factory=dict)


def plan_walks(robots_arg: str, cases_arg: str | None, model_paths) -> Plan:
    """The walks of ``--robots``, ``--cases`` and ``--model`` (:class:`Plan`).

    Raises
    ------
    HexoptError
        An unknown robot or case, a case of its own model asked for with ``--model``, the
        same model twice.
    """
    from hexopt.errors import HexoptError
    from hexopt.robot.leg_kinds import SERIAL_3DOF
    from hexopt.robot.model import load_model

    robots = [{"calibrated": CALIBRATED, "drawn": AS_DRAWN}.get(r.strip()) for r in robots_arg.split(",")]
    if None in robots:
        raise HexoptError(f"--robots: calibrated and/or drawn, got {robots_arg!r}")
    own = [c[0] for c in CASES if c[1] != WALK_MODEL]  # cases of a model of their own
    default = [c[0] for c in CASES if not model_paths or c[0] not in own]
    wanted = default if cases_arg is None else [c.strip() for c in cases_arg.split(",")]
    cases = [c for c in CASES if c[0] in wanted]
    if len(cases) != len(wanted):
        raise HexoptError(f"--cases: known cases are {', '.join(c[0] for c in CASES)}; got {cases_arg!r}")
    if not model_paths:
        return Plan(robots, [(c, c[1]) for c in cases])
    if any(c[0] in own for c in cases):
        raise HexoptError(f"--cases: {', '.join(c[0] for c in cases if c[0] in own)} walk their own model "
                          f"({S3111_MODEL}), not one of --model")
    models = {}
    for path in model_paths:
        m = load_model(path)
        if any(name == m.name for name, _ in models.values()):
            raise HexoptError(f"--model: {m.name} given twice")
        models[path] = (m.name, m.leg_kind)
    not_run = {name: {c[0]: f"{kind} legs walk on one plane, not a ramp (hexopt walk refuses --terrain ramp)"
                      for c in cases if c[4] == "ramp"} for name, kind in models.values() if kind == SERIAL_3DOF}
    # case by case, the models in turn: with two workers each model's walk of a case runs beside
    # the other's, so the tick costs (wall clock) meet the same load on the machine
    walks = [(c, path) for c in cases for path, (name, _) in models.items() if c[0] not in not_run.get(name, {})]
    return Plan(robots, walks, models, {n: w for n, w in not_run.items() if w})


def run(args) -> int:
    """``hexopt walk-bench``; returns the exit code."""
    from hexopt.errors import HexoptError
    from hexopt.robot.model import load_model

    plan = plan_walks(args.robots, args.cases, args.model)
    opts = sweep_options(args)
    with opts.executor() as ex:
        cal = {}
        if CALIBRATED in plan.robots:  # build seed 0 of each model, calibrated once and cached
            paths = list(dict.fromkeys(path for _, path in plan.walks))
            cal = dict(zip(paths, calibrate_builds(ex, [(load_model(p), 0) for p in paths])))
            for path in cal.values():
                if path.startswith("error:"):
                    raise HexoptError(path[len("error: "):])
        jobs = with_calibration_text(walk_job(c, robot, cal.get(path) if robot == CALIBRATED else None,
                                              args.distance, path)
                                     for robot in plan.robots for c, path in plan.walks)
        rows = ex.map(walk_run, jobs, what="walks", **opts.stream_args())
    if len(plan.models) > 1:
        return _report_side_by_side(plan, rows, args.json)
    path = next(iter(plan.models), WALK_MODEL)
    env = walking_envelope(path) if _rod_linkage(path) else None
    print(format_table(rows))
    print(format_envelope(env) if env is not None else _NO_ENVELOPE)
    for why in plan.not_run.values():
        print("\n".join(f"not walked: {case}: {reason}" for case, reason in why.items()))
    if args.json:
        _write(args.json, _document(rows, env))
    return 0


#: What is printed instead of the walking envelope for 3-DOF legs.
_NO_ENVELOPE = ("walking envelope: not computed for serial-3dof legs (hexopt.walking.legs.steepest_walkable "
                "is the rod-linkage knees' stroke)")


def _rod_linkage(path: str) -> bool:
    from hexopt.robot.leg_kinds import ROD_LINKAGE_2DOF
    from hexopt.robot.model import load_model

    return load_model(path).leg_kind == ROD_LINKAGE_2DOF


def _document(rows, env) -> dict:
    """One model's JSON document (the default run's shape)."""
    return {"targets": TARGETS, "ticks": tick_figures(rows), "walking_envelope_deg": env,
            "rows": [{k: v for k, v in r.items() if k != "tick_ms"} for r in rows]}


def _write(path: str, doc: dict) -> None:
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
    print(f"wrote {path}")


def _report_side_by_side(plan: Plan, rows, json_path) -> int:
    """Several ``--model``: each model's table, then :mod:`hexopt.bench.walk_sides`' table; the
    JSON ``{"targets", "models": {name: one model's document}, "side_by_side"}``."""
    from hexopt.bench import walk_sides

    rows_of = {name: [r for r in rows if r["model"] == name] for name, _ in plan.models.values()}
    docs = {}
    for path, (name, _) in plan.models.items():
        env = walking_envelope(path) if _rod_linkage(path) else None
        print(f"model {name}\n{format_table(rows_of[name])}")
        print(format_envelope(env) if env is not None else _NO_ENVELOPE)
        print()
        docs[name] = _document(rows_of[name], env)
    table = walk_sides.side_by_side(rows_of, {n: k for n, k in plan.models.values()}, plan.not_run)
    print(walk_sides.format_side_by_side(table))
    if json_path:
        _write(json_path, {"targets": TARGETS, "models": docs, "side_by_side": table})
    return 0
