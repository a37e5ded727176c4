"""Twin benchmark scenarios beyond one-shot levelling: ``hexopt twin-bench --scenario
hold|step|attitude|ground`` (the targets of hold mode, of levelling to an attitude and of the
ground estimate).

``hold``
    From a 3° slope, band ±0.3°: the ground tilts at 0.2 °/s by 4° (``tilt:0.2:4``) while the
    body is held for 30 s. Target: the true tilt over the hold rms ≤ 0.2°, max ≤ 0.5°.
``step``
    The same slope; the ground turns 3° in 0.5 s (``step:3@8``) 8 s after the start of levelling,
    during a 14 s hold. Target: the true roll and pitch back inside the band within 1.5 s of the
    step's start (and staying there for 1 s: :func:`hexopt.sim.level_run.band_recovery_s`).
``attitude``
    The same slope levelled, then brought to four attitudes (paper roll, pitch in degrees:
    (2, −1.5), (−1, 2.5), (3, 0), (0, −3)). Target: the true roll and pitch inside the band of
    the target, in no more iterations than levelling the same placement took.
``ground``
    Slopes of 3, 5, 7.6 and 10° at each yaw, levelled once; the summary's ground estimate
    (``ground_inclination_deg``, ``ground_yaw_deg``) against the twin's slope and yaw. Target:
    the inclination within 0.3° always, the yaw within 3° on slopes of 5° and more.

Each runs on the robot as drawn and on each robot as built with its calibration (build seed 0
by default, any ``--build-seeds`` and ``--build-family``; the calibrations cached like the
levelling benchmark's, :func:`hexopt.bench.twin_job.calibration_path`), over the given yaws
(run seed = yaw index). A robot whose calibration failed fails each of its runs (its rows say
``calibration_failed``), it is not left out. These are figures, not tests: nothing here
asserts; the ``pass`` columns compare with the targets.
"""

from __future__ import annotations

import math

from hexopt.bench.twin_job import AS_DRAWN, TwinJob

SCENARIOS = ("hold", "step", "attitude", "ground")
SLOPE_DEG = 3.0
BAND_DEG = 0.3
HOLD_MOTION, HOLD_S = "tilt:0.2:4", 30.0
STEP_MOTION, STEP_HOLD_S = "step:3@8", 14.0
ATTITUDES_DEG = ((2.0, -1.5), (-1.0, 2.5), (3.0, 0.0), (0.0, -3.0))
GROUND_SLOPES_DEG = (3.0, 5.0, 7.6, 10.0)
TARGETS = {"hold_true_tilt_rms_deg": 0.2, "hold_true_tilt_max_deg": 0.5, "step_recovery_s": 1.5,
           "ground_inclination_error_deg": 0.3, "ground_yaw_error_deg": 3.0,
           "ground_yaw_min_slope_deg": 5.0}


def scenario_run(job: TwinJob) -> dict:
    """One run of a scenario (a sweep's task)."""
    from hexopt.runner import RunnerConfig
    from hexopt.sim.ground_motion import parse_ground_motion
    from hexopt.sim.level_run import band_recovery_s, run_on_twin

    scenario, robot, slope_deg, yaw, seed, attitude = (job.scenario, job.robot, job.slope_deg, job.yaw,
                                                       job.seed, job.attitude_deg)
    model, cal = job.load()
    tol = math.radians(BAND_DEG)
    gm, hold = None, None
    if scenario == "hold":
        gm, hold = parse_ground_motion(HOLD_MOTION), HOLD_S
    elif scenario == "step":
        gm, hold = parse_ground_motion(STEP_MOTION), STEP_HOLD_S
    att = None if attitude is None else tuple(math.radians(a) for a in attitude)
    cfg = RunnerConfig(tolerance=tol, hold_s=hold, attitude=att)
    run = run_on_twin(model, config=cfg, ground_motion=gm, **job.twin_args(cal))
    s = run.summary
    row = {**_identity(job), "success": s.success, "outcome": s.outcome, "message": s.message,
           "iterations": s.iterations, "time_to_band_s": s.time_to_band_s, "relevels": s.relevels,
           "hold_s": s.hold_s, "hold_tilt_rms_deg": s.hold_tilt_rms_deg, "hold_tilt_max_deg": s.hold_tilt_max_deg,
           "hold_true_tilt_rms_deg": s.hold_true_tilt_rms_deg, "hold_true_tilt_max_deg": s.hold_true_tilt_max_deg,
           "true_roll_deg": s.true_roll_deg, "true_pitch_deg": s.true_pitch_deg,
           "true_tilt_deg": s.true_tilt_deg, "max_foot_slip_mm": s.max_foot_slip_mm, "wall_s": run.wall_s}
    if scenario == "step" and run.t_levelling is not None:
        t_step = run.t_levelling + gm.at_s
        row["step_recovery_s"] = band_recovery_s(run.truth, t_step, BAND_DEG)
        row["step_recovery_imu_s"] = band_recovery_s(run.imu_hold, t_step, BAND_DEG)  # the IMU's view
    if attitude is not None:
        row["true_error_deg"] = max(abs(s.true_roll_deg - attitude[0]), abs(s.true_pitch_deg - attitude[1]))
    if scenario == "ground":
        row.update(slope_deg=slope_deg, ground_inclination_deg=s.ground_inclination_deg,
                   ground_yaw_deg=s.ground_yaw_deg, stability_margin_mm=s.stability_margin_mm)
        row["inclination_error_deg"] = (None if s.ground_inclination_deg is None
                                        else s.ground_inclination_deg - slope_deg)
        row["yaw_error_deg"] = yaw_error_deg(s.ground_yaw_deg, math.degrees(yaw))
    return row


def _identity(job: TwinJob) -> dict:
    """The keys of a scenario row that say which run it is."""
    row = {"scenario": job.scenario, "robot": job.robot, "yaw_deg": round(math.degrees(job.yaw), 3),
           "seed": job.seed, "build_seed": job.build_seed, "attitude_deg": job.attitude_deg}
    if job.scenario == "ground":
        row["slope_deg"] = job.slope_deg
    return row


def failed_row(job: TwinJob, message: str) -> dict:
    """The row of a run that could not run because its robot's calibration failed: a failure
    (``success`` false, ``outcome`` "fault", every figure None)."""
    row = {**_identity(job), "success": False, "outcome": "fault", "message": message,
           "calibration_failed": True, "iterations": None, "relevels": None, "true_tilt_deg": None,
           "hold_true_tilt_rms_deg": None, "hold_true_tilt_max_deg": None, "true_error_deg": None}
    if job.scenario == "ground":
        row.update(ground_inclination_deg=None, ground_yaw_deg=None, stability_margin_mm=None,
                   inclination_error_deg=None, yaw_error_deg=None)
    return row


def jobs(model_path, scenario: str, robots, yaws, build_seed, cal_path, slope_deg: float,
         family: str = "standard") -> list:
    """The runs of ``scenario``: the :class:`~hexopt.bench.twin_job.TwinJob` of each for
    :func:`scenario_run`. ``build_seed``: one build seed or a list; ``cal_path``: its
    calibration, or ``{build seed: path}`` (the robots as built; the robot as drawn runs once)."""
    seeds = [build_seed] if isinstance(build_seed, int) else list(build_seed)
    cal_of = cal_path if isinstance(cal_path, dict) else {bs: cal_path for bs in seeds}
    out = []
    for robot, bs in ((r, b) for r in robots for b in ([None] if r == AS_DRAWN else seeds)):
        common = dict(seed=0, build_seed=bs, calibration_path=cal_of.get(bs), robot=robot, band_deg=BAND_DEG,
                      build_family=family)
        for i, yaw in enumerate(yaws):
            common["seed"] = i
            if scenario == "ground":
                out += [TwinJob(str(model_path), sl, float(yaw), scenario=scenario, **common)
                        for sl in GROUND_SLOPES_DEG]
                continue
            targets = [None] + list(ATTITUDES_DEG) if scenario == "attitude" else [None]
            for att in targets:
                kind = "level" if scenario == "attitude" and att is None else scenario
                out.append(TwinJob(str(model_path), slope_deg, float(yaw), scenario=kind,
                                   attitude_deg=att, **common))
    return out


def yaw_error_deg(estimate, truth: float):
    """Estimate − truth on the circle, deg in [−180, 180); None without an estimate."""
    return None if estimate is None else (estimate - truth + 180.0) % 360.0 - 180.0


def ground_pass(row: dict) -> bool:
    """The ground estimate's target for one run (any outcome: the estimate is reported always)."""
    inc, yaw = row["inclination_error_deg"], row["yaw_error_deg"]
    if inc is None or abs(inc) > TARGETS["ground_inclination_error_deg"]:
        return False
    if row["slope_deg"] < TARGETS["ground_yaw_min_slope_deg"]:
        return True
    return yaw is not None and abs(yaw) <= TARGETS["ground_yaw_error_deg"]


def summarise(scenario: str, rows: list[dict]) -> dict:
    """Per robot: the rows and the figures against the targets."""
    out = {}
    for robot in dict.fromkeys(r["robot"] for r in rows):
        rs = [r for r in rows if r["robot"] == robot]
        if scenario == "attitude":
            level = {(r.get("build_seed"), r["yaw_deg"]): r for r in rs if r["attitude_deg"] is None}
            att = [r for r in rs if r["attitude_deg"] is not None]
            for r in att:
                r["level_iterations"] = level[r.get("build_seed"), r["yaw_deg"]]["iterations"]
                r["pass"] = bool(r["success"] and r["true_error_deg"] <= BAND_DEG
                                 and r["level_iterations"] is not None
                                 and r["iterations"] <= r["level_iterations"])
            out[robot] = {"passed": sum(r["pass"] for r in att), "runs": len(att), "rows": rs}
            continue
        for r in rs:
            if scenario == "ground":
                r["pass"] = ground_pass(r)
            elif scenario == "hold":
                r["pass"] = bool(r["success"] and r["hold_true_tilt_rms_deg"] is not None
                                 and r["hold_true_tilt_rms_deg"] <= TARGETS["hold_true_tilt_rms_deg"]
                                 and r["hold_true_tilt_max_deg"] <= TARGETS["hold_true_tilt_max_deg"])
            else:
                rec = r.get("step_recovery_s")
                r["pass"] = bool(r["success"] and rec is not None and rec <= TARGETS["step_recovery_s"])
        out[robot] = {"passed": sum(r["pass"] for r in rs), "runs": len(rs), "rows": rs}
    return out


def format_table(scenario: str, result: dict) -> str:
    """The scenario's table (one line per run)."""
    f = (lambda v, fmt="{:.3f}": "-" if v is None else fmt.format(v))
    slopes = ", ".join(f"{x:g}" for x in GROUND_SLOPES_DEG) if scenario == "ground" else f"{SLOPE_DEG:g}"
    lines = [f"twin-bench --scenario {scenario}: {slopes} deg slope, band +-{BAND_DEG:g} deg"]
    if scenario == "ground":
        lines += _ground_lines(result, f)
    elif scenario == "hold":
        lines.append(f"ground {HOLD_MOTION}, hold {HOLD_S:g} s; target true tilt rms <= 0.2, max <= 0.5 deg")
        lines.append(f"{'robot':>20} {'yaw':>7} {'ok':>4} {'relevels':>8} {'IMU rms/max':>13} "
                     f"{'true rms/max':>13} {'pass':>5} {'wall s':>7}")
        for robot, r in result.items():
            for x in _ran(r["rows"]):
                lines.append(f"{robot:>20} {x['yaw_deg']:>7.1f} {'yes' if x['success'] else 'no':>4} "
                             f"{x['relevels']:>8} {f(x['hold_tilt_rms_deg'])}/{f(x['hold_tilt_max_deg'])} "
                             f"{f(x['hold_true_tilt_rms_deg']):>6}/{f(x['hold_true_tilt_max_deg'])} "
                             f"{'yes' if x['pass'] else 'NO':>5} {x['wall_s']:>7.1f}")
    elif scenario == "step":
        lines.append(f"ground {STEP_MOTION} (3 deg in 0.5 s), hold {STEP_HOLD_S:g} s; target back in the band "
                     f"within 1.5 s of the step's start")
        lines.append(f"{'robot':>20} {'yaw':>7} {'ok':>4} {'relevels':>8} {'recovery s':>10} "
                     f"{'(IMU)':>6} {'true max':>8} {'pass':>5} {'wall s':>7}")
        for robot, r in result.items():
            for x in _ran(r["rows"]):
                lines.append(f"{robot:>20} {x['yaw_deg']:>7.1f} {'yes' if x['success'] else 'no':>4} "
                             f"{x['relevels']:>8} {f(x.get('step_recovery_s'), '{:.2f}'):>10} "
                             f"{f(x.get('step_recovery_imu_s'), '{:.2f}'):>6} "
                             f"{f(x['hold_true_tilt_max_deg'], '{:.2f}'):>8} {'yes' if x['pass'] else 'NO':>5} "
                             f"{x['wall_s']:>7.1f}")
    else:
        lines.append("target: true roll/pitch within the band of the target, iterations <= levelling's")
        lines.append(f"{'robot':>20} {'yaw':>7} {'target roll/pitch':>17} {'ok':>4} {'iter':>4} "
                     f"{'level iter':>10} {'true roll/pitch':>15} {'err':>6} {'pass':>5}")
        for robot, r in result.items():
            for x in _ran(r["rows"]):
                if x["attitude_deg"] is None:
                    continue
                a = x["attitude_deg"]
                lines.append(f"{robot:>20} {x['yaw_deg']:>7.1f} {a[0]:>+8.1f}/{a[1]:<+8.1f} "
                             f"{'yes' if x['success'] else 'no':>4} {x['iterations']:>4} "
                             f"{x['level_iterations']:>10} {x['true_roll_deg']:>+7.2f}/{x['true_pitch_deg']:<+7.2f} "
                             f"{x['true_error_deg']:>6.3f} {'yes' if x['pass'] else 'NO':>5}")
    for robot, r in result.items():
        failed = {x.get("build_seed"): x["message"] for x in r["rows"] if x.get("calibration_failed")}
        lines += [f"{robot}: build seed {bs}: calibration failed, its runs fail: {msg}" for bs, msg in failed.items()]
        lines.append(f"{robot}: {r['passed']}/{r['runs']} meet the target")
    return "\n".join(lines)


def _ground_lines(result: dict, f) -> list:
    """The ground scenario's lines: one per run, then each robot's largest errors."""
    lines = ["target: |inclination error| <= 0.3 deg; |yaw error| <= 3 deg on slopes >= 5 deg"]
    lines.append(f"{'robot':>20} {'build':>7} {'slope':>6} {'yaw':>7} {'outcome':>9} {'incl est':>8} {'err':>7} "
                 f"{'yaw est':>8} {'err':>7} {'margin mm':>9} {'pass':>5}")
    for robot, r in result.items():
        for x in _ran(r["rows"]):
            lines.append(f"{robot:>20} {f(x.get('build_seed'), '{}'):>7} {x['slope_deg']:>6.1f} "
                         f"{x['yaw_deg']:>7.1f} {x['outcome']:>9} "
                         f"{f(x['ground_inclination_deg']):>8} {f(x['inclination_error_deg'], '{:+.3f}'):>7} "
                         f"{f(x['ground_yaw_deg'], '{:.1f}'):>8} {f(x['yaw_error_deg'], '{:+.2f}'):>7} "
                         f"{f(x['stability_margin_mm'], '{:.1f}'):>9} {'yes' if x['pass'] else 'NO':>5}")
    for robot, r in result.items():
        rows_ = r["rows"]
        inc = [abs(x["inclination_error_deg"]) for x in rows_ if x["inclination_error_deg"] is not None]
        yaw = [abs(x["yaw_error_deg"]) for x in rows_ if x["yaw_error_deg"] is not None
               and x["slope_deg"] >= TARGETS["ground_yaw_min_slope_deg"]]
        lines.append(f"{robot}: max |inclination error| {max(inc, default=float('nan')):.3f} deg, "
                     f"max |yaw error| (slope >= 5) {max(yaw, default=float('nan')):.2f} deg")
    return lines


def _ran(rows: list) -> list:
    """The rows of runs that ran (not those of a robot whose calibration failed)."""
    return [x for x in rows if not x.get("calibration_failed")]
