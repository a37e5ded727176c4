"""Hobby-servo model of the twin: Futaba S3111-like, every parameter in :class:`ServoParams`.

What a servo does here: it receives the pulse the (emulated) Maestro outputs on its channel,
turns it into a commanded joint angle through the model's calibration
(:func:`hexopt.robot.servo.pulse_to_angle`) and moves its output shaft toward it

* at most at the no-load speed (``speed_s_per_60deg``),
* slowing down in a proportional zone near the target (first-order lag ``time_constant_s``:
  speed = min(max speed, |error| / time constant)), as an analog servo's amplifier does,
* not at all while the error is inside the dead band: the shaft starts moving only when the
  error exceeds half the dead band width and stops as soon as it is back inside it. So a
  servo stops up to half a dead band short of its command, on the side it came from, and
  ignores command changes smaller than that (the servo's hysteresis).

A channel whose pulse is 0 (Maestro output off) holds its position.

As built (:mod:`hexopt.sim.as_built`), a bank may also have per-servo offsets and gains (a pulse
then means :func:`actual_angle` of the calibration's angle) and a stop point drawn inside the
dead band on each move (``stop_rng``); the torque-limited servos of the default twin are
:class:`hexopt.sim.loaded_servo.LoadedServoBank`.

The shaft angle is the joint angle of the model (knee θ, hip φ); the twin turns knee angles
into the parallelogram arm angle β (the four-bar, :func:`hexopt.robot.linkage.arm_angle`) and has
MuJoCo position actuators track them.

Numbers (no S3111 datasheet was found; these are the figures of comparable standard analog
servos): 0.19 s/60° at 4.8 V no load (Hitec HS-311: 0.19 s/60° at 4.8 V; Futaba S3003:
0.23 s/60° at 4.8 V, 0.19 s/60° at 6 V), dead band width 5 µs (HS-311 datasheet).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.robot.servo import STANDARD_SERVO_S_PER_60DEG, pulse_to_angle


@dataclass(frozen=True)
class ServoParams:
    """Parameters of one hobby servo.

    Attributes
    ----------
    name : str
        What the numbers describe.
    speed_s_per_60deg : float
        No-load transit time for 60° of shaft rotation, s.
    deadband_us : float
        Dead band width (full width), µs of pulse. The servo moves only when the commanded
        pulse is more than half of it away from its position.
    time_constant_s : float
        First-order lag of the proportional zone near the target, s (0: bang-bang at full
        speed until inside the dead band).
    """

    name: str = "Futaba S3111-like standard analog servo, 4.8 V"
    speed_s_per_60deg: float = STANDARD_SERVO_S_PER_60DEG
    deadband_us: float = 5.0
    time_constant_s: float = 0.02

    def __post_init__(self):
        if not self.speed_s_per_60deg > 0:
            raise ValueError(f"speed_s_per_60deg must be > 0, got {self.speed_s_per_60deg!r}")
        if not self.deadband_us >= 0:
            raise ValueError(f"deadband_us must be >= 0, got {self.deadband_us!r}")
        if not self.time_constant_s >= 0:
            raise ValueError(f"time_constant_s must be >= 0, got {self.time_constant_s!r}")

    @property
    def max_speed_rad_s(self) -> float:
        """No-load shaft speed, rad/s (0.19 s/60° -> 5.51 rad/s)."""
        return (math.pi / 3.0) / self.speed_s_per_60deg

    def deadband_half_rad(self, us_per_rad: float) -> float:
        """Half the dead band as a joint angle, rad, for a calibration of ``us_per_rad``."""
        return 0.5 * self.deadband_us / us_per_rad


#: The twin's default servo.
S3111 = ServoParams()


class ServoBank:
    """All servos of the robot, stepped together (vectorised).

    Parameters
    ----------
    calibrations : sequence of :class:`hexopt.robot.servo.ServoCalibration`
        One per servo (``model.servos``); their channels index the Maestro's pulses.
    params : ServoParams
        The servo type (all servos alike).
    initial_angles : array_like
        Start shaft angles, rad, one per calibration (the commands start there too).
    offset, gain : array_like, optional
        The servos as built (:mod:`hexopt.sim.as_built`): angle error at the neutral pulse
        (rad) and actual/nominal angle per µs, one per calibration; a pulse then means
        :func:`actual_angle` of the calibration's angle. Default: exactly the calibration.
    deadband_us : array_like, optional
        Each servo's own full dead band, µs (one per calibration: the validation family's
        robots, :attr:`hexopt.sim.as_built.AsBuilt.servo_deadband_us`). Default: every servo
        ``params.deadband_us``.
    stop_rng : numpy.random.Generator, optional
        Given: on each move the servo stops at a point drawn uniformly inside its dead band
        (an analog servo), not at the band's edge.
    """

    def __init__(self, calibrations, params: ServoParams, initial_angles, *, offset=None,
                 gain=None, deadband_us=None, stop_rng=None):
        self.calibrations = tuple(calibrations)
        self.params = params
        self.names = tuple(c.name for c in self.calibrations)
        self.channels = np.array([c.channel for c in self.calibrations], dtype=int)
        # the calibration's fields as arrays, for hexopt.robot.servo.pulse_to_angle
        self._cal = {f: np.array([getattr(c, f) for c in self.calibrations], float)
                     for f in ("neutral_us", "neutral_angle", "us_per_rad", "direction")}
        bands = [params.deadband_us] * len(self.calibrations) if deadband_us is None else list(deadband_us)
        if len(bands) != len(self.calibrations) or not all(b >= 0 for b in bands):
            raise ValueError(f"deadband_us must be {len(self.calibrations)} values >= 0, got {deadband_us!r}")
        self.deadband_half = np.array([0.5 * b / c.us_per_rad for b, c in zip(bands, self.calibrations)], float)
        self.angle = np.array(initial_angles, dtype=float).copy()
        if self.angle.shape != (len(self.calibrations),):
            raise ValueError(f"initial_angles must have {len(self.calibrations)} values, "
                             f"got shape {self.angle.shape}")
        self.command = self.angle.copy()
        self.moving = np.zeros(len(self.calibrations), dtype=bool)
        #: Per servo: the shaft is blocked where it stands (a stalled servo: jammed gear,
        #: overload) and follows no command; set by fault injection (:mod:`hexopt.sim.faults`).
        self.blocked = np.zeros(len(self.calibrations), dtype=bool)
        self._idle = False
        n = len(self.calibrations)
        self.offset = np.zeros(n) if offset is None else np.array(offset, float)
        self.gain = np.ones(n) if gain is None else np.array(gain, float)
        # an exact servo skips the map, so the robot as drawn stays bit for bit today's
        self._as_built_map = bool(np.any(self.offset != 0.0) or np.any(self.gain != 1.0))
        self._stop_rng = stop_rng
        self._dir = np.zeros(n)       # direction of the current move (random stop point)
        self._stop_err = np.zeros(n)  # command - angle where the current move ends, rad

    def set_pulses(self, pulses_us) -> None:
        """Take the Maestro's current output pulses (µs, indexed by channel; 0 = off)."""
        p = np.asarray(pulses_us, dtype=float)[self.channels]
        on = p > 0
        cmd = pulse_to_angle(p, **self._cal)
        if self._as_built_map:
            cmd = actual_angle(cmd, self._cal["neutral_angle"], self.offset, self.gain)
        self.command = np.where(on, cmd, self.command)
        self._idle = False

    def step(self, dt: float) -> np.ndarray:
        """Advance ``dt`` s. Returns a boolean mask of the servos whose angle changed."""
        if self._idle:  # nothing moving and no new command since: nothing to do
            return self.moving
        if self._stop_rng is not None:
            return self._step_random_stop(dt)
        err = self.command - self.angle
        aerr = np.abs(err)
        db = self.deadband_half
        # move while outside the dead band; stop as soon as inside it
        self.moving = aerr > db
        if not self.moving.any():
            self._idle = True
            return self.moving
        vmax = self.params.max_speed_rad_s
        tau = self.params.time_constant_s
        speed = np.minimum(vmax, aerr / tau) if tau > 0 else np.full_like(aerr, vmax)
        step = np.minimum(speed * dt, aerr) * np.sign(err)
        changed = self.moving & ~self.blocked
        self.angle = np.where(changed, self.angle + step, self.angle)
        # stop as soon as the error is inside the dead band
        self.moving = changed & (np.abs(self.command - self.angle) > db)
        return changed

    def _step_random_stop(self, dt: float) -> np.ndarray:
        """:meth:`step` with the stop point drawn inside the dead band on each move: a move
        starts when the error leaves the band and ends where ``command - angle`` reaches the
        drawn stop error (either side of the target); the speed stays at least the one at the
        band's edge, so a stop point past the target is reached."""
        db = self.deadband_half
        err = self.command - self.angle
        start = ~self.moving & (np.abs(err) > db)
        if start.any():
            self._dir[start] = np.sign(err[start])
            self._stop_err[start] = self._stop_rng.uniform(-1.0, 1.0, int(start.sum())) * db[start]
        togo = self._dir * (err - self._stop_err)
        self.moving = (self.moving | start) & (togo > 0)
        if not self.moving.any():
            self._idle = True
            return self.moving
        vmax = self.params.max_speed_rad_s
        tau = self.params.time_constant_s
        aerr = np.maximum(np.abs(err), db)
        speed = np.minimum(vmax, aerr / tau) if tau > 0 else np.full_like(aerr, vmax)
        arrive = speed * dt >= togo
        changed = self.moving & ~self.blocked
        self.angle = np.where(changed, np.where(arrive, self.command - self._stop_err,
                                                self.angle + speed * dt * self._dir), self.angle)
        self.moving = changed & ~arrive
        return changed


def actual_angle(nominal, neutral, offset, gain):
    """The as-built servo map: the true joint angle (rad) of a pulse whose angle by the
    model's calibration is ``nominal`` (rad): ``neutral + offset + gain · (nominal − neutral)``
    (offset: the error at the neutral pulse, rad; gain: actual / nominal angle change).
    Floats or arrays."""
    return neutral + offset + gain * (nominal - neutral)
