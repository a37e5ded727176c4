"""``hexopt calibrate``: what a builder runs once, before levelling (docs/design.md §15).

``hexopt calibrate --sim [--build-seed N] [--seed S] [--model M] -o cal.toml [--json r.json]``
    On the twin of the robot as built.
``hexopt calibrate --port /dev/ttyACM0 --i2c-bus 2 [--model M] -o cal.toml``
    On the robot: follow the prompts. It asks you to rest the body on a stand (legs in the
    air), turn it by 180° on the stand, put it on its feet on a flat floor, and turn it by 180°
    on the same spot half-way through the poses.

It writes a calibration file (TOML) that ``hexopt level ... --calibration cal.toml`` uses.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from hexopt.cli.args import add_build_family_argument, add_robot_arguments, int_in
from hexopt.cli.packages import require_simulator
from hexopt.scenarios import default_model

EXIT_OK = 0


def add_calibrate_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="identify the IMU level reference and the knee servos' gain and offset",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arguments(p, sim_help="calibrate the twin of the robot as built")
    p.add_argument("--build-seed", type=int_in(0), default=0, metavar="N",
                   help="twin: which physical robot (default 0)")
    add_build_family_argument(p)
    p.add_argument("--ideal", action="store_true", help="twin: the robot as drawn")
    p.add_argument("--seed", type=int_in(0), default=0, help="twin: sensor noise and floor seed")
    p.add_argument("-o", "--output", required=True, metavar="TOML", help="calibration file to write")
    p.add_argument("--json", metavar="FILE", help="write the report (estimate, 1 sigma, truth on the twin)")
    p.add_argument("--warm-step", type=float, default=None, metavar="MIN",
                   help="after the floor's poses wait MIN minutes powered, then measure on the stand at both "
                        "headings again: the level reference's temperature coefficient from the IMU's warm-up "
                        "(start straight after power-on)")
    p.add_argument("--deadbands", action="store_true",
                   help="measure each knee's (3-DOF: femur's) dead band by stepping its pulse at the first "
                        "floor heading, about 30 s a servo (not on PCA9685 boards: a count is as wide as a "
                        "band); the runner then plans with the measured band (docs/calibration.md)")
    p.set_defaults(func=run_calibrate)


def usb_serial_number(servo) -> str | None:
    """The servo controller's USB serial number (a Maestro on a USB port:
    :meth:`hexopt.servo.Maestro.usb_serial_number`); None for PCA9685 boards, a pty or a UART."""
    read = getattr(servo, "usb_serial_number", None)
    return read() if callable(read) else None


def _identity_line(cal, servo_kind: str) -> str:
    """What the file stores of the robot's identity, for the builder."""
    trim = "none" if cal.imu_self_test is None else " ".join(f"0x{b:02X}" for b in cal.imu_self_test)
    line = f"robot identity: IMU self-test trim {trim}"
    if servo_kind == "maestro":
        line += (f"; Maestro USB serial number {cal.maestro_serial_number}" if cal.maestro_serial_number
                 else "; Maestro USB serial number none (the port is no USB device: a pty or a UART)")
    return line


def _fit_and_write(model, recording, args, *, truth=None, extra=None, imu_self_test=None,
                   maestro_serial_number=None) -> int:
    from hexopt.calibration import handling
    from hexopt.calibration.estimate import check_fit, estimate, layout, method_of
    from hexopt.calibration.result import calibration_from, report

    est = estimate(model, recording.measurements, clock=recording.clock, magnitudes=recording.magnitudes)
    check_fit(model, est)
    cal = calibration_from(model, est, temperature_c=recording.temperature_c, method=method_of(model),
                           magnitudes=recording.magnitudes, imu_self_test=imu_self_test,
                           maestro_serial_number=maestro_serial_number, deadbands=recording.deadbands,
                           clock=recording.clock)
    cal.write(args.output)
    from hexopt.cli.robot import is_pca9685

    print(_identity_line(cal, "pca9685" if is_pca9685(model) else "maestro"))
    deg = math.degrees
    print(f"IMU level reference: roll {deg(cal.imu_level[0]):+.4f} pitch {deg(cal.imu_level[1]):+.4f} deg "
          f"(1 sigma {deg(cal.imu_level_sigma[0]):.4f} / {deg(cal.imu_level_sigma[1]):.4f})")
    print(handling.level_line(est, layout(model).LEVEL, layout(model).STAND_SLOPE))
    if cal.accel_scale is not None:
        print(f"accelerometer scale at rest: {cal.accel_scale[0]:.5f} +- {cal.accel_scale[1]:.5f} g "
              f"(poses within {deg(cal.accel_scale[2]):.2f} deg of the level reference)")
    for key, c in cal.joints.items():
        print(f"{key}: gain {c.gain:.4f} +- {c.gain_sigma:.4f}, offset "
              f"{deg(c.offset):+.3f} +- {deg(c.offset_sigma):.3f} deg")
    for key, (band, sigma) in (cal.deadbands or {}).items():
        print(f"{key}: dead band {band:.2f} +- {sigma:.2f} us")
    for b, (k, sk) in enumerate(zip(cal.clock_factor or (), cal.clock_factor_sigma or ())):
        print(f"PCA9685 board {b} (0x{model.controller.addresses[b]:02X}): clock factor {k:.4f} +- {sk:.4f} "
              f"({k * model.controller.oscillator_hz / 1e6:.3f} MHz against the model's "
              f"{model.controller.oscillator_hz / 1e6:g} MHz)")
    if cal.imu_level_tempco is not None:
        print(f"IMU level reference's temperature coefficient: roll {deg(cal.imu_level_tempco[0]):+.4f} pitch "
              f"{deg(cal.imu_level_tempco[1]):+.4f} deg/C (1 sigma {deg(cal.imu_level_tempco_sigma[0]):.4f} / "
              f"{deg(cal.imu_level_tempco_sigma[1]):.4f}; the datasheet's drift, 0.029, where the measurements "
              f"span too little temperature)")
    for combo in cal.unobserved:
        print(f"not observed by these measurements (left at its prior): {combo}")
    print(f"fit: {len(recording.measurements)} poses, rms residual {est.rms_residual:.2f} sigma, "
          f"IMU at {recording.temperature_c:.1f} C; wrote {args.output}")
    note = cal.fit_note()
    if note:
        print(f"warning: {note}", file=sys.stderr)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report(cal, truth=truth, extra=extra), f, indent=1)
        print(f"wrote {args.json}")
    return EXIT_OK


def _deadbands(args, model) -> bool:
    """``--deadbands``; on PCA9685 boards it is one ``error:`` line (a count, 4.9 µs at 50 Hz, is
    as wide as a band: nothing to step by)."""
    from hexopt.cli.robot import is_pca9685
    from hexopt.errors import HexoptError

    if args.deadbands and is_pca9685(model):
        raise HexoptError("--deadbands: the servos' dead bands cannot be measured on PCA9685 boards (one "
                          "count is as wide as a band); the model's deadband_us stays")
    return bool(args.deadbands)


def _warm_step_s(args) -> float | None:
    """``--warm-step`` in s (None without it); a negative one is refused."""
    from hexopt.errors import HexoptError

    if args.warm_step is None:
        return None
    if not (args.warm_step >= 0 and math.isfinite(args.warm_step)):
        raise HexoptError(f"--warm-step {args.warm_step:g}: expected minutes, 0 or more")
    return 60.0 * args.warm_step


def _prompt(message: str) -> None:
    from hexopt.errors import HexoptError

    print(message, file=sys.stderr)
    try:
        input("press Enter when done ")
    except EOFError:
        raise HexoptError("hexopt calibrate on the robot asks you to place and turn it: run it "
                          "from a terminal (standard input is closed)") from None


def _calibrate_twin(args, model) -> int:
    """``hexopt calibrate --sim``: the procedure on the twin behind the real drivers, then the fit."""
    require_simulator("hexopt calibrate --sim")
    from hexopt.sim.calibrate import calibrate_on_twin

    run = calibrate_on_twin(model, seed=args.seed, build_seed=args.build_seed, ideal=args.ideal,
                            device_number=args.device_number, build_family=args.build_family,
                            warm_step_s=_warm_step_s(args), deadbands=_deadbands(args, model))
    family = "" if args.build_family == "standard" else f", {args.build_family} family"
    if run.recording.clock is not None:
        from hexopt.cli.robot import clock_lines

        print("\n".join(clock_lines(run.recording.clock, model)))
    print(f"calibrated the twin (build seed {args.build_seed}{family}{', ideal' if args.ideal else ''}) "
          f"in {run.sim_time_s:.1f} s of simulated time")
    return _fit_and_write(model, run.recording, args, truth=run.truth,
                          extra={"sim_time_s": run.sim_time_s, "build_seed": args.build_seed,
                                 "build_family": args.build_family,
                                 "ideal": args.ideal}, imu_self_test=run.imu_self_test,
                          maestro_serial_number=run.maestro_serial_number)


def run_calibrate(args) -> int:
    from hexopt.robot.model import load_model

    model = load_model(args.model or default_model())
    from hexopt.cli.robot import check_robot_arguments

    check_robot_arguments(args, model, "hexopt calibrate")
    from hexopt.calibration.clock import run_note

    probed = bool(getattr(model.controller, "clock_probes", ()))
    if probed:
        print("note: each PCA9685 board's clock is timed on its GPIO line before the first pose; the plan "
              "stays inside what the timed clocks allow")
    else:
        note = run_note(model)  # PCA9685 boards: the plan stays inside what their clocks allow
        if note:
            print(f"note: {note}")
    if args.sim:
        return _calibrate_twin(args, model)
    from hexopt.calibration.procedure import Calibrator
    from hexopt.cli.robot import clock_lines, open_robot, time_clocks
    from hexopt.clock import RealClock
    from hexopt.servo import ServoMap

    clock, timed = RealClock(), []
    probes = time_clocks(model, timed) if probed else None
    with open_robot(args, model=model, before_rest=probes) as robot:  # PCA9685 boards: opened at rest
        self_test = robot.imu.read_self_test()  # the IMU's fingerprint: [identity]
        serial_number = usb_serial_number(robot.maestro)  # the Maestro's, on a USB port
        cal = Calibrator(model, robot.imu, robot.maestro, ServoMap(model), now=clock.now, sleep=clock.sleep,
                         deadbands=_deadbands(args, model))
        if timed:  # the boards' clocks, timed before the first pose: the boards run at them
            cal.recording.clock = timed[0]
            print("\n".join(clock_lines(timed[0], model)))
        _prompt("Power the robot and let the IMU warm up for a few minutes (the die temperature "
                "is recorded). Keep clear of the legs.")

        def turn(place, heading):
            if place == "stand" and not heading:
                _prompt("Rest the robot's body plate on a stand: a box with a flat top about 100 mm "
                        "across, under the middle of the body, tall enough that no foot touches "
                        "anything. Mark where the body sits on it.")
            elif place == "stand":
                _prompt(f"Turn the robot by {math.degrees(heading):.0f} deg about the vertical on the "
                        f"stand, on the same spot (the same part of the plate on the same part of the "
                        f"stand).")
            elif not heading:
                _prompt("Put the robot on its feet on a flat, firm floor, servos at the stance.")
            else:
                _prompt(f"Turn the robot by {math.degrees(heading):.0f} deg about the vertical, on "
                        f"the same spot (mark where its feet stand before turning).")

        if args.warm_step:
            print(f"warm step: after the floor's poses the robot stands powered for {args.warm_step:g} min, "
                  f"then goes on the stand once more", file=sys.stderr)
        recording = cal.run(turn, warm_step_s=_warm_step_s(args))
    return _fit_and_write(model, recording, args, imu_self_test=self_test, maestro_serial_number=serial_number)
