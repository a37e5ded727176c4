"""NXP PCA9685 driver over an smbus2-shaped I²C bus: one or more 16-output boards as one servo
controller, channels numbered globally (``board × 16 + output``).

Reference: NXP PCA9685 product data sheet, Rev. 4 ("DS"); the register map is
:mod:`hexopt.servo.pca9685_registers`. Public drivers do the same steps (Adafruit's
``setPWMFreq``: sleep, PRE_SCALE, wake, wait, RESTART; pca9685-smbus2 on PyPI); this one adds
what a servo controller behind the loop needs:

- **Frame rate and counts.** PRE_SCALE = ``round(osc / (4096 f)) − 1`` (DS §7.3.5) with the
  board's clock as the host knows it (``oscillator_hz``: the nominal 25 MHz, or a calibrated
  value per board); one count is ``(PRE_SCALE + 1) / osc``. A quarter-µs target becomes a count
  in one place, :func:`hexopt.robot.servo.pwm_counts`, with the prescale actually written. A
  pulse is ON at count 0 and OFF after its counts (no staggering: a servo reads the width).
- **One transfer per board.** :meth:`Pca9685.set_targets` writes every changed output of a
  board in one auto-increment write through ``i2c_rdwr`` (an SMBus block is at most 32 bytes;
  sixteen outputs are 64), from the lowest changed output to the highest, outputs in between
  re-sent as they are. With MODE2 OCH = 0 the outputs change together at that STOP (DS §7.3.2).
- **A safe start.** A board that is asleep, reset or configured otherwise is started cold:
  every output full off first (ALL_LED_OFF_H bit 4, the "orderly shutdown" of DS §7.3.1.1),
  then sleep, PRE_SCALE (writable only asleep), wake, 500 µs for the oscillator, RESTART
  cleared, and everything read back. The outputs stay full off until the first pose: the
  channels of one command start at one STOP per board, and with ``channels`` given, none starts
  before every one of them has a target. A board found running with this driver's
  configuration (a previous run's :meth:`Pca9685.close` left its pose held) is adopted as it
  is: its outputs keep the pose, which reads back.
- **Read-back.** There is no servo position and no error register. :meth:`get_position_us`
  reads the LEDn registers: the pulse the board is set to emit, by the host's idea of its
  clock — not where the servo is, and not what a clock that is off really emits.
  :meth:`board_states` reads MODE1/MODE2/PRE_SCALE of every board and :func:`classify` says
  what they show: a board that reset (SLEEP or RESTART set, the prescale lost: a brown-out
  brings it back at its power-on values, asleep), one changed otherwise while awake, one that
  left the bus (its I/O error); :meth:`get_error_names` is the same as one message per board.
  A board that reset emits nothing until :meth:`reinitialise` starts it again (with
  ``restore``: the last pose sent, every output of the board at one STOP).
- **Retries.** Every transfer is idempotent (a write of the same registers with the same
  bytes, or a read: the PCA9685 has no register a read changes, and outputs change at the
  STOP), so a failed one is tried again, up to ``retries`` more times; :attr:`retries_used`
  counts them. After the last, :class:`Pca9685Error` names the board, the bus and the errno.
- **The end.** :meth:`close` leaves every output as it is: the boards run on their own clock,
  so the last pose is held (servos that went limp would drop the body). :meth:`limp` turns
  every output off.

Not done here: EXTCLK (the driver runs the internal clock; DS §7.3.1: EXTCLK is sticky until
a power cycle), the All Call and sub-addresses (All Call is switched off), OE.
"""

from __future__ import annotations

import errno as errno_mod
import os
import time
from dataclasses import dataclass

from hexopt.errors import HexoptError
from hexopt.hardware import ServoCapabilities
from hexopt.robot.servo import (PCA9685_COUNTS, PCA9685_DEFAULT_FREQUENCY_HZ, PCA9685_OSCILLATOR_HZ,
                                PCA9685_OSCILLATOR_TOLERANCE, PCA9685_OUTPUTS, QUARTERS_PER_US,
                                pca9685_prescale, pwm_count_us, pwm_counts)
from hexopt.servo import pca9685_registers as reg

#: What a PCA9685 can do behind the servo port: read back the pulse it is set to emit and its
#: mode registers (positions, errors); no moving flag, no speed ramps (the loop ramps).
PCA9685 = ServoCapabilities(positions=True, moving=False, errors=True, speed=False)
#: The oscillator's start-up after SLEEP is cleared, s (DS §7.3.1.1: "500 µs").
OSCILLATOR_START_S = 500e-6
#: MODE1 this driver runs a board with: awake, auto-increment, internal clock, no All Call.
RUN_MODE1 = reg.AI
#: MODE2: totem-pole outputs (servo inputs want a driven level), change on STOP, not inverted.
RUN_MODE2 = reg.OUTDRV
#: errnos that mean no device acknowledged the address (Linux i2c-dev: the Pi's bus driver
#: reports EREMOTEIO, "Remote I/O error"; others ENXIO).
_NO_DEVICE = (errno_mod.EREMOTEIO, errno_mod.ENXIO)
#: Extra attempts after a failed transfer (at most four in all, as the MPU-6050 driver's).
RETRIES = 3
#: Pause between two attempts, s (as the MPU-6050 driver's).
RETRY_DELAY_S = 0.002

#: What a board's mode registers show (:func:`classify`): running as this driver set it up;
#: reset (SLEEP or RESTART set, or PRE_SCALE not the one written: its outputs are stopped until
#: it is started again); changed otherwise while awake (another program on the bus?); gone
#: from the bus (its registers could not be read).
OK, RESET, CHANGED, ABSENT = "ok", "reset", "changed", "absent"


def classify(mode1: int, mode2: int, prescale: int, expected_prescale: int) -> str:
    """What a board's MODE1, MODE2 and PRE_SCALE say about it: :data:`OK`, :data:`RESET` or
    :data:`CHANGED` (module constants).

    A brown-out or a software reset brings a PCA9685 back at its power-on values (DS §7.3:
    MODE1 0x11, asleep; PRE_SCALE 30): SLEEP set. RESTART set means it was put to sleep while
    running and its outputs stay stopped until restarted; PRE_SCALE can only change while
    asleep (DS §7.3.5). Any of these: reset. Awake with the prescale written but another MODE1
    or MODE2 (auto-increment off, All Call or a sub-address on, EXTCLK, inverted or open-drain
    outputs): changed behind the driver's back.
    """
    if mode1 & (reg.SLEEP | reg.RESTART) or prescale != expected_prescale:
        return RESET
    if mode1 & ~(reg.SUB1 | reg.SUB2 | reg.SUB3 | reg.ALLCALL) != RUN_MODE1 or mode2 != RUN_MODE2:
        return CHANGED
    return OK


@dataclass(frozen=True)
class BoardState:
    """One board's mode registers as read (:meth:`Pca9685.board_states`).

    Attributes
    ----------
    board : int
        Its index (channel = board × 16 + output).
    where : str
        The board, its address and bus, for messages (``PCA9685 board 0 (0x40) on I2C bus 1``).
    kind : str
        :data:`OK`, :data:`RESET`, :data:`CHANGED` or :data:`ABSENT` (:func:`classify`).
    mode1, mode2, prescale : int or None
        What it reads (None: it could not be read).
    expected_prescale : int
        The PRE_SCALE the driver writes.
    reason : str
        An absent board's I/O error (``Remote I/O error``); else empty.
    errno : int or None
        That error's errno.
    """

    board: int
    where: str
    kind: str
    mode1: int | None = None
    mode2: int | None = None
    prescale: int | None = None
    expected_prescale: int = 0
    reason: str = ""
    errno: int | None = None

    def message(self) -> str:
        """One line: what the board shows (empty for :data:`OK`)."""
        if self.kind == OK:
            return ""
        if self.kind == ABSENT:
            return f"{self.where}: left the bus ({self.reason})"
        if self.kind == CHANGED:
            what = "not as configured (changed while awake)"
        elif self.mode1 & reg.SLEEP:
            what = "reset (asleep, outputs stopped)"
        elif self.mode1 & reg.RESTART:
            what = "reset (outputs stopped)"
        else:
            what = "reset (not as configured)"  # the prescale lost
        return (f"{self.where}: {what}: MODE1 0x{self.mode1:02X}, MODE2 0x{self.mode2:02X}, PRE_SCALE "
                f"{self.prescale} (wrote 0x{RUN_MODE1:02X}, 0x{RUN_MODE2:02X}, {self.expected_prescale})")


class Pca9685Error(HexoptError):
    """A PCA9685 cannot be used: it does not answer, or it does not read back as configured.

    The message names the bus and the address.

    Attributes
    ----------
    bus : int or str or None
        The I²C bus (``1`` for ``/dev/i2c-1``), when known.
    address : int or None
        The board's 7-bit address.
    errno : int or None
        The errno of the failed transfer, when there was one.
    """

    def __init__(self, message, *, bus=None, address=None, errno=None):
        super().__init__(message)
        self.bus, self.address, self.errno = bus, address, errno


def _i2c_msg():
    from smbus2 import i2c_msg  # imported here so a test's bus needs no smbus2 until it is used

    return i2c_msg


def _per_board(value, n: int, what: str) -> list[float]:
    values = [float(v) for v in value] if isinstance(value, (list, tuple)) else [float(value)] * n
    if len(values) != n:
        raise ValueError(f"{what}: {len(values)} values for {n} boards")
    return values


class Pca9685:
    """PCA9685 boards on one I²C bus as one servo controller (:class:`~hexopt.hardware.ServoPort`).

    Parameters
    ----------
    bus : int or smbus2.SMBus-like
        A bus number (opened as ``smbus2.SMBus(bus)``, closed by :meth:`close`) or an open bus
        with ``i2c_rdwr`` (the caller owns it).
    addresses : sequence of int
        Each board's 7-bit address, board 0 first (channel = board × 16 + output).
    frequency_hz : float, optional
        PWM frame rate asked for, Hz (default 50); it runs at what the prescale gives
        (:attr:`frame_us`).
    oscillator_hz : float or sequence of float, optional
        Each board's clock as the host knows it, Hz: the nominal 25 MHz, or calibrated values
        (:func:`hexopt.calibration.clock.driver_clock`).
    clock_tolerance : float or sequence of float, optional
        How far each board's real clock may be from ``oscillator_hz``, a fraction (default the
        internal oscillator's ±5 %, :data:`~hexopt.robot.servo.PCA9685_OSCILLATOR_TOLERANCE`;
        a calibrated clock's few σ). The driver does not use it: it tells the loop how far
        inside the pulse limits to command (:func:`hexopt.calibration.clock.clock_limited`).
    channels : iterable of int, optional
        The channels the robot uses. Given, no output of a cold-started board emits before each
        of them has had a target (the first pose complete); None: the first command's.
    bus_id : int or str, optional
        Bus number for messages (default: ``bus`` when it is a number).
    sleep : callable, optional
        ``sleep(seconds)``: the oscillator's start-up wait and the pause between attempts.
    retries : int, optional
        Extra attempts after a failed transfer (default :data:`RETRIES`: at most four).
    retry_delay_s : float, optional
        Pause between attempts, s.

    Attributes
    ----------
    retries_used : int
        Extra attempts made so far (a transfer that failed once and then went through: 1).

    Raises
    ------
    Pca9685Error
        A board does not answer, or does not read back what was written.
    ValueError
        An argument is out of range (a frame rate the prescale cannot make, a bad address).
    """

    capabilities = PCA9685
    #: Where a pose read back comes from (the log's ``pose`` row).
    readback_source = "the PCA9685 boards' registers"

    def __init__(self, bus, addresses=(0x40,), *, frequency_hz=PCA9685_DEFAULT_FREQUENCY_HZ,
                 oscillator_hz=PCA9685_OSCILLATOR_HZ, clock_tolerance=PCA9685_OSCILLATOR_TOLERANCE,
                 channels=None, bus_id=None, sleep=time.sleep, retries=RETRIES, retry_delay_s=RETRY_DELAY_S):
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ValueError(f"retries must be a whole number >= 0, got {retries!r}")
        self.retries, self.retry_delay_s, self.retries_used = retries, float(retry_delay_s), 0
        self.addresses = tuple(int(a) for a in addresses)
        if not self.addresses or len(set(self.addresses)) != len(self.addresses) \
                or not all(0x03 <= a <= 0x77 for a in self.addresses):
            raise ValueError(f"addresses must be distinct 7-bit addresses, got {list(addresses)}")
        n = len(self.addresses)
        self.oscillator_hz = _per_board(oscillator_hz, n, "oscillator_hz")
        self.clock_tolerance = _per_board(clock_tolerance, n, "clock_tolerance")
        if not all(0 <= t < 1 for t in self.clock_tolerance):
            raise ValueError(f"clock_tolerance must be fractions in [0, 1), got {self.clock_tolerance}")
        self.frequency_hz = float(frequency_hz)
        self._clocks(self.oscillator_hz)
        self._sleep = sleep
        self._owns_bus = isinstance(bus, int) and not isinstance(bus, bool)
        self.bus_id = bus if self._owns_bus and bus_id is None else bus_id
        self.bus = self._open(bus) if self._owns_bus else bus
        #: What each board's LEDn registers hold (64 bytes), as last written or read, and what
        #: they should hold; a command writes where the two differ.
        self._regs = [bytearray(reg.LED_STRIDE * PCA9685_OUTPUTS) for _ in range(n)]
        self._want = [bytearray(r) for r in self._regs]
        self._targets: dict[int, int] = {}  # channel -> counts (0: off) last asked for
        self._declared = set()
        for c in channels or ():
            self._board_output(c)
            self._declared.add(int(c))
        self._gate: set[int] = set()  # channels kept full off while the first pose is incomplete
        self._held: set[int] = set()  # the gated channels still without a target
        #: Per board: True when it was found running as configured and adopted as it was.
        self.warm = [self._start(b) for b in range(n)]

    def _clocks(self, oscillator_hz) -> None:
        """PRE_SCALE per board, and one count and one frame of each, µs, at ``oscillator_hz``."""
        self.prescales = [pca9685_prescale(osc, self.frequency_hz) for osc in oscillator_hz]
        self.count_us = [pwm_count_us(p, osc) for p, osc in zip(self.prescales, oscillator_hz)]
        self.frame_us = [PCA9685_COUNTS * c for c in self.count_us]

    def set_clocks(self, oscillator_hz, clock_tolerance) -> None:
        """Run each board at a clock measured since it was opened (Hz, per board; and how far
        it may still be off, fractions): every count from now on is by it, and a board whose
        PRE_SCALE changes is started cold again at the new one (its outputs off until the first
        pose). Only before the first pose: no channel the robot uses has a target yet.

        Raises
        ------
        ValueError
            A channel in use has a target already, or a value per board is missing.
        """
        used = sorted(set(self._targets) & self._declared)
        if used:
            raise ValueError(f"the clocks are set before the first pose; channel {used[0]} has a target")
        n = len(self.addresses)
        osc, tol = _per_board(oscillator_hz, n, "oscillator_hz"), _per_board(clock_tolerance, n, "clock_tolerance")
        before = list(self.prescales)
        self.oscillator_hz, self.clock_tolerance = osc, tol
        self._clocks(osc)
        for board in range(n):
            if self.prescales[board] != before[board]:
                self._cold_start(board)
                self.warm[board] = False

    @property
    def readback_step_us(self) -> float:
        """The read-back's step: the longest count of the boards, µs (4.88 at 50 Hz)."""
        return max(self.count_us)

    def describe(self) -> str:
        """The boards, for messages."""
        bus = "?" if self.bus_id is None else self.bus_id
        return f"PCA9685 {', '.join(f'0x{a:02X}' for a in self.addresses)} on I2C bus {bus}"

    # -- transport -----------------------------------------------------------------------------

    def _open(self, number):
        import smbus2

        try:
            return smbus2.SMBus(number)
        except OSError as exc:
            raise Pca9685Error(f"cannot open I2C bus {number} (/dev/i2c-{number}): {exc.strerror} "
                               f"(is I2C enabled, and may this user open it?)", bus=number,
                               errno=exc.errno) from exc

    def _where(self, board: int) -> str:
        bus = "?" if self.bus_id is None else self.bus_id
        return f"PCA9685 board {board} (0x{self.addresses[board]:02X}) on I2C bus {bus}"

    def _bus_error(self, board: int, what: str, exc: OSError, attempts: int = 1) -> Pca9685Error:
        reason = os.strerror(exc.errno) if exc.errno else str(exc)
        if exc.errno in _NO_DEVICE:
            bus = "N" if self.bus_id is None else self.bus_id
            hint = (f"no device acknowledges 0x{self.addresses[board]:02X}: check its power, SDA/SCL "
                    f"and address pins (`i2cdetect -y {bus}` lists what answers)")
        else:
            hint = "the bus failed mid-transfer (wiring, noise, or a device holding the bus?)"
        tried = f"; tried {attempts} times" if attempts > 1 else ""
        return Pca9685Error(f"{self._where(board)}: {what} failed ({reason}): {hint}{tried}", bus=self.bus_id,
                            address=self.addresses[board], errno=exc.errno)

    def _rdwr(self, board: int, what: str, *msgs) -> None:
        """One combined transfer, tried again up to :attr:`retries` times (every transfer of
        this driver is idempotent); a closed bus (EBADF) is not retried."""
        for attempt in range(self.retries + 1):
            try:
                self.bus.i2c_rdwr(*msgs)
                return
            except OSError as exc:
                if attempt == self.retries or exc.errno == errno_mod.EBADF:
                    raise self._bus_error(board, what, exc, attempt + 1) from exc
            self.retries_used += 1
            if self.retry_delay_s > 0:
                self._sleep(self.retry_delay_s)

    def _write(self, board: int, register: int, data) -> None:
        """One write transfer: ``register`` then ``data`` (auto-incrementing when MODE1 AI)."""
        msg = _i2c_msg().write(self.addresses[board], [register, *data])
        self._rdwr(board, f"write of {len(data)} byte(s) at 0x{register:02X}", msg)

    def _read(self, board: int, register: int, n: int = 1) -> list[int]:
        """``n`` bytes from ``register`` on (auto-increment must be on for n > 1)."""
        m = _i2c_msg()
        out = m.read(self.addresses[board], n)
        self._rdwr(board, f"read of {n} byte(s) at 0x{register:02X}", m.write(self.addresses[board], [register]), out)
        return list(out)

    def _read_modes(self, board: int) -> tuple[int, int, int]:
        """(MODE1, MODE2, PRE_SCALE) in one transfer, each register addressed on its own (so
        it reads right with auto-increment off, as at power-on)."""
        m, a = _i2c_msg(), self.addresses[board]
        reads = [m.read(a, 1) for _ in range(3)]
        msgs = [x for r, rd in zip((reg.MODE1, reg.MODE2, reg.PRE_SCALE), reads) for x in (m.write(a, [r]), rd)]
        self._rdwr(board, "read of MODE1, MODE2 and PRE_SCALE", *msgs)
        return tuple(list(rd)[0] for rd in reads)

    # -- start ---------------------------------------------------------------------------------

    def _start(self, board: int) -> bool:
        """Adopt a board that runs as configured (True), or start it cold (False)."""
        mode1, mode2, prescale = self._read_modes(board)
        if self._runs_as_configured(board, mode1, mode2, prescale):
            self._holds(board, bytes(self._read(board, reg.LED0_ON_L, len(self._regs[board]))))
            return True
        self._cold_start(board)
        return False

    def _runs_as_configured(self, board, mode1, mode2, prescale) -> bool:
        return (mode1 & ~(reg.SUB1 | reg.SUB2 | reg.SUB3 | reg.ALLCALL) == RUN_MODE1
                and mode2 == RUN_MODE2 and prescale == self.prescales[board])

    def _cold_start(self, board: int) -> None:
        """Every output full off, PRE_SCALE written asleep, woken, RESTART cleared, read back
        (DS §7.3.1.1 restart mode, §7.3.5)."""
        self._write(board, reg.ALL_LED_OFF_H, [reg.FULL])  # every output off before it sleeps
        self._write(board, reg.MODE1, [reg.SLEEP | reg.AI])
        self._write(board, reg.ALL_LED_ON_L, reg.led_bytes(0, 0, full_off=True))  # AI on now
        self._write(board, reg.PRE_SCALE, [self.prescales[board]])
        self._write(board, reg.MODE1, [RUN_MODE1, RUN_MODE2])  # wake; MODE2 follows (AI)
        self._sleep(OSCILLATOR_START_S)
        mode1, mode2, prescale = self._read_modes(board)
        if mode1 & reg.RESTART:
            self._write(board, reg.MODE1, [RUN_MODE1 | reg.RESTART])  # writing 1 clears it
            mode1, mode2, prescale = self._read_modes(board)
        if not self._runs_as_configured(board, mode1, mode2, prescale):
            raise Pca9685Error(
                f"{self._where(board)}: wrote MODE1 0x{RUN_MODE1:02X}, MODE2 0x{RUN_MODE2:02X}, PRE_SCALE "
                f"{self.prescales[board]}; reads 0x{mode1:02X}, 0x{mode2:02X}, {prescale} (is it a "
                f"PCA9685, and is no other device at this address?)",
                bus=self.bus_id, address=self.addresses[board])
        self._holds(board, bytes(reg.led_bytes(0, 0, full_off=True) * PCA9685_OUTPUTS))
        self._hold_off(board, self._declared)

    def _holds(self, board: int, data: bytes, start: int = 0) -> None:
        """The board's LEDn registers from byte ``start`` on hold ``data`` (written or read)."""
        self._regs[board][start:start + len(data)] = data
        self._want[board][start:start + len(data)] = data

    def _hold_off(self, board: int, channels) -> None:
        """Keep ``board``'s outputs among ``channels`` off until each has a (new) target."""
        mine = {c for c in channels if c // PCA9685_OUTPUTS == board}
        self._gate |= mine
        self._held |= mine

    def reinitialise(self, board: int, *, restore: bool = False) -> None:
        """Start ``board`` cold again (after :meth:`board_states` showed it reset): every output
        full off, PRE_SCALE written asleep, woken, RESTART cleared, read back. Its outputs then
        stay off until each of its channels in use has a new target; with ``restore``, the last
        target each was sent is written again at once, in one transfer, so they all start at
        its STOP (a channel that never had one keeps the board's outputs off, as at a cold
        start)."""
        self._cold_start(board)
        self._hold_off(board, set(self._targets) | self._declared)
        if restore:
            mine = {ch: n for ch, n in self._targets.items() if ch // PCA9685_OUTPUTS == board}
            if mine:
                self._apply(mine)

    # -- the servo port ------------------------------------------------------------------------

    def _board_output(self, channel: int) -> tuple[int, int]:
        if isinstance(channel, bool) or not isinstance(channel, int) \
                or not 0 <= channel < PCA9685_OUTPUTS * len(self.addresses):
            raise ValueError(f"channel {channel!r} is not one of {len(self.addresses)} PCA9685 "
                             f"board(s)' channels 0-{PCA9685_OUTPUTS * len(self.addresses) - 1}")
        return divmod(channel, PCA9685_OUTPUTS)

    def counts(self, channel: int, target_q: int) -> int:
        """The counts a quarter-µs target becomes on ``channel``'s board (0: off, as a
        Maestro's target 0 stops the pulses)."""
        board, _ = self._board_output(channel)
        if isinstance(target_q, bool) or not isinstance(target_q, int) or target_q < 0:
            raise ValueError(f"target {target_q!r} for channel {channel} is not a quarter-us count >= 0")
        if target_q == 0:
            return 0
        return pwm_counts(target_q / QUARTERS_PER_US, self.count_us[board])

    def count_size_us(self, channel: int) -> float:
        """One count of ``channel``'s board, µs by the host's clock (the step a pulse on it can
        take: :func:`hexopt.levelling.count_choice.choose_pulses`)."""
        return self.count_us[self._board_output(channel)[0]]

    def emitted_us(self, channel: int, target_q: int) -> float:
        """The pulse a quarter-µs target is emitted as on ``channel``, µs by the host's clock:
        its whole counts × the board's count (what the calibration models as commanded)."""
        return self.counts(channel, target_q) * self.count_us[self._board_output(channel)[0]]

    def set_targets(self, targets: dict) -> None:
        """Set ``{channel: target in quarter-µs}``: one write transfer per board whose
        registers change (none for a board whose outputs stay as they are).

        Raises
        ------
        ValueError
            A channel beyond the boards or a target that is not a whole quarter-µs ≥ 0:
            nothing is sent.
        Pca9685Error
            A board's transfer failed (the boards before it have their new pulses).
        """
        self._apply({int(ch): self.counts(int(ch), q) for ch, q in targets.items()})

    def _apply(self, counts: dict) -> None:
        """Set ``{channel: counts}`` (0: off), the gate of a cold-started board obeyed, and write
        what changed (:meth:`_flush`)."""
        self._targets.update(counts)
        self._held -= set(counts)
        channels = set(counts)
        if not self._held:  # the first pose is complete: the gated outputs start with it
            channels |= self._gate & set(self._targets)
            self._gate = set()
        for ch in channels:
            board, out = divmod(ch, PCA9685_OUTPUTS)
            n = self._targets[ch]
            self._want[board][reg.LED_STRIDE * out:reg.LED_STRIDE * (out + 1)] = \
                bytes(reg.led_bytes(0, n, full_off=n == 0 or ch in self._gate))
        for board in range(len(self.addresses)):
            self._flush(board)

    def _flush(self, board: int) -> None:
        """Write the board's outputs whose wanted registers differ from what it holds, in one
        transfer from the lowest to the highest."""
        want, have = self._want[board], self._regs[board]
        changed = [o for o in range(PCA9685_OUTPUTS)
                   if want[reg.LED_STRIDE * o:reg.LED_STRIDE * (o + 1)] != have[reg.LED_STRIDE * o:reg.LED_STRIDE * (o + 1)]]
        if not changed:
            return
        lo, hi = reg.LED_STRIDE * changed[0], reg.LED_STRIDE * (changed[-1] + 1)
        self._write(board, reg.LED0_ON_L + lo, list(want[lo:hi]))
        have[lo:hi] = want[lo:hi]

    def get_position_us(self, channel: int) -> float:
        """The pulse ``channel`` is set to emit, µs, read back from its LEDn registers: counts ×
        the host's count length (0.0 when full off; a full frame when full on). Not the
        servo's position, and by the nominal or calibrated clock, not the board's real one."""
        board, out = self._board_output(channel)
        data = self._read(board, reg.led_register(out), reg.LED_STRIDE)
        self._holds(board, bytes(data), reg.LED_STRIDE * out)
        return reg.high_counts(data) * self.count_us[board]

    def board_states(self) -> list:
        """Every board's MODE1, MODE2 and PRE_SCALE, read (one combined transfer a board, with
        the retries) and classified (:func:`classify`): a :class:`BoardState` per board, board
        order; a board whose registers cannot be read is :data:`ABSENT`, with its I/O error.
        Reading clears nothing: a reset board reads so until :meth:`reinitialise`."""
        out = []
        for board in range(len(self.addresses)):
            where, expected = self._where(board), self.prescales[board]
            try:
                mode1, mode2, prescale = self._read_modes(board)
            except Pca9685Error as exc:
                reason = os.strerror(exc.errno) if exc.errno else str(exc)
                out.append(BoardState(board, where, ABSENT, expected_prescale=expected, reason=reason,
                                      errno=exc.errno))
                continue
            out.append(BoardState(board, where, classify(mode1, mode2, prescale, expected), mode1, mode2,
                                  prescale, expected))
        return out

    def get_error_names(self) -> list:
        """One message per board that reset (MODE1 SLEEP or RESTART set, the prescale lost),
        was changed while awake (auto-increment off, EXTCLK switched on, …) or left the bus (its
        I/O error, with bus and address): :meth:`board_states` as messages. Reading clears
        nothing: a reset board is reported until :meth:`reinitialise`."""
        return [st.message() for st in self.board_states() if st.kind != OK]

    def limp(self, channels=None) -> None:
        """Every output of every board full off (ALL_LED_OFF_H bit 4): the servos go limp.
        ``channels`` is taken for the Maestro's signature (:meth:`hexopt.servo.Maestro.limp`):
        one ALL_LED write a board turns every output off, the spare ones included."""
        for board in range(len(self.addresses)):
            self._write(board, reg.ALL_LED_OFF_H, [reg.FULL])
            for regs in (self._regs[board], self._want[board]):
                regs[3::reg.LED_STRIDE] = bytes([reg.FULL]) * PCA9685_OUTPUTS

    def close(self) -> None:
        """Release the bus (closed if this driver opened it). The outputs are left as they are:
        each board keeps emitting the last pose on its own clock (call :meth:`limp` first for
        limp servos)."""
        if self._owns_bus:
            self.bus.close()
