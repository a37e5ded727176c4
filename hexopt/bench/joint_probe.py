"""``python -m hexopt.bench.joint_probe [--model FILE] [--joint tibia] [--steps 2,5,8]
[--build-seeds 0,3] [--fault NAME] [--json FILE]``: what a probe of one joint of every leg would
see on the 3-DOF twin once the run has levelled (docs/faults.md, "A jammed tibia").

Each build seed's robot as built, calibrated (its calibration cached as the twin benchmark
caches it, :func:`hexopt.bench.twin_job.calibrate_builds`), levels the default scenario (the
Fig. 7 placement, ±0.3°, seed 0), with ``--fault`` injected if given; once it is "done", each
leg's ``--joint`` is turned alone by each step the way that moves its foot down and then the
other way, from the levelled pose (:func:`hexopt.loop.probe.probe_pair`, the femur probes' own
measurement), the pose commanded back after each round of six. Per step, each leg's fraction
of its predicted turn (the femur probes call a leg jammed below 30 %), the smallest and largest
of the six, and the twin's largest foot slip before and after the round (the robot cannot
measure it): a probe whose healthy fractions spread across the threshold cannot tell a jammed
joint from a good one, and one that drags the feet does harm of its own.

Exit 0 with the table; 2 with one ``error:`` line for a model that is not a ``serial-3dof``
one, a joint it does not have, a fault it does not take, a calibration refused, or a bad option.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field

import numpy as np

from hexopt.errors import HexoptError
from hexopt.loop.level_job import AroundLevel

DEFAULT_MODEL = "models/freenove_big_hexapod.toml"
DEFAULT_STEPS_DEG = (2.0, 5.0, 8.0)
DEFAULT_BUILD_SEEDS = (0, 3)


@dataclass
class ProbeRound:
    """One step's probe of every leg (:class:`hexopt.loop.probe.PairProbe` as dicts, rad and
    m), and the twin's largest foot slip before and after it, mm."""

    step_deg: float
    probes: list
    slip_before_mm: float
    slip_after_mm: float


@dataclass
class BuildResult:
    """One build's run: its outcome, the twin's true tilt once levelled (deg), what the fault
    did, and the rounds of probes (none unless the run was done)."""

    build_seed: int
    fault: str | None
    outcome: str
    true_tilt_deg: float | None = None
    fault_detail: str = ""
    rounds: list = field(default_factory=list)


class LevelThenProbe(AroundLevel):
    """The levelling job, then, when it ends "done", a round of :func:`probe_pair` of ``joint``
    on every leg for each of ``steps`` (rad) from the levelled pose, the pose commanded back
    after each round; ``slip`` and ``true_tilt`` are the twin's (foot slip m, body tilt deg)."""

    def __init__(self, session, joint: str, steps, slip, true_tilt):
        from hexopt.loop.level_job import LevelJob

        self.level, self.joint, self.steps = LevelJob(session), joint, tuple(steps)
        self.slip, self.true_tilt = slip, true_tilt
        self.rounds: list = []
        self.levelled_tilt_deg = None

    def run(self, session) -> None:
        from hexopt.loop.probe import probe_pair, send_joints

        self.level.run(session)
        if session.summary.outcome != "done":
            return
        self.levelled_tilt_deg = self.true_tilt()
        base, up = session.ledger.q.copy(), np.asarray(session.last_up, float)
        for step in self.steps:
            before = self.slip()
            pairs = [probe_pair(session, i, base, up, self.joint, step) for i in range(len(session.model.leg_names))]
            send_joints(session, base, "the levelled pose")
            self.rounds.append(ProbeRound(math.degrees(step), [None if p is None else asdict(p) for p in pairs],
                                          before * 1e3, self.slip() * 1e3))



def run_build(model, calibration_path: str, build_seed: int, joint: str, steps_deg, fault=None) -> BuildResult:
    """Level build ``build_seed`` of ``model`` on its twin with its calibration, then probe
    (:class:`LevelThenProbe`); the default scenario, seed 0."""
    from hexopt.calibration.file import read
    from hexopt.runner import SessionFront
    from hexopt.scenarios import PAPER_PLACEMENTS
    from hexopt.loop.session import Session
    from hexopt.sim.level_run import twin_build
    from hexopt.sim.session import twin_session

    fig7, cal = PAPER_PLACEMENTS["Fig. 7"], read(calibration_path, model)
    faults = () if fault is None else (fault,)
    with twin_session(model, inclination=fig7.inclination, yaw=fig7.yaw, seed=0, build=twin_build(model, build_seed),
                      faults=faults, truth=lambda twin, m: (lambda *_: None), calibration=cal) as s:
        session = Session(model, s.imu, s.maestro, s.servo_map, log=s.log, now=s.clock.now, sleep=s.clock.sleep,
                          slip=s.twin.max_foot_slip, calibration=cal, calibration_path=calibration_path)
        job = LevelThenProbe(session, joint, [math.radians(d) for d in steps_deg], s.twin.max_foot_slip,
                             s.true_tilt_deg)
        summary = SessionFront(session, job).run()
        detail = "; ".join(f"{r['fault']}: {r['detail']}" for r in s.faults.records())
    return BuildResult(build_seed, fault, summary.outcome, job.levelled_tilt_deg, detail, job.rounds)


def table(model, joint: str, results) -> str:
    """The bench's table: per build and step, each leg's fraction of its predicted turn, %
    (``-``: no end within the limits; in brackets: a prediction under five standard errors,
    too small to judge), the range of the judged ones, and the foot slip before and after."""
    from hexopt.loop.probe import PROBE_FRACTION, PROBE_MIN_SIGMAS

    legs = model.leg_names
    out = [f"{model.name}: {joint} probes once levelled (Fig. 7 placement, seed 0, as built and calibrated); "
           f"a femur probe below {100 * PROBE_FRACTION:.0f} % is a jam",
           f"{'build':>5} {'fault':<14} {'step':>5}  " + " ".join(f"{n:>6}" for n in legs)
           + f"  {'judged range %':>15}  foot slip mm"]
    for r in results:
        label = f"{r.build_seed:>5} {r.fault or '-':<14}"
        if not r.rounds:
            out.append(f"{label} {'':>5}  ended {r.outcome}, no probes")
        for rd in r.rounds:
            cells, judged = [], []
            for p in rd.probes:
                if p is None:
                    cells.append(f"{'-':>6}")
                    continue
                pct = 100 * p["fraction"]
                ok = p["size"] >= PROBE_MIN_SIGMAS * p["stderr"]
                judged += [pct] if ok else []
                cells.append(f"{pct:6.0f}" if ok else f"{f'({pct:.0f})':>6}")
            span = f"{min(judged):.0f} .. {max(judged):.0f}" if judged else "none judged"
            out.append(f"{label} {rd.step_deg:5.1f}  " + " ".join(cells)
                       + f"  {span:>15}  {rd.slip_before_mm:.1f} -> {rd.slip_after_mm:.1f}")
        if r.fault_detail:
            out.append(f"{'':>5} {r.fault_detail}")
    return "\n".join(out)


def _parse(argv):
    p = argparse.ArgumentParser(prog="python -m hexopt.bench.joint_probe",
                                description="A probe of one joint of every leg, once the 3-DOF twin has levelled.")
    p.add_argument("--model", default=DEFAULT_MODEL, help=f"a serial-3dof model (default {DEFAULT_MODEL})")
    p.add_argument("--joint", default="tibia", help="the joint probed on every leg (default tibia)")
    p.add_argument("--steps", default=",".join(f"{s:g}" for s in DEFAULT_STEPS_DEG),
                   help="the steps, deg, comma-separated (default 2,5,8)")
    p.add_argument("--build-seeds", default=",".join(map(str, DEFAULT_BUILD_SEEDS)),
                   help="the robots as built, comma-separated (default 0,3)")
    p.add_argument("--fault", default=None, help="a --fault of hexopt level to inject (default none)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    return p.parse_args(argv)


def _numbers(text: str, kind, what: str, lo: float) -> list:
    try:
        vals = [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        vals = []
    if not vals or any(not math.isfinite(v) or v <= lo for v in vals):
        raise HexoptError(f"--{what} {text!r}: comma-separated numbers above {lo:g}")
    return vals


def _setup(args):
    """(model, joint, steps deg, build seeds) of ``args`` (HexoptError: one line)."""
    from hexopt.robot.leg_kinds import SERIAL_3DOF
    from hexopt.robot.model import load_model
    from hexopt.sim.faults import FAULTS

    model = load_model(args.model)
    if model.leg_kind != SERIAL_3DOF:
        raise HexoptError(f"{args.model}: a {model.leg_kind} model; this bench probes serial-3dof legs")
    if args.joint not in model.joint_names:
        raise HexoptError(f"--joint {args.joint!r}: {model.name}'s joints are {', '.join(model.joint_names)}")
    if args.fault is not None and (args.fault not in FAULTS or FAULTS[args.fault].controller != model.controller.kind):
        own = [n for n, f in FAULTS.items() if f.controller == model.controller.kind]
        raise HexoptError(f"--fault {args.fault!r}: {model.name}'s twin takes {', '.join(own)}")
    steps = _numbers(args.steps, float, "steps", 0.0)
    if max(steps) > 20.0:
        raise HexoptError(f"--steps {args.steps!r}: at most 20 deg")
    seeds = [int(v) for v in _numbers(args.build_seeds, int, "build-seeds", -1)]
    return model, args.joint, steps, seeds


def main(argv=None) -> int:
    """The bench (the module doc); exit 0, or 2 with one ``error:`` line."""
    from hexopt.bench.twin_job import calibrate_builds
    from hexopt.sweep import Executor

    try:
        args = _parse(argv)
        model, joint, steps, seeds = _setup(args)
        with Executor(jobs=1, progress=False) as ex:
            paths = calibrate_builds(ex, [(model, s) for s in seeds])
        refused = [(s, p) for s, p in zip(seeds, paths) if p.startswith("error:")]
        if refused:
            seed, why = refused[0]
            raise HexoptError(f"build seed {seed}'s calibration: {why.removeprefix('error:').strip()}")
        results = [run_build(model, p, s, joint, steps, args.fault) for s, p in zip(seeds, paths)]
        print(table(model, joint, results))
        if args.json:
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump({"model": str(args.model), "joint": joint, "steps_deg": steps,
                           "results": [asdict(r) for r in results]}, f, indent=1)
    except (HexoptError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
