"""The real robot's hardware, opened once for ``hexopt level``, ``walk`` and ``calibrate``.

:func:`open_robot` takes the robot's locks (:mod:`hexopt.cli.lock`: the Maestro's serial port,
the IMU's I²C bus and address), opens the I²C bus (:func:`open_i2c_bus`), the MPU-6050 on it
and the Maestro on its serial port (``--device-number``: the Pololu protocol), and yields them
as one :class:`Robot`; leaving the block closes the Maestro, the bus and the locks, in that
order. A model whose ``[controller]`` is a PCA9685 has its boards on the IMU's bus: the same
bus object carries both drivers (one lock per device: the bus and each address), the boards
are started (or adopted as a previous run left them) and, started cold, brought to the rest
pose (:func:`hexopt.loop.rest_pose.start_at_rest`) before the loop runs.
:func:`check_robot_arguments` settles ``--port`` / ``--i2c-bus`` against the model first.
Every failure is a :class:`~hexopt.errors.HexoptError` naming the device (one
``error:`` line). Only numpy, pyserial and smbus2 are needed (the onboard install).
"""

from __future__ import annotations

import errno
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass

from hexopt.cli.lock import i2c_device_lock, serial_port_lock
from hexopt.errors import HexoptError

#: ``--i2c-bus`` without the option or the model's ``i2c_bus``: the BeagleBone Black's P9_19/20.
DEFAULT_I2C_BUS = 2


def is_pca9685(model) -> bool:
    """Whether ``model``'s servos are on PCA9685 boards (``[controller] kind = "pca9685"``)."""
    return getattr(getattr(model, "controller", None), "kind", None) == "pca9685"


def default_i2c_bus(model) -> int:
    """The bus the robot's I²C devices are on when ``--i2c-bus`` is not given: a PCA9685 model's
    ``i2c_bus``, else :data:`DEFAULT_I2C_BUS`."""
    bus = model.controller.i2c_bus if is_pca9685(model) else None
    return DEFAULT_I2C_BUS if bus is None else bus


def check_robot_arguments(args, model, command: str) -> None:
    """``--sim``, ``--port`` and ``--i2c-bus`` against ``model`` (``args`` from
    :func:`hexopt.cli.args.add_robot_arguments`, changed in place): ``--i2c-bus`` defaults to
    :func:`default_i2c_bus`; a Maestro model's robot needs ``--port``; a PCA9685 model's takes
    none (nor ``--device-number``).

    Raises
    ------
    HexoptError
        One line naming the option and the model file.
    """
    if getattr(args, "i2c_bus", None) is None:
        args.i2c_bus = default_i2c_bus(model)
    if getattr(args, "sim", False):
        return
    where = getattr(model, "path", None) or model.name
    if is_pca9685(model):
        for option, value in (("--port", args.port), ("--device-number", getattr(args, "device_number", None))):
            if value is not None:
                raise HexoptError(f"{command}: {option} {value}: {where} drives its servos through PCA9685 "
                                  f"boards on I2C bus {args.i2c_bus} ([controller] kind = \"pca9685\"), "
                                  f"not a Maestro: leave out {option} (--i2c-bus N picks the bus)")
    elif args.port is None:
        raise HexoptError(f"{command}: one of the arguments --sim --port is required ({where}: the "
                          f"robot's Maestro port; a model with [controller] kind = \"pca9685\" takes neither)")


@dataclass(frozen=True)
class Robot:
    """The robot's opened hardware (see the module).

    Attributes
    ----------
    imu : hexopt.imu.MPU6050
    maestro : hexopt.servo.Maestro or hexopt.servo.pca9685.Pca9685
        The servo controller's driver.
    bus : smbus2.SMBus-like
        The I²C bus the IMU (and a PCA9685 model's boards) is on.
    port : str or None
        The Maestro's command port (None: PCA9685 boards).
    i2c_bus : int
        The bus number.
    rest_pose : str or None
        What :func:`hexopt.loop.rest_pose.start_at_rest` did (PCA9685 boards started cold), for
        the user; None: nothing was sent.
    """

    imu: object
    maestro: object
    bus: object
    port: str | None
    i2c_bus: int
    rest_pose: str | None = None

    def describe(self) -> str:
        """The servo controller and the IMU, for the run's first line."""
        servo = getattr(self.maestro, "addresses", None)
        where = f"Maestro {self.port}" if servo is None else \
            f"PCA9685 {', '.join(f'0x{a:02X}' for a in servo)}"
        return f"{where}, MPU-6050 on I2C bus {self.i2c_bus}"


def _open_smbus(number: int):
    import smbus2

    return smbus2.SMBus(number)


def i2c_bus_error(number: int, exc: OSError) -> str:
    """The one message for an I²C bus that cannot be opened (every robot command's): no such
    device node (the bus is not enabled, or has another number), no permission (not in group
    ``i2c``), or else the system's reason."""
    head = f"cannot open I2C bus {number} (/dev/i2c-{number}): {exc.strerror or exc}"
    if exc.errno == errno.ENOENT:
        return (f"{head}: I2C bus {number} is not enabled, or has another number (`ls /dev/i2c-*` "
                f"lists the buses; on a Raspberry Pi: sudo raspi-config nonint do_i2c 0, or "
                f"dtparam=i2c_arm=on in /boot/firmware/config.txt, then reboot)")
    if exc.errno in (errno.EACCES, errno.EPERM):
        return (f"{head}: this user may not open it (sudo usermod -aG i2c $USER, then log in again; "
                f"`groups` lists yours)")
    return f"{head} (is the bus enabled, and are you in group i2c?)"


def open_i2c_bus(number: int, factory=None):
    """``smbus2.SMBus(number)`` (or ``factory(number)``), or a :class:`HexoptError` naming
    the bus (:func:`i2c_bus_error`)."""
    try:
        return (factory or _open_smbus)(number)
    except OSError as exc:
        raise HexoptError(i2c_bus_error(number, exc)) from None


def close_quietly(device, errors=(HexoptError, OSError)) -> None:
    """``device.close()`` when it has one; a failure is ignored (the port or bus is gone, and
    the run's record already says what failed)."""
    close = getattr(device, "close", None)
    if close is None:
        return
    try:
        close()
    except errors:
        pass


@contextmanager
def robot_locks(port: str | None = None, i2c: tuple | None = None, boards: tuple = ()):
    """Hold the locks of the Maestro on ``port``, the I²C device ``i2c`` = (bus, address) and
    the PCA9685 ``boards`` = (bus, address) … while the block runs (either of the first two may
    be None: not opened).

    Raises
    ------
    hexopt.cli.lock.RobotInUseError
        Another process holds one of them.
    """
    with ExitStack() as stack:
        if port is not None:
            stack.enter_context(serial_port_lock(port))
        if i2c is not None:
            stack.enter_context(i2c_device_lock(*i2c))
        for bus, address in boards:
            stack.enter_context(i2c_device_lock(bus, address, what="PCA9685"))
        yield


@contextmanager
def open_robot(args, *, imu_options=None, bus_factory=None, model=None, calibration=None, before_rest=None):
    """Open the robot's hardware named by ``args`` (``--port``, ``--device-number``,
    ``--i2c-bus``, ``--imu-address``) and yield it as a :class:`Robot`.

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`hexopt.cli.args.add_robot_arguments` (checked by
        :func:`check_robot_arguments`).
    model : hexopt.Model, optional
        The robot's model: with ``[controller] kind = "pca9685"`` the boards are opened on the
        IMU's bus instead of a Maestro (None: a Maestro).
    imu_options : dict, optional
        More keyword arguments of :class:`hexopt.imu.MPU6050` (``hexopt walk``: its DLPF and
        the sleep its tick meter counts).
    bus_factory : callable, optional
        ``bus_factory(number) -> smbus2-like``; default ``smbus2.SMBus``.
    calibration : hexopt.calibration.file.Calibration, optional
        The run's calibration: PCA9685 boards are run at its clocks
        (:func:`hexopt.calibration.clock.driver_clock`; without one, the nominal clock).
    before_rest : callable, optional
        ``before_rest(boards)``: run on PCA9685 boards once opened, before the rest pose
        (``hexopt calibrate`` times their clocks there: :func:`time_clocks`).

    Raises
    ------
    HexoptError
        The robot is in use (:class:`~hexopt.cli.lock.RobotInUseError`), or the bus, the IMU
        or the Maestro cannot be opened (the message names it).
    """
    from hexopt.imu import MPU6050
    from hexopt.servo import Maestro

    boards = tuple((args.i2c_bus, a) for a in model.controller.addresses) if is_pca9685(model) else ()
    with robot_locks(args.port, (args.i2c_bus, args.imu_address), boards), ExitStack() as stack:
        bus = open_i2c_bus(args.i2c_bus, bus_factory)
        stack.callback(close_quietly, bus)
        imu = MPU6050(bus, address=args.imu_address, bus_id=args.i2c_bus, **(imu_options or {}))
        if boards:
            servo, rest = _open_boards(model, bus, args.i2c_bus, calibration, before_rest)
            yield Robot(imu=imu, maestro=servo, bus=bus, port=None, i2c_bus=args.i2c_bus, rest_pose=rest)
            return
        maestro = Maestro(args.port, device_number=args.device_number)
        stack.callback(close_quietly, maestro)
        yield Robot(imu=imu, maestro=maestro, bus=bus, port=args.port, i2c_bus=args.i2c_bus)


def _open_boards(model, bus, bus_id, calibration=None, before_rest=None):
    """``model``'s PCA9685 boards on ``bus`` (the IMU's bus object: the driver leaves it open),
    started or adopted, ``before_rest(boards)`` run, then at rest; returns (the driver, what the
    rest pose did)."""
    from hexopt.calibration.clock import driver_clock
    from hexopt.loop.rest_pose import start_at_rest
    from hexopt.servo import ServoMap
    from hexopt.servo.pca9685 import Pca9685

    c, servo_map = model.controller, ServoMap.from_model(model)
    servo = Pca9685(bus, c.addresses, frequency_hz=c.frequency_hz, channels=servo_map.channels,
                    bus_id=bus_id, **driver_clock(model, calibration))
    if before_rest is not None:
        before_rest(servo)
    return servo, start_at_rest(servo, servo_map, model, time.sleep)


def time_clocks(model, sink: list, open_line=None):
    """A ``before_rest`` for :func:`open_robot` that times every PCA9685 board's clock on the
    GPIO line of its probe and runs the boards at it
    (:func:`hexopt.servo.clock_measure.run_at_timed_clocks`), appending the
    :class:`~hexopt.calibration.clock_probe.ClockMeasurement` to ``sink``; ``open_line(chip,
    line)`` by default the kernel's GPIO character device
    (:class:`hexopt.servo.gpio_edges.GpioEdgeLine`)."""
    def before_rest(boards):
        from hexopt.servo.clock_measure import run_at_timed_clocks
        from hexopt.servo.gpio_edges import GpioEdgeLine

        sink.append(run_at_timed_clocks(model, boards, open_line or GpioEdgeLine))
    return before_rest


def clock_lines(measured, model) -> list[str]:
    """What a timing of the boards' clocks found, one line a board, for the builder."""
    c = model.controller
    return [f"PCA9685 board {b} (0x{c.addresses[b]:02X}): frame {f.period_s * 1e3:.5f} ms timed on "
            f"{p.gpio_chip} line {p.gpio_line} ({f.edges} edges, {f.missed} lost, {f.rejected} late, jitter "
            f"{f.jitter_s * 1e6:.1f} us): clock factor {k:.5f} +- {s:.5f} ({k * c.oscillator_hz / 1e6:.4f} MHz)"
            for b, (k, s, f, p) in enumerate(zip(measured.factors, measured.sigmas, measured.frames,
                                                  sorted(c.clock_probes, key=lambda q: q.board)))]
