"""Fault injection on the twin: real faults at the bus, the port or in the physics.

``hexopt level --sim --fault NAME`` (repeatable) installs faults from :data:`FAULTS` on the
twin before the run; ``--list-faults`` prints them. A fault never touches the runner: it acts
where a real one would — on the emulated I²C bus (a transfer fails, the registers stop
updating, the chip resets), on the emulated Maestro or its pseudo-terminal (no answer, garbage
answers, the port disappears, an error sends the servos home), or in the physics (a servo
stalls, the body is pushed). What the runner makes of it is what is tested
(``tests/twin/test_faults_matrix.py``, ``make faults``).

When a fault strikes is read off the twin, never off the runner:

*run start*
    The twin time of the run's first IMU sample (the first block read of the data
    registers): the runner's gyro calibration begins there. It takes
    ``calibration_samples`` samples (:attr:`hexopt.runner.RunnerConfig.gyro_bias_samples`,
    100 = 1 s at 100 Hz); the first up-measurement ("levelling") begins after them.
*first move*
    The first Set Target or Set Multiple Targets the Maestro executes: the runner's first
    pose command (speed and acceleration settings come before it and do not count). On a
    PCA9685 twin: the first write of a board's LEDn registers after the run start (the rest
    pose before the run does not count; the host ramps, so a move is several such writes).
*mid-run*
    :data:`MID_RUN_DELAY_S` after the first move: the servos are on their way.

A fault belongs to one controller's twin (:attr:`FaultSpec.controller`): the Maestro's (the
default model) or the PCA9685's (``models/paper_hexapod_pca9685.toml``); one of the other is
refused in one line (:mod:`hexopt.sim.session`). The PCA9685 faults act on the boards'
emulators and on the one I²C bus they share with the MPU-6050 (:attr:`hexopt.emulators.i2c_bus.
I2cBus.transfer_hook`): ``pca9685-reset`` (the board's registers at their power-on values after
:data:`RESET_AFTER_COMMANDS` pose commands: a brown-out), ``pca9685-unplug`` (mid-run the board
answers nothing: ``OSError(121, 'Remote I/O error')``), ``pca9685-i2c-flaky`` (a share of the
transfers to any device on the bus fail, EIO or EREMOTEIO, before or after the device acts),
``pca9685-stuck`` (from the first move one knee's output keeps its pulse while its registers
take every command: nothing on the bus shows it).

``i2c-dead`` strikes :data:`DEAD_AFTER_S` (1 s) after the run's first sample, i.e. as the
1 s gyro calibration ends and the first up-measurement begins. (Counting the second from the
end of the calibration would miss the default scenario: the robot as drawn is levelled
0.72 s after its calibration.) ``push`` strikes at the start of the first up-measurement;
on the robot as drawn the body gives only ~0.03 mm under 10 N (rigid servos, feet that
stick), but the accelerometer sees a ~1.5 m/s² jolt, which is what the runner must ride out.

Faults combine (``--fault`` is repeatable) and each acts on its own; of two that rewrite the
same thing (``imu-constant`` and ``imu-dead``: the sample words) the later one wins.

Seeded: a fault that draws random numbers (``i2c-flaky``, ``maestro-garbage``,
``pca9685-i2c-flaky``) uses a generator seeded by the run's seed and the fault's name, so a run
is repeatable.

Every installed :class:`FaultSet` records when each fault struck (:meth:`FaultSet.records`);
:func:`observe` hands the installed sets (and through them the twin) to a caller that drove
the run in the same process (the tests). A caller that runs ``python -m hexopt`` in another
process (the fault matrix, :mod:`hexopt.bench.fault_matrix`) names a file in the environment
variable :data:`OBSERVATION_ENV`: at the end of the twin session the run's
:class:`Observation` is written there as JSON.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import zlib
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from hexopt.emulators.mpu6050_emulator import TransferFault
from hexopt.imu import registers as reg
from hexopt.robot.kinematics import tip_height
from hexopt.robot.leg_kinds import SERIAL_3DOF
from hexopt.robot.servo import PCA9685_OUTPUTS
from hexopt.servo import pca9685_registers as preg
from hexopt.servo import protocol as proto

#: Delay of the "mid-run" faults after the first move, s (the first move of the default
#: scenario takes ~0.12 s at the runner's Maestro speed limit).
MID_RUN_DELAY_S = 0.05
#: ``i2c-flaky``: probability that one I²C transfer fails.
FLAKY_PROBABILITY = 0.02
#: ``i2c-dead``: the bus dies this long after the run's first IMU sample, s.
DEAD_AFTER_S = 1.0
#: ``push``: force along body x, N, and how long it is applied, s.
PUSH_FORCE_N = 10.0
PUSH_DURATION_S = 0.2
#: ``pca9685-reset``: the board resets after this many pose commands of the run (writes of its
#: LEDn registers after the run start): the third step of the first move's host-side ramp.
RESET_AFTER_COMMANDS = 3
#: ``pca9685-i2c-flaky``: probability that one transfer to any device on the bus fails.
SHARED_FLAKY_PROBABILITY = 0.05

#: Slack on "at or after" a fault's time, s: twin times are sums of float steps.
_EPS_S = 1e-9

#: Commands that move a servo (what "nothing commanded after the fault" looks for).
MOVE_COMMANDS = (proto.SET_TARGET, proto.SET_MULTIPLE_TARGETS, proto.GO_HOME)
#: The environment variable naming the file a twin session writes its :class:`Observation`
#: to (unset: nothing is written).
OBSERVATION_ENV = "HEXOPT_FAULT_OBSERVATION"


class Fault:
    """One fault on one twin. Subclasses override the hooks they need.

    Attributes
    ----------
    name : str
    fired_at : float or None
        Twin time at which the fault struck, s (None: not yet).
    detail : str
        What exactly happened (which servo, how many transfers…).
    """

    name = ""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.fired_at = None
        self.detail = ""

    def install(self, twin, fs: "FaultSet") -> None:
        """Called once, before the twin settles."""

    def on_transfer(self, bus, fs: "FaultSet"):
        """Every I²C transfer (main thread): return a :class:`TransferFault` to fail it."""
        return None

    def on_bus_transfer(self, bus, address: int, writes: list, fs: "FaultSet"):
        """Every transfer on a PCA9685 twin's shared bus, to any device (``writes``: its
        write messages' bytes): return a :class:`TransferFault` to fail it."""
        return None

    def step(self, twin, fs: "FaultSet") -> None:
        """Start of every physics step (main thread)."""

    def _fire(self, t: float, detail: str = "") -> None:
        if self.fired_at is None:
            self.fired_at = float(t)
        if detail:
            self.detail = detail


class _MidRun(Fault):
    """Strikes once, :data:`MID_RUN_DELAY_S` after the first move."""

    def step(self, twin, fs):
        if self.fired_at is None and fs.first_move_t is not None \
                and twin.time >= fs.first_move_t + MID_RUN_DELAY_S - _EPS_S:
            self._fire(twin.time)
            self.strike(twin)

    def strike(self, twin) -> None:
        raise NotImplementedError


# -- I²C bus -------------------------------------------------------------------------------

class I2cFlaky(Fault):
    """Each transfer fails with EIO with probability :data:`FLAKY_PROBABILITY`; half of the
    failures before the chip acts (a NACK), half after it (the reply lost: a written register
    is written, a read INT_STATUS is cleared)."""

    name = "i2c-flaky"

    def __init__(self, rng):
        super().__init__(rng)
        self.failed = 0
        self.transfers = 0

    def on_transfer(self, bus, fs):
        self.transfers += 1
        if self.rng.random() >= FLAKY_PROBABILITY:
            return None
        self.failed += 1
        self._fire(bus.clock.now())
        self.detail = f"{self.failed} of {self.transfers} transfers failed with EIO"
        return TransferFault(errno.EIO, after=bool(self.rng.random() < 0.5))


class I2cDead(Fault):
    """Every transfer fails with EIO from :data:`DEAD_AFTER_S` after the run's first IMU
    sample on (the gyro calibration's 100 samples take 1 s: the bus dies as levelling
    begins)."""

    name = "i2c-dead"

    def on_transfer(self, bus, fs):
        if fs.first_sample_t is None:
            return None
        t = bus.clock.now()
        if t < fs.first_sample_t + DEAD_AFTER_S - _EPS_S:
            return None
        self._fire(t, f"bus dead {DEAD_AFTER_S:g} s after the first sample "
                      f"(t = {fs.first_sample_t:.3f} s)")
        return TransferFault(errno.EIO)


# -- the MPU-6050 ---------------------------------------------------------------------------

class ImuFrozen(Fault):
    """From the first move on the data registers hold their last sample and INT_STATUS's
    DATA_RDY stays clear."""

    name = "imu-frozen"

    def step(self, twin, fs):
        if self.fired_at is None and fs.first_move_t is not None:
            twin.i2c_bus.frozen = True
            self._fire(twin.time, "data registers frozen at the first move")


class ImuConstant(Fault):
    """From the start every sample reads exactly 1 g on IMU z, zero on the other axes and
    zero rate: no noise, no bias (the temperature stays live)."""

    name = "imu-constant"

    def install(self, twin, fs):
        bus = twin.i2c_bus

        def constant(t, words):
            if self.fired_at is None:
                self._fire(t, "every sample (0, 0, 1 g), rate 0")
            one_g = reg.ACCEL_LSB_PER_G[bus.accel_range_g]
            return [0, 0, one_g, words[3], 0, 0, 0]

        bus.sample_hook = constant


class ImuDead(Fault):
    """Every data register (0x3B–0x48: accelerometer, temperature, gyro) reads 0; the chip
    otherwise answers and configures normally."""

    name = "imu-dead"

    def install(self, twin, fs):
        def zeros(t, words):
            if self.fired_at is None:
                self._fire(t, "every data register reads 0")
            return [0] * len(words)

        twin.i2c_bus.sample_hook = zeros


class ImuReset(_MidRun):
    """Mid-run the chip resets by itself: asleep (PWR_MGMT_1 = 0x40), sample rate, DLPF and
    ranges back to their defaults (±2 g, ±250 °/s), data registers 0."""

    name = "imu-reset"

    def strike(self, twin):
        twin.i2c_bus.power_on_reset()
        self.detail = "power-on reset (asleep, registers at their reset values)"


# -- the Maestro ------------------------------------------------------------------------------

class MaestroSilent(_MidRun):
    """Mid-run the Maestro stops answering: bytes sent to it are neither executed nor
    answered (the pulses it was sending go on)."""

    name = "maestro-silent"

    def strike(self, twin):
        twin.maestro.silent = True
        self.detail = "no more replies, commands ignored"


class MaestroUnplug(_MidRun):
    """Mid-run the serial port disappears: the pty master closes, so every read and write
    of the driver fails with an I/O error (a USB cable pulled)."""

    name = "maestro-unplug"

    def strike(self, twin):
        twin.server.unplug()
        self.detail = "pty master closed"


class MaestroGarbage(_MidRun):
    """Mid-run every reply of the Maestro is replaced by as many random bytes."""

    name = "maestro-garbage"

    def strike(self, twin):
        twin.maestro.reply_hook = lambda reply: self.rng.bytes(len(reply))
        self.detail = "replies replaced by random bytes"


class MaestroHome(_MidRun):
    """Every servo channel set to "On startup or error: Go to" its start-up stance; mid-run
    a serial error (a stray byte: protocol error) sends every servo there, at its speed
    limit, as a real Maestro does."""

    name = "maestro-home"

    def install(self, twin, fs):
        targets = twin.maestro.targets_us()  # the stance the Maestro starts up with
        twin.maestro.home_us = {int(c): targets[c] for c in twin.servos.channels}

    def strike(self, twin):
        twin.maestro.feed(b"\x00")  # a data byte where a command byte is due
        self.detail = "serial protocol error: every servo sent home"


# -- physics --------------------------------------------------------------------------------

class ServoStall(Fault):
    """On the first move one knee servo stops halfway and stays there (a jammed gear; the
    Maestro has no feedback and reports the move done).

    The knee is the one whose foot the first move's command raises most (the leg shortens;
    :func:`_rising_servo`): stalled, that leg keeps carrying the body where it was and the body
    cannot take the commanded attitude. (A stall on a lengthening leg leaves that foot short of
    the ground; the other five feet then set the attitude as commanded, which no IMU can tell
    from a good move.) On 3-DOF legs it is the joint, of all eighteen, whose own commanded turn
    in the first move raises its foot most; the first move is the first step of the body's
    path, so that joint jams about where it stood. It stops halfway through its commanded turn,
    counted from where its shaft stands.
    """

    name = "servo-stall"

    def __init__(self, rng):
        super().__init__(rng)
        self._servo = None   # index in the twin's ServoBank
        self._half = None    # shaft angle where it stalls, rad
        self._sign = 0.0     # direction of the move
        self._plan = None    # (start, goal) shaft angles, rad

    def step(self, twin, fs):
        bank = twin.servos
        if self._servo is None:
            if fs.first_move_t is None:
                return
            before, goal = _angles(bank, fs.pulses_before_first_move), _angles(bank, twin.maestro.targets_us())
            self._servo = i = _rising_servo(twin.model, bank, before, goal)
            # halfway through the commanded turn, counted from where the shaft stands (a
            # loaded shaft stands short of its command by the servo's compliance)
            start, turn = float(bank.angle[i]), goal[i] - before[i]
            self._half = start + 0.5 * turn
            self._sign = math.copysign(1.0, turn)
            self._plan = (start, start + turn)
        if self.fired_at is None and (bank.angle[self._servo] - self._half) * self._sign >= 0:
            bank.blocked[self._servo] = True
            cal = bank.calibrations[self._servo]
            start, goal = self._plan
            self._fire(twin.time, f"{cal.name} (channel {cal.channel}) stalled at "
                                  f"{math.degrees(bank.angle[self._servo]):.2f} deg, on its way "
                                  f"from {math.degrees(start):.2f} to {math.degrees(goal):.2f} deg")


def _angles(bank, pulses) -> dict:
    """``{servo index: shaft angle, rad}`` that the pulses (channel order, µs) command, through
    the twin's servos as built."""
    return {i: cal.angle_rad(pulses[cal.channel]) for i, cal in enumerate(bank.calibrations)}


def _rising_servo(model, bank, before, goal) -> int:
    """The servo index whose commanded turn from ``before`` to ``goal`` (``{index: rad}``)
    raises its foot most: a knee of a rod-linkage robot (:func:`_knee_rises`), any joint of a
    3-DOF one (:func:`_serial_rises`). The move is the command's, not the shaft's: a loaded
    shaft stands short of its command (the servo's compliance as built), and that sag is no
    part of the move."""
    rises = (_serial_rises if model.leg_kind == SERIAL_3DOF else _knee_rises)(model, bank, before, goal)
    return max(rises, key=rises.get)


def _knee_rises(model, bank, before, goal) -> dict:
    """``{servo index: how far its commanded turn from ``before`` to ``goal`` raises its foot
    toward the body, m}`` of every knee of a rod-linkage robot (its hips turn the foot about
    the hip axis, level)."""
    out = {}
    for i, cal in enumerate(bank.calibrations):
        if cal.name.endswith(".knee"):
            leg = cal.name.split(".")[0]
            out[i] = float(tip_height(model, leg, goal[i]) - tip_height(model, leg, before[i]))
    return out


def _serial_rises(model, bank, before, goal) -> dict:
    """``{servo index: rise, m}`` of every joint of a 3-DOF robot: how far that joint's
    commanded turn alone, from ``before`` to ``goal``, raises its foot toward the body (body z;
    the leg's other joints as ``before`` commands them)."""
    from hexopt.robot.serial_leg import foot_position

    index = {cal.name: i for i, cal in enumerate(bank.calibrations)}
    out = {}
    for leg in model.legs:
        ids = [index[f"{leg.name}.{j}"] for j in leg.joint_names]
        now = [before[i] for i in ids]
        z0 = float(foot_position(leg, now)[2])
        for k, i in enumerate(ids):
            q = list(now)
            q[k] = goal[i]
            out[i] = float(foot_position(leg, q)[2]) - z0
    return out


class Push(Fault):
    """For :data:`PUSH_DURATION_S` from the start of the first up-measurement (after the
    gyro calibration's samples), :data:`PUSH_FORCE_N` along body x at the body's centre of
    mass (MuJoCo ``xfrc_applied``, following the body as it turns)."""

    name = "push"

    def step(self, twin, fs):
        if fs.levelling_t is None:
            return
        if self.fired_at is None:
            self._fire(twin.time, f"{PUSH_FORCE_N:g} N along body x for {PUSH_DURATION_S:g} s")
            self._body = twin.mj_model.body("body").id
        xfrc = twin.mj_data.xfrc_applied[self._body]
        if twin.time < self.fired_at + PUSH_DURATION_S - _EPS_S:
            xfrc[:3] = PUSH_FORCE_N * twin.body_rotation()[:, 0]
        else:
            xfrc[:3] = 0.0


# -- the PCA9685 boards and their bus ------------------------------------------------------

class Pca9685Reset(Fault):
    """After :data:`RESET_AFTER_COMMANDS` pose commands of the run, board 0's registers go to
    their power-on values (a brown-out of its logic supply): MODE1 0x11 (asleep, All Call),
    PRE_SCALE 30, every output full off. Its servos get no pulse until the driver starts it
    again (the twin's servos hold where they are; real ones would go limp)."""

    name = "pca9685-reset"

    def step(self, twin, fs):
        if self.fired_at is None and fs.board_moves >= RESET_AFTER_COMMANDS:
            board = twin.boards[0]
            board.power_on_reset()
            self._fire(twin.time, f"board 0x{board.address:02X} reset after {fs.board_moves} pose commands: "
                                  f"MODE1 0x{board.mode1:02X}, PRE_SCALE {board.prescale}, every output off")


class Pca9685Unplug(_MidRun):
    """Mid-run board 0 leaves the bus (its supply or SDA/SCL lost): every transfer to its
    address fails with ``OSError(121, 'Remote I/O error')``, as Linux's i2c-dev reports a NACK.
    Its outputs stop."""

    name = "pca9685-unplug"

    def strike(self, twin):
        board = twin.boards[0]
        board.present = False
        self.detail = f"board 0x{board.address:02X} gone from the bus: every transfer EREMOTEIO"


class Pca9685Flaky(Fault):
    """Each transfer on the shared bus, to the MPU-6050 or a board, fails with probability
    :data:`SHARED_FLAKY_PROBABILITY`, with EIO or EREMOTEIO (121) alike; half of the failures
    before the device acts (a NACK), half after it (the reply lost: a write still lands, an
    INT_STATUS read still clears DATA_RDY)."""

    name = "pca9685-i2c-flaky"

    def __init__(self, rng):
        super().__init__(rng)
        self.failed: dict = {}
        self.transfers = 0

    def on_bus_transfer(self, bus, address, writes, fs):
        self.transfers += 1
        if self.rng.random() >= SHARED_FLAKY_PROBABILITY:
            return None
        code = errno.EIO if self.rng.random() < 0.5 else errno.EREMOTEIO
        self.failed[address] = self.failed.get(address, 0) + 1
        self._fire(fs.twin.time)
        self.detail = (f"{sum(self.failed.values())} of {self.transfers} transfers failed (EIO or EREMOTEIO): "
                       + ", ".join(f"0x{a:02X} {n}" for a, n in sorted(self.failed.items())))
        return TransferFault(code, after=bool(self.rng.random() < 0.5))


class Pca9685Stuck(Fault):
    """From the first move on, the output of the knee whose foot that move raises most (on
    3-DOF legs the joint, as :class:`ServoStall` chooses it) keeps the pulse it had; its
    registers take every command and read back as written, so only the body's response can
    tell (the leg keeps carrying the body where it was, as a jammed servo's would)."""

    name = "pca9685-stuck"

    def step(self, twin, fs):
        if self.fired_at is not None or fs.first_move_t is None or fs.pulses_before_first_move is None:
            return
        bank, before = twin.servos, fs.pulses_before_first_move
        # the first move's pulses: the servos take them this step
        i = _rising_servo(twin.model, bank, _angles(bank, before), _angles(bank, twin.maestro.positions_us()))
        cal = bank.calibrations[i]
        board, output = divmod(cal.channel, PCA9685_OUTPUTS)
        us = twin.boards[board].stick(output, before[cal.channel])
        self._fire(twin.time, f"{cal.name} (channel {cal.channel}, board 0x{twin.boards[board].address:02X} "
                              f"output {output}) stuck at {us:.1f} us; its registers take every command")


# -- the registry -----------------------------------------------------------------------------

@dataclass(frozen=True)
class FaultSpec:
    """A named fault and what the fault matrix requires of a run with it.

    Attributes
    ----------
    name : str
        The ``--fault`` name.
    description : str
        One line, for ``--list-faults``.
    factory : callable
        ``factory(rng) -> Fault``.
    expected : {"done", "fault", "done_or_fault", "resync", "reinit", "retried"}
        ``done``: levelled, exit 0, true tilt in band. ``fault``: outcome "fault", exit 2,
        the message naming ``part``. ``done_or_fault``: either of those, never "done" with
        the true tilt out of band. ``resync``: levelled with the Maestro's errors in the
        summary. ``reinit``: levelled after the board that reset was started again (the
        summary's ``reinits``, a ``reinit`` log row, the reset among ``maestro_errors``).
        ``retried``: levelled, with the transfers tried again in the summary's ``i2c_retries``.
    part : tuple of str
        What a fault message must name (any one of them, case-insensitive).
    controller : {"maestro", "pca9685"}
        The twin it belongs to: the model's ``[controller] kind``.
    names : tuple of str
        What a fault message must also name, every one of them (case-insensitive).
    quiet : bool
        Nothing the robot can read shows the fault when it strikes (only the body's response
        does), so the fault matrix's "nothing commanded after the fault" counts from the run's
        ``fault`` row, not from the strike.
    quiet_on : tuple of str
        The leg kinds (``[legs] kind``) on which the fault is quiet as above though not on
        others: ``servo-stall`` on 3-DOF legs, whose move is a body path of many commands, so
        the joint jams while the rest of the path is still to be sent (on rod-linkage legs the
        move is one command, sent before it strikes).
    quiet_as_built : bool
        Quiet as above on the robot as built only: its compliant servos let the body turn
        72-97 % of the way with a knee jammed halfway (docs/faults.md), on both sides of what
        the response judge accepts (:data:`hexopt.levelling.response.RESPONSE_FRACTION`), so
        the first check after the strike may pass and the next one end the run.
    """

    name: str
    description: str
    factory: Callable[[np.random.Generator], Fault]
    expected: str
    part: tuple = ()
    controller: str = "maestro"
    names: tuple = ()
    quiet: bool = False
    quiet_on: tuple = ()
    quiet_as_built: bool = False


_IMU = ("IMU", "MPU-6050")
_MAESTRO = ("Maestro",)

FAULTS = {f.name: f for f in (
    FaultSpec("i2c-flaky", "2 % of I2C transfers fail with EIO at random (seeded), before or "
              "after the chip acts", I2cFlaky, "done"),
    FaultSpec("i2c-dead", f"the I2C bus fails for good (EIO) {DEAD_AFTER_S:g} s after the run's "
              "first IMU sample, as levelling begins", I2cDead, "fault", ("I2C bus", "I²C bus")),
    FaultSpec("imu-frozen", "from the first move the MPU-6050's data registers stop updating "
              "and DATA_RDY stays clear", ImuFrozen, "fault", _IMU),
    FaultSpec("imu-constant", "a noise-free constant reading from the start: 1 g on IMU z, "
              "zero rate", ImuConstant, "fault", _IMU),
    FaultSpec("imu-dead", "every MPU-6050 data register reads 0", ImuDead, "fault", _IMU),
    FaultSpec("imu-reset", "mid-run the MPU-6050 resets: asleep, sample rate, DLPF and ranges "
              "at their defaults", ImuReset, "done_or_fault", _IMU),
    FaultSpec("maestro-silent", "mid-run the Maestro stops answering (commands ignored)",
              MaestroSilent, "fault", _MAESTRO),
    FaultSpec("maestro-unplug", "mid-run the Maestro's serial port disappears (pty master "
              "closed: I/O errors)", MaestroUnplug, "fault", _MAESTRO),
    FaultSpec("maestro-garbage", "mid-run the Maestro's replies become random bytes",
              MaestroGarbage, "fault", _MAESTRO),
    FaultSpec("maestro-home", "channels set to 'On startup or error: Go to' the stance; mid-run "
              "a serial error sends every servo home", MaestroHome, "resync"),
    FaultSpec("servo-stall", "on the first move the knee (3-DOF: the joint) that raises its foot most "
              "stops halfway (jammed)",
              ServoStall, "fault", ("servo", "the body did not respond as commanded"),
              quiet_on=(SERIAL_3DOF,), quiet_as_built=True),
    FaultSpec("push", f"{PUSH_FORCE_N:g} N along body x at the body's centre for "
              f"{PUSH_DURATION_S:g} s during the first measurement", Push, "done"),
    FaultSpec("pca9685-reset", f"PCA9685 twin: after {RESET_AFTER_COMMANDS} pose commands board 0x40 resets "
              "(asleep, PRE_SCALE 30, outputs off: a brown-out)", Pca9685Reset, "reinit", controller="pca9685"),
    FaultSpec("pca9685-unplug", "PCA9685 twin: mid-run board 0x40 leaves the bus (every transfer: "
              "Remote I/O error)", Pca9685Unplug, "fault", ("PCA9685",), controller="pca9685",
              names=("0x40", "I2C bus", "Remote I/O error")),
    FaultSpec("pca9685-i2c-flaky", f"PCA9685 twin: {100 * SHARED_FLAKY_PROBABILITY:g} % of the transfers to "
              "any device on the shared bus fail (EIO or EREMOTEIO), before or after it acts",
              Pca9685Flaky, "retried", controller="pca9685"),
    FaultSpec("pca9685-stuck", "PCA9685 twin: from the first move the rising knee's (3-DOF: joint's) output "
              "keeps its pulse (registers fine)", Pca9685Stuck, "fault", ("servo", "the body did not respond as commanded"),
              controller="pca9685", quiet=True),
)}

#: The ``[controller] kind`` of each fault's twin.
CONTROLLERS = ("maestro", "pca9685")


def describe() -> str:
    """The ``--list-faults`` text: one line per fault, name and description."""
    width = max(map(len, FAULTS))
    return "\n".join(f"{name:<{width}}  {spec.description}" for name, spec in FAULTS.items())


class UnknownFaultError(ValueError):
    """A fault name that is not in :data:`FAULTS`."""


def check_names(names) -> tuple:
    """``names`` as a tuple, each checked against :data:`FAULTS` (:class:`UnknownFaultError`)."""
    names = tuple(names or ())
    for n in names:
        if n not in FAULTS:
            raise UnknownFaultError(f"unknown fault {n!r}; known: {', '.join(FAULTS)}")
    return names


# -- installing -------------------------------------------------------------------------------

_observers: list = []


@contextlib.contextmanager
def observe():
    """Collect every :class:`FaultSet` installed inside the block (and its twin).

    Examples
    --------
    >>> with observe() as installed:                       # doctest: +SKIP
    ...     hexopt.cli.main(["level", "--sim", "--fault", "push"])
    >>> installed[0].twin.body_tilt(), installed[0].records()
    """
    found = []
    _observers.append(found)
    try:
        yield found
    finally:
        _observers.remove(found)


@dataclass(frozen=True)
class Observation:
    """What the twin saw of one run, for judging it from outside the process.

    Attributes
    ----------
    true_tilt_deg : float
        The body's true tilt at the end of the run: the angle between body z and the
        vertical, deg.
    faults : tuple of dict
        :meth:`FaultSet.records` (``fault``, ``fired_at_s`` twin time s, ``detail``).
    move_commands : tuple of (float, int)
        Every move command the Maestro received (executed or heard while silent): twin
        time s, command byte.
    samples_delivered, data_reads : int
        The I²C bus's new motion samples delivered to the host and block reads of the data
        registers.
    """

    true_tilt_deg: float
    faults: tuple = ()
    move_commands: tuple = ()
    samples_delivered: int = 0
    data_reads: int = 0

    def records(self) -> list:
        """:attr:`faults` as a list (the :meth:`FaultSet.records` shape)."""
        return [dict(r) for r in self.faults]

    def move_commands_after(self, t: float) -> list:
        """The move commands after twin time ``t``: [(time s, command byte)], sorted."""
        return sorted((tc, cmd) for tc, cmd in self.move_commands if tc > t)

    def write(self, path) -> None:
        """Write as JSON to ``path``."""
        with open(path, "w") as f:
            json.dump(asdict(self), f)

    @classmethod
    def read(cls, path) -> "Observation":
        """The observation :meth:`write` wrote to ``path``.

        Raises
        ------
        OSError
            ``path`` cannot be read.
        ValueError
            It holds no observation.
        """
        with open(path) as f:
            d = json.load(f)
        try:
            return cls(true_tilt_deg=float(d["true_tilt_deg"]), faults=tuple(d["faults"]),
                       move_commands=tuple((float(t), int(c)) for t, c in d["move_commands"]),
                       samples_delivered=int(d["samples_delivered"]), data_reads=int(d["data_reads"]))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a fault observation ({exc})") from exc


class FaultSet:
    """The faults of one run, installed on one twin.

    Parameters
    ----------
    names : sequence of str
        Keys of :data:`FAULTS` (empty: no fault; the set still records the twin).
    seed : int
        The run's seed; each fault's generator is seeded by it and the fault's name.
    calibration_samples : int
        Samples of the runner's gyro calibration: levelling begins after them.

    Attributes
    ----------
    twin : hexopt.sim.Twin or None
        The twin, once installed.
    first_sample_t, levelling_t, first_move_t : float or None
        Twin times of the run's first IMU sample, of the first sample after the
        calibration's, and of the first move command (None: not yet).
    """

    def __init__(self, names=(), *, seed: int = 0, calibration_samples: int = 100):
        self.names = check_names(names)
        self.calibration_samples = int(calibration_samples)
        self.faults = [FAULTS[n].factory(np.random.default_rng((int(seed) & 0xFFFFFFFF,
                                                                 zlib.crc32(n.encode()))))
                       for n in self.names]
        self.twin = None
        self.first_sample_t = None
        self.levelling_t = None
        self.first_move_t = None
        #: A PCA9685 twin's pose commands that reached a board (acknowledged writes of its
        #: LEDn registers): [(twin time s, first register written)].
        self.board_commands: list = []
        #: Of those, how many came after the run start.
        self.board_moves = 0
        #: What the servos were commanded just before the run's first move (channel order), µs:
        #: a PCA9685 twin's boards' pulses, a Maestro's targets.
        self.pulses_before_first_move = None

    def install(self, twin) -> "FaultSet":
        """Hook the faults into ``twin`` (before it settles); returns ``self``. A PCA9685
        twin's bus is watched for pose commands even without faults (the observation's)."""
        self.twin = twin
        for found in _observers:
            found.append(self)
        if getattr(twin, "boards", None):
            self._board_addresses = frozenset(int(b.address) for b in twin.boards)
            twin.bus.transfer_hook = self._on_bus_transfer
        if not self.faults:
            return self
        twin.i2c_bus.transfer_hook = self._on_transfer
        twin.maestro.command_hook = self._on_command
        twin.faults = self
        for f in self.faults:
            f.install(twin, self)
        return self

    def _on_transfer(self, bus, _address):
        for f in self.faults:
            fault = f.on_transfer(bus, self)
            if fault is not None:
                return fault
        return None

    def _on_bus_transfer(self, bus, address, writes):
        """A PCA9685 twin's bus, before each transfer: the faults first; then a write of a
        board's LEDn registers that reaches it (not failed before the board acts, the board on
        the bus) is a pose command (the run's first after its start: the first move)."""
        fault = None
        for f in self.faults:
            fault = f.on_bus_transfer(bus, address, writes, self)
            if fault is not None:
                break
        if address not in self._board_addresses or (fault is not None and not fault.after):
            return fault
        if not getattr(bus.devices.get(address), "present", True):
            return fault
        for w in writes:
            if len(w) > 1 and preg.LED0_ON_L <= w[0] <= preg.LED_LAST:
                self.board_commands.append((self.twin.time, int(w[0])))
                if self.first_sample_t is not None:
                    if self.first_move_t is None:
                        self.first_move_t = self.twin.time
                        self.pulses_before_first_move = self.twin.maestro.positions_us()
                    self.board_moves += 1
        return fault

    def _on_command(self, _emulator, t, command, _data):
        # feeding thread; the lock-step barrier has the command processed before the
        # physics steps past its time, so step() sees it at the right instant
        if self.first_move_t is None and command in (proto.SET_TARGET, proto.SET_MULTIPLE_TARGETS):
            self.first_move_t = t

    def step(self, twin) -> None:
        """Called by the twin at the start of every physics step."""
        reads = twin.i2c_bus.data_reads
        if self.first_move_t is None and not getattr(twin, "boards", None):
            before = twin.maestro.targets_us()  # read first: the move may land meanwhile
            if self.first_move_t is None:
                self.pulses_before_first_move = before
        if self.first_sample_t is None and reads >= 1:
            self.first_sample_t = twin.time
        if self.levelling_t is None and reads >= self.calibration_samples:
            self.levelling_t = twin.time
        for f in self.faults:
            f.step(twin, self)

    def records(self) -> list:
        """``[{"fault", "fired_at_s", "detail"}]``, one per fault, in ``names`` order."""
        return [{"fault": n, "fired_at_s": f.fired_at, "detail": f.detail}
                for n, f in zip(self.names, self.faults)]

    def move_commands_after(self, t: float) -> list:
        """Move commands (Set Target, Set Multiple Targets, Go Home) the Maestro received
        after twin time ``t``: executed ones, and ones it heard while silent. On a PCA9685
        twin: the writes of a board's LEDn registers that reached it (:attr:`board_commands`;
        the all-off of a start or of ``limp`` is not a move).

        Returns
        -------
        list of (float, int)
            (time s, command byte; a board's first LEDn register written).
        """
        if getattr(self.twin, "boards", None):  # a PCA9685 twin: writes of the LEDn registers
            return sorted((tc, r) for tc, r in self.board_commands if tc > t)
        maestro = self.twin.maestro
        out = [(tc, cmd) for tc, cmd, _ in maestro.commands if tc > t and cmd in MOVE_COMMANDS]
        out += [(tc, b) for tc, data in maestro.ignored if tc > t
                for b in data if b in MOVE_COMMANDS]  # command bytes are the only ones >= 0x80
        return sorted(out)

    def observation(self) -> Observation:
        """What the twin saw of the run so far (once installed)."""
        bus = self.twin.i2c_bus
        return Observation(true_tilt_deg=math.degrees(self.twin.body_tilt()), faults=tuple(self.records()),
                           move_commands=tuple(self.move_commands_after(-math.inf)),
                           samples_delivered=int(bus.distinct_samples_delivered),
                           data_reads=int(bus.data_reads))

    def report(self) -> None:
        """Write :meth:`observation` to the file :data:`OBSERVATION_ENV` names (nothing when
        it is unset or the set was never installed)."""
        path = os.environ.get(OBSERVATION_ENV)
        if path and self.twin is not None:
            self.observation().write(path)
