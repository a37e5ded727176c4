"""The hardware interface the loop runs behind: an IMU port and a servo port, as small
protocols the drivers implement (the MPU-6050 and the Maestro here; the twin's emulators speak
the same bytes behind them).

A servo controller declares what it can do beyond taking targets (:class:`ServoCapabilities`):
a Pololu Maestro reports positions, motion and errors and ramps at a set speed; a board that
only takes pulse widths declares none of it, and the loop falls back — host-side ramps for the
speed limit, the end of the ramp for the end of a move, the IMU for the body's response, and no
re-sync without a read-back (:mod:`hexopt.loop.commander`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@runtime_checkable
class ImuPort(Protocol):
    """What the loop reads: samples at a fixed rate, never stale (the driver waits for each
    DATA_RDY and raises :class:`~hexopt.imu.errors.ImuError` rather than repeat one)."""

    sample_rate_hz: float

    def read_samples(self, n: int, period: float | None = None) -> list:
        """``n`` new samples (each with ``t_s``, ``accel`` m/s², ``gyro`` rad/s, IMU axes, and
        ``temp_c``); ``period``: the pace while the servos move (None: the sensor's)."""


@dataclass(frozen=True)
class ServoCapabilities:
    """The optional parts of a servo controller.

    Attributes
    ----------
    positions : bool
        It reports the pulse it outputs on a channel (``get_position_us``): the re-sync.
    moving : bool
        It reports whether any servo is still ramping (``get_moving_state``).
    errors : bool
        It reports and clears its error flags (``get_error_names``).
    speed : bool
        It ramps every channel to its target at a set speed and acceleration (``set_speed``,
        ``set_acceleration``); without, the loop sends the ramp itself.
    """

    positions: bool = True
    moving: bool = True
    errors: bool = True
    speed: bool = True


#: A Pololu Maestro: every optional part.
MAESTRO = ServoCapabilities()
#: A controller that only takes targets.
TARGETS_ONLY = ServoCapabilities(positions=False, moving=False, errors=False, speed=False)


class ServoPort(Protocol):
    """What the loop commands. ``set_targets`` is the whole of the required part; the rest is
    called only where :func:`capabilities` says the controller has it. ``describe()`` names the
    controller in messages (default :func:`describe`), ``readback_source`` where a pose read
    back comes from (the log's ``pose`` row) and ``readback_step_us`` the coarsest step its
    read-back reports in (a Maestro the quarter-µs it was sent, so 0; a PCA9685 whole counts)."""

    def set_targets(self, targets: dict) -> None:
        """Set ``{channel: target in quarter-µs}`` at once."""

    def set_speed(self, channel: int, speed: int) -> None: ...

    def set_acceleration(self, channel: int, acceleration: int) -> None: ...

    def get_position_us(self, channel: int) -> float: ...

    def get_moving_state(self) -> bool: ...

    def get_error_names(self) -> list: ...

    def limp(self, channels) -> None:
        """No more pulses on ``channels`` (called after a fault only, and only when the model
        says ``[controller] on_fault = "limp"``)."""


def capabilities(servo) -> ServoCapabilities:
    """What ``servo`` declares (its ``capabilities`` attribute); a controller that declares
    nothing is taken for a Maestro-like one, with every part."""
    return getattr(servo, "capabilities", MAESTRO)


def describe(servo) -> str:
    """The controller ``servo`` is, for messages: its own ``describe()``, else a Maestro on its
    ``port_name``."""
    own = getattr(servo, "describe", None)
    return own() if callable(own) else f"Maestro on {getattr(servo, 'port_name', None) or '?'}"


def readback_source(servo) -> str:
    """Where a pose read back from ``servo`` comes from (default: the Maestro)."""
    return getattr(servo, "readback_source", None) or "the Maestro"


def readback_step_us(servo) -> float:
    """The coarsest step ``servo``'s read-back reports in, µs (default 0: what was sent)."""
    return float(getattr(servo, "readback_step_us", 0.0) or 0.0)
