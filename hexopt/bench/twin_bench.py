"""Twin benchmark: levelling on the MuJoCo twin over random yaws of a 7.6° slope (seeds fixed).

    hexopt twin-bench [--yaws 20] [--slope 7.6] [--method compiled] [--build-seeds 0-4]
                      [--ideal] [--fault NAME ...] [--jobs 2] [--json out.json]
                      [--scheduler tcp://HOST:8786] [--stream runs.jsonl [--resume]]

For each robot — *as built* (:mod:`hexopt.sim.as_built`, one robot per build seed, the default
of ``hexopt level --sim``) and, with ``--ideal``, *as drawn* — and each band (±0.3° and
±0.035°, the paper's), it runs the full loop (twin, emulated MPU-6050 and Maestro behind the
real drivers, compiled solver) once per yaw and build seed, and prints the success rate,
iterations, simulated time to band and the twin's true final tilt (medians and maxima over the
runs that succeeded; the true tilt also over all runs), the foot slip and the wall time, and
how far the first correction turned the body (:mod:`hexopt.bench.first_turn`: what decides a
run in one iteration).
Run seed = the yaw's index, so every robot meets the same noise. A ±0.3° run has the runner's
5 commands; a ±0.035° run as many as fit in the paper's 20 s of robot time
(:data:`BAND_LIMITS`). These are figures, not tests:
nothing here asserts. The runs are one sweep (:mod:`hexopt.sweep`: ``--jobs``, ``--scheduler``,
``--stream``, ``--resume``; the calibrations a sweep of their own before it, cached).

``--fault NAME`` (repeatable; the names of ``hexopt level --sim --list-faults``,
:data:`hexopt.sim.faults.FAULTS`): every run of the sweep gets these faults on its twin, and a
second table counts each robot's outcomes per band and over both: done, gave up, fault — the
faults split by where the message came from: the probe before a give-up ("probing the
knees", on 3-DOF legs "probing the joints": :mod:`hexopt.loop.probe`), the body-response
check after a command ("the body did not respond as commanded",
:mod:`hexopt.levelling.response`) or elsewhere — with the true tilt of the runs that ended
done.

``--scenario hold|step|attitude|ground``: hold mode under a tilting ground and a step,
levelling to attitudes, and the ground estimate over slopes and yaws, against the issue's
targets (:mod:`hexopt.bench.twin_scenarios`).

JSON: ``slope_deg, method, yaws_deg, build_seeds, build_families, bands`` (the as-built robot's
statistics per band — ``success_rate``, ``one_iteration_rate``, ``beyond_reach`` (give-ups whose
solve found the slope beyond reach) and ``beyond_true_reach`` (those of them the oracle
:func:`beyond_true_reach` confirms from the twin's truth: correct give-ups; the rest are
failures), iterations, times, true tilts (median, ``_p95``, max), the first correction
(``first_turn_runs``, ``first_turn_median``, ``_p05``, ``_p95``, ``first_turn_across_deg_rms``;
in each run ``first_turn`` and ``first_turn_across_deg``, None without a measured first
command) — each with its ``runs``) and ``robots`` (``{"as built": {"build_seeds",
"bands"}, "as drawn": {"bands"}}``). With ``--fault`` also ``faults`` (the names), each
band's and each robot's ``counts`` (:func:`count_outcomes`) and in each run ``message``,
``fault_source``, ``probes`` (knee or femur probes logged), ``unprobed`` (the knees or
femurs a give-up left unprobed) and ``faults_injected`` (what each fault did).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys

import numpy as np

from hexopt.bench import first_turn as ft
from hexopt.bench.twin_job import (AS_BUILT, AS_DRAWN, CALIBRATED, STANDARD, TwinJob, calibrate_builds,
                                   with_calibration_text)
from hexopt.robot.leg_kinds import ROD_LINKAGE_2DOF
from hexopt.sweep import Executor, add_sweep_arguments, sweep_options

BANDS_DEG = (0.3, 0.035)
#: Each band's (iteration limit, robot-time limit s or None) (:class:`hexopt.runner.RunnerConfig`'s
#: ``max_iterations``, ``max_time_s``): the ±0.3° band the runner's defaults; the paper's ±0.035°
#: its 20 s, however many commands fit in them.
BAND_LIMITS = {0.3: (5, None), 0.035: (100, 20.0)}
SEED = 20261212
#: ``--robots``' default (the other scenarios then run drawn and calibrated).
ROBOTS_DEFAULT = "drawn,built,calibrated"
#: Every robot the benchmark knows, in table order, and their ``--robots`` names.
ROBOT_NAMES = {"drawn": AS_DRAWN, "built": AS_BUILT, "calibrated": CALIBRATED}
#: Where a fault's message came from (``fault_source``): the substrings that tell, in order.
FAULT_SOURCES = (("probe", "probing the knees"), ("probe", "probing the joints"),
                 ("response check", "the body did not respond as commanded"))


#: ``--build-seeds random:N`` draws N distinct seeds in [0, RANDOM_SEED_RANGE) from this seed.
RANDOM_BUILD_SEED = 0x726F626F74
RANDOM_SEED_RANGE = 1_000_000
#: ``--ambient-within``'s default: a calibrated run's ambient within this of its calibration's, °C.
AMBIENT_WITHIN_C = 6.0
#: The twin's ambient population, °C (:attr:`hexopt.sim.as_built.AsBuiltSpec.ambient_c`).
AMBIENT_RANGE_C = (18.0, 30.0)
#: The calibrated robot again, its runs' ambient drawn over the whole population.
CALIBRATED_ANY = "as built calibrated, 18-30 C"


def parse_build_seeds(text: str) -> list[int]:
    """``"0-4"`` → [0, 1, 2, 3, 4]; ``"0,3,7"`` → [0, 3, 7]; ``"2"`` → [2] (seeds ≥ 0);
    ``"random:N"`` → N distinct seeds drawn from a seeded generator over
    [0, :data:`RANDOM_SEED_RANGE`) (an unfiltered population; the same N gives the same seeds)."""
    if text.strip().startswith("random:"):
        try:
            n = int(text.strip()[len("random:"):])
        except ValueError:
            n = 0
        if not 1 <= n <= 10_000:
            raise ValueError(f"--build-seeds: random:N needs a whole N in 1-10000, got {text!r}")
        rng, out = np.random.default_rng(RANDOM_BUILD_SEED), []
        while len(out) < n:  # one at a time: random:5 is the first five of random:40
            v = int(rng.integers(RANDOM_SEED_RANGE))
            out += [] if v in out else [v]
        return out
    out = []
    try:
        for part in text.split(","):
            a, _, b = part.strip().partition("-")
            out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    except ValueError:
        raise ValueError(f"--build-seeds: expected N, N-M or a comma list, got {text!r}") from None
    if not out:
        raise ValueError(f"--build-seeds: {text!r} names no seed (write N-M with N <= M)")
    return out


def fault_source(outcome: str, message: str) -> str | None:
    """Where a run's fault came from: ``"probe"`` (the knee probe before a give-up),
    ``"response check"`` (the body-response check after a command) or ``"other"``; None when
    the run did not fault."""
    if outcome != "fault":
        return None
    return next((name for name, text in FAULT_SOURCES if text in message), "other")


class _ProbeEvents:
    """A :class:`hexopt.record.RunLog` sink that keeps what a ``--fault`` row reports of the
    give-up: how many ``probe`` rows, and the knees the ``give_up`` row says went unprobed."""

    def __init__(self):
        self.probes, self.unprobed = 0, []

    def write(self, t, roll, pitch, iteration, knees, hips, event, detail, sample, joints=None) -> None:
        if event == "probe":
            self.probes += 1
        elif event == "give_up":
            m = re.search(r"(?:knees|joints) (.+?) not probed", detail or "")
            self.unprobed = m.group(1).split(", ") if m else []

    def close(self) -> None:
        pass


def _one_run(job: TwinJob) -> dict:
    """One levelling run (a sweep's task)."""
    from hexopt.record import RunLog
    from hexopt.runner import RunnerConfig
    from hexopt.sim.level_run import run_on_twin

    model, cal = job.load()
    iterations, seconds = BAND_LIMITS.get(job.band_deg, (5, None))
    cfg = RunnerConfig(tolerance=math.radians(job.band_deg), method=job.method, max_iterations=iterations,
                       max_time_s=seconds)
    events, first = _ProbeEvents(), ft.FirstMove()
    log = RunLog(None, model.leg_names, sinks=[events, first])
    try:
        run = run_on_twin(model, config=cfg, faults=job.faults, log=log, **job.twin_args(cal))
    finally:
        log.close()
    s = run.summary
    row = {"yaw_deg": round(math.degrees(job.yaw), 3), "build_seed": job.build_seed,
           "build_family": None if job.build_seed is None else job.build_family, "seed": job.seed,
           "calibration": job.calibration_path, "ambient_c": _run_ambient(job),
           "success": s.success, "outcome": s.outcome, "iterations": s.iterations,
           "time_to_band_s": s.time_to_band_s, "true_tilt_deg": run.true_tilt_deg,
           "max_foot_slip_mm": s.max_foot_slip_mm, "solve_ms_median": s.solve_ms_median,
           "wall_s": run.wall_s, "beyond_reach": beyond_reach(s.outcome, s.message), **first.figures()}
    if row["beyond_reach"] and job.build_seed is not None and model.leg_kind == ROD_LINKAGE_2DOF:
        row["beyond_true_reach"] = beyond_true_reach(model, job, run)
    if job.faults:
        row.update({"message": s.message, "fault_source": fault_source(s.outcome, s.message),
                    "probes": events.probes, "unprobed": events.unprobed,
                    "faults_injected": [dict(r) for r in run.faults]})
    return row


def _run_ambient(job: TwinJob) -> float | None:
    """The run's ambient temperature, °C: the job's, or the one its run seed draws (None: the
    robot as drawn has none)."""
    if job.ambient_c is not None or job.build_seed is None:
        return job.ambient_c
    from hexopt.sim.as_built import AS_BUILT, conditions_rng, draw_run_conditions

    return round(draw_run_conditions(AS_BUILT, conditions_rng(job.seed, "run", job.build_seed)).ambient_c, 3)


def _failed_calibrations(model, entries, cal_paths: dict, yaws, slope_deg: float, method: str):
    """``(job, row)`` for every calibrated run of a robot whose calibration failed: a failure
    of the calibrated robot (:func:`_calibration_fault`), not a filter. ``entries``: (label,
    robot, family) of :func:`_entries`; ``cal_paths``: ``{(build seed, family): path}``."""
    for label, robot, family in entries:
        if robot not in (CALIBRATED, CALIBRATED_ANY):
            continue
        for (bs, fam), msg in cal_paths.items():
            if fam != family or not msg.startswith("error:"):
                continue
            for band in BANDS_DEG:
                for i, yaw in enumerate(yaws):
                    job = TwinJob(str(model.path), slope_deg, float(yaw), seed=i, build_seed=bs,
                                  robot=label, band_deg=band, method=method, build_family=family)
                    yield job, _calibration_fault(job, msg)


def _calibration_fault(job: TwinJob, message: str) -> dict:
    """The row of a calibrated run that could not run because its robot's calibration failed:
    a fault (``outcome`` "fault", ``calibration_failed`` true)."""
    return {"yaw_deg": round(math.degrees(job.yaw), 3), "build_seed": job.build_seed,
            "build_family": job.build_family, "seed": job.seed, "calibration": None, "success": False,
            "outcome": "fault", "iterations": None,
            "time_to_band_s": None, "true_tilt_deg": None, "max_foot_slip_mm": None,
            "solve_ms_median": None, "wall_s": None, "message": message, "calibration_failed": True}


def count_outcomes(rows: list[dict]) -> dict:
    """``rows``' outcomes: ``runs, done, gave_up, fault, interrupted``, the faults by
    :func:`fault_source` (``fault_probe, fault_response_check, fault_other``), the give-ups that
    left knees unprobed (``gave_up_unprobed``), the runs whose injected faults all fired
    (``faults_fired``) and the true tilt of the runs that ended done (``done_true_tilt_deg_min``,
    ``_max``; None without one)."""
    c = {"runs": len(rows), "done": 0, "gave_up": 0, "fault": 0, "interrupted": 0,
         "fault_probe": 0, "fault_response_check": 0, "fault_other": 0, "gave_up_unprobed": 0,
         "faults_fired": 0}
    for r in rows:
        c[r["outcome"]] = c.get(r["outcome"], 0) + 1
        src = r.get("fault_source") or fault_source(r["outcome"], r.get("message", ""))
        if src is not None:
            c["fault_" + src.replace(" ", "_")] += 1
        if r["outcome"] == "gave_up" and r.get("unprobed"):
            c["gave_up_unprobed"] += 1
        injected = r.get("faults_injected") or []
        if injected and all(f.get("fired_at_s") is not None for f in injected):
            c["faults_fired"] += 1
    tilts = [r["true_tilt_deg"] for r in rows if r["outcome"] == "done" and r["true_tilt_deg"] is not None]
    c["done_true_tilt_deg_min"] = min(tilts) if tilts else None
    c["done_true_tilt_deg_max"] = max(tilts) if tilts else None
    return c


def beyond_reach(outcome: str, message: str | None) -> bool:
    """Whether a run gave up because its solve found the slope beyond reach (not at the
    iteration or time limit): correct when the placement is beyond the robot's true envelope,
    which :func:`beyond_true_reach` judges (:func:`_stats` counts both)."""
    return outcome == "gave_up" and (message or "").startswith("slope beyond reach")


def beyond_true_reach(model, job: TwinJob, run) -> bool:
    """The oracle of a give-up beyond reach on a rod-linkage robot as built: whether the slope is
    beyond that robot's reach as the model's rigid NLP (IPOPT) sees its true state at the run's
    start — each knee at the true angle its stance pulse gives (:func:`hexopt.sim.servo_model.actual_angle`
    of the robot's offsets and gains), the hips at the stance, the true gravity-up (the twin's
    first truth row) — against the model's knee limits, which are true angles. What it leaves
    out: the knees' sag, the links' tolerances, the floor's unevenness."""
    from hexopt.levelling.attitude import up_from_paper_roll_pitch
    from hexopt.levelling.nlp import solve_nlp
    from hexopt.sim.as_built import draw, family_spec
    from hexopt.sim.servo_model import actual_angle

    robot = draw(model, int(job.build_seed), family_spec(job.build_family))
    knees, hips = model.stance()
    true_knees = np.array([actual_angle(k, leg.servo("knee").neutral_angle, math.radians(robot.knee_offset_deg[leg.name]),
                                        robot.knee_gain[leg.name]) for k, leg in zip(knees, model.legs)])
    lo, hi = model.limits_array("knee")
    up = model.imu_rotation @ up_from_paper_roll_pitch(math.radians(run.truth.roll_deg[0]),
                                                       math.radians(run.truth.pitch_deg[0]))
    result = solve_nlp(model, np.clip(true_knees, lo, hi), hips, up, method="ipopt")
    return not result.reachable and result.residual_tilt > math.radians(job.band_deg)


def _stats(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["success"]]

    def pick(key, rs):
        return [r[key] for r in rs if r[key] is not None]

    def med(key, rs=ok):
        vals = pick(key, rs)
        return statistics.median(vals) if vals else None

    def mx(key, rs=ok):
        vals = pick(key, rs)
        return max(vals) if vals else None

    outcomes = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    tilts_ok = pick("true_tilt_deg", ok)
    return {
        "success_rate": len(ok) / len(rows),
        "one_iteration_rate": sum(1 for r in ok if r["iterations"] is not None and r["iterations"] <= 1) / len(rows),
        "beyond_reach": sum(1 for r in rows if r.get("beyond_reach")),
        "beyond_true_reach": sum(1 for r in rows if r.get("beyond_true_reach")),
        "true_tilt_deg_p95": float(np.percentile(tilts_ok, 95)) if tilts_ok else None,
        "iterations_median": med("iterations"), "iterations_max": mx("iterations"),
        "time_to_band_s_median": med("time_to_band_s"), "time_to_band_s_max": mx("time_to_band_s"),
        "true_tilt_deg_median": med("true_tilt_deg"), "true_tilt_deg_max": mx("true_tilt_deg"),
        "true_tilt_deg_all_median": med("true_tilt_deg", rows), "true_tilt_deg_all_max": mx("true_tilt_deg", rows),
        "max_foot_slip_mm_median": med("max_foot_slip_mm", rows), "max_foot_slip_mm_max": mx("max_foot_slip_mm", rows),
        "solve_ms_median": med("solve_ms_median", rows),
        "wall_s_median": med("wall_s", rows), "wall_s_max": mx("wall_s", rows),
        **ft.summarise(rows),
        "outcomes": outcomes,
        "runs": rows,
    }


def _ambients(model, build_seeds, n_yaws: int, within_c: float, family: str = STANDARD) -> dict:
    """``{(build seed, yaw index): ambient °C}`` of the calibrated runs: uniform within
    ``within_c`` of the calibration's ambient, clipped to :data:`AMBIENT_RANGE_C`."""
    from hexopt.bench.twin_job import calibration_ambient_c

    out = {}
    for bs in build_seeds:
        cal = calibration_ambient_c(model, bs, family)
        rng = np.random.default_rng([int(bs), SEED, 0x616D62])
        for i, d in enumerate(rng.uniform(-within_c, within_c, n_yaws)):
            out[bs, i] = float(np.clip(cal + d, *AMBIENT_RANGE_C))
    return out


def _calibrations(model, robots, build_seeds, families, executor, warn, warm_step_min=None) -> dict:
    """``{(build seed, family): calibration path or "error: …"}`` when the calibrated robot
    runs (each robot calibrated once, with a warm step of ``warm_step_min`` from power-on when
    given, and cached: :func:`hexopt.bench.twin_job.calibrate_builds`)."""
    if CALIBRATED not in robots:
        return {}
    keys = [(bs, fam) for fam in families for bs in build_seeds]
    cal_paths = dict(zip(keys, calibrate_builds(executor, [(model, bs, fam) for bs, fam in keys], warm_step_min)))
    for (_, fam), p in cal_paths.items():
        if p.startswith("error:") and warn:
            warn(f"calibration failed ({fam} family), no calibrated runs: {p}")
    return cal_paths


def robot_label(robot: str, family: str) -> str:
    """A robot's name in the tables: the standard family's as it is, another family's with the
    family in brackets (``as built [validation]``); the robot as drawn belongs to none."""
    return robot if family == STANDARD or robot == AS_DRAWN else f"{robot} [{family}]"


def _entries(robots, families) -> list:
    """(label, robot, family) of every robot of the sweep, in table order: each family's robots
    (the robot as drawn once)."""
    out = []
    for fam in families:
        out += [(robot_label(r, fam), r, fam) for r in robots if r != AS_DRAWN or fam == families[0]]
    return out


def run_bench(model, *, n_yaws: int, slope_deg: float, method: str, build_seeds=(0,),
              ideal: bool = False, executor=None, stream=None, resume: bool = False, warn=None,
              robots=None, faults=(), ambient_within_c: float = AMBIENT_WITHIN_C,
              families=(STANDARD,), calibration_warm_step_min: float | None = None) -> dict:
    """Run the benchmark; returns the JSON document (see the module doc).

    ``robots``: names from :data:`ROBOT_NAMES` values (default: all three); ``ideal`` has no
    effect (the robots are ``robots``). ``faults``: :data:`hexopt.sim.faults.FAULTS` names
    injected in every levelling run (the calibrations run without them); the document then
    counts the outcomes (:func:`count_outcomes`). Calibrated runs: ambient within ``ambient_within_c``
    of the calibration's (:func:`_ambients`); :data:`CALIBRATED_ANY` over the whole 18–30 °C.
    ``executor``: the :class:`hexopt.sweep.Executor` the calibrations and the runs are swept on
    (default: inline, no progress line); ``stream``, ``resume``: the runs' stream
    (:meth:`hexopt.sweep.Executor.map`); ``warn(text)``: told of a calibration that failed.
    ``families``: the build families (:data:`hexopt.sim.as_built.FAMILIES`) each robot as built
    is drawn from, on the same build seeds and yaws (a family besides the standard one names
    its robots :func:`robot_label`). ``calibration_warm_step_min``: each robot calibrated from
    power-on with a warm step of this many minutes (``hexopt calibrate --warm-step``: the level
    reference's temperature coefficient from the warm-up), None: as ``hexopt calibrate`` runs by
    default."""
    executor = Executor(jobs=1, progress=False) if executor is None else executor
    faults = tuple(faults)
    yaws = np.random.default_rng(SEED).uniform(-math.pi, math.pi, n_yaws)
    if robots is None:
        robots = [AS_DRAWN, AS_BUILT, CALIBRATED]
    if CALIBRATED in robots and CALIBRATED_ANY not in robots:
        robots = list(robots) + [CALIBRATED_ANY]
    robots = [r for r in (AS_DRAWN, AS_BUILT, CALIBRATED, CALIBRATED_ANY) if r in robots]
    families = list(families)
    entries = _entries(robots, families)
    cal_paths = _calibrations(model, robots, build_seeds, families, executor, warn, calibration_warm_step_min)
    seeds_of, ambient = {}, {}
    for fam in families:
        calibrated = [bs for bs in build_seeds if not str(cal_paths.get((bs, fam), "")).startswith("error:")]
        seeds_of.update({(AS_DRAWN, fam): [None], (AS_BUILT, fam): list(build_seeds),
                         (CALIBRATED, fam): calibrated, (CALIBRATED_ANY, fam): calibrated})
        if CALIBRATED in robots:
            ambient.update({(bs, i, fam): t for (bs, i), t in
                            _ambients(model, calibrated, n_yaws, ambient_within_c, fam).items()})
    jobs_list = with_calibration_text(
        TwinJob(str(model.path), slope_deg, float(yaw), seed=i, build_seed=bs, build_family=fam,
                calibration_path=cal_paths.get((bs, fam)) if robot in (CALIBRATED, CALIBRATED_ANY) else None,
                robot=label, band_deg=band, method=method, faults=faults,
                ambient_c=ambient.get((bs, i, fam)) if robot == CALIBRATED else None)
        for label, robot, fam in entries for band in BANDS_DEG
        for bs in seeds_of[robot, fam] for i, yaw in enumerate(yaws))
    results = executor.map(_one_run, jobs_list, stream=stream, resume=resume, what="runs")
    for job, row in _failed_calibrations(model, entries, cal_paths, yaws, slope_deg, method):
        jobs_list.append(job)
        results.append(row)
    out = {"slope_deg": slope_deg, "method": method,
           "yaws_deg": [round(math.degrees(y), 3) for y in yaws],
           "build_seeds": list(build_seeds), "build_families": families,
           "ambient_within_c": ambient_within_c, "calibration_warm_step_min": calibration_warm_step_min,
           "robots": {},
           "calibrations": {(str(bs) if fam == STANDARD else f"{fam}:{bs}"): p
                            for (bs, fam), p in cal_paths.items()}}
    for label, robot, fam in entries:
        bands = {}
        for band in BANDS_DEG:
            rows = [r for j, r in zip(jobs_list, results) if j.robot == label and j.band_deg == band]
            bands[f"{band:g}"] = _stats(rows) if rows else {"success_rate": None, "runs": []}
        out["robots"][label] = {"bands": bands}
        if robot != AS_DRAWN:
            out["robots"][label]["build_seeds"] = list(seeds_of[robot, fam])
            out["robots"][label]["build_family"] = fam
        if faults:
            for b in bands.values():
                b["counts"] = count_outcomes(b["runs"])
            out["robots"][label]["counts"] = count_outcomes([r for b in bands.values() for r in b["runs"]])
    if faults:
        out["faults"] = list(faults)
    first = robot_label(AS_BUILT, families[0]) if AS_BUILT in robots else entries[0][0]
    out["bands"] = out["robots"][first]["bands"]  # the (uncalibrated) as-built robot's
    return out


def format_table(result: dict) -> str:
    seeds = result.get("build_seeds", [])
    families = ", ".join(result.get("build_families", [STANDARD]))
    lines = [f"twin benchmark: {len(result['yaws_deg'])} random yaws on a {result['slope_deg']:g} deg slope, "
             f"solver {result['method']}, as built: build seeds {','.join(map(str, seeds))} ({families} family)"
             + ("" if result.get("calibration_warm_step_min") is None else
                f"; calibrated from power-on with a {result['calibration_warm_step_min']:g} min warm step"),
             f"{'robot':>9} {'band':>8} {'success':>8} {'1 iter':>7} {'beyond (true)':>13} {'iter med/max':>13} "
             f"{'t_band s med/max':>17} {'true tilt deg med/p95/max':>26} {'(all runs)':>12} {'slip mm med/max':>16} "
             f"{'wall s med/max':>15}"]
    robots = result.get("robots") or {AS_BUILT: {"bands": result["bands"]}}
    width = max(9, *(len(r) for r in robots))
    lines[1] = f"{'robot':>{width}}" + lines[1][9:]
    for robot, r in robots.items():
        for band, b in r["bands"].items():
            def pair(a, c, fmt="{:.2f}"):
                return "/".join("-" if b.get(k) is None else fmt.format(b[k]) for k in (a, c))
            if b.get("success_rate") is None:
                lines.append(f"{robot:>{width}} {'+-' + band:>8}  no runs (calibration failed)")
                continue
            tilt = "/".join("-" if b.get(k) is None else f"{b[k]:.3f}"
                            for k in ("true_tilt_deg_median", "true_tilt_deg_p95", "true_tilt_deg_max"))
            one = "-" if b.get("one_iteration_rate") is None else f"{b['one_iteration_rate']:.0%}"
            lines.append(f"{robot:>{width}} {'+-' + band:>8} {b['success_rate']:>8.0%} {one:>7} "
                         f"{str(b.get('beyond_reach', 0)) + ' (' + str(b.get('beyond_true_reach', 0)) + ')':>13} "
                         f"{pair('iterations_median', 'iterations_max', '{:g}'):>13} "
                         f"{pair('time_to_band_s_median', 'time_to_band_s_max'):>17} "
                         f"{tilt:>26} "
                         f"{pair('true_tilt_deg_all_median', 'true_tilt_deg_all_max', '{:.2f}'):>12} "
                         f"{pair('max_foot_slip_mm_median', 'max_foot_slip_mm_max', '{:.1f}'):>16} "
                         f"{pair('wall_s_median', 'wall_s_max'):>15}")
    first = ft.format_table(robots)
    if first:
        lines += ["", first]
    if result.get("faults"):
        lines += ["", format_outcomes(result)]
    return "\n".join(lines)


def format_outcomes(result: dict) -> str:
    """The ``--fault`` table: each robot's outcomes per band and over both bands."""
    robots = result["robots"]
    width = max(9, *(len(r) for r in robots))
    lines = [f"outcomes with --fault {' --fault '.join(result['faults'])} (fault: by the probe before a "
             f"give-up / by the response check / other)",
             f"{'robot':>{width}} {'band':>8} {'runs':>5} {'done':>5} {'gave up':>8} {'fault':>6} "
             f"{'probe/response/other':>21} {'gave up w/ unprobed':>20} {'done: true tilt deg':>20}"]

    def row(robot, band, c):
        tilt = ("-" if c["done_true_tilt_deg_min"] is None
                else f"{c['done_true_tilt_deg_min']:.2f}-{c['done_true_tilt_deg_max']:.2f}")
        split = f"{c['fault_probe']}/{c['fault_response_check']}/{c['fault_other']}"
        return (f"{robot:>{width}} {band:>8} {c['runs']:>5} {c['done']:>5} {c['gave_up']:>8} {c['fault']:>6} "
                f"{split:>21} {c['gave_up_unprobed']:>20} {tilt:>20}")

    for robot, r in robots.items():
        for band, b in r["bands"].items():
            if b.get("counts"):
                lines.append(row(robot, "+-" + band, b["counts"]))
        if r.get("counts") and r["counts"]["runs"]:
            lines.append(row(robot, "both", r["counts"]))
    return "\n".join(lines)


DESCRIPTION = "Levelling benchmark on the twin: success, iterations and time to band over yaws."


def configure(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the twin benchmark's arguments to ``p``."""
    p.add_argument("--model", action="append", default=None,
                   help="model file (default: models/paper_hexapod.toml); repeat it to run several "
                        "models on the same build seeds and yaws in one run, side by side")
    from hexopt.bench.twin_scenarios import SCENARIOS

    p.add_argument("--scenario", default="levelling", choices=("levelling", "calibration") + SCENARIOS,
                   help="levelling (default): one-shot over yaws; calibration: each robot's calibration "
                        "against its truth, per build family (hexopt.bench.calibration_bench); hold, step, "
                        "attitude: hold mode under ground motion and levelling to attitudes; ground: the "
                        "ground estimate over slopes 3-10 deg (hexopt.bench.twin_scenarios)")
    p.add_argument("--yaws", type=int, default=None,
                   help="random yaws per band (default: 20; 1 for the other scenarios)")
    p.add_argument("--slope", type=float, default=None, metavar="DEG",
                   help="inclination (default: 7.6; 3 for the other scenarios)")
    p.add_argument("--method", default="compiled", choices=["compiled", "sqp"])
    p.add_argument("--build-seeds", default="0", metavar="SEEDS",
                   help="robots as built: N, N-M, a comma list, or random:N (N seeds drawn from a "
                        "seeded generator over 0-999999, printed; default: 0)")
    p.add_argument("--build-family", default=STANDARD, metavar="LIST",
                   help="the families the robots as built are drawn from, a comma list of "
                        "standard, validation (default: standard); several run side by side on "
                        "the same build seeds and yaws (hexopt.sim.as_built.FAMILIES)")
    p.add_argument("--ambient-within", type=float, default=AMBIENT_WITHIN_C, metavar="DEG_C",
                   help="the calibrated robot's runs: ambient within this of its calibration's "
                        f"(default {AMBIENT_WITHIN_C:g} C); '{CALIBRATED_ANY}' runs it over 18-30 C")
    p.add_argument("--warm-step", type=float, default=None, metavar="MIN",
                   help="calibrate each robot as built from power-on with a warm step of MIN minutes "
                        "(hexopt calibrate --warm-step: the level reference's temperature coefficient "
                        "from the warm-up), cached apart; default: as hexopt calibrate runs without one")
    p.add_argument("--ideal", action="store_true",
                   help="no effect: the robot as drawn is one of --robots")
    p.add_argument("--robots", default=ROBOTS_DEFAULT, metavar="LIST",
                   help="which robots, a comma list of drawn, built, calibrated (default: all three; "
                        "calibrated calibrates each build seed once, cached in build/<model>/)")
    p.add_argument("--fault", action="append", default=[], metavar="NAME",
                   help="inject this fault in every levelling run (repeatable; the names of "
                        "hexopt level --sim --list-faults) and count each robot's outcomes")
    p.add_argument("--json", metavar="FILE", help="write every run and the statistics as JSON")
    add_sweep_arguments(p, what="runs")
    return p


def run(args: argparse.Namespace) -> int:
    """Run the benchmark for parsed ``args``; returns the exit code."""
    from hexopt.robot.model import load_model
    from hexopt.scenarios import default_model

    try:
        seeds = parse_build_seeds(args.build_seeds)
        families = parse_families(args.build_family)
        if not (math.isfinite(args.ambient_within) and args.ambient_within >= 0):
            raise ValueError(f"--ambient-within: expected a temperature >= 0 C, got {args.ambient_within:g}")
        if args.warm_step is not None and not (math.isfinite(args.warm_step) and args.warm_step > 0):
            raise ValueError(f"--warm-step: expected minutes > 0, got {args.warm_step:g}")
        names = [n.strip() for n in args.robots.split(",") if n.strip()]
        bad = [n for n in names if n not in ROBOT_NAMES]
        if bad or not names:
            raise ValueError(f"--robots: expected a comma list of {', '.join(ROBOT_NAMES)}, got {args.robots!r}")
        robots = [ROBOT_NAMES[n] for n in names]
        faults = check_faults(args.fault)
        if faults and args.scenario != "levelling":
            raise ValueError(f"--fault {faults[0]}: only the levelling sweep injects faults "
                             f"(not --scenario {args.scenario})")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    paths = args.model or [default_model()]
    if len(families) > 1 and args.scenario not in ("levelling", "calibration"):
        print(f"error: --build-family: one family for --scenario {args.scenario} (several for the levelling "
              f"sweep and --scenario calibration)", file=sys.stderr)
        return 2
    if args.scenario in ("hold", "step") and families != [STANDARD]:
        print(f"error: --build-family: --scenario {args.scenario} turns the ground, a flat slab, and the "
              f"validation family's floor is uneven: use --build-family standard", file=sys.stderr)
        return 2
    if len(paths) > 1 and args.scenario != "levelling":
        print(f"error: --model: one model for --scenario {args.scenario} (several only for the levelling "
              f"sweep)", file=sys.stderr)
        return 2
    opts = sweep_options(args)
    if args.build_seeds.strip().startswith("random:"):
        print(f"build seeds ({args.build_seeds.strip()}): {', '.join(map(str, seeds))}", file=sys.stderr)
    models = [load_model(p) for p in paths]
    with opts.executor() as ex:
        if args.scenario == "calibration":
            return _run_calibration(args, models[0], seeds, families, ex, opts)
        if args.scenario != "levelling":
            return run_scenario(args, models[0], seeds, robots, ex, opts, families[0])
        results = {}
        for model in models:
            stream = opts.stream_args()
            if len(models) > 1 and stream["stream"] is not None:
                stream["stream"] = model_stream(stream["stream"], model)
            results[model.name] = run_bench(
                model, n_yaws=args.yaws or 20, slope_deg=7.6 if args.slope is None else args.slope,
                method=args.method, build_seeds=seeds, robots=robots, faults=faults,
                ambient_within_c=args.ambient_within, executor=ex, families=families,
                calibration_warm_step_min=args.warm_step,
                warn=lambda msg: print(f"  {msg}", file=sys.stderr), **stream)
    _report(results, args.json)
    return 0


def parse_families(text: str) -> list:
    """``--build-family``'s comma list as family names, in order, each once; an unknown or
    missing name raises ValueError naming the known ones."""
    from hexopt.sim.as_built import FAMILIES

    names = list(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    bad = [n for n in names if n not in FAMILIES]
    if bad or not names:
        raise ValueError(f"--build-family: expected a comma list of {', '.join(FAMILIES)}, got {text!r}")
    return names


def _run_calibration(args, model, seeds, families, executor, opts) -> int:
    """``--scenario calibration`` (:mod:`hexopt.bench.calibration_bench`): prints the table,
    writes ``--json``."""
    from hexopt.bench import calibration_bench as cb

    doc = cb.run(model, seeds, families, executor, opts.stream_args(), args.warm_step)
    print(cb.format_table(model.name, doc["families"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=1)
        print(f"wrote {args.json}")
    return 0


def model_stream(path, model):
    """The stream file of ``model``'s runs when several models share one ``--stream PATH``:
    ``<stem>.<model name><suffix>`` beside it."""
    from pathlib import Path

    path = Path(path)
    return path.with_name(f"{path.stem}.{model.name}{path.suffix}")


def _report(results: dict, json_path) -> None:
    """Print each model's table (and, for several, :func:`format_side_by_side`); write the JSON:
    one model's document as it is, several as ``{"models": {name: document}}``."""
    for name, result in results.items():
        if len(results) > 1:
            print(f"model {name}")
        print(format_table(result))
    if len(results) > 1:
        print(format_side_by_side(results))
    if json_path:
        doc = next(iter(results.values())) if len(results) == 1 else {"models": results}
        with open(json_path, "w") as f:
            json.dump(doc, f, indent=1)
        print(f"wrote {json_path}")


def format_side_by_side(results: dict) -> str:
    """One row per robot and band, one column group per model: success, iterations (median/max),
    true tilt (median/max over the runs that succeeded) — the same build seeds and yaws."""
    names = list(results)
    first = results[names[0]]["robots"]
    width = max(9, *(len(r) for r in first))
    head = f"{'robot':>{width}} {'band':>8}" + "".join(f" | {n[:30]:>30}" for n in names)
    lines = ["side by side (success, iterations med/max, true tilt deg med/max):", head]
    for robot, r in first.items():
        for band in r["bands"]:
            cells = []
            for n in names:
                b = results[n]["robots"].get(robot, {}).get("bands", {}).get(band, {})
                if b.get("success_rate") is None:
                    cells.append(f" | {'-':>30}")
                    continue
                it = "/".join("-" if b.get(k) is None else f"{b[k]:g}" for k in ("iterations_median", "iterations_max"))
                tt = ("-" if b.get("true_tilt_deg_median") is None
                      else f"{b['true_tilt_deg_median']:.3f}/{b['true_tilt_deg_max']:.3f}")
                cells.append(f" | {b['success_rate']:>5.0%} {it:>9} {tt:>14}")
            lines.append(f"{robot:>{width}} {'+-' + band:>8}" + "".join(cells))
    return "\n".join(lines)


def check_faults(names) -> tuple:
    """``--fault``'s names as a tuple; an unknown one raises ValueError naming the known ones."""
    from hexopt.sim.faults import FAULTS

    for n in names:
        if n not in FAULTS:
            raise ValueError(f"--fault: unknown fault {n!r} (hexopt level --sim --list-faults lists "
                             f"them: {', '.join(FAULTS)})")
    return tuple(names)


def run_scenario(args, model, build_seeds, robots, executor, opts, family: str = STANDARD) -> int:
    """``--scenario hold|step|attitude|ground`` (:mod:`hexopt.bench.twin_scenarios`): on the robot
    as drawn and each robot as built (``build_seeds`` of ``family``) with its calibration unless
    ``--robots`` says otherwise, swept on ``executor`` (streamed as ``opts`` say:
    :class:`hexopt.sweep.SweepOptions`); prints the table, writes ``--json``. A robot whose
    calibration failed fails each of its runs."""
    from hexopt.bench import twin_scenarios as sc

    if args.robots == ROBOTS_DEFAULT:
        robots = [AS_DRAWN, CALIBRATED]
    robots = [AS_DRAWN if r == AS_DRAWN else CALIBRATED for r in robots if r != AS_BUILT] or [AS_DRAWN]
    seeds = list(build_seeds)
    cal_paths = {}
    if CALIBRATED in robots:
        cal_paths = dict(zip(seeds, calibrate_builds(executor, [(model, bs, family) for bs in seeds], args.warm_step)))
        for bs, p in cal_paths.items():
            if p.startswith("error:"):
                print(f"calibration failed, its runs fail: {p}", file=sys.stderr)
    slope = sc.SLOPE_DEG if args.slope is None else args.slope
    yaws = np.random.default_rng(SEED).uniform(-math.pi, math.pi, args.yaws or 1)
    every = sc.jobs(model.path, args.scenario, robots, yaws, seeds, cal_paths, slope, family)
    failed = [j for j in every if str(j.calibration_path).startswith("error:")]
    tasks = with_calibration_text([j for j in every if j not in failed])
    rows = executor.map(sc.scenario_run, tasks, what="runs", **opts.stream_args())
    rows += [sc.failed_row(j, j.calibration_path) for j in failed]
    result = sc.summarise(args.scenario, rows)
    print(sc.format_table(args.scenario, result))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"scenario": args.scenario, "slope_deg": slope, "build_seeds": seeds,
                       "build_seed": seeds[0], "build_family": family,
                       "calibration": cal_paths.get(seeds[0]), "calibrations": {str(k): v for k, v in cal_paths.items()},
                       "robots": result}, f, indent=1)
        print(f"wrote {args.json}")
    return 0


def add_twin_bench_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``hexopt twin-bench`` on ``subparsers``."""
    p = configure(subparsers.add_parser("twin-bench", help=DESCRIPTION[:-1].lower(), description=DESCRIPTION))
    p.set_defaults(func=run)
    return p
