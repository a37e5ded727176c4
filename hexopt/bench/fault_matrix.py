"""The fault matrix (``make faults``): every ``--fault`` of :mod:`hexopt.sim.faults` and the
bad-input cases, each run through the command line and judged against what it requires.

One row per case: case, robot, expected, observed, pass; the count at the end as
``N passed, M failed``. Exit code 0 when every row passes, 1 otherwise.

Every row runs the command line as its user does, ``python -m hexopt …`` in a subprocess,
so the exit code, stdout and stderr are the command line's. Fault rows run the default
scenario (the Fig. 7 placement, ±0.3°, seed 0); the twin behind the run is seen through the
observation its session writes (:class:`hexopt.sim.faults.Observation`, to the file
:data:`hexopt.sim.faults.OBSERVATION_ENV` names: the ground-truth tilt, the Maestro's command
record, the IMU's read counters). Each row runs on the robot as drawn (``--ideal``) and on the
as-built robot (the default, build seed 0) with its calibration (``hexopt calibrate --sim``,
~40 s, made once per matrix, or ``--calibration FILE``).

A fault of the PCA9685 twin (:attr:`hexopt.sim.faults.FaultSpec.controller` ``"pca9685"``) runs
on that controller's model (:data:`CONTROLLER_MODELS`: ``models/paper_hexapod_pca9685.toml``,
its solver built first when stale) and only on the robot as drawn (:data:`CONTROLLER_ROBOTS`:
as built, that robot does not level the Fig. 7 slope within ±0.3° even calibrated, docs/
pca9685.md); the observation's move commands are then the writes of the board's LEDn registers.

The 3-DOF rows (:data:`LEG_KINDS`, ``--leg-kinds``) run on the Freenove robot
(:data:`LEG_KIND_MODELS`, each model's compiled level phase built first when stale): the
baseline and every Maestro fault on ``models/freenove_big_hexapod.toml`` (a Mini Maestro 24),
the baseline and every PCA9685 fault on ``models/freenove_big_hexapod_pca9685.toml`` (two
boards), each as drawn (uncalibrated: :func:`hexopt.sim.as_drawn_calibration.as_drawn_calibration`
writes a rod-linkage robot's file) and as built (build seed :data:`SERIAL_BUILD_SEED`) with that
build's calibration as the twin benchmark caches it (:func:`serial_calibration`), judged as the
rod-linkage rows are. The robot column says ``3-DOF ideal``, ``3-DOF as-built``, and
``3-DOF PCA9685 …`` for the PCA9685 model's rows.

Bad-input rows run in a fresh interpreter too (for environment variables and files like
``/dev/full``); they must end as exactly one ``error:`` line naming what is wrong, exit 2, no
traceback. The ``hexopt servo`` cases talk to an emulated Maestro on a pseudo-terminal, which
must receive no target.

The rows are one sweep (:mod:`hexopt.sweep`): ``--jobs N`` rows at once on this machine (default:
one per core), or ``--scheduler`` on a Dask cluster; ``--stream FILE`` keeps each row as it
finishes and ``--resume`` runs only the rest. Each row is a :class:`MatrixTask` (the as-built
rows carry the calibration's text, so a worker elsewhere needs no copy of it).

Usage::

    python -m hexopt.bench.fault_matrix [--only NAME ...] [--robots ideal,as-built] [--markdown]
                                        [--leg-kinds rod-linkage-2dof,serial-3dof]
                                        [--jobs N | --scheduler ADDRESS] [--stream FILE [--resume]]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from hexopt.sweep import Executor, TaskFailure, add_sweep_arguments, sweep_options

#: "True tilt in band": the twin's ground-truth body tilt at the end, deg.
TRUE_TILT_BAND_DEG = 0.45
#: The Maestro error a ``maestro-home`` run must report (the stray byte's).
HOME_ERROR = "Serial protocol error"
ROBOTS = ("ideal", "as-built")
#: The control row: no fault at all.
BASELINE = "none"
#: Longest a row's command line may take, s (a fault row takes a few seconds of wall time;
#: ``hexopt calibrate --sim`` about 40 s).
TIMEOUT_S = 300.0
#: The model a fault's row runs on, by its twin's controller (None: the default model).
CONTROLLER_MODELS = {"maestro": None, "pca9685": "models/paper_hexapod_pca9685.toml"}
#: The robots a fault's row runs on, by its twin's controller.
CONTROLLER_ROBOTS = {"maestro": ROBOTS, "pca9685": ("ideal",)}
#: The leg kinds the matrix runs (``[legs] kind``), the rod-linkage robot's first.
LEG_KINDS = ("rod-linkage-2dof", "serial-3dof")
#: The model of a leg kind's rows by the twin's controller (None: :data:`CONTROLLER_MODELS`').
LEG_KIND_MODELS = {"rod-linkage-2dof": None,
                   "serial-3dof": {"maestro": "models/freenove_big_hexapod.toml",
                                   "pca9685": "models/freenove_big_hexapod_pca9685.toml"}}
#: The robots a 3-DOF row runs on, of either controller: as built only calibrated (uncalibrated,
#: the robot as built ends in the IMU's band with its body ~2 deg truly off).
SERIAL_ROBOTS = ROBOTS
#: The 3-DOF robots as built: ``hexopt level``'s default build seed, which calibrates on both
#: Freenove models (on the PCA9685 model builds 2 and 4 are refused by the fit's residual gate).
SERIAL_BUILD_SEED = 0


@dataclass(frozen=True)
class Check:
    """One requirement of a row and whether the run met it."""

    name: str
    ok: bool
    detail: str = ""


@dataclass
class RowResult:
    """What one command-line run produced (``leg_kind``: the model's, :data:`LEG_KINDS`)."""

    case: str
    robot: str
    argv: list
    leg_kind: str = LEG_KINDS[0]
    exit_code: int | None = None
    stdout: str = ""
    stderr: str = ""
    traceback: str | None = None
    summary: dict | None = None
    log: list = field(default_factory=list)
    #: What the twin saw of the run (fault rows; None: no twin was observed).
    observed: object | None = None  # hexopt.sim.faults.Observation
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def true_tilt_deg(self) -> float | None:
        return None if self.observed is None else self.observed.true_tilt_deg

    def error_lines(self) -> list:
        return [ln for ln in self.stderr.splitlines() if ln.startswith("error:")]


# -- the robots ---------------------------------------------------------------------------------

def robot_args(robot: str, calibration=None) -> list:
    """``hexopt level`` arguments selecting ``robot``: ``ideal`` is ``--ideal``; ``as-built``
    the default robot, with ``--calibration calibration`` when given."""
    if robot == "ideal":
        return ["--ideal"]
    if robot == "as-built":
        return [] if calibration is None else ["--calibration", str(calibration)]
    raise ValueError(f"unknown robot {robot!r}; one of {ROBOTS}")


def _as_drawn_calibration(model_path, workdir) -> Path:
    """The robot as drawn's calibration file (:func:`hexopt.sim.as_drawn_calibration.as_drawn_calibration`:
    its PCA9685 board's clock known), written into ``workdir``."""
    from hexopt.robot.model import load_model
    from hexopt.sim.as_drawn_calibration import as_drawn_calibration

    path = Path(workdir) / "as_drawn_calibration.toml"
    as_drawn_calibration(load_model(model_path)).write(path)
    return path


def robot_label(robot: str, args: list, leg_kind: str = LEG_KINDS[0], controller: str = "maestro") -> str:
    """The matrix's robot column: ``ideal``, ``as-built`` (calibrated) or ``as-built,
    uncalibrated``; a 3-DOF row's with ``3-DOF`` before it (``3-DOF ideal``), and ``3-DOF
    PCA9685`` on the PCA9685 model (``3-DOF PCA9685 as-built``)."""
    label = "as-built, uncalibrated" if robot == "as-built" and "--calibration" not in args else robot
    if leg_kind == LEG_KINDS[0]:
        return label
    return f"3-DOF {label}" if controller == "maestro" else f"3-DOF {controller.upper()} {label}"


def as_built_calibration(workdir) -> Path:
    """The as-built robot's calibration file (``hexopt calibrate --sim --build-seed 0``,
    written into ``workdir``).

    Raises
    ------
    RuntimeError
        ``hexopt calibrate`` failed (its stderr in the message).
    """
    path = Path(workdir) / "as_built_calibration.toml"
    code, _, err = run_cli(["calibrate", "--sim", "--build-seed", "0", "--seed", "0", "-o", str(path)])
    if code != 0 or not path.is_file():
        raise RuntimeError(f"hexopt calibrate --sim failed (exit {code}): {err.strip()}")
    return path


def serial_calibration(model_path) -> Path:
    """The 3-DOF robot as built's calibration (build seed :data:`SERIAL_BUILD_SEED` of
    ``model_path``): the twin benchmark's, from its cache in build/<model>/ when valid, else
    made now (:func:`hexopt.bench.twin_job.calibrate_builds`, ~15-35 s) and cached there.

    Raises
    ------
    RuntimeError
        The calibration failed (its one line in the message).
    """
    from hexopt.bench.twin_job import calibrate_builds
    from hexopt.robot.model import load_model

    with Executor(jobs=1, progress=False) as ex:
        (path,) = calibrate_builds(ex, [(load_model(model_path), SERIAL_BUILD_SEED)])
    if path.startswith("error:"):
        raise RuntimeError(f"{model_path}: {path}")
    return Path(path)


# -- running ------------------------------------------------------------------------------------

def _read_log(path) -> list:
    try:
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    except (OSError, csv.Error):
        return []


def _read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def run_cli(argv: list, env: dict | None = None, timeout_s: float = TIMEOUT_S) -> tuple:
    """``python -m hexopt *argv`` in a subprocess, with ``env`` added to the environment.

    Returns
    -------
    (exit_code or None when it timed out, stdout, stderr)
    """
    try:
        p = subprocess.run([sys.executable, "-m", "hexopt", *argv], capture_output=True, text=True,
                           env=dict(os.environ, **(env or {})), timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        return None, str(exc.stdout or ""), f"timed out after {timeout_s:g} s"
    return p.returncode, p.stdout, p.stderr


def row_controllers(name: str, leg_kind: str = LEG_KINDS[0]) -> tuple:
    """The controllers whose twin a row of ``name`` runs on for ``leg_kind``: a fault's own
    (:attr:`hexopt.sim.faults.FaultSpec.controller`); :data:`BASELINE` on the Maestro, and on
    3-DOF legs on each controller of :data:`LEG_KIND_MODELS` (a control row per model)."""
    from hexopt.sim.faults import FAULTS

    if name in FAULTS:
        return (FAULTS[name].controller,)
    return ("maestro",) if leg_kind == LEG_KINDS[0] else tuple(LEG_KIND_MODELS[leg_kind])


def fault_model(name: str, leg_kind: str = LEG_KINDS[0], controller: str | None = None) -> Path | None:
    """The model file the row of fault ``name`` runs on for ``leg_kind`` (a 3-DOF row:
    :data:`LEG_KIND_MODELS`; else :data:`CONTROLLER_MODELS`; None: the default model, as the
    rod-linkage :data:`BASELINE`'s). ``controller``: the twin's (default: the fault's, the
    Maestro for :data:`BASELINE`)."""
    from hexopt.scenarios import default_model
    from hexopt.sim.faults import FAULTS

    spec = FAULTS.get(name)
    controller = controller or ("maestro" if spec is None else spec.controller)
    by_kind = LEG_KIND_MODELS[leg_kind]
    rel = by_kind[controller] if by_kind else CONTROLLER_MODELS[controller]
    return None if rel is None else Path(default_model()).parent.parent / rel


def fault_robots(name: str, robots=ROBOTS, leg_kind: str = LEG_KINDS[0]) -> tuple:
    """Of ``robots``, those fault ``name``'s row runs on for ``leg_kind``
    (:data:`CONTROLLER_ROBOTS`; a 3-DOF row: :data:`SERIAL_ROBOTS`)."""
    from hexopt.sim.faults import FAULTS

    spec = FAULTS.get(name)
    controller = "maestro" if spec is None else spec.controller
    allowed = SERIAL_ROBOTS if leg_kind != LEG_KINDS[0] else CONTROLLER_ROBOTS[controller]
    return tuple(r for r in robots if r in allowed)


def fault_runs(names, robots=ROBOTS, leg_kinds=LEG_KINDS) -> list:
    """Every fault row of ``names`` (faults and :data:`BASELINE`) as ``(leg kind, controller,
    robot, name)``: by leg kind, then robot, then name, a 3-DOF :data:`BASELINE` once per
    controller (:func:`fault_robots`, :func:`row_controllers`)."""
    return [(kind, c, robot, n) for kind in leg_kinds for robot in robots for n in names
            if robot in fault_robots(n, leg_kind=kind) for c in row_controllers(n, kind)]


def ensure_solver(model_path):
    """The compiled solver of ``model_path`` current in its default build directory (built
    now, native only, when stale: ``make solver`` builds only the default model's); returns
    (the model, that directory). Sweep workers share build/, so the check and the build hold a
    lock beside the directory: a worker that finds another building waits, then finds it
    current, rather than reading a manifest being rewritten."""
    import fcntl

    from hexopt.codegen.manifest import stale_reasons
    from hexopt.compiled.runtime import default_build_dir
    from hexopt.robot.model import load_model

    m = load_model(model_path)
    out = default_build_dir(m)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.parent / f".{out.name}.build-lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if stale_reasons(out, m):
            from hexopt.codegen.build import build

            build(m.path, out, target="native")
    return m, out


def run_fault_row(name: str, robot: str = "ideal", workdir=None, *, calibration=None,
                  leg_kind: str = LEG_KINDS[0], controller: str | None = None) -> RowResult:
    """Run ``hexopt level --sim [--fault NAME]`` (the default scenario) on ``robot``, of
    ``leg_kind`` (a 3-DOF row: :data:`LEG_KIND_MODELS`' model of ``controller``, default the
    fault's, its solver current).

    ``name`` is a key of :data:`hexopt.sim.faults.FAULTS` or :data:`BASELINE`. Writes the log,
    summary and the twin's observation into ``workdir`` (a temporary directory if None).
    ``calibration``: the as-built robot's calibration file (:func:`as_built_calibration`;
    only the as-built robot takes it). A PCA9685 twin's fault runs on its model
    (:func:`fault_model`; its solver must be current: :func:`ensure_solver`), as drawn with its
    board's clock known (:func:`_as_drawn_calibration`).
    """
    from hexopt.sim.faults import OBSERVATION_ENV, Observation

    workdir = Path(tempfile.mkdtemp(prefix="hexopt-fault-") if workdir is None else workdir)
    stem = f"{name}-{robot}" + ("" if leg_kind == LEG_KINDS[0] else f"-{leg_kind}") + (
        "" if controller in (None, "maestro") else f"-{controller}")
    log, summary = workdir / f"{stem}.csv", workdir / f"{stem}.json"
    observed = workdir / f"{stem}.observed.json"
    argv = ["level", "--sim", "--seed", "0", "--log", str(log), "--summary", str(summary)]
    model = fault_model(name, leg_kind, controller)
    argv += ([] if model is None else ["--model", str(model)])
    if model is not None and robot == "ideal" and leg_kind == LEG_KINDS[0]:
        # a PCA9685 as drawn: its clock known, not cut by ±5 %
        argv += ["--calibration", str(_as_drawn_calibration(model, workdir))]
    argv += robot_args(robot, calibration) + ([] if name == BASELINE else ["--fault", name])
    t0 = time.perf_counter()
    code, out, err = run_cli(argv, {OBSERVATION_ENV: str(observed)})
    try:
        observation = Observation.read(observed)
    except (OSError, ValueError):
        observation = None
    tb = err[err.index("Traceback"):] if "Traceback" in err else None
    return RowResult(case=name, robot=robot, argv=argv, leg_kind=leg_kind, exit_code=code, stdout=out,
                     stderr=err, traceback=tb, summary=_read_json(summary), log=_read_log(log),
                     observed=observation, wall_s=time.perf_counter() - t0)


# -- judging a fault row -----------------------------------------------------------------------

def _expected_text(spec) -> str:
    if spec is None or spec.expected == "done":
        return f"done, exit 0, true tilt <= {TRUE_TILT_BAND_DEG:g} deg"
    if spec.expected == "fault":
        also = f" and {', '.join(spec.names)}" if spec.names else ""
        return f"fault, exit 2, names {' / '.join(spec.part)}{also}"
    if spec.expected == "done_or_fault":
        return "done in band, or fault (exit 2); never a wrong done"
    if spec.expected == "reinit":
        return "board restarted and done in band, the reset in maestro_errors, reinits >= 1"
    if spec.expected == "retried":
        return f"done in band, the board's retries in i2c_retries, true tilt <= {TRUE_TILT_BAND_DEG:g} deg"
    return "re-synced and done in band, maestro_errors in the summary"


def _fault_checks(spec, r: RowResult, struck_at) -> list:
    """The requirements of an outcome "fault" (exit 2)."""
    s = r.summary or {}
    message = str(s.get("message", ""))
    checks = [Check("exit 2", r.exit_code == 2, f"exit {r.exit_code}"),
              Check("outcome fault", s.get("outcome") == "fault", f"outcome {s.get('outcome')!r}")]
    low = message.lower()
    named = [p for p in spec.part if p.lower() in low]
    checks.append(Check("message names the part", bool(named),
                        f"{' / '.join(spec.part)} not in {message[:120]!r}" if not named else named[0]))
    missing = [n for n in spec.names if n.lower() not in low]
    if spec.names:
        checks.append(Check("message names " + ", ".join(spec.names), not missing,
                            f"{', '.join(missing)} not in {message[:120]!r}" if missing else ""))
    errors = r.error_lines()
    checks.append(Check("one error: line", len(errors) == 1, f"{len(errors)} error: lines on stderr"))
    events = [row.get("event") for row in r.log]
    checks.append(Check("log has a fault row", "fault" in events))
    fault_t = [float(row["t_s"]) for row in r.log if row.get("event") == "fault"]
    seen = r.observed
    if seen is not None:
        # a quiet fault shows only in the body's response: counted from the fault row
        quiet = spec.quiet or r.leg_kind in spec.quiet_on or (spec.quiet_as_built and r.robot == "as-built")
        struck = None if quiet else struck_at
        since = min([t for t in (struck, *fault_t[:1]) if t is not None], default=None)
        late = seen.move_commands_after(since) if since is not None else []
        checks.append(Check("nothing commanded after the fault", not late,
                            f"{len(late)} move command(s) after t = {since}: first at "
                            f"{late[0][0]:.3f} s" if late else ""))
    else:
        checks.append(Check("nothing commanded after the fault", False, "no twin observed"))
    return checks


def _done_checks(r: RowResult) -> list:
    s = r.summary or {}
    tilt = r.true_tilt_deg
    return [Check("exit 0", r.exit_code == 0, f"exit {r.exit_code}"),
            Check("outcome done", s.get("outcome") == "done", f"outcome {s.get('outcome')!r}"),
            Check(f"true tilt <= {TRUE_TILT_BAND_DEG:g} deg",
                  tilt is not None and tilt <= TRUE_TILT_BAND_DEG,
                  "no twin" if tilt is None else f"{tilt:.3f} deg")]


def _common_checks(name, r: RowResult) -> tuple:
    """No traceback, the fault struck, the summary and a complete log. Returns (checks,
    time the fault struck or None)."""
    checks = [Check("no traceback", r.traceback is None and "Traceback" not in r.stderr,
                    (r.traceback or r.stderr).strip().splitlines()[-1] if r.traceback
                    or "Traceback" in r.stderr else "")]
    struck = None
    seen = r.observed
    if name != BASELINE:
        rec = next((x for x in (seen.records() if seen else []) if x["fault"] == name), None)
        struck = None if rec is None else rec["fired_at_s"]
        checks.append(Check("the fault struck", struck is not None,
                            "the run ended before the fault struck" if rec else "not installed"))
    checks.append(Check("summary JSON written", r.summary is not None))
    events = [row.get("event") for row in r.log]
    checks.append(Check("log ends with an end row", bool(events) and events[-1] == "end",
                        f"last event {events[-1] if events else None!r}"))
    if seen is not None:
        n = events.count("sample")
        # every burst that brought the host new motion data must be in the log; a log row
        # cannot come from nowhere either
        checks.append(Check("log holds every sample read",
                            seen.samples_delivered <= n <= seen.data_reads,
                            f"{n} sample rows, {seen.samples_delivered} new samples read "
                            f"({seen.data_reads} data reads)"))
    return checks, struck


def evaluate_fault_row(r: RowResult) -> list:
    """Every requirement of a fault row (:class:`Check` list); the row passes if all are ok."""
    from hexopt.sim.faults import FAULTS

    spec = FAULTS.get(r.case)
    checks, struck = _common_checks(r.case, r)
    kind = "done" if spec is None else spec.expected
    if kind == "done":
        checks += _done_checks(r)
    elif kind == "fault":
        checks += _fault_checks(spec, r, struck)
    elif kind == "done_or_fault":
        outcome = (r.summary or {}).get("outcome")
        if outcome == "done":
            checks += _done_checks(r)  # a done with the body out of band is a wrong done
        elif outcome == "fault":
            checks += _fault_checks(spec, r, struck)
        else:
            checks.append(Check("done or fault", False, f"outcome {outcome!r}"))
    elif kind == "resync":
        checks += _done_checks(r)
        errors = (r.summary or {}).get("maestro_errors")
        checks.append(Check("maestro_errors in the summary",
                            isinstance(errors, list) and HOME_ERROR in errors,
                            f"maestro_errors = {errors!r}"))
    elif kind == "reinit":
        checks += _done_checks(r) + _reinit_checks(r)
    elif kind == "retried":
        checks += _done_checks(r)
        retries = (r.summary or {}).get("i2c_retries")
        board = {k: v for k, v in (retries or {}).items() if "PCA9685" in k} if isinstance(retries, dict) else {}
        checks.append(Check("the board's retries in i2c_retries", bool(board) and all(v > 0 for v in board.values()),
                            f"i2c_retries = {retries!r}"))
    else:  # pragma: no cover - a registry entry with a new kind
        raise ValueError(f"{r.case}: unknown expected outcome {kind!r}")
    return checks


def _reinit_checks(r: RowResult) -> list:
    """A board that reset was started again: the reset among ``maestro_errors``, ``reinits``
    counted, a ``reinit`` log row, and it came after the reset struck."""
    s = r.summary or {}
    errors = s.get("maestro_errors") if isinstance(s.get("maestro_errors"), list) else []
    reset = [e for e in errors if "PCA9685" in str(e) and "reset" in str(e)]
    reinits = s.get("reinits")
    rows = [row for row in r.log if row.get("event") == "reinit"]
    rec = next((x for x in (r.observed.records() if r.observed else []) if x["fault"] == r.case), None)
    struck = None if rec is None else rec["fired_at_s"]
    after = bool(rows) and struck is not None and float(rows[0]["t_s"]) >= struck - 1e-9
    return [Check("the reset in maestro_errors", bool(reset), f"maestro_errors = {errors!r}"),
            Check("reinits >= 1 in the summary", isinstance(reinits, int) and reinits >= 1, f"reinits = {reinits!r}"),
            Check("a reinit row after the reset", after,
                  f"{len(rows)} reinit row(s), first at {rows[0]['t_s'] if rows else None}, reset at {struck}")]


def _observed_text(r: RowResult) -> str:
    s = r.summary or {}
    tilt = r.true_tilt_deg
    parts = [str(s.get("outcome") or ("traceback" if r.traceback else "no summary")),
             f"exit {r.exit_code}"]
    if tilt is not None:
        parts.append(f"true tilt {tilt:.2f} deg")
    msg = str(s.get("message", "")) or (r.error_lines() or [""])[0]
    if msg:
        parts.append(repr(msg[:70] + ("..." if len(msg) > 70 else "")))
    return ", ".join(parts)


# -- bad inputs ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class BadInput:
    """A bad-input case: ``argv`` for ``python -m hexopt`` after ``setup(workdir)``.

    ``names``: what the one ``error:`` line must name (any of them, case-insensitive).
    ``setup(workdir) -> dict`` returns substitutions for ``{key}`` in ``argv`` and an ``env``
    entry of extra environment variables. ``maestro``: serve an emulated Maestro as
    ``{port}``; it must receive no target. ``summary``: the run must still write its summary
    (``{summary}``) with outcome "fault" and a log (``{log}``) with a fault and an end row.
    """

    name: str
    argv: tuple
    names: tuple
    setup: object = None
    maestro: bool = False
    summary: bool = False


def _repo_model() -> Path:
    from hexopt.scenarios import default_model

    return Path(default_model())


def _model_variant(pattern: str, replacement: str):
    def setup(workdir: Path) -> dict:
        text = _repo_model().read_text()
        new, n = re.subn(pattern, replacement, text, count=1, flags=re.M)
        if n != 1:
            raise RuntimeError(f"model edit {pattern!r} matched {n} times")
        path = workdir / "model.toml"
        path.write_text(new)
        return {"model": str(path)}

    return setup


def _garbage_model(workdir: Path) -> dict:
    path = workdir / "broken.toml"
    path.write_text("name = \"broken\"\n[linkage\nAB_mm = 24.5\n")
    return {"model": str(path)}


def _manifest_variant(edit):
    def setup(workdir: Path) -> dict:
        from hexopt.compiled.runtime import default_build_dir
        from hexopt.robot.model import load_model

        src = default_build_dir(load_model(_repo_model()))
        dst = workdir / "build"
        shutil.copytree(src, dst, ignore=shutil.ignore_patterns("obj"))
        manifest = json.loads((dst / "manifest.json").read_text())
        edit(manifest)
        (dst / "manifest.json").write_text(json.dumps(manifest))
        return {"env": {"HEXOPT_BUILD_DIR": str(dst)}}

    return setup


def _empty_build_dir(workdir: Path) -> dict:
    (workdir / "build").mkdir()
    return {"env": {"HEXOPT_BUILD_DIR": str(workdir / "build")}}


def _functions_null(m):
    m["functions"] = None


def _target_string(m):
    targets = m.get("targets") or {}
    name = next(iter(targets), "native")
    targets[name] = "liblevelling.so"
    m["targets"] = targets


BAD_INPUTS = (
    BadInput("bad model file", ("level", "--sim", "--model", "{model}"), ("broken.toml",),
             _garbage_model),
    BadInput("duplicate channel", ("level", "--sim", "--model", "{model}"), ("channel",),
             _model_variant(r"^(knee_servo = \{ channel = )3,", r"\g<1>1,")),
    BadInput("AB_mm = 1e308", ("level", "--sim", "--model", "{model}"), ("AB_mm",),
             _model_variant(r"^AB_mm = 24\.5", "AB_mm = 1e308")),
    BadInput("--log /dev/full", ("level", "--sim", "--log", "/dev/full"), ("/dev/full",)),
    BadInput("servo --us nan", ("servo", "--port", "{port}", "--channel", "1", "--us", "nan"),
             ("--us", "nan"), maestro=True),
    BadInput("servo --limits 10 5000", ("servo", "--port", "{port}", "--channel", "1", "--us",
                                        "1500", "--limits", "10", "5000"), ("--limits",),
             maestro=True),
    BadInput("--slope inf", ("level", "--sim", "--slope", "inf"), ("--slope",)),
    BadInput("--slope 50", ("level", "--sim", "--slope", "50"), ("--slope",)),
    BadInput("--seed -1", ("level", "--sim", "--seed", "-1"), ("--seed",)),
    BadInput("--tolerance inf", ("level", "--sim", "--tolerance", "inf"), ("--tolerance",)),
    BadInput("--tolerance 0", ("level", "--sim", "--tolerance", "0"), ("--tolerance",)),
    BadInput("--tolerance 20", ("level", "--sim", "--tolerance", "20"), ("--tolerance",)),
    BadInput("--imu-address 0x42", ("level", "--sim", "--imu-address", "0x42"),
             ("--imu-address", "0x42")),
    BadInput("manifest functions: null", ("level", "--sim"), ("functions",),
             _manifest_variant(_functions_null)),
    BadInput("manifest target is a string", ("level", "--sim"), ("target",),
             _manifest_variant(_target_string)),
    BadInput("refused solver (no build)", ("level", "--sim", "--summary", "{summary}",
                                           "--log", "{log}"), ("manifest", "make solver"),
             _empty_build_dir, summary=True),
    BadInput("--fault without --sim", ("level", "--port", "{port}", "--fault", "push"),
             ("--fault",), maestro=True),
    BadInput("unknown --fault", ("level", "--sim", "--fault", "no-such-fault"), ("--fault",)),
    BadInput("robot I2C bus cannot be opened",
             ("level", "--port", "{port}", "--i2c-bus", "99", "--summary", "{summary}",
              "--log", "{log}"), ("I2C bus 99",), maestro=True, summary=True),
)


def run_bad_input(case: BadInput, workdir=None, *, timeout_s: float = 120.0) -> RowResult:
    """Run one bad-input case in a subprocess."""
    workdir = Path(tempfile.mkdtemp(prefix="hexopt-bad-") if workdir is None else workdir)
    subs = {"summary": str(workdir / "summary.json"), "log": str(workdir / "log.csv")}
    if case.setup is not None:
        subs.update(case.setup(workdir))
    env = subs.pop("env", {})
    server = emulator = None
    if case.maestro:
        from hexopt.clock import RealClock
        from hexopt.emulators import MaestroEmulator, PtyMaestroServer

        emulator = MaestroEmulator(12, clock=RealClock(), initial_us={c: 1500.0 for c in range(12)})
        server = PtyMaestroServer(emulator).start()
        subs["port"] = server.port_path
    argv = [a.format(**subs) for a in case.argv]
    t0 = time.perf_counter()
    try:
        code, out, err = run_cli(argv, env, timeout_s)
    finally:
        if server is not None:
            server.stop()
    r = RowResult(case=case.name, robot="-", argv=argv, exit_code=code, stdout=out, stderr=err,
                  summary=_read_json(subs["summary"]), log=_read_log(subs["log"]),
                  wall_s=time.perf_counter() - t0)
    if emulator is not None:
        r.extra["targets_sent"] = [c for c in emulator.commands
                                   if c[1] in (0x84, 0x9F, 0xA2)]  # Set Target, Multiple, Go Home
    return r


def evaluate_bad_input(case: BadInput, r: RowResult) -> list:
    """Every requirement of a bad-input row."""
    errors = r.error_lines()
    checks = [Check("exit 2", r.exit_code == 2, f"exit {r.exit_code}"),
              Check("no traceback", "Traceback" not in r.stderr,
                    r.stderr.strip().splitlines()[-1] if "Traceback" in r.stderr else ""),
              Check("one error: line", len(errors) == 1, f"{len(errors)} error: lines")]
    line = errors[0] if errors else ""
    named = [n for n in case.names if n.lower() in line.lower()]
    checks.append(Check("names what is wrong", bool(named),
                        f"{' / '.join(case.names)} not in {line[:120]!r}" if not named else named[0]))
    if case.maestro:
        sent = r.extra.get("targets_sent", [])
        checks.append(Check("nothing sent to the Maestro", not sent, f"{len(sent)} target(s) sent"))
    if case.summary:
        outcome = (r.summary or {}).get("outcome")
        checks.append(Check("summary written, outcome fault", outcome == "fault",
                            f"summary {'missing' if r.summary is None else repr(outcome)}"))
        events = [row.get("event") for row in r.log]
        checks.append(Check("log has fault and end rows", "fault" in events and events[-1:] == ["end"],
                            f"events {events[-3:]}"))
    return checks


def _observed_bad(r: RowResult) -> str:
    line = (r.error_lines() or [""])[0]
    tail = r.stderr.strip().splitlines()[-1] if "Traceback" in r.stderr else ""
    text = tail or line or (r.stderr.strip().splitlines() or [""])[-1]
    return f"exit {r.exit_code}, " + repr(text[:80] + ("..." if len(text) > 80 else ""))


# -- the matrix ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class MatrixRow:
    case: str
    robot: str
    expected: str
    observed: str
    checks: tuple

    @property
    def passed(self) -> bool:
        return all(c.ok for c in self.checks)

    def failed_checks(self) -> str:
        return "; ".join(f"{c.name} ({c.detail})" if c.detail else c.name
                         for c in self.checks if not c.ok)

    def as_dict(self) -> dict:
        """The row as JSON data (a sweep's result; :meth:`from_dict` reads it back)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "MatrixRow":
        return cls(d["case"], d["robot"], d["expected"], d["observed"], tuple(Check(**c) for c in d["checks"]))


@dataclass(frozen=True)
class MatrixTask:
    """One row of the matrix as a sweep's task (:func:`matrix_row`): a fault row (``kind``
    ``"fault"``: the fault ``name`` or :data:`BASELINE` on ``robot`` of ``leg_kind``, shown as
    ``label``, on the twin of ``controller``) or a bad-input case (``kind`` ``"bad input"``, by
    its ``name``). ``calibration_toml``: the as-built robot's calibration file's text (not part
    of the row's identity)."""

    kind: str
    name: str
    robot: str = "-"
    label: str = "-"
    calibration_toml: str | None = field(default=None, compare=False, repr=False)
    leg_kind: str = LEG_KINDS[0]
    controller: str = "maestro"


def matrix_row(task: MatrixTask) -> dict:
    """Run one row and judge it (a sweep's task, in a temporary directory of its own);
    returns the :class:`MatrixRow` as :meth:`MatrixRow.as_dict`."""
    from hexopt.sim.faults import FAULTS

    if task.kind == "fault":
        with tempfile.TemporaryDirectory(prefix="hexopt-fault-") as tmp:
            cal = None
            if task.calibration_toml is not None:
                cal = Path(tmp) / "as_built_calibration.toml"
                cal.write_text(task.calibration_toml, encoding="utf-8")
            r = run_fault_row(task.name, task.robot, tmp, calibration=cal, leg_kind=task.leg_kind,
                              controller=task.controller)
            row = MatrixRow(task.name, task.label, _expected_text(FAULTS.get(task.name)), _observed_text(r),
                            tuple(evaluate_fault_row(r)))
        return row.as_dict()
    case = next(c for c in BAD_INPUTS if c.name == task.name)
    with tempfile.TemporaryDirectory(prefix="hexopt-bad-") as tmp:
        r = run_bad_input(case, tmp)
        row = MatrixRow(case.name, "-", "error: line naming " + " / ".join(case.names) + ", exit 2",
                        _observed_bad(r), tuple(evaluate_bad_input(case, r)))
    return row.as_dict()


def matrix_tasks(names=None, robots=ROBOTS, *, bad_inputs=True, calibration=None,
                 leg_kinds=LEG_KINDS) -> list:
    """The :class:`MatrixTask` of every row: for each of ``leg_kinds``, the baseline and every
    fault on each robot it runs on (:func:`fault_runs`), then the bad inputs. ``names``,
    ``calibration``: :func:`fault_matrix`'s (the rod-linkage robot's calibration is made here
    when an as-built row needs one and none is given, a 3-DOF model's by
    :func:`serial_calibration`; a PCA9685 or 3-DOF row's solver is built when stale)."""
    from hexopt.sim.faults import FAULTS

    everything = names is None
    names = [BASELINE, *FAULTS, *(c.name for c in BAD_INPUTS)] if everything else list(names)
    unknown = [n for n in names if n not in FAULTS and n != BASELINE
               and n not in {c.name for c in BAD_INPUTS}]
    bad_kinds = [k for k in leg_kinds if k not in LEG_KINDS]
    if unknown or bad_kinds:
        raise ValueError(f"unknown matrix rows: {', '.join(unknown)}" if unknown else
                         f"unknown leg kinds: {', '.join(bad_kinds)} (known: {', '.join(LEG_KINDS)})")
    runs = fault_runs([n for n in names if n in FAULTS or n == BASELINE], robots, leg_kinds)
    for model in {fault_model(n, kind, c) for kind, c, _, n in runs} - {None}:  # the default's: make solver
        ensure_solver(model)
    tasks = []
    with tempfile.TemporaryDirectory(prefix="hexopt-cal-") as cal_dir:
        texts = {}  # calibration file text by the model it is of (None: the rod-linkage robot)
        for kind, controller, robot, n in runs:
            model = None if kind == LEG_KINDS[0] else fault_model(n, kind, controller)
            if robot == "as-built" and model not in texts:
                path = (serial_calibration(model) if model is not None
                        else calibration or as_built_calibration(cal_dir))
                texts[model] = Path(path).read_text(encoding="utf-8")
            text = texts.get(model) if robot == "as-built" else None
            label = robot_label(robot, ["--calibration"] if text else [], kind, controller)
            tasks.append(MatrixTask("fault", n, robot, label, text, leg_kind=kind, controller=controller))
    if bad_inputs:
        tasks += [MatrixTask("bad input", c.name) for c in BAD_INPUTS if c.name in names]
    return tasks


def fault_matrix(names=None, robots=ROBOTS, *, bad_inputs=True, progress=None,
                 calibration=None, executor=None, stream=None, resume=False, leg_kinds=LEG_KINDS) -> list:
    """Run the matrix: the baseline and every fault on each robot of each of ``leg_kinds``,
    then the bad inputs.

    ``names``: only these rows (fault names, :data:`BASELINE`, bad-input case names).
    ``calibration``: the as-built robot's calibration file; None: made here when needed.
    ``progress(row)``: told of each row as it finishes. ``executor``: the
    :class:`hexopt.sweep.Executor` the rows are swept on (default: one after the other, here);
    ``stream``, ``resume``: the sweep's stream (:meth:`hexopt.sweep.Executor.map`).
    Returns the :class:`MatrixRow` list, in the order of the rows.
    """
    tasks = matrix_tasks(names, robots, bad_inputs=bad_inputs, calibration=calibration, leg_kinds=leg_kinds)
    executor = Executor(jobs=1, progress=False) if executor is None else executor

    def told(_task, row):
        if progress is not None and not isinstance(row, TaskFailure):
            progress(MatrixRow.from_dict(row))

    rows = executor.map(matrix_row, tasks, what="rows", stream=stream, resume=resume, on_result=told)
    return [MatrixRow.from_dict(r) for r in rows]


def format_count(rows) -> str:
    """``N passed, M failed``."""
    n = sum(r.passed for r in rows)
    return f"{n} passed, {len(rows) - n} failed"


def format_text(rows) -> str:
    out = []
    for r in rows:
        out.append(f"{'PASS' if r.passed else 'FAIL'}  {r.case:<30} {r.robot:<8}  expected: {r.expected}")
        out.append(f"      observed: {r.observed}")
        if not r.passed:
            out.append(f"      failed:   {r.failed_checks()}")
    return "\n".join(out)


def format_markdown(rows) -> str:
    out = ["| fault | robot | expected | observed | pass |", "|---|---|---|---|---|"]
    for r in rows:
        obs = r.observed.replace("|", "\\|")
        if not r.passed:
            obs += " — failed: " + r.failed_checks().replace("|", "\\|")
        out.append(f"| `{r.case}` | {r.robot} | {r.expected} | {obs} | "
                   f"{'pass' if r.passed else '**fail**'} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hexopt.bench.fault_matrix",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="only these faults / bad-input cases")
    ap.add_argument("--robots", default=",".join(ROBOTS),
                    help="comma-separated: ideal, as-built (default both)")
    ap.add_argument("--no-bad-inputs", action="store_true", help="fault rows only")
    ap.add_argument("--leg-kinds", default=",".join(LEG_KINDS),
                    help="comma-separated: the leg kinds whose fault rows run (default both: the "
                         "paper robot's rod-linkage-2dof, the Freenove robot's serial-3dof on its "
                         "Maestro and on its two PCA9685 boards)")
    ap.add_argument("--calibration", metavar="TOML",
                    help="the rod-linkage as-built robot's calibration (default: made by hexopt "
                         "calibrate --sim --build-seed 0; the 3-DOF robots': the twin benchmark's, "
                         "cached in build/<model>/)")
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    add_sweep_arguments(ap, what="rows")
    args = ap.parse_args(argv)
    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    for r in robots:
        if r not in ROBOTS:
            ap.error(f"--robots: unknown robot {r!r}; one of {', '.join(ROBOTS)}")
    from hexopt.errors import run_command

    return run_command(_run, args, robots, ap)


def _run(args, robots, ap) -> int:
    """The matrix for parsed ``args`` (an expected fault: :func:`hexopt.errors.run_command`)."""
    opts = sweep_options(args)

    def progress(row):
        if not args.markdown:
            print(format_text([row]), flush=True)

    with opts.executor() as ex:
        try:
            kinds = [k.strip() for k in args.leg_kinds.split(",") if k.strip()]
            rows = fault_matrix(args.only, robots, bad_inputs=not args.no_bad_inputs, progress=progress,
                                calibration=args.calibration, executor=ex, leg_kinds=kinds,
                                **opts.stream_args())
        except ValueError as exc:
            ap.error(str(exc))
    if args.markdown:
        print(format_markdown(rows))
    print(format_count(rows))
    return 0 if all(r.passed for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
