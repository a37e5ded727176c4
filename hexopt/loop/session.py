"""The session: the parts of the loop for one robot and one run, its start-up, and the run of a
job with its signals and its faults turned into an outcome (docs/design.md §10).

A job (:class:`~hexopt.loop.level_job.LevelJob`, the reposition and walk jobs of
:mod:`hexopt.stepping` and :mod:`hexopt.walking`) is anything with ``run(session)``,
``iterations()``, ``interrupted(session) -> bool`` and ``finish(session, summary)``: it drives
the parts — the :class:`~hexopt.loop.meter.Meter`, the :class:`~hexopt.loop.commander.Commander`
and its :class:`~hexopt.loop.ledger.PoseLedger`, the :class:`~hexopt.loop.recorder.Recorder`,
the guarded :meth:`Session.solve` — and the session does the rest: ``start``, the pose read
back, the servos' speed limits, the gyro bias, ``levelling``; then the job; then the summary's
closing figures and ``end``. :meth:`Session.run` never raises for an expected fault (a
:class:`HexoptError`: hardware, the log, a refused command, the robot has fallen) or a stop
signal: the summary says what happened and the log ends with a ``fault``/``interrupted`` row
and an ``end`` row. A second Ctrl-C or SIGTERM while the record is finished is ignored.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Callable

import numpy as np

from hexopt.errors import HexoptError
from hexopt.levelling.band import Band
from hexopt.levelling.frame import target_frame
from hexopt.levelling.guard import aimed_solve, guard
from hexopt.loop.commander import Commander
from hexopt.loop.config import LevelSummary, RunnerConfig
from hexopt.loop.ledger import PoseLedger
from hexopt.loop.leg_moves import leg_moves
from hexopt.loop.meter import SETTLE_RATE_RAD_S, Meter
from hexopt.loop.recorder import Recorder
from hexopt.record import RunLog
from hexopt.servo.deadband import approach_signs
from hexopt.stop_signals import StopSignals


class Session:
    """One robot in the loop for one run.

    Parameters
    ----------
    model : Model
    imu : hexopt.hardware.ImuPort
    servo : hexopt.hardware.ServoPort
    servo_map : hexopt.servo.ServoMap
    knees, hips : (6,) arrays, optional
        The pose the servos hold when the run starts (rad); by default read back from the
        controller.
    joints : (6, n) array, optional
        That pose for any leg kind (a 3-DOF robot's (coxa, femur, tibia) per leg), rad.
    config : RunnerConfig
    log : RunLog, optional
    now, sleep : callables
        Time source and sleep (s); the twin passes its lock-step clock's.
    solve : callable, optional
        ``solve(model, knees, hips, up) -> LevellingResult`` (a 3-DOF robot's:
        ``solve(model, joints, up, target_up) -> SerialLevellingResult``); default
        ``config.method``'s.
    slip : callable, optional
        ``slip() -> m``: the largest foot slip so far (the twin knows; a robot does not).
    calibration : hexopt.calibration.file.Calibration, optional
        What ``hexopt calibrate`` identified. The run then uses the corrected servo
        calibrations and limits (:meth:`Calibration.apply`: the servo map is rebuilt from
        them), clamps every solution into the shrunk limits (the compiled solver's bounds are
        the model's), turns every raw accelerometer vector by
        :meth:`Calibration.imu_correction`, and aims the solver for the knees' sag. The
        solver keeps the model's geometry.
    calibration_path : str, optional
        Where ``calibration`` came from, for the log and the summary.
    on_event : callable, optional
        ``on_event(event, t)`` after every logged event.
    summary : LevelSummary, optional
        The summary to fill (a job's own kind); default a new :class:`LevelSummary`.
    """

    def __init__(self, model, imu, servo, servo_map, *, knees=None, hips=None, joints=None,
                 config: RunnerConfig = RunnerConfig(), log: RunLog | None = None,
                 now: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 solve=None, slip: Callable[[], float] | None = None, calibration=None,
                 calibration_path: str | None = None, on_event: Callable[[str, float], None] | None = None,
                 summary: LevelSummary | None = None):
        self.summary = summary if summary is not None else LevelSummary()
        self.config, self.calibration, self.now, self.sleep, self.slip = config, calibration, now, sleep, slip
        correction, self.limits_shrunk, self.sag = None, False, None
        self.model = model
        #: What depends on the legs' kind, chosen once (:mod:`hexopt.loop.leg_moves`); it refuses
        #: what the kind does not support yet (a LegKindError) before anything else.
        self.moves = leg_moves(self)
        if calibration is not None:
            model, servo_map, correction = self._apply(model, calibration, calibration_path)
        model, servo_map = self._apply_clock(model, servo_map, servo)
        self.model, self.servo_map = model, servo_map
        if joints is not None:
            self.pose_given, start = True, {"joints": joints}
        else:
            self.pose_given = knees is not None and hips is not None
            start = self.moves.stance(model)
            if "knees" in start:
                start = {"knees": start["knees"] if knees is None else knees,
                         "hips": start["hips"] if hips is None else hips}
        self.ledger = PoseLedger(model, servo_map, **start)
        self.recorder = Recorder(log or RunLog(None, model.leg_names), self.summary, self.ledger, now, on_event)
        if solve is None:
            solve = self.moves.solver(model, config.method)  # "compiled" loads the library once, no CasADi
        self._solve = solve
        #: Per axis, rad: where a correction lands scatters by this (:meth:`moves.landing_scatter`).
        self.scatter = self.moves.landing_scatter() if config.landing_scatter else 0.0
        self.band = Band(config.tolerance, confidence=config.confidence, precision=config.precision,
                         scatter=self.scatter)
        #: The frame levelled in: level, or the commanded attitude (:mod:`hexopt.levelling.frame`).
        self.frame = target_frame(config.attitude, model.imu_rotation)
        self.summary.target_roll_deg = math.degrees(self.frame.roll)
        self.summary.target_pitch_deg = math.degrees(self.frame.pitch)
        self.meter = Meter(model, imu, self.recorder, config, correction,
                           accel_scale=None if calibration is None else accel_scale_check(calibration, model))
        settle_rate = SETTLE_RATE_RAD_S if config.hold_s is None else config.hold_policy.fast_rate_rad_s
        self.commander = Commander(servo, servo_map, self.ledger, self.meter, self.recorder, config,
                                   settle_rate=settle_rate, approach_sign=approach_signs(model, servo_map))
        #: The clock when levelling began (after the gyro bias), None before.
        self.t_start = None
        #: The last measured gravity-up (body frame), None before the first measurement.
        self.last_up = None
        #: (gravity-up, body frame; the pose held: :meth:`moves.snapshot`) of the run's first
        #: still measurement, before anything moved; None before it.
        self.first_up = None

    def _apply_clock(self, model, servo_map, servo):
        """PCA9685 boards: the pulse limits shrunk by how far the driver's clocks may be off
        (:func:`hexopt.calibration.clock.clock_limited`), the clamp on where that cut a joint
        limit, and its one note in the summary and the ``start`` row."""
        from hexopt.calibration import clock

        tolerance = getattr(servo, "clock_tolerance", None)
        if tolerance is None or not clock.is_pca9685(model):
            return model, servo_map
        clock.check_driver(model, self.calibration, servo)
        model, cut = clock.clock_limited(model, tolerance, servo.oscillator_hz)
        note = clock.clock_note(model, tolerance, cut, self.calibration)
        if note:
            self.limits_shrunk = True
            self.summary.calibration_notes.append(note)
        from hexopt.servo import ServoMap

        return model, ServoMap.from_model(model)

    def _apply(self, model, calibration, path):
        """The calibration's model, servo map and accelerometer correction; its name and notes
        in the summary."""
        from hexopt.servo import ServoMap

        model2, notes = calibration.apply(model)
        correction = calibration.imu_correction(model)
        self.limits_shrunk = bool(notes)
        self.sag = calibration.sag() if self.config.sag_compensation else None
        self.summary.calibration = path or f"{calibration.model_name} ({calibration.date})"
        fit = calibration.fit_note()
        self.summary.calibration_notes = list(notes) + ([fit] if fit else [])
        return model2, ServoMap.from_model(model2), correction

    # -- the guarded solve -------------------------------------------------------------------

    def solve(self, model, knees, hips, up):
        """The run's solver, aimed for the knees' sag and guarded (:mod:`hexopt.levelling.guard`);
        the solve's wall time goes to the summary's ``solve_ms``."""
        t0 = time.perf_counter()
        result, up = aimed_solve(model, self._solve, knees, hips, up, self.sag)
        self.summary.solve_ms.append((time.perf_counter() - t0) * 1e3)
        return guard(model, knees, hips, up, result, limits_shrunk=self.limits_shrunk,
                     check_limits=self.servo_map.check, to_body=self.frame.from_target)

    def leveller(self, band: Band, max_iterations: int):
        """A leveller of ``band`` in the run's frame, solving with :meth:`solve` (the legs'
        kind's: :meth:`hexopt.loop.leg_moves.RodLinkageMoves.leveller`)."""
        return self.moves.leveller(band, max_iterations)

    # -- start-up ----------------------------------------------------------------------------

    def start_up(self) -> None:
        """The pose read back (or given), the servos' speed limits, the gyro bias."""
        self.commander.start(self.pose_given)
        self.commander.configure()
        self.measure_gyro_bias()

    def check_identity(self) -> None:
        """A calibration note (and so the ``start`` row and the report's line) when the robot is
        not the one the calibration was made with:

        - the IMU's self-test trim (:meth:`hexopt.imu.MPU6050.read_self_test`) differs from the
          file's ``[identity] imu_self_test`` (:meth:`Calibration.identity_note`);
        - the Maestro's USB serial number (:meth:`hexopt.servo.Maestro.usb_serial_number`)
          differs from ``[identity] maestro_serial_number`` (:meth:`Calibration.maestro_note`).

        Each is not checked without a calibration or its key, or with a port that cannot tell
        (a test's IMU; PCA9685 boards; a pty, such as the twin's Maestro, or a port that is no
        USB device: no serial number). The run goes on either way; the still measurements'
        |a| against the calibration's speaks for the IMU too (:meth:`Meter.judge_scale`)."""
        if self.calibration is None:
            return
        read = getattr(self.meter.imu, "read_self_test", None)
        if self.calibration.imu_self_test is not None and read is not None:
            note = self.calibration.identity_note(read())
            if note:
                self.summary.calibration_notes.append(note)
        serial_number = getattr(self.commander.servo, "usb_serial_number", None)
        if self.calibration.maestro_serial_number is not None and callable(serial_number):
            note = self.calibration.maestro_note(serial_number())
            if note:
                self.summary.calibration_notes.append(note)

    def measure_gyro_bias(self) -> None:
        """Wait until still, measure the gyro bias (:meth:`Meter.measure_gyro_bias`), start the
        gyro carry, and log it with the calibration's temperature warning."""
        bias, temp = self.meter.measure_gyro_bias()
        shift = self.correct_for_temperature(temp)
        if self.config.gyro_carry:
            offset = {} if self.calibration is None else {"offset_rad": math.hypot(*self.calibration.level_at(temp))}
            self.meter.start_carry(bias.stderr_rad_s, temp, offset)
        detail = " ".join(f"{math.degrees(b):.4f}" for b in self.meter.gyro_bias) + f" deg/s; IMU at {temp:.1f} C"
        if shift is not None:
            detail += (f"; level reference corrected by {math.degrees(shift[0]):+.4f} {math.degrees(shift[1]):+.4f} "
                       f"deg for {temp - self.calibration.temperature_c:+.1f} C")
        if self.calibration is not None:
            self.summary.imu_reference_drift_bound_deg = math.degrees(self.calibration.reference_drift_bound(temp))
            note = self.calibration.temperature_note(temp, self.config.tolerance)
            if note:
                self.summary.calibration_notes.append(note)
                detail += f"; warning: {note}"
        self.recorder.event("gyro_bias", detail)

    def correct_for_temperature(self, temp: float) -> tuple[float, float] | None:
        """With a calibration that has the level reference's temperature coefficient: the
        accelerometer correction (and the magnitude check's view of the raw reading) from the
        level reference at die temperature ``temp`` (°C, the gyro-bias window's:
        :meth:`Calibration.level_at`). Returns the change of the level reference (paper roll,
        pitch, rad), None without the coefficient (nothing changes)."""
        cal = self.calibration
        if cal is None or cal.imu_level_tempco is None or not math.isfinite(temp):
            return None
        self.meter.correction = cal.imu_correction(self.model, temp)
        if self.meter.accel_scale is not None:
            self.meter.accel_scale = accel_scale_check(cal, self.model, temp)
        at = cal.level_at(temp)
        return at[0] - cal.imu_level[0], at[1] - cal.imu_level[1]

    # -- the run -----------------------------------------------------------------------------

    def run(self, job):
        """Run ``job`` (module doc); returns the summary."""
        s, rec = self.summary, self.recorder
        with StopSignals():
            try:
                self.check_identity()
                cal = ("" if self.calibration is None else f", calibration {s.calibration}") + "".join(
                    f"; {n}" for n in s.calibration_notes)  # a PCA9685's clock note without a calibration too
                rec.event("start", f"band +-{math.degrees(self.config.tolerance):g} deg, "
                                   f"solver {self.config.method}{cal}")
                self.start_up()
                self.t_start = self.now()
                rec.event("levelling")
                job.run(self)
            except KeyboardInterrupt:
                if not job.interrupted(self):
                    rec.stop("interrupted", "interrupted (Ctrl-C or SIGTERM): nothing more is "
                                            "commanded, the Maestro holds the last pose")
            except HexoptError as exc:
                # Expected faults (hardware, the log, a stalled solver, the robot has fallen:
                # ProblemError, the twin's physics diverging): logged, summarised, no traceback.
                # Nothing more is commanded. Anything else is a bug and propagates.
                rec.stop("fault", str(exc))
                self._limp_on_fault()
            finally:
                self._finish(job)
        return s

    def _limp_on_fault(self) -> None:
        """After a fault, the outputs hold the last pose unless the model asks for limp servos
        (``[controller] on_fault = "limp"``): then no more pulses, and a ``limp`` row says
        whether the controller took it (a controller gone from its bus or port cannot)."""
        if self.model.controller.on_fault != "limp":
            return
        try:
            self.commander.servo.limp(self.servo_map.channels)
            detail = "every servo output off ([controller] on_fault = \"limp\")"
        except (HexoptError, OSError) as exc:
            detail = f"the servo outputs could not be turned off: {exc}"
        self.recorder.note("limp", detail)

    def _finish(self, job) -> None:
        """The summary's closing figures, then the ``end`` row."""
        s = self.summary
        s.iterations = job.iterations()
        s.i2c_retries = i2c_retries(self.meter.imu, self.commander.servo)
        if s.solve_ms:
            s.solve_ms_median = statistics.median(s.solve_ms)
        if self.slip is not None:
            s.max_foot_slip_mm = self.slip() * 1e3
        job.finish(self, s)
        if self.last_up is not None:
            s.ground_inclination_deg, s.ground_yaw_deg, s.stability_margin_mm = self.moves.standing(self.last_up)
        if self.first_up is not None and self.config.hold_s is None and self.calibration is not None \
                and self.calibration.sag() is not None:
            # the ground from where the run started (docs/hold-and-ground.md, "What the robot
            # knows about the ground"): one-shot, the ground holds still; calibrated, the load
            # model says how the weight sat on the feet before the body moved over them
            s.ground_inclination_deg, s.ground_yaw_deg, _ = self.moves.standing(*self.first_up)
        self.recorder.note("end", s.outcome)


def i2c_retries(*devices) -> dict:
    """``{device: extra attempts}`` of the drivers among ``devices`` that count their retries
    (``retries_used``: the MPU-6050's, a PCA9685's) and needed any, each named as in its
    messages (``describe()``)."""
    out = {}
    for d in devices:
        n = getattr(d, "retries_used", 0)
        if isinstance(n, int) and not isinstance(n, bool) and n > 0:
            name = getattr(d, "describe", None)
            out[name() if callable(name) else type(d).__name__] = n
    return out


def accel_scale_check(calibration, model, temperature_c: float | None = None):
    """The calibrated run's tighter accelerometer magnitude check
    (:class:`hexopt.imu.plausibility.AccelScale`: the readings it sees are corrected by
    :meth:`Calibration.imu_correction` at die temperature ``temperature_c``, °C), or None
    when the file carries no ``accel_scale`` (the datasheet's worst case then applies)."""
    if calibration.accel_scale is None:
        return None
    from hexopt.calibration.file import level_up_imu
    from hexopt.imu.plausibility import AccelScale

    scale, sigma, tilt_rad = calibration.accel_scale
    return AccelScale(scale=scale, sigma=sigma, tilt_rad=tilt_rad, temperature_c=calibration.temperature_c,
                      raw_from_corrected=np.linalg.inv(calibration.imu_correction(model, temperature_c)),
                      level_up_imu=level_up_imu(calibration.level_at(temperature_c)))
