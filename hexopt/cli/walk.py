"""``hexopt walk``: walk on the slope with the body kept level (:mod:`hexopt.walking`).

``hexopt walk --sim --slope 5 --yaw 0 --heading 0 --distance 1 --summary walk.json --log walk.csv``
    The MuJoCo twin, as built (``--build-seed``, ``--ideal``), behind the real drivers;
    ``--terrain ramp`` starts on flat ground and walks onto the slope (0.3 m flat, 0.2 m of
    transition: :mod:`hexopt.sim.terrain`).
``hexopt walk --port /dev/ttyACM0 --i2c-bus 2 --model M --distance 0.5``
    The real robot: the same loop on the real I²C bus and USB serial port (numpy, pyserial and
    smbus2 only). A model whose servos are on PCA9685 boards (``[controller] kind =
    "pca9685"``) takes no ``--port``: the boards share the IMU's bus, each tick's pose goes to
    them in one transfer per board, and the plan refuses a gait whose tick steps a servo cannot
    make in a tick (docs/pca9685.md).

``--yaw`` is the body's heading from the uphill direction, as in ``hexopt level``;
``--heading`` the walking direction relative to the body (0 forward, 180 backward; a hip-and-
knee leg walks square to its hips, so at most ~20° off those). The default model is
``models/paper_hexapod_hs645mg.toml``: the paper's robot with knee servos strong enough to carry
the wave gait on a slope (the paper's S3111 carry it on up to ~2°, and ``hexopt walk`` refuses a
walk whose lifts would load a knee beyond ``[servos] max_knee_load_fraction``, before anything
moves).

A model with 3-DOF legs (``[legs] kind = "serial-3dof"``, models/freenove_big_hexapod.toml)
walks the gait its statics choose (tripod, else tetrapod, else wave) with the body level; it
takes every option here but ``--terrain ramp``, and ``--heading`` is bounded only by the
joints' limits (docs/walking.md, "Walking a 3-DOF robot").

Exit codes: 0 walked the distance, 1 interrupted (Ctrl-C or SIGTERM), 2 fault (a bad argument,
a walk the legs cannot make, a refused lift, a driver fault, a fall), with one ``error: ...``
line on stderr. ``--summary`` and ``--log`` are complete whatever happens.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path

from hexopt.cli.args import add_build_family_argument, add_robot_arguments, float_in, int_in

#: The model ``hexopt walk`` drives by default (module doc).
WALK_MODEL = "models/paper_hexapod_hs645mg.toml"
#: Steepest ``--slope``, deg.
MAX_WALK_SLOPE_DEG = 30.0
#: Longest ``--distance``, m.
MAX_DISTANCE_M = 100.0


def add_walk_parser(sub) -> None:
    p = sub.add_parser("walk", help="walk on the slope with the body level (twin with --sim, or the robot)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arguments(p, sim_help="walk the MuJoCo twin",
                        default_model=f"{WALK_MODEL}, the paper's robot with HS-645MG knees")
    p.set_defaults(model=None)
    p.add_argument("--slope", type=float_in(0.0, MAX_WALK_SLOPE_DEG), default=5.0, metavar="DEG",
                   help="twin: slope inclination, 0..30 (default 5)")
    p.add_argument("--yaw", type=float_in(-360.0, 360.0), default=0.0, metavar="DEG",
                   help="twin: body heading from uphill, CCW (0: facing uphill; default 0)")
    p.add_argument("--heading", type=float_in(-360.0, 360.0), default=0.0, metavar="DEG",
                   help="walking direction relative to the body, CCW from forward (default 0)")
    p.add_argument("--distance", type=float_in(0.0, MAX_DISTANCE_M, lo_open=True), default=1.0, metavar="M",
                   help="how far to walk, m (the gait's odometry; default 1)")
    p.add_argument("--speed", type=float_in(0.0, 0.2, lo_open=True), default=0.02, metavar="M_S",
                   help="body speed the gait is timed for, m/s (default 0.02)")
    p.add_argument("--terrain", choices=("plane", "ramp"), default="plane",
                   help="twin: the plane slope (default) or ramp: 0.3 m flat, 0.2 m to the full slope")
    p.add_argument("--tolerance", type=float_in(0.0, 10.0, lo_open=True), default=0.3, metavar="DEG",
                   help="band of the level start (before the first step), deg (default 0.3)")
    p.add_argument("--seed", type=int_in(0), default=0, help="twin: sensor noise, gyro bias, ... (default 0)")
    p.add_argument("--build-seed", type=int_in(0), default=0, metavar="N",
                   help="twin: which robot as built (default 0)")
    add_build_family_argument(p)
    p.add_argument("--ideal", action="store_true", help="twin: the robot as drawn")
    p.add_argument("--calibration", metavar="TOML", default=None,
                   help="calibration file written by hexopt calibrate for this model")
    p.add_argument("--log", metavar="CSV", help="every sample and event, with the gait phase and, on "
                   "the twin, the body's position")
    p.add_argument("--summary", metavar="JSON", help="write the summary here")
    p.add_argument("--plot", metavar="PNG", help="plot roll and pitch against distance")
    from hexopt.cli.fault_args import add_fault_arguments

    add_fault_arguments(p)
    p.set_defaults(func=run_walk)


def _walk_config(args):
    from hexopt.walking.walker import WalkConfig

    return WalkConfig(distance_m=args.distance, heading=math.radians(args.heading), speed_m_s=args.speed)


@dataclass
class _Walked:
    summary: object
    started: bool  # the walk ran (its log and summary are complete)
    model_name: str = ""


def run_walk(args) -> int:
    from hexopt.cli.packages import require, require_simulator
    from hexopt.errors import HexoptError
    from hexopt.record import write_summary
    from hexopt.stop_signals import StopSignals

    if args.sim:
        require_simulator("hexopt walk --sim")
    if args.plot:
        require("matplotlib", "hexopt walk --plot")
    log_path = args.log or (str(Path(args.plot).with_suffix(".csv")) if args.plot else None)
    wall0 = time.perf_counter()
    with StopSignals():
        run = _walk(args, log_path)
        if args.summary:
            write_summary(run.summary, args.summary)
    summary = run.summary
    if run.started:
        _report(summary, time.perf_counter() - wall0, log_path)
    if args.summary:
        print(f"wrote {args.summary}")
    if args.plot and run.started:
        from hexopt.plotting.trace import plot_walk

        plot_walk(log_path, args.plot, title=f"{run.model_name}: walk on {args.slope:g} deg, yaw {args.yaw:g} deg")
        print(f"wrote {args.plot}")
    if summary.outcome == "fault":
        raise HexoptError(summary.message)
    return 0 if summary.success else 1


def _walk(args, log_path) -> _Walked:
    """Walk (twin or robot); a fault or a stop before the walk's loop still leaves a complete
    record (:func:`hexopt.record.record_early_end`)."""
    from hexopt.errors import HexoptError
    from hexopt.record import RunLog, record_early_end
    from hexopt.robot.model import load_model
    from hexopt.runner import RunnerConfig
    from hexopt.scenarios import default_model
    from hexopt.walking.walker import WalkSummary

    summary, log = WalkSummary(calibration=args.calibration), None
    try:
        model = load_model(args.model or default_model(WALK_MODEL))
        _refuse_for_legs(args, model)
        from hexopt.cli.robot import check_robot_arguments

        check_robot_arguments(args, model, "hexopt walk")
        config = RunnerConfig(tolerance=math.radians(args.tolerance))
        walk = _walk_config(args)
        log = RunLog(log_path, model.leg_names, columns=_columns(args.sim), joint_names=model.joint_names)
        cal = None
        if args.calibration:
            from hexopt.calibration.file import read

            cal = read(args.calibration, model)
        if args.sim:
            return _Walked(_walk_twin(args, model, config, walk, log, cal), True, model.name)
        from hexopt.cli.fault_args import check_fault_arguments

        check_fault_arguments(args)
        if args.terrain != "plane":
            raise HexoptError("--terrain shapes the twin's ground: it needs --sim")
        return _Walked(_walk_robot(args, model, config, walk, log, cal), True, model.name)
    except HexoptError as exc:
        record_early_end(log, summary, "fault", str(exc))
    except KeyboardInterrupt:
        record_early_end(log, summary, "interrupted", "interrupted before the walk started")
    finally:
        if log is not None:
            log.close()
    return _Walked(summary, False)


def _walk_twin(args, model, config, walk, log, cal):
    from hexopt.sim.walk_run import walk_on_twin

    print(f"twin: {model.name} on a {args.slope:g} deg slope ({args.terrain}), yaw {args.yaw:g} deg, "
          f"walking {args.distance:g} m at heading {args.heading:g} deg, seed {args.seed}, "
          + ("robot as drawn (--ideal)" if args.ideal else f"robot as built, build seed {args.build_seed}"
             + ("" if args.build_family == "standard" else f" ({args.build_family} family)")))
    run = walk_on_twin(model, inclination=math.radians(args.slope), yaw=math.radians(args.yaw),
                       walk=walk, config=config, seed=args.seed, build_seed=args.build_seed,
                       ideal=args.ideal, terrain=None if args.terrain == "plane" else "ramp",
                       log=log, calibration=cal, calibration_path=args.calibration,
                       device_number=args.device_number, faults=args.fault, build_family=args.build_family)
    return run.summary


def _refuse_for_legs(args, model) -> None:
    """What a 3-DOF walk cannot take, in one line (HexoptError): ``--terrain ramp`` (its plan
    keeps the feet on one plane; the rod-linkage walk's height replanning over the bend is not
    done for these legs)."""
    from hexopt.errors import HexoptError
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    if model.leg_kind == SERIAL_3DOF and args.terrain != "plane":
        raise HexoptError(f"--terrain {args.terrain}: not for {SERIAL_3DOF} legs ({model.path}): their walk keeps "
                          f"the feet on the one plane measured at the start (walk them on --terrain plane)")


def _columns(sim: bool) -> tuple:
    """The log's extra columns: the gait's, and on the twin the body's position."""
    if sim:
        from hexopt.sim.walk_run import WALK_COLUMNS

        return WALK_COLUMNS
    from hexopt.walking.walker import LOG_COLUMNS

    return LOG_COLUMNS


def _walk_robot(args, model, config, walk, log, cal):
    """The real robot, opened and locked by :func:`hexopt.cli.robot.open_robot`."""
    from hexopt.cli.robot import open_robot
    from hexopt.servo import ServoMap
    from hexopt.walking.serial_walker import walk_runner
    from hexopt.walking.walker import WALK_DLPF, SleepMeter

    meter = SleepMeter(time.sleep)  # the ticks' cost leaves the waits for the IMU out
    with open_robot(args, imu_options={"dlpf": WALK_DLPF, "sleep": meter}, model=model, calibration=cal) as robot:
        print(f"robot: {model.name}, {robot.describe()}")
        if robot.rest_pose:
            print(robot.rest_pose)
        return walk_runner(model, robot.imu, robot.maestro, ServoMap.from_model(model), config=config,
                           log=log, walk=walk, calibration=cal, calibration_path=args.calibration,
                           sleep=meter, sleep_meter=meter).run()


def _report(s, wall: float, log_path) -> None:
    f = (lambda v, fmt: "-" if v is None else fmt.format(v))
    for note in getattr(s, "calibration_notes", ()):  # another robot's calibration, limits shrunk
        print(f"  calibration:    {note}")
    print(f"  outcome:        {s.outcome} ({s.message})")
    print(f"  distance:       {s.distance_m:.3f} m at {100 * s.speed_m_s:.2f} cm/s (odometry {s.odometry_m:.3f} m, "
          f"{s.strides:.1f} gait cycles, strides of {f(s.stride_mm, '{:.1f}')} mm)")
    print(f"  IMU attitude:   roll rms {f(s.roll_rms_deg, '{:.3f}')} pitch rms {f(s.pitch_rms_deg, '{:.3f}')} "
          f"max tilt {f(s.tilt_max_deg, '{:.3f}')} deg")
    if getattr(s, "true_tilt_rms_deg", None) is not None:
        print(f"  true tilt:      rms {s.true_tilt_rms_deg:.3f} max {s.true_tilt_max_deg:.3f} deg (twin ground truth)")
    if s.max_foot_slip_mm is not None:
        med = getattr(s, "foot_slip_median_mm", None)
        print(f"  foot slip:      {f(med, '{:.2f}')} mm median per stance, {s.max_foot_slip_mm:.2f} mm max")
    print(f"  fell:           {'yes' if s.fell else 'no'}")
    print(f"  tick cost:      {f(s.tick_ms_median, '{:.2f}')} ms median, {f(s.tick_ms_max, '{:.2f}')} ms max "
          f"({s.ticks} ticks at 50 Hz)")
    print(f"  wall time:      {wall:.1f} s" + (f"; log {log_path}" if log_path else ""))
