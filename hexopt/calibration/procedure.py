"""Driving a robot through the calibration plan and measuring each pose (the runtime side of
``hexopt calibrate``; the same code on the robot and on the twin, behind the real drivers).

First the stand step: for each heading of the reversal (:data:`hexopt.calibration.plan.HEADINGS`)
``turn("stand", heading)`` (the robot: the user rests its body plate on a stand, legs in the
air, then turns it 180° on the stand; the twin: it is placed so), wait until still and
average the accelerometer for :data:`STAND_MEASURE_S` (the gyro bias from its first second):
the two readings give the IMU's level reference, whatever the legs and feet are like. Then
the feet: for each heading ``turn("floor", heading)`` (the user puts the robot on its feet on
a flat floor, then turns it 180° on the same spot), wait until still and measure the gyro
bias, then for each planned pose: command it (the leg kind's part: a rod-linkage robot's knees
in steps, a 3-DOF robot's body along its path over feet that stay where they stand)
(approached from below, so gear backlash always ends on the same side), wait until the move is
over (a Maestro's moving flag; a controller without one, a PCA9685: the end of the host's ramp,
:mod:`hexopt.loop.commander`), wait :data:`SETTLE_S` and until the IMU says still, then average the
accelerometer for :data:`MEASURE_S` into the paper's (roll, pitch) of the raw IMU reading and
its standard error. The die temperature is recorded throughout, and each measurement carries
its own window's (:attr:`hexopt.calibration.estimate.Measurement.temperature_c`: what the fit's
level reference's temperature coefficient is told by). With a warm step the stand's reversal
follows once more after the floor, the robot powered at its stance meanwhile (:meth:`Calibrator.run`). With ``deadbands``, before the
first heading's poses each servo whose move turns the body has its dead band measured
(:mod:`hexopt.calibration.deadband_run`: its pulse stepped by half a µs until the gyro sees the
body turn, then back, four reversals). On PCA9685 boards, whose clock
is what is being calibrated, the plan and every command stay inside the pulse limits shrunk by
the clock's ±5 % (:func:`hexopt.calibration.clock.clock_limited`).

Needs NumPy only (no CasADi): on the robot the measurements can be fitted there (central
differences) or saved with ``--json`` and fitted elsewhere.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
from dataclasses import dataclass, field

import numpy as np

from hexopt.calibration import plan as pl
from hexopt.calibration import serial_plan as sp
from hexopt.calibration.estimate import Measurement
from hexopt.hardware import capabilities
from hexopt.imu import GravityEstimator, StillnessDetector, calibrate_gyro_bias
from hexopt.imu.errors import ImuError, NotStillError
from hexopt.imu.registers import STANDARD_GRAVITY
from hexopt.loop.commander import POLL_SAMPLES, ramp, wait_while_moving
from hexopt.robot import tilt
from hexopt.robot.leg_kinds import SERIAL_3DOF
from hexopt.robot.servo import QUARTERS_PER_US, SERVO_SPEED_LIMIT

#: Approach every pose from this far below (knee angle), rad.
APPROACH = math.radians(3.0)
#: Largest knee change of one step of a move, rad.
MAX_STEP = math.radians(4.0)
#: Wait after the Maestro's ramp of a pose's last step ends (a loaded servo arrives later), s.
SETTLE_S = 0.2
#: Wait after an intermediate step's ramp, s. As long as after the last: measured on the
#: as-built twin, steps hurried at 0.08 s lifted the body onto full extension with its feet
#: scrubbed differently (the tips move outwards as the knees extend), and the pose there read
#: 0.37° more pitch on build seed 1 — a state the fit cannot know.
STEP_SETTLE_S = 0.2
#: Accelerometer averaging per pose, s: the level poses carry the level reference, the tilted
#: ones the gains. Longer does not buy much: each pose also scatters by the knees' random stop
#: points inside their dead bands (about 0.03° of body tilt, more than 1.5 s of the MPU-6050's
#: noise), and the level reference's 1σ is set by what the poses cannot separate
#: (:mod:`hexopt.calibration.estimate`).
MEASURE_S = 0.8
LEVEL_MEASURE_S = 1.0
#: Averaging on the stand, per heading, s. Nothing scatters the reading there but the IMU's
#: own noise (about 0.19° per sample at 100 Hz through the 44 Hz DLPF): 2 s leave 0.013° per
#: heading, 0.01° for the pair, a third of the plate's tolerance
#: (:data:`hexopt.calibration.estimate.PLATE_TILT_TOLERANCE_RAD`).
STAND_MEASURE_S = 2.0
#: Window of the stillness wait before each measurement, s (the body must be still before the
#: averaging starts, so that a whole averaging window is not thrown away).
STILL_WINDOW_S = 0.1
#: The speed limit during calibration, (0.25 µs)/(10 ms): the loop's, one rule (the
#: controller's own ramp, or the host's where it has none).
SERVO_SPEED = SERVO_SPEED_LIMIT
#: Give up waiting for stillness or a move after this long, s.
TIMEOUT_S = 5.0


@dataclass
class Recording:
    """Everything measured: the measurements for the fit, the temperatures seen (°C), one line
    per step for the log, and each still window's accelerometer magnitude
    (``magnitudes``: ``(|a| / 1 g, its standard error, the raw reading's direction (3,))``, for
    :func:`hexopt.calibration.result.accel_scale_from`)."""

    measurements: list = field(default_factory=list)
    temperatures_c: list = field(default_factory=list)
    log: list = field(default_factory=list)
    magnitudes: list = field(default_factory=list)
    #: Each measured servo's dead band (:class:`hexopt.calibration.deadband_run.ServoBand`),
    #: from the first heading on the floor (:meth:`Calibrator.run_deadbands`).
    deadbands: list = field(default_factory=list)
    #: Each PCA9685 board's clock as timed on its probe before the first pose
    #: (:class:`hexopt.calibration.clock_probe.ClockMeasurement`; None: not timed), which the
    #: boards ran at throughout.
    clock: object = None

    @property
    def temperature_c(self) -> float:
        return statistics.median(self.temperatures_c) if self.temperatures_c else float("nan")


class Calibrator:
    """Runs the plan on one robot.

    Parameters
    ----------
    model : hexopt.Model
        The model as drawn (the calibration is relative to its servo calibration).
    imu : hexopt.imu.MPU6050
    maestro : hexopt.hardware.ServoPort
        The servo controller (a Maestro, or PCA9685 boards at rest:
        :func:`hexopt.loop.rest_pose.start_at_rest`); driven through its capabilities.
    servo_map : hexopt.servo.ServoMap
    now, sleep : callables
        Time source and sleep (s); the twin passes its lock-step clock's.
    recording : Recording, optional
        Where the measurements go (shared across headings when the twin is placed anew for
        each one).
    deadbands : bool
        Also measure each servo's dead band, at the first heading on the floor, before its
        poses (:meth:`run_deadbands`: about 30 s a servo, 3 min for six knees); False (the
        default): not, and the model's figure stays.
    """

    def __init__(self, model, imu, maestro, servo_map, *, now, sleep, poses=None,
                 measure_s: float = MEASURE_S, level_measure_s: float = LEVEL_MEASURE_S,
                 settle_s: float = SETTLE_S, recording: Recording | None = None, deadbands: bool = False):
        self.model, self.imu, self.maestro, self.servo_map = model, imu, maestro, servo_map
        self.now, self.sleep = now, sleep
        #: The model with the pulse limits PCA9685 boards' clocks allow (the model otherwise):
        #: what the plan and every command stay inside.
        self.limits = self._clock_limits(model, maestro)
        if self.limits is not model:
            from hexopt.servo import ServoMap

            self.servo_map = ServoMap(self.limits)
        #: The leg kind's part: its plan, how a pose is reached, what a measurement records.
        self.poser = (_SerialPoses if getattr(model, "leg_kind", None) == SERIAL_3DOF else _RodLinkagePoses)(self)
        self.poses = self.poser.plan(self.limits) if poses is None else poses
        self.measure_n = max(20, round(measure_s * imu.sample_rate_hz))
        self.level_measure_n = max(20, round(level_measure_s * imu.sample_rate_hz))
        self.settle_s = settle_s
        self.detector = StillnessDetector()
        self.recording = Recording() if recording is None else recording
        self._held = None  # the knees last commanded (None: unknown, the robot's own stance)
        self.can = capabilities(maestro)
        self._held_us = None  # the pulses last sent, µs, for the host's ramp (None: not yet)
        self._sent = {}       # the targets last sent, quarter-µs by channel
        self.measure_deadbands = deadbands

    @staticmethod
    def _clock_limits(model, servo):
        """``model`` with its pulse limits shrunk by how far the driver's clocks may be off
        (:func:`hexopt.calibration.clock.clock_limited`: the clock is what is being calibrated,
        so ±5 % of it; ``hexopt calibrate`` prints what that cuts, :func:`~hexopt.calibration.clock.run_note`);
        ``model`` itself for a controller without a clock."""
        from hexopt.calibration import clock

        tolerance = getattr(servo, "clock_tolerance", None)
        if tolerance is None or not clock.is_pca9685(model):
            return model
        return clock.clock_limited(model, tolerance, servo.oscillator_hz)[0]

    def _command(self, knees, hips, *, arrive: bool = True) -> None:
        """Go to a pose in steps of at most :data:`MAX_STEP` of knee (all knees together, so the
        body is lifted or lowered evenly: standard servos near their torque limit lift at
        different speeds and can roll the body off its feet), waiting after each step for the
        Maestro's ramp to end and then :data:`STEP_SETTLE_S` (after the last step with
        ``arrive``: :attr:`settle_s`) more (a loaded servo arrives later)."""
        knees = np.asarray(knees, float)
        start = self._held if self._held is not None else knees
        n = max(1, int(math.ceil(np.abs(knees - start).max() / MAX_STEP)))
        for k in range(1, n + 1):
            self._move(start + (knees - start) * k / n, hips,
                       self.settle_s if (arrive and k == n) else min(self.settle_s, STEP_SETTLE_S))
        self._held = knees

    def _move(self, knees, hips, settle_s: float) -> None:
        self._move_to(self.servo_map.targets(knees, hips), settle_s)

    def _move_to(self, targets: dict, settle_s: float) -> None:
        """Send ``targets`` (quarter-µs by channel), wait for the move to end, then ``settle_s``."""
        self._send(targets)
        self._sent.update(targets)
        if self.can.moving:  # without the flag the move ended with the host's ramp
            wait_while_moving(self.maestro, self.now, self.now() + TIMEOUT_S, lambda: self.sleep(0.01),
                              lambda: ImuError(f"calibration: servos still moving {TIMEOUT_S:g} s after a command"))
        self.sleep(settle_s)

    def _send(self, targets: dict) -> None:
        """The targets (quarter-µs) at once to a controller with its own speed limit; else the
        loop's host-side ramp (:func:`hexopt.loop.commander.ramp`) at :data:`SERVO_SPEED`, one
        step per :data:`~hexopt.loop.commander.POLL_SAMPLES` IMU samples, from the pulses last
        sent (at first: read back, where the controller can)."""
        if self.can.speed:
            self.maestro.set_targets(targets)
            return
        if self._held_us is None:
            self._held_us = {} if not self.can.positions else {
                ch: us for ch in targets if (us := self.maestro.get_position_us(ch)) > 0}
        step_s = POLL_SAMPLES / self.imu.sample_rate_hz
        for k, step in enumerate(ramp(self._held_us, targets, SERVO_SPEED, step_s)):
            if k:
                self.sleep(step_s)
            self.maestro.set_targets(step)
        self._held_us.update({ch: q / QUARTERS_PER_US for ch, q in targets.items()})

    def commanded(self) -> dict | None:
        """``{joint: (6,) rad}``: the angles, by the model's servo tables, of the pulses a
        controller with coarse steps emits for the targets last sent — a PCA9685's whole counts
        of its host-side clock (4.88 µs at 50 Hz: up to 0.24° from the pose asked for, which the
        measurement model must not take for the robot's error); None on a controller without
        (a Maestro's quarter-µs: 0.0125° at most, a twentieth of its servos' dead band, so the
        pose asked for is the pose commanded) or before anything was sent."""
        emitted = getattr(self.maestro, "emitted_us", None)
        if emitted is None or not self._sent:
            return None
        return self.servo_map.angles_from_pulses({ch: emitted(ch, q) for ch, q in self._sent.items()})

    def _configure_servos(self) -> None:
        """The controller's speed limit on every joint, as the runner sets it (none to set
        without one: the host ramps, :meth:`_send`)."""
        if not self.can.speed:
            return
        for ch in self.servo_map.channels:
            self.maestro.set_speed(ch, SERVO_SPEED)
            self.maestro.set_acceleration(ch, 0)

    def _wait_still(self, gyro_bias, deadline: float) -> None:
        """Read short windows until one is still (or ``deadline``: the averaging then decides)."""
        n = max(self.detector.min_samples, round(STILL_WINDOW_S * self.imu.sample_rate_hz))
        estimator = GravityEstimator(self.model.imu_rotation, detector=self.detector, gyro_bias=gyro_bias)
        while self.now() < deadline:
            try:
                estimator.estimate(self.imu.read_samples(n))
                return
            except NotStillError:
                continue

    def still_samples(self, n: int, timeout_s: float = TIMEOUT_S) -> list:
        """``n`` IMU samples read while the robot is still (the gyro bias's stillness test:
        windows are read until one passes, or :class:`~hexopt.imu.errors.NotStillError` after
        ``timeout_s``)."""
        deadline = self.now() + timeout_s
        while True:
            samples = self.imu.read_samples(n)
            try:
                calibrate_gyro_bias(samples, detector=self.detector)
                return samples
            except NotStillError:
                if self.now() > deadline:
                    raise

    def _measure(self, gyro_bias, n: int) -> tuple[float, float, float]:
        """(roll, pitch, standard error per axis), rad, of ``n`` still samples; their mean die
        temperature goes to the recording (:attr:`Recording.temperatures_c`, last)."""
        estimator = GravityEstimator(self.model.imu_rotation, detector=self.detector, gyro_bias=gyro_bias)
        deadline = self.now() + TIMEOUT_S
        self._wait_still(gyro_bias, deadline)
        while True:
            samples = self.imu.read_samples(n)
            self.recording.temperatures_c.append(float(np.mean([s.temp_c for s in samples])))
            try:
                est = estimator.estimate(samples)
            except NotStillError as exc:
                if self.now() > deadline:
                    raise ImuError(f"calibration: the robot did not come to rest ({exc})") from None
                continue
            self._record_magnitude(samples, est)
            roll, pitch = tilt.paper_roll_pitch(est.up_imu)
            return roll, pitch, est.stderr_rad / math.sqrt(2)  # per axis

    def _record_magnitude(self, samples, est) -> None:
        """Keep the still window's |a| / 1 g, its standard error and direction (raw readings)."""
        g = STANDARD_GRAVITY
        norms = np.linalg.norm(np.array([s.accel for s in samples], float), axis=1) / g
        self.recording.magnitudes.append((est.magnitude_m_s2 / g, float(np.std(norms, ddof=1) / math.sqrt(len(norms))),
                                          np.asarray(est.up_imu, float)))

    def run_stand(self, heading: float) -> None:
        """Measure the body resting on the stand at ``heading`` (rad): the legs hold the pose
        they have (nothing is commanded); the gyro bias comes from the first second of the
        same still samples."""
        n = max(200, round(STAND_MEASURE_S * self.imu.sample_rate_hz))
        deadline = self.now() + TIMEOUT_S
        while True:
            samples = self.imu.read_samples(n)
            self.recording.temperatures_c.append(float(np.mean([s.temp_c for s in samples])))
            try:
                bias = calibrate_gyro_bias(samples[:100], detector=self.detector).bias_rad_s
                est = GravityEstimator(self.model.imu_rotation, detector=self.detector,
                                       gyro_bias=bias).estimate(samples)
                break
            except NotStillError as exc:
                if self.now() > deadline:
                    raise ImuError(f"calibration: the robot did not come to rest on the stand ({exc})") from None
        self._record_magnitude(samples, est)
        roll, pitch = tilt.paper_roll_pitch(est.up_imu)
        se = est.stderr_rad / math.sqrt(2)
        self.recording.measurements.append(dataclasses.replace(
            self.poser.measurement(self.poser.rest_pose(), heading, (roll, pitch, se)),
            support=(False,) * len(self.model.leg_names), on_stand=True,
            temperature_c=self.recording.temperatures_c[-1]))
        self.recording.log.append(f"stand, heading {math.degrees(heading):.0f} deg: roll {math.degrees(roll):+.4f} "
                                  f"pitch {math.degrees(pitch):+.4f} deg (+-{math.degrees(se):.4f}), "
                                  f"IMU at {self.recording.temperatures_c[-1]:.2f} C")

    def run_heading(self, heading: float) -> None:
        """Measure every planned pose at ``heading`` (rad; the robot already turned there)."""
        self._configure_servos()
        bias = calibrate_gyro_bias(self.still_samples(100), detector=self.detector).bias_rad_s
        if self.measure_deadbands and heading == pl.HEADINGS[0] and not self.recording.deadbands:
            self.run_deadbands()
        for k, pose in enumerate(self.poses):
            self.poser.go(pose)
            n = self.level_measure_n if pose.is_level_reference else self.measure_n
            roll, pitch, se = self._measure(bias, n)
            self.recording.measurements.append(dataclasses.replace(
                self.poser.measurement(pose, heading, (roll, pitch, se)),
                temperature_c=self.recording.temperatures_c[-1]))
            self.recording.log.append(f"heading {math.degrees(heading):.0f} deg, pose {k + 1}/{len(self.poses)}: "
                                      f"roll {math.degrees(roll):+.4f} pitch {math.degrees(pitch):+.4f} deg "
                                      f"(+-{math.degrees(se):.4f})")

    def run_deadbands(self, servos=None) -> list:
        """Measure the dead band of each servo whose move turns the body (``servos``: of those,
        only these names, ``"LF.knee"``), the robot standing still at its stance
        (:mod:`hexopt.calibration.deadband_run`); the bands go to the recording
        (:attr:`Recording.deadbands`) and a line each to its log."""
        from hexopt.calibration.deadband_run import BandSteps

        self._configure_servos()
        bands = BandSteps(self).run(servos)
        self.recording.deadbands.extend(bands)
        for b in bands:
            e = b.estimate
            self.recording.log.append(
                f"dead band {b.name}: " + (f"{e.band_us:.2f} +- {e.sigma_us:.2f} us ({e.reversals} reversals, "
                                           f"{e.rows} pairs, {b.seconds:.0f} s)" if e else f"not measured: {b.note}"))
        return bands

    def run(self, turn, warm_step_s: float | None = None) -> Recording:
        """The whole plan: ``turn(place, heading)`` before each heading of each reversal,
        ``place`` "stand" (the body on the stand) and then "floor" (the robot on its feet).

        ``warm_step_s``: then the warm step: the robot stands at its stance, powered, for that
        long (s) while its IMU's die warms, and the stand's reversal is measured again
        (``turn("stand", heading)`` once more for each heading): the level reference at a
        second die temperature, which is what tells the fit its temperature coefficient
        (:func:`hexopt.calibration.estimate.estimate`). Worth it only on an IMU powered up
        shortly before: the warm-up is about 3 °C with a time constant of about 5 min."""
        for heading in pl.HEADINGS:
            turn("stand", heading)
            self.run_stand(heading)
        for heading in pl.HEADINGS:
            turn("floor", heading)
            self.run_heading(heading)
        self.poser.go(self.poser.rest_pose(), approach=False)
        if warm_step_s:
            self.recording.log.append(f"warm step: {warm_step_s:.0f} s powered at the stance, IMU at "
                                      f"{self.recording.temperatures_c[-1]:.2f} C before")
            self.sleep(warm_step_s)
            for heading in pl.HEADINGS:
                turn("stand", heading)
                self.run_stand(heading)
        return self.recording


class _RodLinkagePoses:
    """The rod-linkage robot's part of :class:`Calibrator`: its plan
    (:func:`hexopt.calibration.plan.plan`), each pose approached from :data:`APPROACH` below in
    knee steps (:meth:`Calibrator._command`)."""

    def __init__(self, cal: Calibrator):
        self.cal = cal

    @staticmethod
    def plan(limits) -> list:
        return pl.plan(limits)

    def rest_pose(self) -> pl.Pose:
        knees, hips = self.cal.model.stance()
        return pl.Pose(knees, hips, 0.5, (0.0, 0.0), (True,) * len(knees))

    def go(self, pose, approach: bool = True) -> None:
        cal = self.cal
        if approach:
            lows = [cal.limits.knee_limits(n)[0] for n in cal.model.leg_names]
            cal._command(np.maximum(pose.knees - APPROACH, lows), pose.hips, arrive=False)
        cal._command(pose.knees, pose.hips)

    def measurement(self, pose, heading: float, reading) -> Measurement:
        """The reading with the knees and hips the controller was commanded to (as emitted where
        its steps are coarse: :meth:`Calibrator.commanded`; else the pose's own)."""
        q = self.cal.commanded()
        if q is None:
            return Measurement(pose.knees, pose.hips, heading, *reading, pose.support)
        return Measurement(q["knee"], q["hip"], heading, *reading, pose.support)


class _SerialPoses:
    """A 3-DOF robot's part of :class:`Calibrator`: its plan
    (:func:`hexopt.calibration.serial_plan.plan`), the body moved from pose to pose over feet
    that stay where they stand (:func:`hexopt.levelling.serial_path.body_path`, every step
    checked against the joint and pulse limits before anything moves), each pose approached
    from :data:`~hexopt.calibration.serial_plan.APPROACH_M` below; a lifted leg is put down
    before the body moves and lifted once it is there, its foot straight up or down
    (:func:`~hexopt.calibration.serial_plan.lift_path`); on six feet each foot is set down anew
    once the body is there (:meth:`_reseat`)."""

    def __init__(self, cal: Calibrator):
        self.cal = cal
        self.joints = sp.stance_joints(cal.model)  # held now; the robot starts at its stance
        self.at = (np.eye(3), np.zeros(3))         # the body now, in the stance's frame
        self.lifted = None                         # the leg in the air now, if any

    @staticmethod
    def plan(limits) -> list:
        """:func:`~hexopt.calibration.serial_plan.plan`; on PCA9685 boards without the lifted
        legs (:data:`~hexopt.calibration.serial_plan.CLOCK_LIFTED_POSES`)."""
        from hexopt.calibration.observation import clock_boards

        return sp.plan(limits, lifted_poses=sp.CLOCK_LIFTED_POSES if clock_boards(limits) else sp.LIFTED_POSES)

    def rest_pose(self) -> sp.SerialPose:
        return sp.SerialPose(sp.stance_joints(self.cal.model), np.eye(3), np.zeros(3), (0.0, 0.0))

    def go(self, pose, approach: bool = True) -> None:
        from hexopt.levelling.serial_path import MAX_JOINT_STEP_RAD

        if self.lifted is not None:
            self._send(sp.lift_path(self.cal.limits, self.joints, self.lifted, -sp.LIFT_M, MAX_JOINT_STEP_RAD),
                       arrive=False)
            self.lifted = None
        if approach:
            self._path(pose.rotation, pose.position - [0.0, 0.0, sp.APPROACH_M], arrive=False)
        self._path(pose.rotation, pose.position, arrive=False)
        if pose.lifted is None:
            self._reseat()  # the last move of a pose on six feet, which waits the settle time
        else:
            self._send(sp.lift_path(self.cal.limits, self.joints, pose.lifted, sp.LIFT_M, MAX_JOINT_STEP_RAD),
                       arrive=True)
            self.lifted = pose.lifted

    def _reseat(self) -> None:
        """Lift each foot in turn :data:`~hexopt.calibration.serial_plan.RESEAT_M` and put it
        back where the joints put it, strain-free.

        While the body moves over them the feet are held by friction, and whatever moves a foot
        against the floor during the move leaves a strain in the legs that tilts the body in a
        way the measurement model (feet where the joints put them) does not describe. On any
        servos the sag does, changing as the body's weight moves from leg to leg along the path
        (docs/calibration.md, "3-DOF legs": without re-seating the fitted femur gains and tilt
        sensitivity come out 3 % low together, and the calibrated robot turns 3 % past level);
        on PCA9685 boards the clocks, until calibrated, turn every joint on a board by up to 9°
        (5 % of a 1750 µs neutral pulse) and drag the feet 1-2 mm at each move."""
        from hexopt.levelling.serial_path import MAX_JOINT_STEP_RAD

        limits, check = self.cal.limits, lambda q: self.cal.servo_map.check(joints=self._by_joint(q))
        for leg in range(len(limits.legs)):
            up = sp.lift_path(limits, self.joints, leg, sp.RESEAT_M, MAX_JOINT_STEP_RAD)
            down = sp.lift_path(limits, up[-1], leg, -sp.RESEAT_M, MAX_JOINT_STEP_RAD)
            for q in up + down:
                check(q)
            self._send(up, arrive=False)
            self._send(down, arrive=leg == len(limits.legs) - 1)

    def _path(self, rotation, position, arrive: bool) -> None:
        from hexopt.levelling.serial_path import body_path

        cal, (r0, t0) = self.cal, self.at
        steps = body_path(cal.limits, self.joints, r0.T @ rotation, r0.T @ (np.asarray(position) - t0),
                          check=lambda q: cal.servo_map.check(joints=self._by_joint(q)))
        self._send(steps, arrive)
        self.at = (np.asarray(rotation, float), np.asarray(position, float))

    def _by_joint(self, q) -> dict:
        return {j: q[:, k] for k, j in enumerate(self.cal.model.legs[0].joint_names)}

    def _send(self, steps, arrive: bool) -> None:
        """Each pose (6, 3) of ``steps`` in turn, waiting for each move; after the last
        :data:`STEP_SETTLE_S`, or with ``arrive`` the calibrator's settle time."""
        cal = self.cal
        for k, q in enumerate(steps):
            last = k == len(steps) - 1
            cal._move_to(cal.servo_map.targets(joints=self._by_joint(q)),
                         cal.settle_s if (arrive and last) else (STEP_SETTLE_S if last else 0.0))
            self.joints = q

    def measurement(self, pose, heading: float, reading) -> Measurement:
        """The reading with the joints the controller was commanded to (as emitted where its
        steps are coarse: :meth:`Calibrator.commanded`; else the pose's own)."""
        joints, q = pose.joints, self.cal.commanded()
        if q is not None:
            joints = np.column_stack([q[j] for j in self.cal.model.legs[0].joint_names])
        return Measurement(None, None, heading, *reading, pose.support, joints=joints)
