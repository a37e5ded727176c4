"""Bring-up commands for the hardware: ``hexopt imu`` and ``hexopt servo``.

``hexopt imu --bus 2 [--address 0x68] [--model FILE] [--rate HZ] [--count N]``
    Streams roll, pitch and stillness lines from an MPU-6050.
``hexopt imu --model FILE --ground [--port /dev/ttyACM0] [--calibration cal.toml]``
    ... and the slope under the feet, the heading from uphill and the stability margin
    (:mod:`hexopt.cli.imu_ground`), the pose read from the Maestro or the model's stance.
``hexopt servo --port /dev/ttyACM0 --channel N --us 1500``
    Sends one target (inside limits: the model's for that channel with ``--model``, else
    ``--limits``, default 1000–2000 µs).
``hexopt servo --port /dev/ttyACM0 --status [--channels 12]``
    Prints positions, the moving state and the error register (reading clears it).
``hexopt servo ... --device-number N``
    The same in the Pololu protocol to the Maestro with device number N (daisy chains).
``hexopt servo --model M --status | --channel N --us 1500 [--i2c-bus 1]``
    A model whose servos are on PCA9685 boards: no ``--port``; the register file (frame rate,
    each channel's pulse, MODE1) or one target through the driver
    (:mod:`hexopt.cli.pca9685_servo`).

:func:`add_imu_parser` / :func:`add_servo_parser` register the sub-commands on an argparse
sub-parsers object and set ``func`` to :func:`imu_main` / :func:`servo_main`; each returns an
exit code: 0 success, 2 expected fault (one ``error: ...`` line on stderr, no traceback),
130 interrupted.
"""

from __future__ import annotations

import collections
import math
import sys
from contextlib import ExitStack
from dataclasses import dataclass, field

import numpy as np

from hexopt.cli.args import add_device_number_argument, finite_float, float_in, imu_address, int_in
# the bus opening and the locks are the robot's (level, walk, calibrate): hexopt.cli.robot
from hexopt.cli.robot import close_quietly, i2c_bus_error, open_i2c_bus, robot_locks  # noqa: F401
from hexopt.errors import HexoptError
from hexopt.robot.servo import MAESTRO_MAX_US, MAESTRO_MIN_US, QUARTERS_PER_US, quarter_us

EXIT_OK = 0
EXIT_FAULT = 2
EXIT_INTERRUPTED = 130


#: Channels of the largest Mini Maestro (24).
MAX_CHANNELS = 24
#: The 14-bit Set Speed value, and Set Acceleration's 0..255.
MAX_SPEED = 0x3FFF
MAX_ACCEL = 255


def _fail(err, message):
    print(f"error: {message}", file=err)
    return EXIT_FAULT


def _default_model_loader(path):
    from hexopt.robot.model import load_model  # the core is only needed with --model

    return load_model(path)


# -- imu -------------------------------------------------------------------------------------

def add_imu_parser(subparsers):
    """Register ``imu`` on an argparse sub-parsers object; returns the new parser."""
    p = subparsers.add_parser(
        "imu", help="stream roll, pitch and stillness from an MPU-6050",
        description="Read an MPU-6050 over I2C and print roll, pitch (body frame, REP-103: "
                    "roll + = left side up, pitch + = nose down) and whether the robot is "
                    "still. Without --model the IMU axes are taken as the body axes.")
    p.add_argument("--bus", "--i2c-bus", dest="bus", type=int_in(0), default=None,
                   help="I2C bus number, /dev/i2c-N (default: a PCA9685 --model's i2c_bus, else 2, "
                        "the BeagleBone Black's P9_19/P9_20)")
    p.add_argument("--address", type=imu_address, default=0x68,
                   help="7-bit address: 0x68 (AD0 low, default) or 0x69")
    p.add_argument("--model", metavar="FILE", help="robot model (TOML) for the IMU mounting")
    p.add_argument("--rate", type=float_in(0.0, 1000.0, lo_open=True), default=10.0,
                   help="lines per second (at most the sample rate is useful)")
    p.add_argument("--count", type=int_in(1), default=None,
                   help="stop after N lines (default: until Ctrl-C)")
    p.add_argument("--window", type=float_in(0.0, 60.0, lo_open=True), default=1.0,
                   help="stillness window, s (default 1)")
    p.add_argument("--ground", action="store_true",
                   help="also print the slope under the feet (inclination, the robot's heading "
                        "from uphill) and the stability margin; needs --model")
    p.add_argument("--port", metavar="PORT",
                   help="with --ground: read the legs' pose from the Maestro on this command port "
                        "(default: the model's [stance])")
    p.add_argument("--calibration", metavar="FILE",
                   help="with --ground: the robot's calibration (hexopt calibrate): its IMU level "
                        "reference and knee servos, as hexopt level --calibration uses them")
    p.set_defaults(func=imu_main)
    return p


@dataclass
class _ImuView:
    """How ``hexopt imu`` reads its IMU: the rotation to body axes, the calibration's level
    reference and sag, the pose source for ``--ground`` (None without it), and the header's
    description of all that."""

    R: np.ndarray
    frame: str
    model: object = None
    correction: np.ndarray = field(default_factory=lambda: np.eye(3))
    sag: object = None
    read_pose: object = None


def _imu_view(args, model_loader) -> _ImuView:
    """Check the options and load the model (HexoptError: one line)."""
    ground = getattr(args, "ground", False)
    if ground and not args.model:
        raise HexoptError("--ground needs --model (the legs' kinematics and the IMU mounting)")
    if (getattr(args, "port", None) or getattr(args, "calibration", None)) and not ground:
        raise HexoptError("--port and --calibration are only used with --ground")
    if not args.model:
        if args.bus is None:
            args.bus = 2
        return _ImuView(np.eye(3), "IMU axes taken as body axes (no --model)")
    try:
        model = (model_loader or _default_model_loader)(args.model)
        R = np.asarray(model.imu_rotation, dtype=float)
    except (HexoptError, OSError, ValueError) as exc:
        raise HexoptError(f"cannot load model {args.model}: {exc}") from None
    from hexopt.cli.robot import default_i2c_bus, is_pca9685

    if args.bus is None:
        args.bus = default_i2c_bus(model)
    if is_pca9685(model) and getattr(args, "port", None):
        raise HexoptError(f"--port {args.port}: {args.model}'s servos are on PCA9685 boards, not a "
                          f"Maestro: leave out --port (--ground takes the model's [stance])")
    return _ImuView(R, f"R_body_imu from {args.model}", model)


def _add_ground(view: _ImuView, args, port_factory, stack: ExitStack) -> None:
    """``--ground``: the calibration, and where the legs' pose comes from (the Maestro on
    ``--port``, opened here and closed by ``stack``, or the model's stance)."""
    from hexopt.cli.imu_ground import calibrated, maestro_pose_reader, stance_pose

    if args.calibration:
        view.model, view.correction, view.sag = calibrated(view.model, args.calibration)
        view.frame += f"; calibration {args.calibration}"
    if args.port:
        maestro = (port_factory or _open_maestro)(args.port, 0.2)
        stack.callback(close_quietly, maestro, HexoptError)
        view.read_pose = maestro_pose_reader(view.model, maestro)
        view.frame += f"; pose read from the Maestro on {args.port}"
    else:
        stance = stance_pose(view.model)
        view.read_pose = lambda: stance
        view.frame += f"; pose: the [stance] of {args.model}"


def _stream(args, imu, view: _ImuView, clock, out) -> None:
    """Print ``args.count`` lines (None: until Ctrl-C) of roll, pitch, stillness, ... ."""
    from hexopt.cli.imu_ground import ground_text
    from hexopt.imu import StillnessDetector, body_roll_pitch
    from hexopt.imu.registers import STANDARD_GRAVITY

    per_line = max(1, round(imu.sample_rate_hz / args.rate))
    window = collections.deque(maxlen=max(10, round(args.window * imu.sample_rate_hz)))
    detector = StillnessDetector(min_samples=min(10, window.maxlen))
    print(f"# MPU-6050 bus {args.bus} address 0x{args.address:02X}, "
          f"{imu.sample_rate_hz:g} Hz, {view.frame}; roll + = left side up, "
          f"pitch + = nose down (REP-103)", file=out)
    t0 = clock.now()
    line = 0
    while args.count is None or line < args.count:
        samples = imu.read_samples(per_line)
        clock.sleep(1.0 / imu.sample_rate_hz)
        window.extend(samples)
        accel = np.mean([s.accel for s in samples], axis=0)
        gyro = np.mean([s.gyro for s in samples], axis=0)
        roll, pitch = body_roll_pitch(view.R @ accel)
        acc_w = np.array([s.accel for s in window])
        gyr_w = np.array([s.gyro for s in window])
        if len(window) < detector.min_samples:
            still = "?  "  # not enough samples yet
        else:
            still = "yes" if detector.check(acc_w, gyr_w) else "no "
        sat = "  SATURATED" if any(s.saturated for s in samples) else ""
        # the slope: gravity-up averaged over the stillness window, the pose held now
        slope = "" if view.read_pose is None else ground_text(
            view.model, view.read_pose(), view.R @ view.correction @ acc_w.mean(axis=0), view.sag)
        print(f"{samples[-1].t_s - t0:8.2f} s  roll {math.degrees(roll):+7.2f} deg  "
              f"pitch {math.degrees(pitch):+7.2f} deg  still {still}"
              f"  |a| {np.linalg.norm(accel) / STANDARD_GRAVITY:.3f} g  "
              f"|w| {math.degrees(np.linalg.norm(gyro)):6.2f} deg/s  "
              f"T {samples[-1].temp_c:5.1f} C{sat}{slope}", file=out, flush=True)
        line += 1


def imu_main(args, *, bus_factory=None, model_loader=None, clock=None, out=None, err=None,
             port_factory=None):
    """Run ``hexopt imu``.

    The IMU (and with ``--ground --port`` the Maestro) is locked against a second process
    first (:mod:`hexopt.cli.lock`).

    Parameters
    ----------
    args : argparse.Namespace
        From the parser of :func:`add_imu_parser`.
    bus_factory : callable, optional
        ``bus_factory(bus_number) -> smbus2-like``; default opens ``smbus2.SMBus``.
    model_loader : callable, optional
        ``model_loader(path) -> model`` with ``imu_rotation``; default
        :func:`hexopt.robot.model.load_model`.
    clock : object with ``now()`` and ``sleep(dt)``, optional
        Default a real clock; tests pass an emulator ``ManualClock``.
    out, err : file, optional
        Default ``sys.stdout`` / ``sys.stderr``.
    port_factory : callable, optional
        ``port_factory(port, timeout) -> Maestro`` for ``--ground --port``; default opens the
        serial port.

    Returns
    -------
    int
        Exit code.
    """
    from hexopt.clock import RealClock
    from hexopt.imu import MPU6050, ImuError

    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    clock = RealClock() if clock is None else clock
    try:
        with ExitStack() as stack:
            view = _imu_view(args, model_loader)
            port = args.port if getattr(args, "ground", False) else None
            stack.enter_context(robot_locks(port, (args.bus, args.address)))
            if getattr(args, "ground", False):
                _add_ground(view, args, port_factory, stack)
            bus = open_i2c_bus(args.bus, bus_factory)
            stack.callback(close_quietly, bus)
            imu = MPU6050(bus, args.address, bus_id=args.bus, time_source=clock.now, sleep=clock.sleep)
            _stream(args, imu, view, clock, out)
    except (ImuError, HexoptError) as exc:  # HexoptError: the Maestro, the pose (--ground)
        return _fail(err, str(exc))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    return EXIT_OK


# -- servo -----------------------------------------------------------------------------------

def add_servo_parser(subparsers):
    """Register ``servo`` on an argparse sub-parsers object; returns the new parser."""
    p = subparsers.add_parser(
        "servo", help="send a servo target or show the Maestro's status",
        description="Talk to a Pololu Mini Maestro (serial mode 'USB Dual Port'; the command "
                    "port is the first ACM device).")
    p.add_argument("--port", default=None, help="the Maestro's command port (default /dev/ttyACM0); "
                   "not with a --model whose servos are on PCA9685 boards")
    p.add_argument("--i2c-bus", type=int_in(0), default=None, metavar="N",
                   help="with a PCA9685 --model: the boards' I2C bus (default: the model's "
                        "[controller] i2c_bus, else 2)")
    add_device_number_argument(p)
    p.add_argument("--timeout", type=float_in(0.0, 10.0, lo_open=True), default=0.2,
                   help="reply timeout, s")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--us", type=finite_float, help="target pulse for --channel, µs")
    what.add_argument("--off", action="store_true", help="stop the pulses on --channel")
    what.add_argument("--status", action="store_true",
                      help="print positions, moving state and errors (reading clears them)")
    what.add_argument("--clock", action="store_true",
                      help="with a PCA9685 --model with [controller] clock_probes: time each board's clock "
                           "on the GPIO line its probe output is wired to")
    p.add_argument("--channel", type=int_in(0), help="channel for --us / --off: a Maestro's "
                   f"0..{MAX_CHANNELS - 1}, or a PCA9685 --model's board x 16 + output")
    p.add_argument("--channels", type=int_in(1, MAX_CHANNELS), default=12,
                   help="channels to list with --status")
    p.add_argument("--speed", type=int_in(0, MAX_SPEED),
                   help="speed limit first, (0.25 us)/(10 ms), 0 = none")
    p.add_argument("--accel", type=int_in(0, MAX_ACCEL), help="acceleration limit first, 0..255, 0 = none")
    p.add_argument("--model", metavar="FILE", help="robot model: use its limits for --channel")
    p.add_argument("--limits", type=float_in(MAESTRO_MIN_US, MAESTRO_MAX_US, unit=" us"), nargs=2,
                   metavar=("MIN_US", "MAX_US"), default=(1000.0, 2000.0),
                   help=f"allowed pulse range without --model, inside the Maestro's "
                        f"{MAESTRO_MIN_US:g}..{MAESTRO_MAX_US:g} us (default 1000 2000)")
    p.set_defaults(func=servo_main)
    return p


def _open_maestro(port, timeout, device_number=None):
    from hexopt.servo import Maestro

    return Maestro(port, timeout=timeout, device_number=device_number)


def _channel_limits(args, model_loader):
    """(name, min_us, max_us) allowed for ``args.channel``: a PCA9685 model's shrunk by its
    uncalibrated clock's ±5 % (:func:`hexopt.calibration.clock.clock_limited`)."""
    if not args.model:
        lo, hi = args.limits
        return f"channel {args.channel}", lo, hi
    model = (model_loader or _default_model_loader)(args.model)
    if getattr(getattr(model, "controller", None), "kind", None) == "pca9685":
        from hexopt.calibration.clock import clock_limited, driver_clock

        kw = driver_clock(model)  # no calibration here: the clock known to ±5 %
        model, _ = clock_limited(model, kw["clock_tolerance"], kw["oscillator_hz"])
    for cal in model.servos:
        if cal.channel == args.channel:
            return cal.name, cal.min_us, cal.max_us
    raise ValueError(f"no servo on channel {args.channel} in {args.model}")


def _servo_target(args, model_loader):
    """Check ``--us``/``--off``/``--limits`` (HexoptError: one line); with ``--us``, set
    ``args.us`` to the pulse the Maestro gets and return ``(name, min_us, max_us)`` of the
    channel, else None."""
    from hexopt.servo import ServoLimitError

    if not (args.status or getattr(args, "clock", False)) and args.channel is None:
        raise HexoptError("--us and --off need --channel")
    if not args.limits[0] < args.limits[1]:
        raise HexoptError(f"--limits {args.limits[0]:g} {args.limits[1]:g}: MIN_US must be below MAX_US")
    if args.us is None:
        return None
    try:
        limits = _channel_limits(args, model_loader)
    except (HexoptError, OSError, ValueError) as exc:
        raise HexoptError(f"cannot get limits: {exc}") from None
    name, lo, hi = limits
    if not math.isfinite(args.us):
        raise HexoptError(f"--us {args.us}: not a finite pulse width")
    if not lo <= args.us <= hi:
        raise HexoptError(str(ServoLimitError([(name, args.channel, args.us, lo, hi, "pulse")])))
    args.us = quarter_us(args.us, lo, hi) / QUARTERS_PER_US  # what the Maestro gets
    return limits


def _servo_status(maestro, args, out) -> None:
    from hexopt.servo import decode_errors

    print("channel  position_us", file=out)
    for ch in range(args.channels):  # any channel: an input reports 0..1023
        print(f"{ch:7d}  {maestro.get_position_us(ch, servo=False):11.2f}", file=out)
    print(f"moving   {'yes' if maestro.get_moving_state() else 'no'}", file=out)
    bits = maestro.get_errors()
    names = ", ".join(decode_errors(bits)) or "none"
    print(f"errors   0x{bits:04X} {names}", file=out)


def _servo_command(maestro, args, limits, out, err) -> None:
    """Speed, acceleration, then the target or off; the Maestro's errors after it are a
    fault (HexoptError)."""
    from hexopt.servo import decode_errors

    stale = maestro.get_errors()
    if stale:
        print(f"note: cleared earlier errors 0x{stale:04X} "
              f"{', '.join(decode_errors(stale))}", file=err)
    if args.speed is not None:
        maestro.set_speed(args.channel, args.speed)
    if args.accel is not None:
        maestro.set_acceleration(args.channel, args.accel)
    if args.off:
        maestro.set_target(args.channel, 0)
        print(f"channel {args.channel} off", file=out)
    else:
        maestro.set_target_us(args.channel, args.us)
        print(f"{limits[0]} target {args.us:.2f} us", file=out)
    bits = maestro.get_errors()
    if bits:
        raise HexoptError(f"Maestro on {args.port} reports 0x{bits:04X} "
                          f"{', '.join(decode_errors(bits))} after the command")


#: ``hexopt servo``'s Maestro port without ``--port``.
DEFAULT_PORT = "/dev/ttyACM0"


def _pca9685_model(args, model_loader):
    """The ``--model`` when its servos are on PCA9685 boards, else None."""
    if not args.model:
        return None
    try:
        model = (model_loader or _default_model_loader)(args.model)
    except (HexoptError, OSError, ValueError) as exc:
        raise HexoptError(f"cannot load model {args.model}: {exc}") from None
    return model if getattr(getattr(model, "controller", None), "kind", None) == "pca9685" else None


def servo_main(args, *, port_factory=None, model_loader=None, out=None, err=None, bus_factory=None,
               line_factory=None):
    """Run ``hexopt servo``.

    The port is locked against a second process first (:mod:`hexopt.cli.lock`).

    Parameters
    ----------
    args : argparse.Namespace
        From the parser of :func:`add_servo_parser`.
    port_factory : callable, optional
        ``port_factory(port, timeout) -> Maestro``; default opens the serial port.
    model_loader : callable, optional
        ``model_loader(path) -> model`` with ``servos``.
    out, err : file, optional
        Default ``sys.stdout`` / ``sys.stderr``.
    bus_factory : callable, optional
        ``bus_factory(number) -> smbus2-like`` for a PCA9685 model's bus
        (:mod:`hexopt.cli.pca9685_servo`); default ``smbus2.SMBus``.
    line_factory : callable, optional
        ``line_factory(chip, line)`` for ``--clock``'s GPIO lines; default
        :class:`hexopt.servo.gpio_edges.GpioEdgeLine`.

    Returns
    -------
    int
        Exit code.
    """
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    try:
        limits = _servo_target(args, model_loader)
        boards = _pca9685_model(args, model_loader)
        if boards is not None:  # no Maestro: the model's PCA9685 boards on I2C
            from hexopt.cli.pca9685_servo import run

            run(args, boards, out, limits, bus_factory, line_factory)
            return EXIT_OK
        if args.clock:
            raise HexoptError("--clock times PCA9685 boards' clocks (--model M with [controller] kind = "
                              "\"pca9685\" and clock_probes); a Maestro runs on a crystal")
        if args.i2c_bus is not None:
            raise HexoptError("--i2c-bus is the bus of a PCA9685 model's boards (--model M with "
                              "[controller] kind = \"pca9685\"); a Maestro is on --port")
        if args.channel is not None and args.channel >= MAX_CHANNELS:  # PCA9685 boards number past it
            raise HexoptError(f"--channel {args.channel}: a Maestro's channels are 0..{MAX_CHANNELS - 1}")
        args.port = args.port or DEFAULT_PORT
        with robot_locks(args.port), ExitStack() as stack:
            maestro = (port_factory or (lambda port, timeout: _open_maestro(
                port, timeout, args.device_number)))(args.port, args.timeout)
            stack.callback(close_quietly, maestro, HexoptError)
            if args.status:
                _servo_status(maestro, args, out)
            else:
                _servo_command(maestro, args, limits, out, err)
    except HexoptError as exc:  # the Maestro's errors (MaestroError) among them
        return _fail(err, str(exc))
    except ValueError as exc:  # channel / value out of protocol range
        return _fail(err, str(exc))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    return EXIT_OK
