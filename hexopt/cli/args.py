"""Argument parsing of the command line: one ``error:`` line for a bad argument, and the
argument types that check ranges.

argparse's own ``error`` prints the usage and a ``prog: error: ...`` line; every hexopt
fault is one ``error: ...`` line and exit code 2 (:data:`hexopt.errors.EXIT_FAULT`), so
:class:`OneLineParser` replaces it. The types below raise ``argparse.ArgumentTypeError``
naming the value and the range it must lie in; argparse adds the option's name.
"""

from __future__ import annotations

import argparse
import math
import sys

from hexopt.errors import EXIT_FAULT


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (``error: hexopt level: ...``)
    and exit code 2; sub-parsers inherit the class."""

    def error(self, message):  # noqa: D401 - argparse's API
        sys.stderr.write(f"error: {self.prog}: {message} (see {self.prog} --help)\n")
        sys.exit(EXIT_FAULT)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def finite_float(text: str) -> float:
    """A finite number (no ``nan``/``inf``)."""
    value = _number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def float_in(lo: float, hi: float, *, lo_open: bool = False, unit: str = ""):
    """Type: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    left = "(" if lo_open else "["

    def parse(text: str) -> float:
        value = finite_float(text)
        if not ((lo < value) if lo_open else (lo <= value)) or not value <= hi:
            raise argparse.ArgumentTypeError(f"must be in {left}{lo:g}, {hi:g}]{unit}, got {text!r}")
        return value

    return parse


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def int_in(lo: int, hi: int | None = None, *, base: int = 10):
    """Type: an integer in ``[lo, hi]`` (``hi=None``: no upper bound); ``base=0`` accepts
    ``0x68``."""

    def parse(text: str) -> int:
        try:
            value = int(text, base)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            span = f">= {lo}" if hi is None else f"in {lo}..{hi}"
            raise argparse.ArgumentTypeError(f"must be an integer {span}, got {text!r}")
        return value

    return parse


#: The MPU-6050's two 7-bit addresses: AD0 low, AD0 high (datasheet §9.2).
MPU6050_ADDRESSES = (0x68, 0x69)


def imu_address(text: str) -> int:
    """``0x68`` or ``0x69`` (any base: ``104`` works)."""
    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value not in MPU6050_ADDRESSES:
        raise argparse.ArgumentTypeError(f"an MPU-6050 answers on 0x68 (AD0 low) or 0x69 (AD0 "
                                         f"high), got {text!r}")
    return value


#: Pololu protocol device numbers (user's guide §5.a "Serial Settings"; factory 12).
DEVICE_NUMBERS = (0, 127)


#: ``--build-family``'s names: :data:`hexopt.sim.as_built.FAMILIES`' keys (named here so that
#: building a parser imports nothing of the twin; a test checks the two agree).
BUILD_FAMILIES = ("standard", "validation")


def add_build_family_argument(p: argparse.ArgumentParser) -> None:
    """``--build-family``: which family the twin's robot as built is drawn from."""
    p.add_argument("--build-family", choices=BUILD_FAMILIES, default="standard",
                   help="twin: the family the robot as built is drawn from: standard (the figures the "
                        "calibration models) or validation (also what it does not: per-servo dead bands, "
                        "a four-bar that is not a parallelogram, an uneven floor, hand turns, the "
                        "plate re-seating, quadratic zero-g drift; docs/twin.md); default standard")


def add_device_number_argument(p: argparse.ArgumentParser) -> None:
    """``--device-number N``: speak the Pololu protocol to the Maestro with device number N
    (0..127) instead of the compact protocol (``args.device_number``, None without it)."""
    p.add_argument("--device-number", type=int_in(*DEVICE_NUMBERS), default=None, metavar="N",
                   help="talk to the Maestro with this device number (0..127, factory 12) in "
                        "the Pololu protocol, for daisy-chained controllers (default: the "
                        "compact protocol, which every Maestro on the line obeys)")


def add_robot_arguments(p: argparse.ArgumentParser, *, sim_help: str,
                        default_model: str = "models/paper_hexapod.toml, the paper's robot") -> None:
    """The arguments that say which robot a command drives, shared by ``hexopt level``,
    ``hexopt calibrate`` and ``hexopt walk``: ``--sim`` (the twin) or ``--port`` (the real
    robot's Maestro) with ``--device-number``, ``--i2c-bus``, ``--imu-address`` and ``--model``
    (``default_model`` says, in its help, which model the command takes without it). Neither
    ``--sim`` nor ``--port`` is the real robot of a PCA9685 model: checked, and ``--i2c-bus``'s
    default taken, once the model is read (:func:`hexopt.cli.robot.check_robot_arguments`)."""
    # neither --sim nor --port: the real robot of a model whose servos are on PCA9685 boards
    # (on the I2C bus); hexopt.cli.robot.check_robot_arguments decides once the model is read
    where = p.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help=sim_help)
    where.add_argument("--port", metavar="DEV", help="Maestro command port of the real robot (/dev/ttyACM0); "
                       "not with a model whose [controller] is a PCA9685 (its boards are on --i2c-bus)")
    add_device_number_argument(p)
    p.add_argument("--i2c-bus", type=int_in(0), default=None, metavar="N",
                   help="I2C bus of the MPU-6050 and of a PCA9685 model's boards (default: the "
                        "model's [controller] i2c_bus, else 2)")
    p.add_argument("--imu-address", type=imu_address, default=0x68, metavar="ADDR",
                   help="7-bit address of the MPU-6050: 0x68 (AD0 low, default) or 0x69")
    p.add_argument("--model", default=None, help=f"model file (default: {default_model})")
