"""Robot models: ``models/*.toml`` loaded into frozen, validated dataclasses.

Model files use millimetres and degrees with the unit in the key (``AB_mm``,
``knee_limits_deg``); everything here is in metres and radians, REP-103 body frame (x forward,
y left, z up). Every error is a :class:`hexopt.ModelError` that names the file and the key.

Sections of a model file (see ``models/paper_hexapod.toml``, which documents each key):

``name``
    Model name (used for ``build/<name>/``).
``[linkage]``
    The planar knee linkage of a left leg (:class:`hexopt.robot.linkage.Linkage`).
``[body]``
    ``mass_kg``, ``size_mm`` (box used by the simulator); optional ``com_mm = [x, y, z]`` (the
    whole robot's centre of mass, body frame; default ``[0, 0, 0]``, the body centre) and
    ``min_stability_margin_mm`` (the least distance the centre of mass's vertical may come to
    an edge of the support polygon in a commanded pose, ≥ 0; default 20):
    :mod:`hexopt.levelling.stability`. They live in ``[body]`` because both are about the body's
    balance, and the margin is measured from ``com_mm``. Leaving them out keeps the file, and
    so its SHA-256 (what the compiled solver and calibration files are bound to), unchanged.
``[imu]``
    ``body_from_imu`` (3×3 proper rotation, IMU axes -> body axes), ``position_mm``.
``[servos]`` (optional)
    ``stall_torque_Nm`` (every servo's stall torque at its shaft, > 0; default
    :data:`hexopt.robot.servo.STANDARD_SERVO_STALL_TORQUE_NM`, the Hitec HS-311's 3.0 kg·cm
    at 4.8 V) and ``max_knee_load_fraction`` (the largest share of it a stance knee may be
    asked to carry when a leg is lifted, > 0; default 1.0: up to stall, where a real servo
    already stops holding its position): :mod:`hexopt.robot.statics`; ``speed_s_per_60deg``
    (no-load transit time, s per 60°, > 0; default: none, the twin then uses its standard
    servo's): what the as-built twin's servos run at (:func:`hexopt.sim.as_built.draw`). Leaving
    the table out keeps the file's SHA-256 unchanged.
``[stance]``
    ``knee_deg`` and ``hip_deg``, one value per leg: the nominal stance.
``[controller]`` (optional)
    The servo controller: ``kind`` (one of :data:`hexopt.robot.servo.CONTROLLER_KINDS`;
    default ``"maestro"``) and, for a Maestro, ``channels`` (6, 12, 18 or 24: Micro Maestro 6,
    Mini Maestro 12/18/24; default 24); for ``kind = "pca9685"``, ``addresses`` (one 7-bit
    I²C address per board, board 0 first), ``frequency_hz`` (default 50), ``oscillator_hz``
    (default 25e6, the data sheet's nominal clock) and ``i2c_bus`` (optional). Each kind takes
    only its own keys. Every servo's ``channel`` must be one of the controller's. Leaving the
    table out keeps the file's SHA-256 unchanged.
``[legs]`` ``kind`` (optional)
    ``"rod-linkage-2dof"`` (the default: the legs described here) or ``"serial-3dof"``
    (coxa, femur and tibia: :mod:`hexopt.robot.serial_model` reads the rest of such a file,
    docs/model-file.md "3-DOF legs").
``[legs.<NAME>]`` for NAME in LF, LM, LR, RF, RM, RR
    ``hip_mm`` (hip frame origin, body frame) and, for each joint of the leg (:attr:`Leg.joint_names`:
    ``hip``, ``knee``), ``<joint>_limits_deg`` and ``<joint>_servo``. A servo table is the same
    for every joint: ``channel`` (numbered globally across the controller's boards,
    ``board × outputs + output``; a Maestro's channel is its output), ``neutral_us``,
    ``neutral_deg``, ``us_per_rad``, ``direction``, ``min_us``, ``max_us``, ``deadband_us``.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import ClassVar

import numpy as np

from hexopt.robot import linkage as lk
from hexopt.robot.leg_kinds import LEG_KINDS, ROD_LINKAGE_2DOF
from hexopt.robot.servo import (CONTROLLER_KINDS, NamedJoints, DEFAULT_CONTROLLER, MAESTRO_CHANNEL_COUNTS,
                                STANDARD_SERVO_STALL_TORQUE_NM, Controller, ServoCalibration)
from hexopt.robot import servo as _servo
from hexopt.errors import ModelError

LEG_NAMES = ("LF", "LM", "LR", "RF", "RM", "RR")
#: ``[body] com_mm`` when the file leaves it out: the body centre (the body frame's origin), m.
DEFAULT_COM_M = (0.0, 0.0, 0.0)
#: ``[body] min_stability_margin_mm`` when the file leaves it out, m: 20 mm, a seventh of the
#: reference robot's 143 mm in its stance on level ground; its centre of mass, 93 mm above the
#: feet, moves 22 mm nearer an edge standing unlevelled on its steepest levelable slope (11.8°).
DEFAULT_MIN_STABILITY_MARGIN_M = 0.020
#: ``[servos] max_knee_load_fraction`` when the file leaves it out: a lift may load a stance
#: knee up to its stall torque, no further (beyond it the servo gives way and the body sags).
DEFAULT_MAX_KNEE_LOAD_FRACTION = 1.0

# Geometry checks made on load.
_DC_TOLERANCE_M = 0.05e-3
_MIN_TRANSMISSION_RAD = math.radians(20.0)
_CHECK_STEP_RAD = math.radians(0.25)


@dataclass(frozen=True)
class Leg(NamedJoints):
    """One leg: where it is mounted, its limits, its servos and its nominal stance.

    Angles in rad, positions in m, body frame.
    """

    name: str
    side: int  # +1 left, -1 right (the linkage is mirrored, v -> -v)
    hip_position: tuple[float, float, float]
    knee_limits: tuple[float, float]
    hip_limits: tuple[float, float]
    knee_servo: ServoCalibration
    hip_servo: ServoCalibration
    stance_knee: float
    stance_hip: float

    #: The leg's joints, in the order the servo map and :attr:`Model.servos` list them. The
    #: fields above name them (``<joint>_servo``, ``<joint>_limits``, ``stance_<joint>``).
    joint_names: ClassVar[tuple[str, ...]] = ("hip", "knee")


@dataclass(frozen=True)
class Model:
    """A validated robot model (m, rad, REP-103 body frame).

    Build one with :func:`load_model`.
    """

    name: str
    path: str
    sha256: str
    linkage: lk.Linkage
    legs: tuple[Leg, ...]
    body_mass: float
    body_size: tuple[float, float, float]
    imu_rotation_rows: tuple[tuple[float, float, float], ...]
    imu_position: tuple[float, float, float]
    #: The robot's centre of mass, body frame, m (``[body] com_mm``; default the body centre).
    com: tuple[float, float, float] = DEFAULT_COM_M
    #: Least stability margin a commanded pose may have, m (``[body] min_stability_margin_mm``).
    min_stability_margin: float = DEFAULT_MIN_STABILITY_MARGIN_M
    #: Stall torque of every servo at its shaft, N·m (``[servos] stall_torque_Nm``).
    stall_torque: float = STANDARD_SERVO_STALL_TORQUE_NM
    #: Largest share of :attr:`stall_torque` a lift may put on a stance knee
    #: (``[servos] max_knee_load_fraction``).
    max_knee_load_fraction: float = DEFAULT_MAX_KNEE_LOAD_FRACTION
    #: No-load transit time of every servo, s per 60° (``[servos] speed_s_per_60deg``); None:
    #: not given (the twin's standard servo's).
    servo_speed_s_per_60deg: float | None = None
    #: The servo controller (``[controller]``; default a 24-channel Maestro).
    controller: Controller = DEFAULT_CONTROLLER
    #: The legs' kind (``[legs] kind``, :data:`hexopt.robot.leg_kinds.LEG_KINDS`): for
    #: ``"serial-3dof"`` :attr:`legs` are :class:`hexopt.robot.serial_leg.SerialLeg` and
    #: :attr:`linkage` the shared :class:`~hexopt.robot.serial_leg.SharedSerialLinks`.
    leg_kind: str = ROD_LINKAGE_2DOF

    def __hash__(self) -> int:
        # The kinematics cache per-model results (functools.lru_cache): hashing every field on
        # every call cost more than the geometry. Equal models have the same file hash, so this
        # stays consistent with the field-by-field equality.
        return hash((self.sha256, self.name))

    @property
    def leg_names(self) -> tuple[str, ...]:
        """Leg names in the order every per-leg array uses."""
        return tuple(leg.name for leg in self.legs)

    def leg(self, name: str) -> Leg:
        """The :class:`Leg` called ``name``; ``KeyError`` naming the known legs otherwise."""
        for leg in self.legs:
            if leg.name == name:
                return leg
        raise KeyError(f"no leg {name!r} in model {self.name!r} (legs: {', '.join(self.leg_names)})")

    def hip_position(self, name: str) -> np.ndarray:
        """Origin of leg ``name``'s hip frame in the body frame, (3,) m."""
        return np.array(self.leg(name).hip_position)

    def knee_limits(self, name: str) -> tuple[float, float]:
        """Knee limits (lo, hi) of leg ``name``, rad (the paper's θ)."""
        return self.leg(name).knee_limits

    def hip_limits(self, name: str) -> tuple[float, float]:
        """Hip limits (lo, hi) of leg ``name``, rad (the paper's φ, positive CCW from above)."""
        return self.leg(name).hip_limits

    @property
    def imu_rotation(self) -> np.ndarray:
        """IMU mounting rotation (3, 3): maps vectors in IMU axes to body axes."""
        return np.array(self.imu_rotation_rows)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints of every leg (all legs of a model are of one kind), servo order."""
        return self.legs[0].joint_names

    def servo(self, leg: str, joint: str) -> ServoCalibration:
        """The servo calibration of ``joint`` on leg ``leg``; ``KeyError`` naming what exists."""
        return self.leg(leg).servo(joint)

    @property
    def servos(self) -> tuple[ServoCalibration, ...]:
        """Every servo calibration, legs in order, each leg's in :attr:`Leg.joint_names` order
        (hip before knee)."""
        return tuple(s for leg in self.legs for s in leg.servos)

    def stance(self) -> tuple[np.ndarray, np.ndarray]:
        """Nominal stance (knees, hips), each (6,) rad in :attr:`leg_names` order."""
        return (np.array([leg.stance_knee for leg in self.legs]),
                np.array([leg.stance_hip for leg in self.legs]))

    def limits_array(self, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) arrays (6,) of the ``joint`` ("knee" or "hip") limits, rad."""
        lims = np.array([leg.limits(joint) for leg in self.legs])
        return lims[:, 0], lims[:, 1]


# -- loading ------------------------------------------------------------------------------


class _Reader:
    """Reads one TOML table, remembering which keys were used, for clear error messages."""

    def __init__(self, path: str, table: dict, where: str):
        self.path, self.table, self.where = path, table, where
        self.used: set[str] = set()

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def error(self, k: str, msg: str) -> ModelError:
        return ModelError(f"{self.path}: {self.key(k)}: {msg}")

    def has(self, k: str) -> bool:
        """Whether the optional key ``k`` is present (marks it used)."""
        self.used.add(k)
        return k in self.table

    def get(self, k: str):
        self.used.add(k)
        if k not in self.table:
            raise ModelError(f"{self.path}: missing key {self.key(k)}")
        return self.table[k]

    def number(self, k: str, *, positive: bool = False) -> float:
        v = self.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.error(k, f"expected a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.error(k, f"must be positive, got {v!r}")
        _check_magnitude(self, k, v)
        return float(v)

    def vector(self, k: str, n: int) -> tuple[float, ...]:
        v = self.get(k)
        if (not isinstance(v, list) or len(v) != n
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
            raise self.error(k, f"expected a list of {n} finite numbers, got {v!r}")
        for x in v:
            _check_magnitude(self, k, x)
        return tuple(float(x) for x in v)

    def interval(self, k: str) -> tuple[float, float]:
        lo, hi = self.vector(k, 2)
        if not lo < hi:
            raise self.error(k, f"min must be less than max, got [{lo}, {hi}]")
        return lo, hi

    def sub(self, k: str) -> "_Reader":
        v = self.get(k)
        if not isinstance(v, dict):
            raise self.error(k, f"expected a table, got {v!r}")
        return _Reader(self.path, v, self.key(k))

    def done(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise ModelError(f"{self.path}: unknown key {self.key(unknown[0])}"
                             + (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else ""))


def load_model(path: str | Path) -> Model:
    """Load and validate a model file.

    Parameters
    ----------
    path : str or Path
        A ``models/*.toml`` file.

    Returns
    -------
    Model

    Raises
    ------
    ModelError
        Missing or unknown keys, non-positive lengths, limits with min ≥ max, a linkage that
        does not assemble (or whose tip height turns) somewhere inside a leg's knee limits,
        servo calibrations whose pulse limits do not cover the joint limits.
    """
    p = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ModelError(f"{p}: cannot read model file: {exc.strerror}") from None
    return model_from_bytes(raw, p)


def model_from_bytes(raw: bytes, path: str) -> Model:
    """Validate the bytes of a model file as :func:`load_model` does; ``path`` is the name its
    errors (and :attr:`Model.path`) give. What a design sweep uses for candidates it has not
    written to disk."""
    p = path
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"{p}: not a valid TOML file: {exc}") from None

    top = _Reader(p, doc, "")
    name = top.get("name")
    if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
        raise top.error("name", f"expected a plain identifier, got {name!r}")
    if _read_leg_kind(top) != ROD_LINKAGE_2DOF:
        # Its own reader (with this module's) keeps the 2-DOF path below as it was.
        from hexopt.robot.serial_model import load_serial_model  # noqa: PLC0415 - it imports this module

        return load_serial_model(p, raw, top, name)
    linkage = _read_linkage(top.sub("linkage"))

    mass, size, com, min_margin = _read_body(top.sub("body"))
    imu = top.sub("imu")
    rot = _read_rotation(imu, "body_from_imu")
    imu_pos = tuple(x * 1e-3 for x in imu.vector("position_mm", 3))
    imu.done()
    stall, load_fraction, speed = _read_servos(top)
    controller = _read_controller(top)

    stance = top.sub("stance")
    stance_knee = _per_leg(stance.sub("knee_deg"))
    stance_hip = _per_leg(stance.sub("hip_deg"))
    stance.done()

    legs_tab = top.sub("legs")
    legs_tab.has("kind")  # read (and checked) by _read_leg_kind
    legs = []
    for name_ in LEG_NAMES:
        legs.append(_read_leg(legs_tab.sub(name_), name_, stance_knee[name_], stance_hip[name_],
                              controller))
    legs_tab.done()
    top.done()
    _check_channels(p, legs, controller)

    linkage = _fix_branches(p, linkage, legs[0])
    checked = set()
    for leg in legs:  # one linkage for all: each distinct knee range checked once, by its first leg
        if leg.knee_limits not in checked:
            checked.add(leg.knee_limits)
            _check_leg_geometry(p, linkage, leg)
    return Model(name=name, path=p, sha256=hashlib.sha256(raw).hexdigest(), linkage=linkage,
                 legs=tuple(legs), body_mass=mass, body_size=tuple(x * 1e-3 for x in size),
                 imu_rotation_rows=rot, imu_position=imu_pos, com=com,
                 min_stability_margin=min_margin, stall_torque=stall,
                 max_knee_load_fraction=load_fraction, servo_speed_s_per_60deg=speed,
                 controller=controller)


def _read_leg_kind(top: _Reader) -> str:
    """``[legs] kind`` (:data:`ROD_LINKAGE_2DOF` when absent, so today's files read as before)."""
    legs = top.table.get("legs")
    if not isinstance(legs, dict) or "kind" not in legs:
        return ROD_LINKAGE_2DOF
    kind = legs["kind"]
    if kind not in LEG_KINDS:
        raise ModelError(f"{top.path}: legs.kind: unknown leg kind {kind!r} (known: "
                         f"{', '.join(repr(k) for k in LEG_KINDS)})")
    return kind


def _read_servos(top: "_Reader") -> tuple[float, float, float | None]:
    """The optional ``[servos]`` table: (stall torque N·m, largest knee load fraction, no-load
    s per 60° or None)."""
    if not top.has("servos"):
        return STANDARD_SERVO_STALL_TORQUE_NM, DEFAULT_MAX_KNEE_LOAD_FRACTION, None
    r = top.sub("servos")
    stall = r.number("stall_torque_Nm", positive=True) if r.has("stall_torque_Nm") \
        else STANDARD_SERVO_STALL_TORQUE_NM
    fraction = r.number("max_knee_load_fraction", positive=True) if r.has("max_knee_load_fraction") \
        else DEFAULT_MAX_KNEE_LOAD_FRACTION
    speed = r.number("speed_s_per_60deg", positive=True) if r.has("speed_s_per_60deg") else None
    r.done()
    return stall, fraction, speed


def _read_body(body: _Reader) -> tuple:
    """``[body]``: (mass kg, size mm, centre of mass m, least stability margin m)."""
    mass = body.number("mass_kg", positive=True)
    size = body.vector("size_mm", 3)
    if min(size) <= 0:
        raise body.error("size_mm", f"lengths must be positive, got {list(size)}")
    com = tuple(x * 1e-3 for x in body.vector("com_mm", 3)) if body.has("com_mm") else DEFAULT_COM_M
    min_margin = DEFAULT_MIN_STABILITY_MARGIN_M
    if body.has("min_stability_margin_mm"):
        min_margin = body.number("min_stability_margin_mm") * 1e-3
        if min_margin < 0:
            raise body.error("min_stability_margin_mm", f"must be >= 0 (a negative minimum would "
                             f"allow poses that tip over), got {min_margin * 1e3:g}")
    body.done()
    return mass, size, com, min_margin


def _read_controller(top: _Reader) -> Controller:
    """The optional ``[controller]`` table (:data:`DEFAULT_CONTROLLER` without it)."""
    if not top.has("controller"):
        return DEFAULT_CONTROLLER
    r = top.sub("controller")
    kind = r.get("kind") if r.has("kind") else DEFAULT_CONTROLLER.kind
    if kind not in CONTROLLER_KINDS:
        raise r.error("kind", f"unknown servo controller {kind!r} (known: "
                      f"{', '.join(repr(k) for k in CONTROLLER_KINDS)})")
    controller = _CONTROLLER_READERS[kind](r)
    if r.has("on_fault"):
        on_fault = r.get("on_fault")
        if on_fault not in _servo.ON_FAULT:
            raise r.error("on_fault", f"expected one of {', '.join(repr(v) for v in _servo.ON_FAULT)} "
                          f"(what the servo outputs do when a run faults), got {on_fault!r}")
        controller = replace(controller, on_fault=on_fault)
    r.done()
    return controller


def _read_maestro(r: _Reader) -> Controller:
    """A Maestro's ``channels`` (one board: a channel is an output)."""
    n = r.get("channels") if r.has("channels") else DEFAULT_CONTROLLER.outputs_per_board
    if isinstance(n, bool) or not isinstance(n, int) or n not in MAESTRO_CHANNEL_COUNTS:
        raise r.error("channels", f"expected a Maestro's channel count "
                      f"({', '.join(map(str, MAESTRO_CHANNEL_COUNTS))}), got {n!r}")
    return Controller(kind="maestro", boards=1, outputs_per_board=n)


def _read_pca9685(r: _Reader) -> Controller:
    """PCA9685 boards: ``addresses``, ``frequency_hz``, ``oscillator_hz``, ``i2c_bus``; the
    channels' pulse range is 1…4095 counts of the frame the prescale gives (nominal clock)."""
    addresses = _read_addresses(r)
    osc = r.number("oscillator_hz", positive=True) if r.has("oscillator_hz") else _servo.PCA9685_OSCILLATOR_HZ
    if osc > _servo.PCA9685_MAX_CLOCK_HZ:
        raise r.error("oscillator_hz", f"{osc:g} Hz is beyond a PCA9685's clock (at most "
                      f"{_servo.PCA9685_MAX_CLOCK_HZ:g} Hz external, 25e6 internal)")
    freq = r.number("frequency_hz", positive=True) if r.has("frequency_hz") \
        else _servo.PCA9685_DEFAULT_FREQUENCY_HZ
    try:
        count_us = _servo.pwm_count_us(_servo.pca9685_prescale(osc, freq), osc)
    except ValueError as exc:
        raise r.error("frequency_hz", str(exc)) from None
    bus = r.get("i2c_bus") if r.has("i2c_bus") else None
    if bus is not None and (isinstance(bus, bool) or not isinstance(bus, int) or bus < 0):
        raise r.error("i2c_bus", f"expected a bus number >= 0 (/dev/i2c-N), got {bus!r}")
    return Controller(kind="pca9685", boards=len(addresses), outputs_per_board=_servo.PCA9685_OUTPUTS,
                      min_us=count_us, max_us=(_servo.PCA9685_COUNTS - 1) * count_us,
                      addresses=addresses, frequency_hz=freq, oscillator_hz=osc, i2c_bus=bus,
                      clock_probes=_read_clock_probes(r, len(addresses)))


def _whole(r: _Reader, k: str, lo: int, hi: int | None = None) -> int:
    """The whole number ``k`` in ``lo``…``hi`` (no upper bound: None)."""
    v = r.get(k)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        span = f">= {lo}" if hi is None else f"{lo}-{hi}"
        raise r.error(k, f"expected a whole number {span}, got {v!r}")
    return v


def _read_clock_probes(r: _Reader, boards: int) -> tuple:
    """``clock_probes``: optional, a list of ``{ board, output, gpio_chip, gpio_line }``, at
    most one per board, each on its own GPIO line."""
    if not r.has("clock_probes"):
        return ()
    v = r.get("clock_probes")
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise r.error("clock_probes", f"expected a list of tables {{ board, output, gpio_chip, gpio_line }}, "
                      f"got {v!r}")
    probes = []
    for i, table in enumerate(v):
        t = _Reader(r.path, table, r.key(f"clock_probes[{i}]"))
        board = _whole(t, "board", 0, boards - 1)
        output = _whole(t, "output", 0, _servo.PCA9685_OUTPUTS - 1)
        chip = t.get("gpio_chip") if t.has("gpio_chip") else _servo.ClockProbe.gpio_chip
        if not isinstance(chip, str) or not chip:
            raise t.error("gpio_chip", f"expected a GPIO character device path (/dev/gpiochipN), got {chip!r}")
        probe = _servo.ClockProbe(board=board, output=output, gpio_chip=chip, gpio_line=_whole(t, "gpio_line", 0))
        t.done()
        for j, other in enumerate(probes):
            if other.board == board:
                raise t.error("board", f"board {board} has a clock probe already (clock_probes[{j}])")
            if (other.gpio_chip, other.gpio_line) == (chip, probe.gpio_line):
                raise t.error("gpio_line", f"{chip} line {probe.gpio_line} is clock_probes[{j}]'s already")
        probes.append(probe)
    return tuple(probes)


#: A PCA9685's addresses: 0x40 + its pins A5…A0 (NXP PCA9685 data sheet §7.1.1, Fig 4: "1 A5
#: A4 A3 A2 A1 A0"), less 0x78-0x7F, which I²C reserves (10-bit addressing, "1111 0XX", and
#: "1111 1XX"); 0x70 is the LED All Call address every board answers at power-on (§7.1.2).
_PCA9685_ADDRESSES = range(0x40, 0x78)
_PCA9685_ALL_CALL = 0x70


def _read_addresses(r: _Reader) -> tuple[int, ...]:
    """``addresses``: distinct PCA9685 addresses, one per board."""
    v = r.get("addresses")
    if not isinstance(v, list) or not v:
        raise r.error("addresses", f"expected a list of 7-bit I2C addresses, one per board "
                      f"(e.g. [0x40, 0x41]), got {v!r}")
    for i, a in enumerate(v):
        where = f"addresses[{i}]"
        if isinstance(a, bool) or not isinstance(a, int) or a not in _PCA9685_ADDRESSES:
            raise r.error(where, f"expected a PCA9685 address 0x40-0x77, got "
                          f"{hex(a) if isinstance(a, int) and not isinstance(a, bool) else repr(a)}")
        if a == _PCA9685_ALL_CALL:
            raise r.error(where, "0x70 is the LED All Call address every PCA9685 answers at "
                          "power-on: set the board's address pins to another")
        if a in v[:i]:
            raise r.error(where, f"0x{a:02X} is board {v.index(a)}'s address already")
    return tuple(v)


#: How each ``[controller] kind`` reads the rest of its table.
_CONTROLLER_READERS = {"maestro": _read_maestro, "pca9685": _read_pca9685}


def _read_linkage(r: _Reader) -> lk.Linkage:
    L = {k: r.number(f"{k}_mm", positive=True) * 1e-3
         for k in ("AB", "BC", "DC", "IC", "ID", "FD", "EG", "GH")}
    D = tuple(x * 1e-3 for x in r.vector("D_mm", 2))
    E = tuple(x * 1e-3 for x in r.vector("E_mm", 2))
    foot = math.radians(r.number("foot_angle_deg"))
    if not -math.pi / 4 < foot < math.pi / 4:
        raise r.error("foot_angle_deg", "must lie between -45 and 45 degrees")
    hip_offset = tuple(x * 1e-3 for x in r.vector("hip_offset_mm", 2))
    r.done()
    dc = math.hypot(L["IC"], L["ID"])
    if abs(dc - L["DC"]) > _DC_TOLERANCE_M:
        raise r.error("DC_mm", f"the rocker D-I-C has a right angle at I, so DC must equal "
                      f"sqrt(IC^2 + ID^2) = {dc * 1e3:.3f} mm, got {L['DC'] * 1e3:.3f} mm")
    if L["FD"] != L["EG"]:
        raise r.error("FD_mm", f"DFGE is a parallelogram, so FD must equal EG "
                      f"({L['EG'] * 1e3} mm), got {L['FD'] * 1e3} mm")
    if math.dist(D, E) == 0:
        raise r.error("E_mm", "E coincides with D")
    return lk.Linkage(D=D, E=E, foot_angle=foot, hip_offset=hip_offset, **L)


def _read_rotation(r: _Reader, k: str) -> tuple[tuple[float, float, float], ...]:
    v = r.get(k)
    try:
        m = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise r.error(k, f"expected a 3x3 list of numbers, got {v!r}") from None
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise r.error(k, f"expected a 3x3 list of finite numbers, got {v!r}")
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or np.linalg.det(m) < 0:
        raise r.error(k, "must be a proper rotation (orthonormal rows, determinant +1)")
    return tuple(tuple(float(x) for x in row) for row in m)


def _per_leg(r: _Reader) -> dict[str, float]:
    out = {n: math.radians(r.number(n)) for n in LEG_NAMES}
    r.done()
    return out


def _read_leg(r: _Reader, name: str, stance_knee: float, stance_hip: float,
              controller: Controller = DEFAULT_CONTROLLER) -> Leg:
    hip_pos = tuple(x * 1e-3 for x in r.vector("hip_mm", 3))
    side = 1 if name.startswith("L") else -1
    if side * hip_pos[1] <= 0:
        raise r.error("hip_mm", f"a {'left' if side > 0 else 'right'} leg's hip must have "
                      f"y {'>' if side > 0 else '<'} 0 (REP-103: y is left), got {hip_pos[1] * 1e3} mm")
    knee_lim = tuple(math.radians(x) for x in r.interval("knee_limits_deg"))
    hip_lim = tuple(math.radians(x) for x in r.interval("hip_limits_deg"))
    if not (-math.pi / 2 < hip_lim[0] and hip_lim[1] < math.pi / 2):
        raise r.error("hip_limits_deg", "must lie strictly between -90 and 90 degrees")
    servos = {}
    for joint, lims in (("knee", knee_lim), ("hip", hip_lim)):
        servos[joint] = _read_servo(r.sub(f"{joint}_servo"), f"{name}.{joint}", lims, controller)
    r.done()
    where = r.where.replace("legs.", "stance.")
    for joint, value, lims in (("knee", stance_knee, knee_lim), ("hip", stance_hip, hip_lim)):
        if not lims[0] <= value <= lims[1]:
            raise ModelError(f"{r.path}: stance.{joint}_deg.{name}: {math.degrees(value):.2f} deg "
                             f"is outside {where}.{joint}_limits_deg "
                             f"[{math.degrees(lims[0]):.2f}, {math.degrees(lims[1]):.2f}]")
    return Leg(name=name, side=side, hip_position=hip_pos, knee_limits=knee_lim, hip_limits=hip_lim,
               knee_servo=servos["knee"], hip_servo=servos["hip"],
               stance_knee=stance_knee, stance_hip=stance_hip)


#: The largest magnitude a number may have, by the unit its key ends with: a hexapod is not
#: 10 m across, no joint turns more than a full turn, no servo pulse is 0.1 s long.
_MAGNITUDE_LIMITS = {"_mm": 10_000.0, "_deg": 360.0, "_us": 100_000.0, "_kg": 1_000.0,
                     "us_per_rad": 100_000.0, "_Nm": 1_000.0, "_fraction": 100.0}


def _check_magnitude(r: "_Reader", k: str, v: float) -> None:
    for suffix, limit in _MAGNITUDE_LIMITS.items():
        if k.endswith(suffix) and abs(v) > limit:
            raise r.error(k, f"{v!r} is absurd: more than {limit:g} in magnitude")


def _check_channels(path: str, legs: list, controller: Controller = DEFAULT_CONTROLLER) -> None:
    """Every joint on its own channel of the controller (two servos on one channel would both
    follow one pulse; a channel the controller lacks sends none)."""
    seen = {}
    for leg in legs:
        for joint in leg.joint_names:
            ch = leg.servo(joint).channel
            key = f"legs.{leg.name}.{joint}_servo.channel"
            if not controller.has_channel(ch):
                raise ModelError(f"{path}: {key}: channel {ch} of leg {leg.name}'s {joint} is beyond "
                                 f"the controller, {controller.describe()} (see [controller])")
            if ch in seen:
                raise ModelError(f"{path}: {key}: channel {ch} is already used by {seen[ch]}")
            seen[ch] = key
    for i, probe in enumerate(controller.clock_probes):
        if probe.channel in seen:
            raise ModelError(f"{path}: controller.clock_probes[{i}]: board {probe.board}'s output "
                             f"{probe.output} (channel {probe.channel}) drives a servo ({seen[probe.channel]}): "
                             f"wire a spare output to the GPIO line")


def _read_servo(r: _Reader, joint: str, limits: tuple[float, float],
                controller: Controller = DEFAULT_CONTROLLER) -> ServoCalibration:
    """One ``<joint>_servo`` table, for any joint; its pulse limits inside the controller's
    range and covering the joint ``limits`` (rad). Whether the channel is the controller's is
    :func:`_check_channels`'s (its message names the leg and the joint)."""
    ch = r.get("channel")
    if isinstance(ch, bool) or not isinstance(ch, int) or ch < 0:
        raise r.error("channel", f"expected a channel number >= 0, got {ch!r}")
    direction = r.get("direction")
    if direction not in (1, -1) or isinstance(direction, bool):
        raise r.error("direction", f"expected 1 or -1, got {direction!r}")
    lo, hi = r.number("min_us"), r.number("max_us")
    if not lo < hi:
        raise r.error("min_us", f"min_us must be less than max_us, got {lo} >= {hi}")
    if lo < controller.min_us or hi > controller.max_us:
        raise r.error("min_us", f"pulse limits [{lo}, {hi}] us leave the {controller.kind}'s range "
                      f"[{controller.min_us}, {controller.max_us}] us")
    cal = ServoCalibration(name=joint, channel=ch, neutral_us=r.number("neutral_us", positive=True),
                           neutral_angle=math.radians(r.number("neutral_deg")),
                           us_per_rad=r.number("us_per_rad", positive=True), direction=direction,
                           min_us=lo, max_us=hi, deadband_us=r.number("deadband_us"))
    if not 0 <= cal.deadband_us <= 50:
        raise r.error("deadband_us", f"expected 0-50 us, got {cal.deadband_us}")
    r.done()
    for a in limits:
        us = cal.pulse_us(a)
        if not lo - 1e-9 <= us <= hi + 1e-9:
            raise ModelError(
                f"{r.path}: {r.where}: joint limit {math.degrees(a):.2f} deg maps to {us:.1f} us, "
                f"outside the calibrated pulse limits [{lo}, {hi}] us: a command inside the joint "
                f"limits could leave the servo's limits")
    return cal


def _fix_branches(path: str, link: lk.Linkage, leg: Leg) -> lk.Linkage:
    branches = lk.assembly_branches(link, leg.stance_knee)
    if branches is None:
        raise ModelError(f"{path}: linkage: the mechanism does not assemble (or is ambiguous) at "
                         f"the stance knee angle {math.degrees(leg.stance_knee):.2f} deg of {leg.name}")
    return replace(link, rocker_branch=branches[0], crank_branch=branches[1])


def check_widened_knee_range(model: Model, margin: float) -> None:
    """The load-time geometry checks of every leg (:func:`load_model`: the linkage assembles,
    stays on its branch, keeps its transmission angle and moves the tip monotonically) over
    the knee range widened by ``margin`` (rad) at both ends: whether the mechanism still works
    where a servo can turn past its joint limits.

    Raises
    ------
    ModelError
        Naming the leg's ``knee_limits_deg`` and the first failing knee angle.
    """
    seen = set()
    for leg in model.legs:  # the legs share one linkage: one check per distinct knee range
        if leg.knee_limits not in seen:
            seen.add(leg.knee_limits)
            lo, hi = leg.knee_limits
            _check_leg_geometry(model.path, model.linkage, replace(leg, knee_limits=(lo - margin, hi + margin)))


def _check_leg_geometry(path: str, link: lk.Linkage, leg: Leg) -> None:
    """The linkage assembles, stays on its branch and moves the tip monotonically over the
    whole knee range of ``leg``; errors name the first failing angle."""
    key = f"legs.{leg.name}.knee_limits_deg"
    lo, hi = leg.knee_limits
    n = max(2, int(math.ceil((hi - lo) / _CHECK_STEP_RAD)) + 1)
    prev_w = None
    sign = 0.0
    for i in range(n):
        q = lo + (hi - lo) * i / (n - 1)
        at = f"at knee {math.degrees(q):.2f} deg"
        if abs(lk.rocker_cos_argument(link, q)) > 1.0:
            raise ModelError(f"{path}: {key}: the linkage does not assemble {at} "
                             f"(the coupler BC cannot reach the rocker DC)")
        beta = float(lk.arm_angle(link, q))
        if math.cos(beta) >= 0.0:
            raise ModelError(f"{path}: {key}: the parallelogram arm points inboard {at} "
                             f"(beta = {math.degrees(beta) % 360:.1f} deg, must be in (90, 270))")
        mu = lk.transmission_angle(link, q)
        if not _MIN_TRANSMISSION_RAD <= mu <= math.pi - _MIN_TRANSMISSION_RAD:
            raise ModelError(f"{path}: {key}: transmission angle {math.degrees(mu):.1f} deg {at} "
                             f"is within 20 deg of a dead point")
        back = float(lk.knee_from_arm(link, beta))
        if abs(math.remainder(back - q, 2 * math.pi)) > 1e-7:
            raise ModelError(f"{path}: {key}: the linkage changes assembly branch {at}")
        w = float(lk.tip(link, q)[1])
        if prev_w is not None:
            step = math.copysign(1.0, w - prev_w)
            if sign and step != sign:
                raise ModelError(f"{path}: {key}: the tip height turns {at}: "
                                 f"the full extension would not be at a knee limit")
            sign = step
        prev_w = w
