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

:func:`add_imu_parser` / :func:`add_servo_parser` register the sub-commands on an argparse
sub-parsers object and set ``func`` to :func:`imu_main` / :func:`servo_main`; each returns an
exit code: 0 success, 2 expected fault (one ``error: ...`` line on stderr, no traceback),
130 interrupted.
"""

from __future__ import annotations

import collections
import math
import sys

import numpy as np

from hexopt.cli.args import add_device_number_argument, finite_float, float_in, imu_address, int_in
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
    p.add_argument("--bus", type=int_in(0), default=2,
                   help="I2C bus number, /dev/i2c-N (BeagleBone Black P9_19/P9_20: 2)")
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


def _open_smbus(bus):
    import smbus2

    return smbus2.SMBus(bus)


def i2c_bus_error(number: int, exc: OSError) -> str:
    """The one message for an I²C bus that cannot be opened (every robot command's)."""
    return (f"cannot open I2C bus {number} (/dev/i2c-{number}): {exc.strerror or exc} "
            f"(is the bus enabled, and are you in group i2c?)")


def open_i2c_bus(number: int):
    """``smbus2.SMBus(number)``, or a :class:`~hexopt.errors.HexoptError` naming the bus
    (:func:`i2c_bus_error`): what ``hexopt level``, ``walk`` and ``calibrate`` open."""
    from hexopt.errors import HexoptError

    try:
        return _open_smbus(number)
    except OSError as exc:
        raise HexoptError(i2c_bus_error(number, exc)) from None


def imu_main(args, *, bus_factory=None, model_loader=None, clock=None, out=None, err=None,
             port_factory=None):
    """Run ``hexopt imu``.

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
    from hexopt.imu import MPU6050, ImuError, StillnessDetector, body_roll_pitch
    from hexopt.imu.registers import STANDARD_GRAVITY

    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    clock = RealClock() if clock is None else clock
    R = np.eye(3)
    frame = "IMU axes taken as body axes (no --model)"
    ground, maestro = getattr(args, "ground", False), None
    if ground and not args.model:
        return _fail(err, "--ground needs --model (the legs' kinematics and the IMU mounting)")
    if (getattr(args, "port", None) or getattr(args, "calibration", None)) and not ground:
        return _fail(err, "--port and --calibration are only used with --ground")
    if args.model:
        try:
            model = (model_loader or _default_model_loader)(args.model)
            R = np.asarray(model.imu_rotation, dtype=float)
        except (HexoptError, OSError, ValueError) as exc:
            return _fail(err, f"cannot load model {args.model}: {exc}")
        frame = f"R_body_imu from {args.model}"
    correction, sag = np.eye(3), None  # the calibration's level reference and sag (--calibration)
    if ground:
        from hexopt.cli.imu_ground import calibrated, ground_text, maestro_pose_reader

        if args.calibration:
            try:
                model, correction, sag = calibrated(model, args.calibration)
            except HexoptError as exc:
                return _fail(err, str(exc))
            frame += f"; calibration {args.calibration}"
        if args.port:
            try:
                maestro = (port_factory or _open_maestro)(args.port, 0.2)
            except HexoptError as exc:
                return _fail(err, str(exc))
            read_pose = maestro_pose_reader(model, maestro)
            frame += f"; pose read from the Maestro on {args.port}"
        else:
            stance = model.stance()
            read_pose = lambda: stance  # noqa: E731
            frame += f"; pose: the [stance] of {args.model}"
    try:
        bus = (bus_factory or _open_smbus)(args.bus)
    except OSError as exc:
        if maestro is not None:
            maestro.close()
        return _fail(err, i2c_bus_error(args.bus, exc))
    try:
        imu = MPU6050(bus, args.address, bus_id=args.bus, time_source=clock.now,
                      sleep=clock.sleep)
        per_line = max(1, round(imu.sample_rate_hz / args.rate))
        window = collections.deque(maxlen=max(10, round(args.window * imu.sample_rate_hz)))
        detector = StillnessDetector(min_samples=min(10, window.maxlen))
        print(f"# MPU-6050 bus {args.bus} address 0x{args.address:02X}, "
              f"{imu.sample_rate_hz:g} Hz, {frame}; roll + = left side up, "
              f"pitch + = nose down (REP-103)", file=out)
        t0 = clock.now()
        line = 0
        while args.count is None or line < args.count:
            samples = imu.read_samples(per_line)
            clock.sleep(1.0 / imu.sample_rate_hz)
            window.extend(samples)
            accel = np.mean([s.accel for s in samples], axis=0)
            gyro = np.mean([s.gyro for s in samples], axis=0)
            roll, pitch = body_roll_pitch(R @ accel)
            acc_w = np.array([s.accel for s in window])
            gyr_w = np.array([s.gyro for s in window])
            if len(window) < detector.min_samples:
                still = "?  "  # not enough samples yet
            else:
                still = "yes" if detector.check(acc_w, gyr_w) else "no "
            sat = "  SATURATED" if any(s.saturated for s in samples) else ""
            # the slope: gravity-up averaged over the stillness window, the pose held now
            slope = ground_text(model, *read_pose(), R @ correction @ acc_w.mean(axis=0), sag) if ground else ""
            print(f"{samples[-1].t_s - t0:8.2f} s  roll {math.degrees(roll):+7.2f} deg  "
                  f"pitch {math.degrees(pitch):+7.2f} deg  still {still}"
                  f"  |a| {np.linalg.norm(accel) / STANDARD_GRAVITY:.3f} g  "
                  f"|w| {math.degrees(np.linalg.norm(gyro)):6.2f} deg/s  "
                  f"T {samples[-1].temp_c:5.1f} C{sat}{slope}", file=out, flush=True)
            line += 1
    except (ImuError, HexoptError) as exc:  # HexoptError: the Maestro, the pose (--ground)
        return _fail(err, str(exc))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        close = getattr(bus, "close", None)
        if close is not None:
            close()
        if maestro is not None:
            try:
                maestro.close()
            except HexoptError:
                pass
    return EXIT_OK


# -- servo -----------------------------------------------------------------------------------

def add_servo_parser(subparsers):
    """Register ``servo`` on an argparse sub-parsers object; returns the new parser."""
    p = subparsers.add_parser(
        "servo", help="send a servo target or show the Maestro's status",
        description="Talk to a Pololu Mini Maestro (serial mode 'USB Dual Port'; the command "
                    "port is the first ACM device).")
    p.add_argument("--port", default="/dev/ttyACM0", help="command port (default %(default)s)")
    add_device_number_argument(p)
    p.add_argument("--timeout", type=float_in(0.0, 10.0, lo_open=True), default=0.2,
                   help="reply timeout, s")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--us", type=finite_float, help="target pulse for --channel, µs")
    what.add_argument("--off", action="store_true", help="stop the pulses on --channel")
    what.add_argument("--status", action="store_true",
                      help="print positions, moving state and errors (reading clears them)")
    p.add_argument("--channel", type=int_in(0, MAX_CHANNELS - 1), help="Maestro channel for --us / --off")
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
    """(name, min_us, max_us) allowed for ``args.channel``."""
    if not args.model:
        lo, hi = args.limits
        return f"channel {args.channel}", lo, hi
    model = (model_loader or _default_model_loader)(args.model)
    for cal in model.servos:
        if cal.channel == args.channel:
            return cal.name, cal.min_us, cal.max_us
    raise ValueError(f"no servo on channel {args.channel} in {args.model}")


def servo_main(args, *, port_factory=None, model_loader=None, out=None, err=None):
    """Run ``hexopt servo``.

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

    Returns
    -------
    int
        Exit code.
    """
    from hexopt.servo import MaestroError, ServoLimitError, decode_errors

    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    if not args.status and args.channel is None:
        return _fail(err, "--us and --off need --channel")
    if not args.limits[0] < args.limits[1]:
        return _fail(err, f"--limits {args.limits[0]:g} {args.limits[1]:g}: MIN_US must be below MAX_US")
    limits = None
    if args.us is not None:
        try:
            limits = _channel_limits(args, model_loader)
        except (HexoptError, OSError, ValueError) as exc:
            return _fail(err, f"cannot get limits: {exc}")
        name, lo, hi = limits
        if not math.isfinite(args.us):
            return _fail(err, f"--us {args.us}: not a finite pulse width")
        if not lo <= args.us <= hi:
            return _fail(err, str(ServoLimitError([(name, args.channel, args.us, lo, hi, "pulse")])))
        args.us = quarter_us(args.us, lo, hi) / QUARTERS_PER_US  # what the Maestro gets
    try:
        maestro = (port_factory or (lambda port, timeout: _open_maestro(
            port, timeout, args.device_number)))(args.port, args.timeout)
    except MaestroError as exc:
        return _fail(err, str(exc))
    try:
        if args.status:
            print("channel  position_us", file=out)
            for ch in range(args.channels):  # any channel: an input reports 0..1023
                print(f"{ch:7d}  {maestro.get_position_us(ch, servo=False):11.2f}", file=out)
            print(f"moving   {'yes' if maestro.get_moving_state() else 'no'}", file=out)
            bits = maestro.get_errors()
            names = ", ".join(decode_errors(bits)) or "none"
            print(f"errors   0x{bits:04X} {names}", file=out)
            return EXIT_OK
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
            return _fail(err, f"Maestro on {args.port} reports 0x{bits:04X} "
                              f"{', '.join(decode_errors(bits))} after the command")
        return EXIT_OK
    except MaestroError as exc:
        return _fail(err, str(exc))
    except ValueError as exc:  # channel / value out of protocol range
        return _fail(err, str(exc))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        try:
            maestro.close()
        except MaestroError:
            pass
