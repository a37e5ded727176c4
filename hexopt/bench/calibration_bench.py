"""``hexopt twin-bench --scenario calibration``: the calibration judged against the twin's truth,
on each build family.

    hexopt twin-bench --scenario calibration --build-seeds random:20 --build-family standard,validation

Each robot (a build seed of a family, :data:`hexopt.sim.as_built.FAMILIES`) is calibrated on the
twin as ``hexopt calibrate --sim`` does it (run seed :data:`~hexopt.bench.twin_job.CALIBRATION_SEED`;
the fit and its residual gate: :func:`hexopt.bench.twin_job.fit_on_twin`), and what it wrote is
compared with the robot's truth (:meth:`hexopt.sim.as_built.AsBuilt.truth`): the level reference
at the calibration's die temperature, each fitted joint's gain and offset, each PCA9685 board's
clock. For each figure the error (estimate − truth) and its ratio to the 1σ the file states.

Per family: the robots the gate refused (failures, counted, never dropped), the level
reference's error (the angle between the fitted and the true reference: median, 95th
percentile), the share of robots whose reference lies within 2σ on both axes (the stated σ
covers the error when that share is ≥ 95 %), each joint kind's gains' rms error over the six
legs, without their common mode (a common gain change reads like the accelerometer's
sensitivity: the tilts see only the product, docs/calibration.md) and on the modes the plan
observes (:func:`observed_errors`: the error's part outside the file's ``[unobserved]``
combinations), the share of joints within 2σ, and the fit's residual. The robots of one sweep run through the sweep executor
(``--jobs``, ``--scheduler``, ``--stream``/``--resume``). Figures, not tests: nothing here
asserts.

JSON (``--json``): ``{"scenario": "calibration", "model", "build_seeds", "build_families",
"families": {name: summary}, "robots": [row, ...]}`` (:func:`summarise`, :func:`calibration_task`).
"""

from __future__ import annotations

import math
import statistics

import numpy as np

from hexopt.calibration.file import FIT_WARNING_SIGMA

#: A figure "covered" by its stated uncertainty: |error| ≤ this many σ.
COVER_SIGMA = 2.0


def calibration_task(task) -> dict:
    """Calibrate one robot and compare it with its truth (a sweep's task: ``(model path, build
    seed, family, warm step min or None)``: with minutes, from power-on with a warm step,
    :func:`hexopt.bench.twin_job.fit_on_twin`); the row of :func:`compare` with
    ``build_seed``, ``build_family``, ``refused``, ``message``, ``rms_residual_sigma`` and
    ``sim_time_s``."""
    from hexopt.bench.twin_job import fit_on_twin
    from hexopt.calibration.result import report
    from hexopt.robot.model import load_model

    model_path, build_seed, family, warm_step_min = task
    model = load_model(model_path)
    fit = fit_on_twin(model, int(build_seed), family, warm_step_min)
    row = {"build_seed": int(build_seed), "build_family": family, "refused": fit.calibration is None,
           "message": fit.error, "rms_residual_sigma": fit.rms_residual,
           "sim_time_s": None if fit.run is None else fit.run.sim_time_s}
    if fit.calibration is not None:
        row.update(compare(report(fit.calibration, truth=fit.run.truth)))
        row["observed"] = observed_errors(model, fit.estimate, row)
    return row


def _error_vector(model, row: dict) -> np.ndarray:
    """The errors of :func:`compare`'s ``row`` as a vector over
    :func:`hexopt.calibration.estimate.reported`'s parameters (rad and fractions)."""
    from hexopt.calibration.estimate import layout, reported

    names = layout(model).parameter_names(model)
    legs = list(model.leg_names)
    out = []
    for i in reported(model):
        kind, _, idx = names[i].rpartition("_")
        if names[i] in ("imu_level_roll", "imu_level_pitch"):
            out.append(math.radians(row["level_error_deg"][names[i] == "imu_level_pitch"]))
        elif kind == "clock_error":
            out.append(row["clock_error"][int(idx)])
        elif kind.endswith("_gain"):
            out.append(row["joints"][kind[:-len("_gain")]]["gain_error"][legs[int(idx)]])
        else:
            out.append(math.radians(row["joints"][kind[:-len("_offset")]]["offset_error_deg"][legs[int(idx)]]))
    return np.array(out)


def observed_errors(model, est, row: dict) -> dict:
    """The part of the calibration's error the plan observes: the error over the reported
    parameters, whitened by their prior σ, projected onto the posterior's observed modes (the
    eigenvectors of the whitened covariance whose σ is at most
    :data:`hexopt.calibration.estimate.UNOBSERVED_RATIO` of the prior's; the others are the
    file's ``[unobserved]`` combinations), unwhitened. ``{"<joint>_gain_rms": …,
    "<joint>_offset_rms_deg": …}`` over the six legs."""
    from hexopt.calibration.estimate import UNOBSERVED_RATIO, layout, prior, reported

    rep = reported(model)
    w = 1.0 / prior(model)[1][rep]
    vals, vecs = np.linalg.eigh(est.covariance[np.ix_(rep, rep)] * np.outer(w, w))
    seen = vecs[:, np.sqrt(np.clip(vals, 0.0, None)) <= UNOBSERVED_RATIO]
    part = seen @ (seen.T @ (w * _error_vector(model, row))) / w
    names = [layout(model).parameter_names(model)[i] for i in rep]
    out = {}
    for joint in row["joints"]:
        g = [v for v, n in zip(part, names) if n.startswith(f"{joint}_gain_")]
        o = [v for v, n in zip(part, names) if n.startswith(f"{joint}_offset_")]
        out[f"{joint}_gain_rms"] = float(np.sqrt(np.mean(np.square(g))))
        out[f"{joint}_offset_rms_deg"] = math.degrees(float(np.sqrt(np.mean(np.square(o)))))
    return out


def compare(rep: dict) -> dict:
    """The errors of a calibration report (:func:`hexopt.calibration.result.report` with the
    twin's ``truth``): ``level_error_deg`` [roll, pitch], ``level_sigma_deg``,
    ``level_error_norm_deg`` (the angle between the fitted and the true reference, small-angle),
    ``level_within``; ``joints``: per joint kind ``gain_error``, ``gain_sigma``,
    ``offset_error_deg``, ``offset_sigma_deg`` by leg; ``clock_error``, ``clock_sigma`` (PCA9685
    boards, fractions); ``tempco_error_deg_per_C``, ``tempco_sigma_deg_per_C`` [roll, pitch]
    (the level reference's temperature coefficient, where the fit has one), °/°C."""
    est, sig, truth = rep["estimate"], rep["uncertainty"], rep["truth"]
    err = [e - t for e, t in zip(est["imu_level_offset_deg"], truth["imu_level_offset_deg"])]
    out = {"level_error_deg": err, "level_sigma_deg": list(sig["imu_level_offset_deg"]),
           "level_error_norm_deg": math.hypot(*err),
           "level_within": all(abs(e) <= COVER_SIGMA * s for e, s in zip(err, sig["imu_level_offset_deg"])),
           "joints": {}}
    for key in est:
        if not key.endswith("_gain"):
            continue
        joint = key[:-len("_gain")]
        legs = list(est[key])
        out["joints"][joint] = {
            "gain_error": {n: est[key][n] - truth[key][n] for n in legs},
            "gain_sigma": {n: sig[key][n] for n in legs},
            "offset_error_deg": {n: est[f"{joint}_offset_deg"][n] - truth[f"{joint}_offset_deg"][n] for n in legs},
            "offset_sigma_deg": {n: sig[f"{joint}_offset_deg"][n] for n in legs}}
    if "clock_factor" in est and "clock_factor" in truth:
        out["clock_error"] = [e - t for e, t in zip(est["clock_factor"], truth["clock_factor"])]
        out["clock_sigma"] = list(sig["clock_factor"])
    key = "imu_level_tempco_deg_per_C"
    if key in est and key in truth:
        out["tempco_error_deg_per_C"] = [e - t for e, t in zip(est[key], truth[key])]
        out["tempco_sigma_deg_per_C"] = list(sig[key])
    return out


def _share(flags) -> float | None:
    flags = list(flags)
    return sum(map(bool, flags)) / len(flags) if flags else None


def _median(vals) -> float | None:
    vals = [v for v in vals if v is not None]
    return statistics.median(vals) if vals else None


def _p95(vals) -> float | None:
    vals = [v for v in vals if v is not None]
    return float(np.percentile(vals, 95)) if vals else None


def _within(errors: dict, sigmas: dict) -> list:
    return [abs(errors[n]) <= COVER_SIGMA * sigmas[n] for n in errors]


def _joint_summary(rows: list, joint: str) -> dict:
    """One joint kind's figures over the calibrated ``rows``."""
    gain_rms, gain_rms_diff, off_rms, gain_in, off_in, seen = [], [], [], [], [], []
    for r in rows:
        j = r["joints"].get(joint)
        if j is None:
            continue
        seen.append(r.get("observed", {}).get(f"{joint}_gain_rms"))
        g = np.array(list(j["gain_error"].values()))
        o = np.array(list(j["offset_error_deg"].values()))
        gain_rms.append(float(np.sqrt(np.mean(g ** 2))))
        gain_rms_diff.append(float(np.sqrt(np.mean((g - g.mean()) ** 2))))
        off_rms.append(float(np.sqrt(np.mean(o ** 2))))
        gain_in += _within(j["gain_error"], j["gain_sigma"])
        off_in += _within(j["offset_error_deg"], j["offset_sigma_deg"])
    return {"gain_rms_error_median": _median(gain_rms), "gain_rms_error_max": max(gain_rms, default=None),
            "gain_rms_error_less_common_median": _median(gain_rms_diff),
            "gain_rms_error_observed_median": _median(seen), "gain_rms_error_observed_max": max(
                (v for v in seen if v is not None), default=None),
            "offset_rms_error_deg_median": _median(off_rms),
            "gain_within_share": _share(gain_in), "offset_within_share": _share(off_in)}


def summarise(rows: list) -> dict:
    """Per family (``build_family``): ``robots``, ``refused``, ``level_error_deg_median``,
    ``level_error_deg_p95``, ``level_within_share`` (of the calibrated robots) and
    ``level_within_share_all`` (a refused robot counted as not covered), ``joints`` (per kind:
    :func:`_joint_summary`), ``clock_within_share``, ``tempco_within_share`` (each axis's
    temperature coefficient against its stated σ) with ``tempco_error_deg_per_C_median`` (|error|)
    and ``tempco_sigma_deg_per_C_median``, ``rms_residual_sigma_median``, ``_max``,
    ``warned`` (written fits above :data:`~hexopt.calibration.file.FIT_WARNING_SIGMA`: said to
    describe the robot only approximately), ``sim_time_s_median``."""
    out = {}
    for family in dict.fromkeys(r["build_family"] for r in rows):
        fam = [r for r in rows if r["build_family"] == family]
        ok = [r for r in fam if not r["refused"]]
        kinds = dict.fromkeys(k for r in ok for k in r["joints"])
        clocks = [abs(e) <= COVER_SIGMA * s for r in ok if "clock_error" in r
                  for e, s in zip(r["clock_error"], r["clock_sigma"])]
        tempco = [(abs(e), s) for r in ok if "tempco_error_deg_per_C" in r
                  for e, s in zip(r["tempco_error_deg_per_C"], r["tempco_sigma_deg_per_C"])]
        out[family] = {
            "robots": len(fam), "refused": len(fam) - len(ok),
            "refused_seeds": [r["build_seed"] for r in fam if r["refused"]],
            "level_error_deg_median": _median(r["level_error_norm_deg"] for r in ok),
            "level_error_deg_p95": _p95(r["level_error_norm_deg"] for r in ok),
            "level_error_deg_max": max((r["level_error_norm_deg"] for r in ok), default=None),
            "level_within_share": _share(r["level_within"] for r in ok),
            "level_within_share_all": _share(not r["refused"] and r["level_within"] for r in fam),
            "joints": {k: _joint_summary(ok, k) for k in kinds},
            "clock_within_share": _share(clocks),
            "tempco_within_share": _share(e <= COVER_SIGMA * sd for e, sd in tempco),
            "tempco_error_deg_per_C_median": _median(e for e, _ in tempco),
            "tempco_sigma_deg_per_C_median": _median(sd for _, sd in tempco),
            "rms_residual_sigma_median": _median(r["rms_residual_sigma"] for r in fam),
            "rms_residual_sigma_max": max((r["rms_residual_sigma"] for r in fam
                                           if r["rms_residual_sigma"] is not None), default=None),
            "warned": sum(1 for r in ok if r["rms_residual_sigma"] > FIT_WARNING_SIGMA),
            "sim_time_s_median": _median(r["sim_time_s"] for r in fam)}
    return out


def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def format_table(model_name: str, summary: dict) -> str:
    """One line per family and joint kind."""
    lines = [f"twin-bench --scenario calibration: {model_name}, within = |error| <= {COVER_SIGMA:g} sigma",
             f"{'family':>10} {'robots':>6} {'refused':>7} {'level err deg med/p95':>22} {'level within':>12} "
             f"{'joint':>6} {'gain rms med: all/less common/observed':>38} {'gains within':>12} {'offs within':>11} "
             f"{'residual med/max':>17}"]
    for family, s in summary.items():
        for i, (joint, j) in enumerate(s["joints"].items() or [("-", {})]):
            head = (f"{family:>10} {s['robots']:>6} {s['refused']:>7} "
                    f"{_fmt(s['level_error_deg_median'], '.3f') + '/' + _fmt(s['level_error_deg_p95'], '.3f'):>22} "
                    f"{_fmt(s['level_within_share'], '.0%'):>12}") if i == 0 else " " * 62
            gains = "/".join(_fmt(j.get(k), ".1%") for k in (
                "gain_rms_error_median", "gain_rms_error_less_common_median", "gain_rms_error_observed_median"))
            resid = (f"{_fmt(s['rms_residual_sigma_median'], '.2f')}/{_fmt(s['rms_residual_sigma_max'], '.2f')}"
                     if i == 0 else "")
            lines.append(f"{head} {joint:>6} {gains:>38} {_fmt(j.get('gain_within_share'), '.0%'):>12} "
                         f"{_fmt(j.get('offset_within_share'), '.0%'):>11} {resid:>17}")
        if s["clock_within_share"] is not None:
            lines.append(f"{'':>10} clocks within {COVER_SIGMA:g} sigma: {s['clock_within_share']:.0%}")
        if s["tempco_within_share"] is not None:
            lines.append(f"{'':>10} temperature coefficient within {COVER_SIGMA:g} sigma: "
                         f"{s['tempco_within_share']:.0%} of axes, |error| median "
                         f"{s['tempco_error_deg_per_C_median']:.4f} deg/C (1 sigma median "
                         f"{s['tempco_sigma_deg_per_C_median']:.4f})")
        if s["warned"]:
            lines.append(f"{'':>10} {s['warned']} fit(s) written with the warning (residual above "
                         f"{FIT_WARNING_SIGMA:g} sigma)")
        if s["refused_seeds"]:
            lines.append(f"{'':>10} refused: build seeds {', '.join(map(str, s['refused_seeds']))}")
    return "\n".join(lines)


def run(model, build_seeds, families, executor, stream_args: dict, warm_step_min: float | None = None) -> dict:
    """Calibrate every (build seed, family) of ``model`` on ``executor`` (streamed as
    ``stream_args`` say; from power-on with a warm step of ``warm_step_min`` when given); the
    JSON document."""
    tasks = [(str(model.path), int(bs), fam, warm_step_min) for fam in families for bs in build_seeds]
    rows = executor.map(calibration_task, tasks, what="calibrations", **stream_args)
    return {"scenario": "calibration", "model": model.name, "build_seeds": list(build_seeds),
            "build_families": list(families), "warm_step_min": warm_step_min,
            "families": summarise(rows), "robots": rows}
