"""Servo calibration: joint angle ↔ pulse, the one formula; the servo controller and its units.

::

    pulse_us = neutral_us + direction · us_per_rad · (angle − neutral_angle)

The functions take floats or NumPy arrays alike (the twin converts every channel at once);
:class:`ServoCalibration` is the model file's per-servo entry. The Maestro counts targets in
quarter-microseconds (1500 µs = 6000; Pololu Maestro user's guide, "Serial Servo Commands"):
:func:`quarter_us` is the only place a pulse is rounded to one. A PCA9685 counts a pulse in
4096ths of its PWM period (NXP PCA9685 data sheet §7.3.3): :func:`pwm_counts` is the only place
a pulse is rounded to a count, :func:`clock_tolerant_limits` the pulse limits to keep while its
clock is uncalibrated.

:class:`Controller` is the model file's ``[controller]``: which kind of board drives the servos
and how many channels it has. Channels are numbered globally across a controller's boards,
``board × outputs_per_board + output`` (two 16-output boards: channels 0–31; a Maestro is one
board, so its channel is its output).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

#: The Maestro's pulse range, µs: the widest Min/Max its channel settings allow; its firmware
#: clamps every target to the channel's Min/Max (Pololu Maestro user's guide, Channel Settings).
MAESTRO_MIN_US = 64.0
MAESTRO_MAX_US = 4080.0
#: Quarter-microseconds per microsecond: the unit of Set Target and Get Position.
QUARTERS_PER_US = 4
#: Stall torque of a standard analog servo at its shaft, N·m: [datasheet] Hitec HS-311,
#: 3.0 kg·cm at 4.8 V (no Futaba S3111 datasheet was found; the HS-311 is the standard servo
#: whose speed and dead band the twin uses). The one home of the figure: the model's
#: ``[servos] stall_torque_Nm`` defaults to it (:mod:`hexopt.robot.model`, the statics of
#: :mod:`hexopt.robot.statics`) and so does the as-built twin
#: (:attr:`hexopt.sim.as_built.AsBuiltSpec.stall_torque_nm`).
STANDARD_SERVO_STALL_TORQUE_NM = 3.0 * 9.80665e-2
#: No-load transit time of the standard servo, s per 60°: the Futaba S3111-class servo's 0.19
#: (at 4.8 V) that the twin's servos run at when the model gives no ``[servos]
#: speed_s_per_60deg`` (:data:`hexopt.sim.servo_model.S3111`), and what the walk's plan takes a
#: servo to turn in a tick then (:meth:`hexopt.walking.walker.WalkJob._check_tick_steps`).
STANDARD_SERVO_S_PER_60DEG = 0.19


def servo_speed_rad_s(s_per_60deg: float | None) -> float:
    """No-load shaft speed, rad/s, of a servo that turns 60° in ``s_per_60deg`` s (None: the
    standard servo's, :data:`STANDARD_SERVO_S_PER_60DEG`; 0.19 s -> 5.51 rad/s)."""
    return (math.pi / 3.0) / (STANDARD_SERVO_S_PER_60DEG if s_per_60deg is None else float(s_per_60deg))


#: Channel counts of the Pololu Maestro family: Micro Maestro 6, Mini Maestro 12, 18 and 24.
MAESTRO_CHANNEL_COUNTS = (6, 12, 18, 24)
#: The servo controllers hexopt drives (``[controller] kind``).
CONTROLLER_KINDS = ("maestro", "pca9685")
#: What the servo outputs do when a run faults (``[controller] on_fault``): ``hold`` the last
#: commanded pose (the default: limp servos drop the body), or go ``limp`` (no pulses).
ON_FAULT = ("hold", "limp")
#: NXP PCA9685 (product data sheet Rev. 4, 16 April 2015, "DS"): 16 outputs per board, a
#: 12-bit counter per PWM period (DS §7.3.3), the internal oscillator's nominal 25 MHz (DS
#: §7.3.5, "oscillator clock frequency of 25 MHz"), PRE_SCALE 3…255 (DS §7.3.5: "The hardware
#: forces a minimum value … at '3'"; an 8-bit register), an external clock of at most 50 MHz
#: (DS Table 15, f_EXTCLK).
PCA9685_OUTPUTS = 16
PCA9685_COUNTS = 4096
PCA9685_OSCILLATOR_HZ = 25e6
PCA9685_MAX_CLOCK_HZ = 50e6
PCA9685_PRESCALE_MIN, PCA9685_PRESCALE_MAX = 3, 255
#: The servos' frame rate when the model gives none, Hz: 50, what analog servos expect.
PCA9685_DEFAULT_FREQUENCY_HZ = 50.0
#: How far the internal oscillator may be off, as a fraction (±5 %). The data sheet gives no
#: tolerance for it (only "25 MHz", and f_EXTCLK for an external clock); ±5 % is the figure
#: reported from boards in use: PX4's PCA9685 driver (PX4-Autopilot pull request 27425:
#: "reported to have an accuracy of +- 5%", a board measured 1570 µs for 1500 µs, 4.6 %) and
#: Adafruit's measurements of four boards at 24.06–25.0 MHz (Adafruit-PWM-Servo-Driver-Library
#: pull request 72). Boards further off exist (Adafruit saw ~27 MHz, +8 %): calibrate the clock.
PCA9685_OSCILLATOR_TOLERANCE = 0.05
#: The Maestro's speed limit on every channel while levelling and calibrating, in its units of
#: (0.25 µs)/(10 ms): 80 is 2000 µs/s, about 200 °/s at 10 µs/°, under the S3111's ~300 °/s,
#: so the Maestro (not the servo) sets the pace and Get Moving State tells when a move is
#: over. One rule for the loop (:class:`hexopt.runner.RunnerConfig`) and the calibration
#: (:mod:`hexopt.calibration.procedure`).
SERVO_SPEED_LIMIT = 80


def angle_to_pulse(angle, neutral_us, neutral_angle, us_per_rad, direction):
    """Pulse (µs) for joint ``angle`` (rad); floats or arrays, not clamped."""
    return neutral_us + direction * us_per_rad * (angle - neutral_angle)


def pulse_to_angle(pulse_us, neutral_us, neutral_angle, us_per_rad, direction):
    """Joint angle (rad) for ``pulse_us`` (µs): the inverse of :func:`angle_to_pulse`."""
    return neutral_angle + (pulse_us - neutral_us) / (direction * us_per_rad)


def quarter_us(pulse_us: float, min_us: float = MAESTRO_MIN_US, max_us: float = MAESTRO_MAX_US) -> int:
    """The nearest quarter-µs to ``pulse_us`` that does not pass ``[min_us, max_us]``.

    Raises
    ------
    ValueError
        ``pulse_us`` is not finite (NaN never reaches a servo).
    """
    if not math.isfinite(pulse_us):
        raise ValueError(f"pulse {pulse_us} us is not finite")
    lo, hi = math.ceil(min_us * QUARTERS_PER_US), math.floor(max_us * QUARTERS_PER_US)
    return int(min(max(round(pulse_us * QUARTERS_PER_US), lo), hi))


def pca9685_prescale(oscillator_hz: float, frequency_hz: float) -> int:
    """PRE_SCALE for a PWM ``frequency_hz`` (Hz) from a clock of ``oscillator_hz`` (Hz):
    ``round(osc / (4096 · f)) − 1`` (DS §7.3.5, Equation 1; 25 MHz, 200 Hz gives 30).

    Raises
    ------
    ValueError
        The frequency needs a prescale outside 3…255 (the range it allows is in the message).
    """
    if not (math.isfinite(frequency_hz) and frequency_hz > 0 and math.isfinite(oscillator_hz)
            and oscillator_hz > 0):
        raise ValueError(f"frequency {frequency_hz!r} Hz and clock {oscillator_hz!r} Hz must be positive")
    value = round(oscillator_hz / (PCA9685_COUNTS * frequency_hz)) - 1
    if not PCA9685_PRESCALE_MIN <= value <= PCA9685_PRESCALE_MAX:
        lo = oscillator_hz / (PCA9685_COUNTS * (PCA9685_PRESCALE_MAX + 1))
        hi = oscillator_hz / (PCA9685_COUNTS * (PCA9685_PRESCALE_MIN + 1))
        raise ValueError(f"{frequency_hz:g} Hz needs PRE_SCALE {value}, outside "
                         f"{PCA9685_PRESCALE_MIN}-{PCA9685_PRESCALE_MAX}: a PCA9685 clocked at "
                         f"{oscillator_hz:g} Hz runs {lo:.1f}-{hi:.1f} Hz")
    return value


def pwm_count_us(prescale: int, oscillator_hz: float) -> float:
    """One count of a PCA9685's PWM counter, µs: ``(prescale + 1) / osc`` (a period is
    4096 counts: 4.88 µs at 50 Hz, prescale 121, 25 MHz)."""
    return 1e6 * (prescale + 1) / oscillator_hz


def pwm_counts(pulse_us: float, count_us: float, min_us: float = 0.0, max_us: float = math.inf) -> int:
    """The nearest whole count of ``count_us`` (µs) to ``pulse_us`` (µs) that does not pass
    ``[min_us, max_us]`` nor leave a PWM period (1…4095 counts): the PCA9685's one rounding,
    as :func:`quarter_us` is the Maestro's. Within the limits the error is at most half a count
    (more only where a limit is not a whole count and the nearest count lies past it).

    Raises
    ------
    ValueError
        ``pulse_us`` is not finite, or no whole count lies inside the limits.
    """
    if not math.isfinite(pulse_us):
        raise ValueError(f"pulse {pulse_us} us is not finite")
    lo = max(math.ceil(min_us / count_us - 1e-9), 1)
    hi = PCA9685_COUNTS - 1 if max_us / count_us >= PCA9685_COUNTS else math.floor(max_us / count_us + 1e-9)
    if lo > hi:
        raise ValueError(f"no count of {count_us:.4f} us lies in [{min_us}, {max_us}] us")
    return int(min(max(round(pulse_us / count_us), lo), hi))


def clock_tolerant_limits(min_us: float, max_us: float,
                          tolerance: float = PCA9685_OSCILLATOR_TOLERANCE) -> tuple[float, float]:
    """Pulse limits to command inside while a PCA9685's clock is known only to ±``tolerance``
    (a fraction of its frequency): every command in the returned ``[lo, hi]`` emits a pulse in
    ``[min_us, max_us]`` however the clock is off. A clock at ``(1 + e)`` times nominal emits a
    command ``c`` as ``c / (1 + e)`` (the counts are the host's, each count is ``1 + e`` times
    shorter), so ``lo = min · (1 + tol)`` and ``hi = max · (1 − tol)``: at ±5 % a 2400 µs
    command may emit 2526 µs, and 2400 µs shrinks to 2280 µs. Apply it to a servo with
    :func:`with_clock_tolerance`.

    Raises
    ------
    ValueError
        ``tolerance`` outside [0, 1), or the limits shrink to nothing.
    """
    if not 0 <= tolerance < 1:
        raise ValueError(f"tolerance must be in [0, 1), got {tolerance!r}")
    lo, hi = min_us * (1 + tolerance), max_us * (1 - tolerance)
    if not lo < hi:
        raise ValueError(f"pulse limits [{min_us}, {max_us}] us leave nothing at a clock "
                         f"tolerance of ±{100 * tolerance:g} %")
    return lo, hi


@dataclass(frozen=True)
class ServoCalibration:
    """How one Maestro channel maps to one joint (:func:`angle_to_pulse`).

    Attributes
    ----------
    name : str
        Joint name, ``"<LEG>.<joint>"`` (``"LF.knee"``).
    channel : int
        Controller channel, numbered globally across its boards (:class:`Controller`).
    neutral_us : float
        Pulse at ``neutral_angle``, µs.
    neutral_angle : float
        Joint angle at ``neutral_us``, rad.
    us_per_rad : float
        Pulse change per radian of joint rotation, µs/rad (> 0).
    direction : int
        +1 when a longer pulse turns the joint to a larger angle, −1 otherwise.
    min_us, max_us : float
        Pulse limits no command may leave, µs.
    deadband_us : float
        Full dead-band width of the servo, µs (0 if unknown): the runner aims half of it past
        each target so the servo stops on it (:mod:`hexopt.servo.deadband`).
    """

    name: str
    channel: int
    neutral_us: float
    neutral_angle: float
    us_per_rad: float
    direction: int
    min_us: float
    max_us: float
    deadband_us: float = 0.0

    def pulse_us(self, angle):
        """Pulse (µs) for joint angle ``angle`` (rad); not clamped."""
        return angle_to_pulse(angle, self.neutral_us, self.neutral_angle, self.us_per_rad, self.direction)

    def angle_rad(self, pulse_us):
        """Joint angle (rad) for pulse ``pulse_us`` (µs)."""
        return pulse_to_angle(pulse_us, self.neutral_us, self.neutral_angle, self.us_per_rad, self.direction)

    def in_pulse_limits(self, pulse_us: float) -> bool:
        """Whether ``pulse_us`` lies inside ``[min_us, max_us]`` (False for NaN)."""
        return self.min_us <= pulse_us <= self.max_us

    @property
    def leg_name(self) -> str:
        """The leg part of :attr:`name` (``"LF"``)."""
        return self.name.partition(".")[0]

    @property
    def joint_name(self) -> str:
        """The joint part of :attr:`name` (``"knee"``)."""
        return self.name.partition(".")[2]


def with_clock_tolerance(cal: ServoCalibration,
                         tolerance: float = PCA9685_OSCILLATOR_TOLERANCE) -> ServoCalibration:
    """``cal`` with its pulse limits shrunk by :func:`clock_tolerant_limits` (the rest as is):
    what to command through a PCA9685 whose clock has not been calibrated."""
    lo, hi = clock_tolerant_limits(cal.min_us, cal.max_us, tolerance)
    return replace(cal, min_us=lo, max_us=hi)


@dataclass(frozen=True)
class ClockProbe:
    """One PCA9685 output wired to a host GPIO line, so the host can time the board's frame
    against its own crystal (``[controller] clock_probes``, docs/pca9685.md "Measuring the
    clocks").

    Attributes
    ----------
    board : int
        The board (0 first, :attr:`Controller.addresses` order).
    output : int
        Its output the wire starts at (0-15; no servo on it).
    gpio_chip : str
        The host's GPIO character device, e.g. ``/dev/gpiochip0`` (a Raspberry Pi's header).
    gpio_line : int
        The line on that chip (a Pi's BCM GPIO number on ``gpiochip0``).
    """

    board: int
    output: int
    gpio_chip: str = "/dev/gpiochip0"
    gpio_line: int = 0

    @property
    def channel(self) -> int:
        """The output's global channel (board × 16 + output)."""
        return self.board * PCA9685_OUTPUTS + self.output


@dataclass(frozen=True)
class Controller:
    """The servo controller of a model (``[controller]``): its kind, boards and pulse range.

    Attributes
    ----------
    kind : str
        One of :data:`CONTROLLER_KINDS`.
    boards : int
        Boards the channels are spread over (≥ 1; a Maestro is one).
    outputs_per_board : int
        Servo outputs on each board (a Maestro's channel count; a PCA9685's 16).
    min_us, max_us : float
        The widest pulse range any channel can be given, µs (a PCA9685: 1 to 4095 counts at
        its frame rate by the nominal clock).
    addresses : tuple of int
        A PCA9685's 7-bit I²C address per board, board 0 first (empty for a Maestro).
    frequency_hz : float or None
        A PCA9685's PWM frame rate asked for, Hz (the rate it runs at is the prescale's).
    oscillator_hz : float or None
        A PCA9685's clock as the host takes it, Hz (nominal 25 MHz until calibrated).
    i2c_bus : int or None
        The I²C bus number of a PCA9685 (``/dev/i2c-N``), None: not given.
    on_fault : str
        One of :data:`ON_FAULT`: what the outputs do when a run faults.
    clock_probes : tuple of ClockProbe
        A PCA9685's outputs wired to host GPIO lines to time each board's clock (at most one
        per board; empty: the calibration fits the clocks from the tilt alone).

    Raises
    ------
    ValueError
        An unknown kind or ``on_fault``, fewer than one board or output, ``min_us >= max_us``,
        or a PCA9685 without one address per board.
    """

    kind: str = "maestro"
    boards: int = 1
    outputs_per_board: int = MAESTRO_CHANNEL_COUNTS[-1]
    min_us: float = MAESTRO_MIN_US
    max_us: float = MAESTRO_MAX_US
    addresses: tuple = ()
    frequency_hz: float | None = None
    oscillator_hz: float | None = None
    i2c_bus: int | None = None
    on_fault: str = "hold"
    clock_probes: tuple = ()

    def __post_init__(self):
        if self.kind not in CONTROLLER_KINDS:
            raise ValueError(f"unknown controller kind {self.kind!r} (known: {', '.join(CONTROLLER_KINDS)})")
        if self.on_fault not in ON_FAULT:
            raise ValueError(f"on_fault must be one of {', '.join(ON_FAULT)}, got {self.on_fault!r}")
        for k in ("boards", "outputs_per_board"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{k} must be a whole number >= 1, got {v!r}")
        if not self.min_us < self.max_us:
            raise ValueError(f"min_us must be less than max_us, got {self.min_us} >= {self.max_us}")
        if self.kind == "pca9685" and len(self.addresses) != self.boards:
            raise ValueError(f"a pca9685 needs one address per board: {self.boards} boards, "
                             f"addresses {list(self.addresses)}")

    @property
    def prescale(self) -> int | None:
        """A PCA9685's PRE_SCALE for :attr:`frequency_hz` at :attr:`oscillator_hz`; None for a
        controller without one."""
        if self.kind != "pca9685":
            return None
        return pca9685_prescale(self.oscillator_hz, self.frequency_hz)

    @property
    def channels(self) -> int:
        """Channels in all, numbered 0 … ``channels - 1`` across the boards."""
        return self.boards * self.outputs_per_board

    def has_channel(self, channel: int) -> bool:
        """Whether ``channel`` is one of this controller's."""
        return 0 <= channel < self.channels

    def board_output(self, channel: int) -> tuple[int, int]:
        """``(board, output)`` of a global ``channel``; ``ValueError`` beyond the controller."""
        if not self.has_channel(channel):
            raise ValueError(f"channel {channel} is beyond {self.describe()}")
        return divmod(channel, self.outputs_per_board)

    def channel(self, board: int, output: int) -> int:
        """The global channel of ``output`` on ``board``; ``ValueError`` if there is none."""
        if not (0 <= board < self.boards and 0 <= output < self.outputs_per_board):
            raise ValueError(f"board {board} output {output} is beyond {self.describe()}")
        return board * self.outputs_per_board + output

    def describe(self) -> str:
        """``"a 12-channel Maestro (channels 0-11)"``: for error messages."""
        boards = "" if self.boards == 1 else f"{self.boards} boards of {self.outputs_per_board}, "
        return f"a {self.channels}-channel {self.kind} ({boards}channels 0-{self.channels - 1})"


#: The controller of a model file without ``[controller]``: the largest Maestro, so every channel
#: such a file may name (0–23) is one of its.
DEFAULT_CONTROLLER = Controller()


class NamedJoints:
    """A leg's joints by name, for any leg kind: ``joint_names`` (a class attribute) and, per
    joint ``j``, the fields ``j_servo``, ``j_limits`` and ``stance_j`` of the leg's dataclass."""

    joint_names: tuple = ()

    def _joint(self, joint: str) -> str:
        if joint not in self.joint_names:
            raise KeyError(f"leg {self.name} has no joint {joint!r} (joints: {', '.join(self.joint_names)})")
        return joint

    def servo(self, joint: str) -> "ServoCalibration":
        """The servo calibration of ``joint``; ``KeyError`` naming the joints."""
        return getattr(self, f"{self._joint(joint)}_servo")

    def limits(self, joint: str) -> tuple[float, float]:
        """The (lo, hi) limits of ``joint``, rad."""
        return getattr(self, f"{self._joint(joint)}_limits")

    def stance_angle(self, joint: str) -> float:
        """The nominal stance angle of ``joint``, rad."""
        return getattr(self, f"stance_{self._joint(joint)}")

    @property
    def servos(self) -> tuple:
        """The leg's servo calibrations in :attr:`joint_names` order."""
        return tuple(self.servo(j) for j in self.joint_names)

    def with_joint(self, joint: str, *, servo: "ServoCalibration | None" = None,
                   limits: tuple[float, float] | None = None):
        """A copy (the leg is a dataclass) with ``joint``'s servo calibration and/or limits
        replaced."""
        from dataclasses import replace

        changes = {}
        if servo is not None:
            changes[f"{self._joint(joint)}_servo"] = servo
        if limits is not None:
            changes[f"{self._joint(joint)}_limits"] = tuple(limits)
        return replace(self, **changes)
