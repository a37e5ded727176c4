"""A benchmark run on the twin as a sweep's task: :class:`TwinJob`, the robots the
benchmarks run (as drawn, as built, as built and calibrated), and where each build seed's
calibration is kept and how it is made.

Used by the twin benchmark (:mod:`hexopt.bench.twin_bench`), its scenarios
(:mod:`hexopt.bench.twin_scenarios`) and the walking benchmark (:mod:`hexopt.bench.walk_bench`),
which run their jobs through the sweep executor (:mod:`hexopt.sweep`). A job is all a worker
needs besides the package, the model file at the job's path and (``method="compiled"``) the
compiled solver beside it: a calibrated job carries its calibration file's text
(:func:`with_calibration_text`), so a worker on another machine needs no copy of the file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

AS_BUILT, AS_DRAWN, CALIBRATED = "as built", "as drawn", "as built calibrated"
#: Run seed of each build seed's calibration (its noise, floor direction and stop points):
#: apart from the levelling runs' seeds (the yaw indices, 0..yaws-1).
CALIBRATION_SEED = 100
CALIBRATION_RUN = "hexopt twin-bench: hexopt.sim.calibrate.calibrate_on_twin, seed 100, each robot its own conditions"
#: The default build family (:data:`hexopt.sim.as_built.FAMILIES`).
STANDARD = "standard"


@dataclass(frozen=True)
class TwinJob:
    """One run on the twin: everything a pool process needs, as paths and numbers.

    Attributes
    ----------
    model_path : str
        The model file.
    slope_deg : float
        The slope's inclination, deg.
    yaw : float
        The slope's yaw, rad (:class:`hexopt.sim.Twin`'s frame).
    seed : int
        The run's seed (noise, turn-on bias, stop points).
    build_seed : int or None
        The robot as built from this seed; None: the robot as drawn.
    build_family : str
        The family the robot is drawn from (:data:`hexopt.sim.as_built.FAMILIES`).
    calibration_path : str or None
        The robot's calibration file (None: uncalibrated).
    robot : str
        The robot's name in the tables (:data:`AS_DRAWN`, :data:`AS_BUILT`, :data:`CALIBRATED`).
    band_deg : float
        The levelling band, ± deg.
    method : str
        The solver (``compiled``, ``sqp``).
    scenario : str or None
        The twin benchmark's scenario (:data:`hexopt.bench.twin_scenarios.SCENARIOS`, or
        ``level`` for the attitude scenario's levelling runs); None: one-shot levelling.
    attitude_deg : tuple of float or None
        The commanded attitude, paper (roll, pitch) deg; None: level.
    case : str or None
        The walking benchmark's case (:data:`hexopt.bench.walk_bench.CASES`).
    terrain : str or None
        ``"ramp"`` or None (the plane slope).
    distance_m : float
        The walk's length, m.
    faults : tuple of str
        Faults injected on the twin (:data:`hexopt.sim.faults.FAULTS` names; ``hexopt
        twin-bench --fault``): passed to :func:`hexopt.sim.level_run.run_on_twin` by the twin
        benchmark's levelling runs; empty: none.
    ambient_c : float or None
        The run's ambient temperature, °C (the twin bench's calibrated runs near their
        calibration's); None: the one the run seed draws.
    calibration_toml : str or None
        The calibration file's text (:func:`with_calibration_text`), read instead of the file
        when set; not part of the job's identity (equality, :func:`hexopt.sweep.task_key`),
        which ``calibration_path`` is.
    """

    model_path: str
    slope_deg: float
    yaw: float
    seed: int = 0
    build_seed: int | None = None
    calibration_path: str | None = None
    robot: str = AS_DRAWN
    band_deg: float = 0.3
    method: str = "compiled"
    scenario: str | None = None
    attitude_deg: tuple | None = None
    case: str | None = None
    terrain: str | None = None
    distance_m: float = 1.0
    faults: tuple = ()
    ambient_c: float | None = None
    build_family: str = STANDARD
    calibration_toml: str | None = field(default=None, compare=False, repr=False)

    def load(self) -> tuple:
        """(the model, its calibration or None), read from the job's files (the calibration
        from ``calibration_toml`` when the job carries it)."""
        from hexopt.robot.model import load_model

        model = load_model(self.model_path)
        if self.calibration_path is None:
            return model, None
        from hexopt.calibration.file import read

        return model, read(self.calibration_path, model, text=self.calibration_toml)

    def twin_args(self, calibration) -> dict:
        """The keyword arguments of :func:`hexopt.sim.level_run.run_on_twin` and
        :func:`hexopt.sim.walk_run.walk_on_twin` that place this robot on this slope."""
        return {"inclination": math.radians(self.slope_deg), "yaw": float(self.yaw), "seed": self.seed,
                "build_seed": 0 if self.build_seed is None else self.build_seed,
                "ideal": self.build_seed is None, "build_family": self.build_family, "calibration": calibration,
                "calibration_path": self.calibration_path,
                **({} if self.ambient_c is None else {"ambient_c": self.ambient_c})}


def calibration_ambient_c(model, build_seed: int, family: str = STANDARD) -> float:
    """The ambient temperature, °C, of :func:`make_calibration`'s calibration of ``build_seed``
    (drawn from the calibration's stream of :data:`CALIBRATION_SEED`)."""
    from hexopt.sim.as_built import conditions_rng, draw, draw_run_conditions, family_spec

    return draw_run_conditions(draw(model, int(build_seed), family_spec(family)).spec,
                               conditions_rng(CALIBRATION_SEED, "calibration", build_seed)).ambient_c


def calibration_path(model, build_seed: int, family: str = STANDARD, warm_step_min: float | None = None):
    """Where the benchmarks keep build seed N's calibration: build/<model>/calibration_build<N>.toml
    (next to the compiled solver, :func:`hexopt.compiled.runtime` conventions), a validation
    robot's calibration_validation_build<N>.toml; one made with a warm step
    (:func:`fit_on_twin`) ``calibration_warm<MIN>_build<N>.toml`` (the family after ``warm<MIN>``)."""
    from hexopt.compiled.runtime import default_build_dir

    prefix = "calibration" + ("" if warm_step_min is None else f"_warm{warm_step_min:g}")
    prefix += "" if family == STANDARD else f"_{family}"
    return default_build_dir(model) / f"{prefix}_build{int(build_seed)}.toml"


def calibration_method(model, build_seed: int, family: str = STANDARD, warm_step_min: float | None = None) -> str:
    """The ``method`` a cached calibration of ``model``'s ``build_seed`` is recognised by."""
    from hexopt.calibration.estimate import method_of

    robot = f"build seed {build_seed}" + ("" if family == STANDARD else f" ({family} family)")
    if warm_step_min is not None:
        robot += f", from power-on with a {warm_step_min:g} min warm step"
    return f"{method_of(model)}; {CALIBRATION_RUN}, {robot}"


def cached_calibration(model, build_seed: int, family: str = STANDARD, warm_step_min: float | None = None):
    """The path of build seed N's calibration when a valid one is cached on this machine
    (made by :func:`make_calibration` for this model file, with every figure a run needs),
    else None."""
    from hexopt.calibration.file import CalibrationFileError, read

    path = calibration_path(model, build_seed, family, warm_step_min)
    try:
        cached = read(path, model)
    except CalibrationFileError:
        return None  # missing, stale or another model's (also when made by another method)
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    needs_sag = model.leg_kind != SERIAL_3DOF  # a 3-DOF calibration carries no [load]
    if (cached.method == calibration_method(model, build_seed, family, warm_step_min)
            and (cached.sag() is not None or not needs_sag)
            and cached.imu_tilt_sensitivity is not None and cached.accel_scale is not None):
        return path
    return None


def make_calibration(task) -> str:
    """Calibrate one build seed on the twin (a sweep task: ``(model_path, build_seed)``,
    ``(model_path, build_seed, family)`` or ``(model_path, build_seed, family, warm_step_min)``);
    returns the calibration file's text, or ``"error: …"`` when the fit failed. Writes no file:
    the caller keeps it (:func:`calibrate_builds`), wherever the task ran."""
    from hexopt.robot.model import load_model

    model_path, build_seed, *rest = task
    family = rest[0] if rest else STANDARD
    warm = rest[1] if len(rest) > 1 else None
    fit = fit_on_twin(load_model(model_path), build_seed, family, warm)
    return fit.error if fit.calibration is None else fit.calibration.to_toml()


@dataclass(frozen=True)
class TwinFit:
    """One robot calibrated on the twin (:func:`fit_on_twin`).

    Attributes
    ----------
    calibration : hexopt.calibration.file.Calibration or None
        None: the calibration faulted or its fit was refused (``error``).
    error : str or None
        ``"error: build seed N: …"``.
    run : hexopt.sim.calibrate.TwinCalibrationRun or None
        The measurements and the twin's truth (None when the run faulted).
    rms_residual : float or None
        The fit's rms residual, σ (also for a refused fit).
    estimate : hexopt.calibration.estimate.Estimate or None
        The fit (also a refused one; None when the run faulted).
    """

    calibration: object
    error: str | None
    run: object
    rms_residual: float | None
    estimate: object = None


def fit_on_twin(model, build_seed: int, family: str = STANDARD, warm_step_min: float | None = None) -> TwinFit:
    """Calibrate one robot as built on the twin (run seed :data:`CALIBRATION_SEED`), fit it and
    apply the residual gate, as ``hexopt calibrate --sim`` does; with ``warm_step_min``, as
    ``hexopt calibrate --sim --warm-step MIN`` started straight after power-on (the warm-up
    the level reference's temperature coefficient is fitted from)."""
    from hexopt.calibration.estimate import check_fit, estimate
    from hexopt.calibration.result import calibration_from
    from hexopt.errors import HexoptError
    from hexopt.sim.calibrate import calibrate_on_twin

    run = est = None
    try:
        warm = {} if warm_step_min is None else {"warm_step_s": 60.0 * warm_step_min, "powered_for_s": 0.0}
        run = calibrate_on_twin(model, seed=CALIBRATION_SEED, build_seed=build_seed, build_family=family, **warm)
        est = estimate(model, run.recording.measurements, clock=run.recording.clock,
                       magnitudes=run.recording.magnitudes)
        check_fit(model, est)
    except HexoptError as exc:  # the calibration faulted or the fit failed: no calibrated rows
        return TwinFit(None, f"error: build seed {build_seed}: {exc}", run,
                       None if est is None else float(est.rms_residual), est)
    cal = calibration_from(model, est, temperature_c=run.recording.temperature_c,
                           method=calibration_method(model, build_seed, family, warm_step_min),
                           magnitudes=run.recording.magnitudes,
                           imu_self_test=run.imu_self_test, clock=run.recording.clock)
    return TwinFit(cal, None, run, float(est.rms_residual), est)


def _keep(model, build_seed: int, family: str, warm_step_min, text: str) -> str:
    """Write a made calibration where this machine caches it; its path (or the error)."""
    if text.startswith("error:"):
        return text
    from hexopt.calibration.file import CalibrationFileError

    path = calibration_path(model, build_seed, family, warm_step_min)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise CalibrationFileError(f"cannot write the calibration {path}: {exc.strerror}") from None
    return str(path)


def calibrate_builds(executor, robots, warm_step_min: float | None = None) -> list:
    """The calibration path (or ``"error: …"``) of each ``(model, build seed)`` or ``(model,
    build seed, family)`` of ``robots`` (each with a warm step of ``warm_step_min`` from power-on
    when given: :func:`fit_on_twin`): the cached ones as they are, the missing ones made as
    one sweep on ``executor`` (:class:`hexopt.sweep.Executor`; on its workers, wherever they
    are) and cached here."""
    robots = [(*r, STANDARD)[:3] for r in robots]
    out = [cached_calibration(model, bs, fam, warm_step_min) for model, bs, fam in robots]
    todo = [i for i, p in enumerate(out) if p is None]
    texts = executor.map(make_calibration, [(str(robots[i][0].path), robots[i][1], robots[i][2], warm_step_min)
                                            for i in todo], what="calibrations")
    for i, text in zip(todo, texts):
        out[i] = _keep(*robots[i], warm_step_min, text)
    return [str(p) for p in out]


def with_calibration_text(jobs) -> list:
    """``jobs`` with each calibrated job's calibration file's text inside
    (:attr:`TwinJob.calibration_toml`), read here once per file."""
    texts = {}
    out = []
    for job in jobs:
        if job.calibration_path is not None and job.calibration_toml is None:
            if job.calibration_path not in texts:
                texts[job.calibration_path] = Path(job.calibration_path).read_text(encoding="utf-8")
            job = dataclasses.replace(job, calibration_toml=texts[job.calibration_path])
        out.append(job)
    return out
