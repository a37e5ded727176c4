"""``hexopt level`` (the main job) and ``hexopt plot`` (its trace).

``hexopt level --sim``
    The paper's Fig. 7 scenario on the MuJoCo twin: 7.6° slope, initial pitch ≈ 3.8° and
    roll ≈ −6°, band ±0.3°. Options: ``--slope DEG --yaw DEG --tolerance DEG --seed N
    --log run.csv --summary run.json --plot run.png``.
``hexopt level --port /dev/ttyACM0 --i2c-bus 2 --model models/paper_hexapod.toml``
    The real robot: the same loop on the real I²C bus and USB serial port.
``hexopt level --model models/paper_hexapod_pca9685.toml [--i2c-bus 1]``
    A robot whose servos are on PCA9685 boards (``[controller] kind = "pca9685"``): no
    ``--port`` (refused); the boards share the IMU's bus (default: the model's ``i2c_bus``).
    Boards found with every output off are started cold and the model's stance is commanded
    first (one line says so: :mod:`hexopt.loop.rest_pose`); boards left running as this
    driver sets them up are adopted and their pulses read back.
``--hold SECONDS`` (both)
    After reaching the band keep it (0: until Ctrl-C, which then ends the run normally, exit 0
    if inside the band): the gyro-propagated attitude is watched and the body re-levelled as
    the tilt drifts (:mod:`hexopt.levelling.hold`).
``--attitude ROLL PITCH`` (both)
    Level to this body attitude: the paper's roll and pitch (deg) a perfectly mounted IMU reads
    there; the same solver, the band judged on the error from the target
    (:mod:`hexopt.levelling.attitude`).
``--ground-motion tilt:RATE[:MAX] | step:DEG@T`` (twin)
    The ground turns about the axis that steepens the slope, from the start of levelling
    (:mod:`hexopt.sim.ground_motion`).
``--mcap run.mcap`` (both)
    Also write every sample and event as MCAP with ROS 2 messages (``/imu/data``,
    ``/joint_states``, ``/rosout``: :mod:`hexopt.record_mcap`) for Foxglove and ``ros2 bag``;
    needs the ``mcap`` package (extra ``logs``). ``hexopt plot`` reads it as it reads the CSV.
``--reposition`` (both)
    Before levelling, estimate the slope, choose hips that level steeper slopes, crouch and
    step one leg at a time to them (stability and knee torque checked before every lift):
    :mod:`hexopt.stepping`. With ``--method compiled`` (default) or ``closed_form`` the hips
    come from the plans the codegen step wrote (``build/<model>/reposition.npz``, no CasADi;
    missing or stale: one error: line); with ``sqp`` or ``ipopt`` from the repositioning NLP
    solved live (CasADi). A ``serial-3dof`` robot chooses where each foot stands instead and
    steps the feet there one leg at a time (the five standing legs' margin and torques, every
    tick's joint and pulse limits checked before anything moves), then levels with the feet
    where they stand: :mod:`hexopt.stepping.serial_reposition_run`, the table
    ``build/<model>/serial_reposition.npz``.
``--video run.mp4`` (twin)
    Render the run headless (MuJoCo's offscreen renderer, EGL or OSMesa; ffmpeg from
    ``imageio-ffmpeg``), 30 frames per simulated second: :mod:`hexopt.sim.video`.
``--calibration cal.toml`` (both)
    Use what ``hexopt calibrate`` identified: the knee servos' gains and offsets (a knee
    limit the corrected servo cannot reach shrinks, and the run says so) and the IMU's level
    reference. A file made for another model is refused.

Exit codes: 0 levelled, 1 not levelled (slope beyond reach, iteration limit, interrupted by
Ctrl-C or SIGTERM), 2 fault (bad argument, bad model, no solver library, hardware error, the
log cannot be written, the body did not respond), with one ``error: ...`` line on stderr.
Whatever happens after the arguments are read, ``--summary`` gets its JSON (outcome "fault"
included) and ``--log`` (and ``--mcap``) its ``fault``/``interrupted`` and ``end`` rows; a
``--video`` is finished too.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path

from hexopt.cli.args import add_build_family_argument, add_robot_arguments, float_in, int_in
from hexopt.scenarios import PAPER_PLACEMENTS, default_model


EXIT_NOT_LEVELLED = 1
#: Widest band ``--tolerance`` accepts, deg: beyond it "levelled" means little (and an
#: infinite band would report success at any tilt).
MAX_TOLERANCE_DEG = 10.0
#: Steepest slope ``--slope`` accepts, deg: the solver refuses up more than 45 deg from body z.
MAX_SLOPE_DEG = 45.0
#: Longest ``--hold``, s (a day; 0 holds until Ctrl-C).
MAX_HOLD_S = 86400.0
#: Largest ``--attitude`` roll or pitch, deg (:data:`hexopt.levelling.attitude.MAX_ATTITUDE_DEG`).
MAX_ATTITUDE_DEG = 30.0


def add_level_parser(sub) -> None:
    fig7 = PAPER_PLACEMENTS["Fig. 7"]
    p = sub.add_parser("level", help="level the body (twin with --sim, or the real robot)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arguments(p, sim_help="run on the MuJoCo twin")
    p.add_argument("--slope", type=float_in(0.0, MAX_SLOPE_DEG), default=math.degrees(fig7.inclination),
                   metavar="DEG", help="twin: slope inclination, 0..45 (default 7.6, the paper's)")
    p.add_argument("--yaw", type=float_in(-360.0, 360.0), default=math.degrees(fig7.yaw), metavar="DEG",
                   help="twin: heading from uphill, CCW (default: the Fig. 7 placement, %(default).1f)")
    p.add_argument("--tolerance", type=float_in(0.0, MAX_TOLERANCE_DEG, lo_open=True),
                   default=math.degrees(fig7.tolerance), metavar="DEG",
                   help="band on roll and pitch, (0, 10] (default 0.3)")
    p.add_argument("--max-iterations", type=int_in(1, 100), default=5, metavar="N")
    p.add_argument("--max-time", type=float_in(0.0, 3600.0, lo_open=True, unit=" s"), default=None, metavar="S",
                   help="give up (holding the last pose) once S s have passed since the start without "
                        "reaching the band (default: only --max-iterations)")
    p.add_argument("--seed", type=int_in(0), default=0,
                   help="twin: what changes from run to run (sensor noise, gyro turn-on bias, "
                        "dead-band stop points, temperature; default 0)")
    p.add_argument("--build-seed", type=int_in(0), default=0, metavar="N",
                   help="twin: which robot as built (servo, IMU and geometry errors; the same N "
                        "gives the same robot in every command; default 0)")
    add_build_family_argument(p)
    p.add_argument("--ideal", action="store_true",
                   help="twin: the robot as drawn (no build errors; ignores --build-seed)")
    p.add_argument("--calibration", metavar="TOML", default=None,
                   help="calibration file written by hexopt calibrate for this model (robot and "
                        "twin): corrected knee servos and IMU level reference")
    p.add_argument("--method", default="compiled", choices=["compiled", "sqp", "ipopt", "closed_form"],
                   help="levelling solver (default: the compiled C library)")
    p.add_argument("--log", metavar="CSV", help="write every sample and event here")
    p.add_argument("--summary", metavar="JSON", help="write the summary here")
    p.add_argument("--plot", metavar="PNG", help="plot the trace (like the paper's Figs. 7-8)")
    p.add_argument("--mcap", metavar="MCAP", help="also write every sample and event as MCAP with "
                   "ROS 2 messages (/imu/data, /joint_states, /rosout) for Foxglove and ros2 bag")
    p.add_argument("--hold", type=float_in(0.0, MAX_HOLD_S), default=None, metavar="SECONDS",
                   help="after reaching the band keep it: measure with the gyro-propagated attitude "
                        "and re-level as the tilt drifts, for SECONDS (0: until Ctrl-C, which then "
                        "ends the run normally)")
    p.add_argument("--attitude", type=float_in(-MAX_ATTITUDE_DEG, MAX_ATTITUDE_DEG), nargs=2,
                   default=None, metavar=("ROLL", "PITCH"),
                   help="level to this body attitude instead: the paper's roll and pitch (eqs. 1-2, "
                        "deg) a perfectly mounted IMU would read, each in [-30, 30]")
    p.add_argument("--ground-motion", type=ground_motion_spec, default=None, metavar="SPEC",
                   help="twin: the ground turns about the axis that steepens the slope, from the "
                        "start of levelling: tilt:RATE[:MAX] (deg/s, until MAX deg added, default 3) "
                        "or step:DEG@T (DEG over 0.5 s, T s after the start)")
    p.add_argument("--video", metavar="MP4", help="twin: render the run into this video (headless "
                   "MuJoCo, 30 frames per simulated second, bubble levels and the band)")
    p.add_argument("--reposition", action="store_true",
                   help="before levelling, estimate the slope, choose hip angles that level steeper "
                        "slopes (--method compiled/closed_form: the plans in build/<model>/reposition.npz; "
                        "sqp/ipopt: the repositioning NLP live) and "
                        "reach them by steps, one leg at a time (stability and knee torque checked "
                        "before every lift); serial-3dof legs: where each foot stands "
                        "(build/<model>/serial_reposition.npz), the feet stepped there")
    from hexopt.cli.fault_args import add_fault_arguments

    add_fault_arguments(p)  # --fault NAME (repeatable), --list-faults
    p.set_defaults(func=run_level)


def add_plot_parser(sub) -> None:
    p = sub.add_parser("plot", help="plot a levelling log: pitch and roll vs time")
    p.add_argument("log", help="CSV written by hexopt level --log, or MCAP written by --mcap")
    p.add_argument("-o", "--output", default="run.png", help="image file (default run.png)")
    p.add_argument("--title", default="")

    def run(args) -> int:
        from hexopt.plotting.trace import plot_trace

        plot_trace(args.log, args.output, args.title)
        print(f"wrote {args.output}")
        return 0

    p.set_defaults(func=run)


def ground_motion_spec(text: str):
    """Argument type of ``--ground-motion``: :func:`hexopt.sim.ground_motion.parse_ground_motion`
    (imported only when the option is given: the robot path needs no simulator)."""
    from hexopt.sim.ground_motion import GroundMotionSpecError, parse_ground_motion

    try:
        return parse_ground_motion(text)
    except GroundMotionSpecError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _check_motion(args) -> None:
    """``--ground-motion`` moves the twin's ground: it needs ``--sim``, and the slope it makes
    must stay within ``--slope``'s range."""
    from hexopt.errors import HexoptError

    gm = getattr(args, "ground_motion", None)
    if gm is None:
        return
    if not args.sim:
        raise HexoptError("--ground-motion moves the twin's ground: it needs --sim")
    if args.build_family != "standard" and not args.ideal:
        raise HexoptError(f"--ground-motion: the twin's turning ground is a flat slab, and the "
                          f"{args.build_family} family's floor is uneven (docs/twin.md, \"Build families\"): "
                          f"use --build-family standard")
    steepest = args.slope + gm.max_added_deg()
    if steepest > MAX_SLOPE_DEG:
        raise HexoptError(f"--ground-motion {gm.describe()} on a {args.slope:g} deg slope makes it "
                          f"{steepest:g} deg, beyond {MAX_SLOPE_DEG:g} deg")


def _config(args):
    from hexopt.runner import RunnerConfig

    attitude = None if args.attitude is None else tuple(math.radians(a) for a in args.attitude)
    return RunnerConfig(tolerance=math.radians(args.tolerance), max_iterations=args.max_iterations,
                        max_time_s=args.max_time,
                        method=args.method, hold_s=args.hold, attitude=attitude)


def _check_solver(model, method: str) -> None:
    """Fail early (before anything moves) when the compiled solver is missing or stale."""
    if method == "compiled":
        from hexopt.robot.leg_kinds import SERIAL_3DOF

        if model.leg_kind == SERIAL_3DOF:
            from hexopt.compiled.serial_runtime import load
        else:
            from hexopt.compiled.runtime import load
        load(model)


def _require_packages(args) -> None:
    """The optional packages this run needs, checked before anything moves (one line each)."""
    from hexopt.cli.packages import require, require_simulator

    if args.sim:
        if args.video:  # MuJoCo reads MUJOCO_GL once, at its first import: the video's first
            from hexopt.sim.video import default_backend

            default_backend()
        require_simulator("hexopt level --sim")
    if args.method in ("sqp", "ipopt"):
        require("casadi", f"hexopt level --method {args.method}")
    if args.plot:
        require("matplotlib", "hexopt level --plot")
    if args.mcap:
        from hexopt.record_mcap import PACKAGES, require_mcap

        require_mcap("hexopt level --mcap", packages=PACKAGES[:1])  # writing needs mcap only
    if args.video:
        from hexopt.errors import HexoptError

        if not args.sim:
            raise HexoptError("--video renders the twin: it needs --sim")
        from hexopt.sim.video import require_video

        require_video()  # the renderer and the encoder, before anything moves


@dataclass
class _Run:
    summary: object
    true_tilt: float | None
    wall: float
    rows: int
    started: bool  # the runner ran (its log and summary are complete)
    model_name: str = ""
    faults: tuple = ()
    video: dict | None = None
    truth: object = None  # the twin's ground truth through the run (hexopt.sim.level_run.TruthTrace)


def run_level(args) -> int:
    from hexopt.errors import HexoptError
    from hexopt.record import write_summary
    from hexopt.stop_signals import StopSignals

    _require_packages(args)
    log_path = args.log
    if args.plot and not log_path:
        log_path = str(Path(args.plot).with_suffix(".csv"))
    with StopSignals():  # SIGTERM as Ctrl-C; a second signal cannot cut the record short
        run = _level(args, log_path)
        if args.summary:
            write_summary(run.summary, args.summary)
    summary = run.summary
    if run.started:
        if args.sim:
            from hexopt.cli.fault_args import report_faults

            report_faults(run.faults)
        _report(summary, run.true_tilt, run.wall, log_path, run.rows, on_twin=args.sim)
        if args.mcap:
            print(f"wrote {args.mcap}")
        if run.video:
            v = run.video
            print(f"{'video incomplete: ' + v['error'] if v['error'] else 'wrote ' + v['path']} "
                  f"({v['frames']} frames, {v['fps']:g} per simulated second; "
                  f"{v['render_s']:.1f} s of rendering for {v['simulated_s']:.1f} s simulated)")
    if args.summary:
        print(f"wrote {args.summary}")
    if args.plot and run.started:
        from hexopt.plotting.trace import plot_trace

        where = "twin" if args.sim else "robot"
        plot_trace(log_path, args.plot, title=f"{run.model_name} ({where}): {args.slope:g} deg slope, "
                                             f"band +-{args.tolerance:g} deg",
                   summary=summary, truth=run.truth)
        print(f"wrote {args.plot}")
    if summary.outcome == "fault":
        raise HexoptError(summary.message)  # one error: line, exit 2
    return 0 if summary.success else EXIT_NOT_LEVELLED


def _level(args, log_path) -> _Run:
    """Run the levelling (twin or robot); any expected fault or stop before the runner's loop
    still leaves a complete record (:func:`hexopt.record.record_early_end`)."""
    from hexopt.errors import HexoptError
    from hexopt.record import RunLog, record_early_end
    from hexopt.robot.model import load_model

    from hexopt.runner import LevelSummary

    wall0 = time.perf_counter()
    summary, log = LevelSummary(calibration=args.calibration), None
    try:
        model = load_model(args.model or default_model())
        from hexopt.cli.robot import check_robot_arguments

        check_robot_arguments(args, model, "hexopt level")  # --port or a PCA9685's bus
        config = _config(args)
        _check_motion(args)
        log = RunLog(log_path, model.leg_names, joint_names=model.joint_names)
        if args.mcap:
            log.sinks.append(_mcap_sink(args, model))
        _check_solver(model, args.method)
        plan = _reposition_plan(model, args.method) if args.reposition else None
        cal = _read_calibration(args, model)
        if args.sim:
            return _run_twin(args, model, config, log, log_path, cal, plan)
        from hexopt.cli.fault_args import check_fault_arguments

        check_fault_arguments(args)  # --fault needs --sim
        summary = _run_robot(args, model, config, log, cal, plan)
        return _Run(summary, None, time.perf_counter() - wall0, log.rows, True, model.name)
    except HexoptError as exc:
        record_early_end(log, summary, "fault", str(exc))
    except KeyboardInterrupt:
        record_early_end(log, summary, "interrupted", "interrupted (Ctrl-C or SIGTERM) before the "
                                                      "levelling loop started: nothing was commanded")
    finally:
        if log is not None:
            log.close()
    return _Run(summary, None, time.perf_counter() - wall0, log.rows if log else 0, False)


def _reposition_plan(model, method: str):
    """``--reposition``'s plan, before anything moves: the table of the build directory
    (``compiled``, ``closed_form``: one error: line when it is missing or stale), or the NLP
    live (``sqp``, ``ipopt``: CasADi, checked with the method)."""
    from hexopt.compiled.runtime import default_build_dir
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    if model.leg_kind == SERIAL_3DOF:  # where each foot stands (hexopt.stepping.serial_reposition_run)
        from hexopt.stepping.serial_reposition_run import serial_nlp_plan, serial_table_plan

        if method in ("sqp", "ipopt"):
            return serial_nlp_plan()
        from hexopt.levelling.serial_plan_table import FILE_NAME, read_table

        return serial_table_plan(read_table(default_build_dir(model) / FILE_NAME, model))
    from hexopt.stepping.reposition_run import nlp_plan, table_plan

    if method in ("sqp", "ipopt"):
        return nlp_plan()
    from hexopt.levelling.plan_table import FILE_NAME, read_table

    return table_plan(read_table(default_build_dir(model) / FILE_NAME, model))


def _read_calibration(args, model):
    """The ``--calibration`` file (one error: line for another model's), or None with the one
    line that says the robot as built is uncalibrated."""
    cal = None
    if args.calibration:
        from hexopt.calibration.file import read

        cal = read(args.calibration, model)  # another model's file: one error: line
        print(f"calibration: {args.calibration} ({cal.method[:40]}..., {cal.date}, "
              f"IMU at {cal.temperature_c:.1f} C)")
    if cal is None and not (args.sim and args.ideal):
        print(uncalibrated_note(args, model))
    from hexopt.calibration.clock import run_note

    note = run_note(model, cal)  # PCA9685 boards: how far inside the pulse limits their clocks keep
    if note:
        print(f"note: {note}")
    return cal


def _run_twin(args, model, config, log, log_path, cal, plan=None) -> _Run:
    """``hexopt level --sim``: the run on the twin, behind the real drivers."""
    from hexopt.sim.level_run import run_on_twin

    print(f"twin: {model.name} on a {args.slope:g} deg slope, yaw {args.yaw:.1f} deg, "
          f"band +-{args.tolerance:g} deg, seed {args.seed}, "
          + ("robot as drawn (--ideal)" if args.ideal else f"robot as built, build seed {args.build_seed}"
             + ("" if args.build_family == "standard" else f" ({args.build_family} family)"))
          + ("" if args.ground_motion is None else f", {args.ground_motion.describe()}"))
    run = run_on_twin(model, inclination=math.radians(args.slope), yaw=math.radians(args.yaw),
                      config=config, seed=args.seed, log_path=log_path, faults=args.fault,
                      build_seed=args.build_seed, ideal=args.ideal, log=log,
                      calibration=cal, calibration_path=args.calibration, video=args.video,
                      ground_motion=args.ground_motion,
                      reposition={"plan": plan} if args.reposition else None,
                      device_number=args.device_number, build_family=args.build_family)
    if run.rest_pose:
        print(run.rest_pose)
    return _Run(run.summary, run.true_tilt_deg, run.wall_s, log.rows, True, model.name,
                tuple(run.faults), run.video, run.truth)


def uncalibrated_note(args, model=None) -> str:
    """One line for a run without ``--calibration`` on a robot as built: what that costs and the
    command that calibrates this robot (the same model, bus and port, or build seed)."""
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    servos = "servos" if model is not None and model.leg_kind == SERIAL_3DOF else "knee servos"
    model = "" if args.model is None else f" --model {args.model}"
    if args.sim:
        family = "" if args.build_family == "standard" else f" --build-family {args.build_family}"
        how = f"hexopt calibrate --sim --build-seed {args.build_seed}{family}{model} -o cal.toml"
    else:
        port = "" if args.port is None else f" --port {args.port}"
        how = f"hexopt calibrate{port} --i2c-bus {args.i2c_bus}{model} -o cal.toml"
    return (f"note: uncalibrated: the {servos} and the IMU's level reference are taken as the model "
            f"draws them, which can leave the body a degree off or the slope beyond reach; "
            f"calibrate once with `{how}`, then add --calibration cal.toml")


def _mcap_sink(args, model):
    """The ``--mcap`` writer, stamps in UTC: the twin's clock starts at 0 now, the robot's
    runner reads ``time.monotonic``."""
    from hexopt.record_mcap import McapSink

    offset = time.time() - (0.0 if args.sim else time.monotonic())
    return McapSink(args.mcap, model.leg_names, clock_offset_s=offset, joint_names=model.joint_names,
                    metadata={"model": model.name, "robot": "twin" if args.sim else "robot"})


def _run_robot(args, model, config, log, cal=None, plan=None):
    """The real robot: its hardware opened and locked (:func:`hexopt.cli.robot.open_robot`).
    Opening can fault (a HexoptError naming the bus, the port, or that the robot is in use);
    once the runner ran, its summary stands."""
    from hexopt.cli.robot import open_robot
    from hexopt.runner import Runner
    from hexopt.servo import ServoMap

    with open_robot(args, model=model, calibration=cal) as robot:
        print(f"robot: {model.name}, {robot.describe()}")
        if robot.rest_pose:
            print(robot.rest_pose)
        make = Runner
        if args.reposition:
            import functools

            from hexopt.stepping.reposition_run import reposition_runner

            make = functools.partial(reposition_runner, plan=plan)
        return make(model, robot.imu, robot.maestro, ServoMap.from_model(model), config=config,
                    log=log, calibration=cal, calibration_path=args.calibration).run()


def _report(s, true_tilt, wall, log_path, rows, *, on_twin: bool) -> None:
    f = (lambda v, fmt: "-" if v is None else fmt.format(v))
    for note in getattr(s, "calibration_notes", ()):
        print(f"  calibration:    {note}")
    print(f"  outcome:        {s.outcome} ({s.message})")
    print(f"  iterations:     {s.iterations}")
    clock = "simulated on the twin" if on_twin else "from the start of levelling"
    print(f"  time to band:   {f(s.time_to_band_s, '{:.2f} s')} ({clock})")
    print(f"  final roll:     {f(s.final_roll_deg, '{:+.3f} deg')}   pitch: {f(s.final_pitch_deg, '{:+.3f} deg')}")
    attitude = bool(getattr(s, "target_roll_deg", 0.0) or getattr(s, "target_pitch_deg", 0.0))
    if attitude:
        print(f"  target roll:    {s.target_roll_deg:+.3f} deg   pitch: {s.target_pitch_deg:+.3f} deg (--attitude)")
    if getattr(s, "true_roll_deg", None) is not None:
        print(f"  true roll:      {s.true_roll_deg:+.3f} deg   pitch: {s.true_pitch_deg:+.3f} deg (twin ground truth)")
    if true_tilt is not None:
        print(f"  true body tilt: {true_tilt:.3f} deg (twin ground truth)")
    if getattr(s, "hold_s", None) is not None:
        print(f"  hold:           {s.hold_s:.1f} s, {s.relevels} re-level(s); tilt rms "
              f"{f(s.hold_tilt_rms_deg, '{:.3f}')} max {f(s.hold_tilt_max_deg, '{:.3f}')} deg (IMU)")
        if getattr(s, "hold_true_tilt_rms_deg", None) is not None:
            print(f"                  true tilt rms {s.hold_true_tilt_rms_deg:.3f} max "
                  f"{s.hold_true_tilt_max_deg:.3f} deg (twin ground truth)")
    if s.residual_tilt_deg is not None and not s.success:
        what = "the nearest reachable attitude leaves from the target" if attitude \
            else "what the most level reachable pose leaves"
        print(f"  residual tilt:  {s.residual_tilt_deg:.3f} deg ({what})")
    print(f"  solve time:     {f(s.solve_ms_median, '{:.3f} ms')} median")
    if s.max_foot_slip_mm is not None:
        print(f"  max foot slip:  {s.max_foot_slip_mm:.2f} mm")
    if getattr(s, "steps", None) is not None:
        print(f"  steps:          {s.steps} (repositioning before levelling)")
    print(f"  wall time:      {wall:.1f} s" + (f"; log {log_path} ({rows} rows)" if log_path else ""))
