"""Measuring each servo's dead band on the robot: the runtime side of
:mod:`hexopt.calibration.deadband` (:meth:`hexopt.calibration.procedure.Calibrator.run_deadbands`).

For each servo whose move turns the body (:func:`measured_joints`: the rod-linkage robot's
knees, a 3-DOF robot's femurs; a hip or coxa swings its foot along the floor and the body does
not turn), the others holding their pulses, on the robot standing still on its feet:

1. a still second: the gyro's bias;
2. the axis: the pulse down by :data:`AXIS_US` and back up at the controller's speed limit;
   the body's turn over the way back (a few tenths of a degree) is the direction, in the body's
   x-y plane, that the servo turns the body for an increasing pulse; then :data:`HOLD_S` and
   another still second: the bias again and the gyro's noise per window (:data:`WINDOW_S`);
3. the probe (:class:`~hexopt.calibration.deadband.BandProbe`): each step's pulse sent, the
   gyro integrated over one window and projected on the axis, until the pattern's triggers
   are found (:func:`~hexopt.calibration.deadband.fit_band` turns them into the band);
4. the pulse back where it was (from below, as the pose steps approach).

A PCA9685 board's pulse moves in whole counts of its clock (4.88 µs at 50 Hz, a band's worth):
its servos' bands are not measured (the model's figure stays; docs/calibration.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.calibration import deadband as db
from hexopt.robot.servo import QUARTERS_PER_US

#: One probe window, s: the command's ramp (one step: 20 ms at the speed limit), the servo's
#: move (tens of ms) and most of the body's settling (the loaded servos creep on for a few
#: tenths of a second: the part past the window is lost, in proportion, which the fitted
#: scale absorbs).
WINDOW_S = 0.25
#: The still window before each servo, s: the gyro's bias and the windows' noise.
BIAS_S = 1.0
#: Hold after a move is seen, s: the body sways on its feet for about a second (a half-second
#: period on the paper's robot, on the twin); the move's net turn is the mean over its second half.
HOLD_S = 1.0
#: The drift left in the windows is the median of this many of the last ones without a move.
DRIFT_WINDOWS = 8
#: Give up waiting for a still second after this long, s.
TIMEOUT_S = 10.0
#: The axis move, µs (about 2° of knee: some 0.2° of body turn on the paper's robot).
AXIS_US = 20.0
#: Wait after the axis move's return, s (the move's ramp is inside it).
AXIS_WINDOW_S = 1.5
#: The axis move must turn the body by this many windows' noise σ, else the servo's band is not
#: observable (its move does not turn the body).
AXIS_MIN_SIGMAS = 20.0
#: The joints measured per leg kind (their move tilts the body).
MEASURED = {"knee": True, "femur": True}


@dataclass(frozen=True)
class ServoBand:
    """One servo's measured dead band (:class:`~hexopt.calibration.deadband.BandEstimate`) by
    name (``"LF.knee"``), or why it is missing (``estimate`` None, ``note`` says)."""

    name: str
    estimate: db.BandEstimate | None
    note: str = ""
    #: How long it took, s.
    seconds: float = 0.0
    #: The moves seen (:class:`~hexopt.calibration.deadband.Trigger`), for the log.
    triggers: tuple = ()


def measured_joints(model) -> tuple[str, ...]:
    """The joints whose dead band the calibration measures on ``model``: the knees, or a 3-DOF
    robot's femurs; none on PCA9685 boards (a count of their clock is a band wide)."""
    from hexopt.calibration import clock

    if clock.is_pca9685(model):
        return ()
    return tuple(j for j in model.legs[0].joint_names if MEASURED.get(j))


class BandSteps:
    """Drives :class:`~hexopt.calibration.deadband.BandProbe` on each measured servo through a
    :class:`~hexopt.calibration.procedure.Calibrator`'s controller and IMU."""

    def __init__(self, cal):
        self.cal = cal
        self.rate = cal.imu.sample_rate_hz
        self.window_n = max(5, round(WINDOW_S * self.rate))
        #: IMU axes -> body axes: the turn about body x and y
        self.rotation = np.asarray(cal.model.imu_rotation, float)

    def run(self, names=None) -> list[ServoBand]:
        """Every measured servo in turn (:func:`measured_joints`; ``names``: only those of them)."""
        joints = measured_joints(self.cal.model)
        return [self.one(servo, limits) for kind, _, servo, limits in self.cal.servo_map.joints
                if kind in joints and (names is None or servo.name in names)]

    def _turns(self, n: int, bias) -> tuple[np.ndarray, np.ndarray]:
        """Read ``n`` samples: (each sample's body rate about x and y minus ``bias``, rad/s (n, 2);
        the window's turn, rad (2,))."""
        g = np.array([s.gyro for s in self.cal.imu.read_samples(n)], float) @ self.rotation.T
        rates = g[:, :2] - (0.0 if bias is None else bias)
        return rates, rates.sum(axis=0) / self.rate

    def _send(self, channel: int, us: float) -> None:
        """``us`` (µs, to the quarter-µs) to one channel, through the calibrator's ramp."""
        self.cal._send({channel: int(round(us * QUARTERS_PER_US))})

    def one(self, servo, joint_limits) -> ServoBand:
        """Measure ``servo`` (:class:`hexopt.robot.servo.ServoCalibration`; its joint's limits
        ``joint_limits``, rad), the others holding their pulses."""
        cal, ch, name = self.cal, servo.channel, servo.name
        t0 = cal.now()
        start = self._held_us(servo)
        lo, hi = self._pulse_window(servo, joint_limits)
        bias, _ = self._bias()
        self._send(ch, max(lo, start - AXIS_US))
        self._turns(round(AXIS_WINDOW_S * self.rate), bias)
        self._send(ch, start)
        _, axis_turn = self._turns(round(AXIS_WINDOW_S * self.rate), bias)
        cal.sleep(HOLD_S)  # the loaded servos creep on after the axis move: the probe starts still
        bias, sigma = self._bias()
        size = float(np.linalg.norm(axis_turn))
        if size < AXIS_MIN_SIGMAS * sigma:
            return ServoBand(name, None, f"the body hardly turns with it ({math.degrees(size):.3f} deg for "
                             f"{AXIS_US:g} us): not observable", cal.now() - t0)
        probe = db.BandProbe(start_us=start, threshold_rad=db.DETECT_SIGMAS * sigma, limits_us=(lo, hi))
        self._probe(probe, ch, bias, axis_turn / size)
        self._send(ch, max(lo, start - AXIS_US / 4))  # back where it was, from below
        cal.sleep(AXIS_WINDOW_S / 2)
        self._send(ch, start)
        cal.sleep(HOLD_S)
        # a move's net turn sums its window and, on average, three quarters of the hold
        est = probe.estimate(sigma * math.sqrt(1.0 + 0.75 * HOLD_S / WINDOW_S))
        note = "" if est is not None else (f"too few moves seen ({len(probe.triggers)} triggers"
                                           + (f"; stopped at {probe.stopped}" if probe.stopped else "") + ")")
        return ServoBand(name, est, note, cal.now() - t0, tuple(probe.triggers))

    def _probe(self, probe, ch: int, bias, axis) -> None:
        """Run ``probe`` to its end: each step's window; after a move, :data:`HOLD_S` more and
        the move's net turn, the mean of the body's turn since the step over the hold's second
        half (the body sways on its feet for a second or so after a move: one window sees its
        first swing, which detects the move well but is not the move's size). The windows
        without a move give the drift left (what the still second's bias missed, and the
        loaded servos' creep): the median of the last :data:`DRIFT_WINDOWS` is taken out."""
        still = []
        while not probe.done:
            self._send(ch, probe.command_us)
            rates, turn = self._turns(self.window_n, bias)
            drift = float(np.median(still[-DRIFT_WINDOWS:])) / self.window_n if len(still) >= 3 else 0.0
            along = float(turn @ axis)
            if probe.observe(along - drift * self.window_n):
                held, _ = self._turns(round(HOLD_S * self.rate), bias)
                path = np.vstack([rates, held]) @ axis / self.rate
                angle = np.cumsum(path - drift)
                probe.settled(float(angle[-len(held) // 2:].mean()))
            else:
                still.append(along)

    def _bias(self) -> tuple[np.ndarray, float]:
        """The gyro's bias (body x, y, rad/s) from a still :data:`BIAS_S`
        (:meth:`~hexopt.calibration.procedure.Calibrator.still_samples`) and one window's turn
        noise, rad (white noise, per axis, from successive differences: a slow sway left in
        the still second does not count as noise)."""
        samples = self.cal.still_samples(max(20, round(BIAS_S * self.rate)), TIMEOUT_S)
        rates = (np.array([s.gyro for s in samples], float) @ self.rotation.T)[:, :2]
        spread = float(np.sqrt(np.mean(np.diff(rates, axis=0).var(axis=0, ddof=1)) / 2.0))
        return rates.mean(axis=0), spread * math.sqrt(self.window_n) / self.rate

    def _held_us(self, servo) -> float:
        """The pulse the servo holds, µs: the last sent, else read back from the controller."""
        q = self.cal._sent.get(servo.channel)
        if q is not None:
            return q / QUARTERS_PER_US
        if self.cal.can.positions:
            us = self.cal.maestro.get_position_us(servo.channel)
            if us > 0:
                return float(us)
        raise RuntimeError(f"{servo.name}: the pulse it holds is unknown")

    @staticmethod
    def _pulse_window(servo, joint_limits) -> tuple[float, float]:
        """The pulses the probe may use: the servo's pulse limits and its joint limits', µs."""
        ends = sorted(float(servo.pulse_us(a)) for a in joint_limits)
        return max(servo.min_us, ends[0]), min(servo.max_us, ends[1])
