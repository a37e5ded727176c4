"""The onboard solve-and-command loop (docs/design.md §10; the twin: §12): the main job.

Calibrate the gyro bias, wait until still, measure gravity-up, solve (compiled runtime by
default), command the knees through the servo controller with speed limits, wait until the
servos stop and the body is still, measure again; repeat until roll and pitch are inside the band
or the iteration limit. The same code runs on the robot (real I²C bus and USB serial port) and
on the MuJoCo twin (emulated bus, pty), so the twin exercises exactly what the robot runs.

:class:`Runner` is the front of the loop's parts (:mod:`hexopt.loop`, drawn in
docs/architecture.md): a :class:`~hexopt.loop.session.Session` — the hardware interface
behind a meter, a commander and its pose ledger, a recorder — running a
:class:`~hexopt.loop.level_job.LevelJob`. Beyond the paper: ``RunnerConfig(attitude=(roll,
pitch))`` levels to a commanded body attitude with the same solver (:mod:`hexopt.levelling.frame`);
``RunnerConfig(hold_s=...)`` keeps the band after reaching it, re-levelling as the tilt drifts
under a moving ground (:mod:`hexopt.loop.hold_job`)::

    Runner(model, imu, maestro, servo_map,
           config=RunnerConfig(hold_s=30.0, attitude=(math.radians(2), math.radians(-1)))).run()

Every sample and event goes to a CSV log, flushed row by row (a crash loses nothing); every run
ends with a summary (done, gave up, fault, Ctrl-C), which ``hexopt level`` writes as JSON
(:mod:`hexopt.record`). Ctrl-C and SIGTERM stop cleanly: no new command is sent and the
controller holds the last pose; a second signal cannot cut the record short
(:mod:`hexopt.stop_signals`).

Nothing is trusted that was not checked: every command goes through the joint and pulse limits
(:meth:`hexopt.servo.ServoMap.targets`: a :class:`ServoLimitError` sends nothing); after every
move and every measurement the loop re-synchronises with the controller
(:meth:`hexopt.loop.commander.Commander.resync`); after every command it checks that the body
turned as the solve predicted (:mod:`hexopt.levelling.response`); the IMU driver never returns
stale data and the measurements refuse a dead, constant or implausible sensor. After a fault
nothing more is commanded.

What is already known is used (docs/design.md §10.6): each still measurement is carried across
the next move by the gyro and fused with the next one (:mod:`hexopt.levelling.carry`); with a
calibration that carries the knees' sag, the rigid solver is aimed so that the loaded robot
lands level (:mod:`hexopt.levelling.sag_aim`); and before giving up as "beyond reach" every
knee is probed (:mod:`hexopt.loop.probe`), so a jammed knee is a fault.
"""

from __future__ import annotations

from hexopt.levelling.response import (DAMPING_MIN, DAMPING_MIN_SIGMAS, RESPONSE_FRACTION,  # noqa: F401
                                       RESPONSE_SHORTFALL_RAD, BodyResponseError, tilt_vector)
from hexopt.loop.config import LevelSummary, RunnerConfig  # noqa: F401 - the runner's API
from hexopt.loop.hold_job import HOLD_CHUNK, HOLD_RESYNC_S, LARGE_TURN_RAD  # noqa: F401
from hexopt.loop.ledger import READBACK_SLACK_RAD, RESYNC_TOLERANCE_US  # noqa: F401
from hexopt.loop.level_job import LevelJob
from hexopt.loop.meter import CORRECTION_PRECISION, FILTER_GAIN, SETTLE_CHUNK, SETTLE_RATE_RAD_S  # noqa: F401
from hexopt.loop.probe import PROBE_FRACTION, PROBE_RAD, PROBE_SAMPLES  # noqa: F401
from hexopt.loop.session import Session
from hexopt.record import EVENTS, RunLog, RunLogError, RunSummary, write_summary  # noqa: F401 - re-exported


class SessionFront:
    """What a caller reads of a run: the session's summary, model, settings, pose and target.

    Parameters
    ----------
    session : Session
    job : object
        The job :meth:`run` runs (:mod:`hexopt.loop.session`).
    """

    def __init__(self, session: Session, job):
        self.session, self.job = session, job

    def run(self):
        """Run the job; returns (and keeps in :attr:`summary`) the outcome (never raises for an
        expected fault or a stop signal: :meth:`Session.run`)."""
        return self.session.run(self.job)

    @property
    def summary(self):
        return self.session.summary

    @property
    def model(self):
        return self.session.model

    @property
    def config(self) -> RunnerConfig:
        return self.session.config

    @property
    def knees(self):
        return self.session.ledger.knees

    @property
    def hips(self):
        return self.session.ledger.hips

    @property
    def joints(self):
        """Every joint held, (6, n) rad (a 3-DOF robot's coxa, femur, tibia per leg)."""
        return self.session.ledger.q

    @property
    def target(self):
        """The commanded attitude (:class:`~hexopt.levelling.attitude.AttitudeTarget`), None:
        level."""
        return self.session.frame.target


class Runner(SessionFront):
    """Levels the robot behind real drivers.

    Parameters
    ----------
    model : Model
    imu : hexopt.hardware.ImuPort
        The MPU-6050 driver (:class:`hexopt.imu.MPU6050`).
    maestro : hexopt.hardware.ServoPort
        The servo controller's driver (:class:`hexopt.servo.Maestro`).
    servo_map : hexopt.servo.ServoMap
    **kwargs
        As :class:`~hexopt.loop.session.Session`: ``knees``, ``hips``, ``config``, ``log``,
        ``now``, ``sleep``, ``solve``, ``slip``, ``calibration``, ``calibration_path``,
        ``on_event``.
    """

    def __init__(self, model, imu, maestro, servo_map, **kwargs):
        session = Session(model, imu, maestro, servo_map, **kwargs)
        super().__init__(session, LevelJob(session))

    @property
    def hold_t0(self):
        """When the hold began (the run's clock, s); None without one."""
        return None if self.job.hold is None else self.job.hold.t0

    @property
    def hold_t1(self):
        """When the hold ended (s); None without one."""
        return None if self.job.hold is None else self.job.hold.t1

    def hold_trace(self) -> dict:
        """The IMU's view of the hold (:meth:`hexopt.loop.hold_job.HoldJob.trace_dict`)."""
        from hexopt.loop.hold_job import HoldJob

        return (self.job.hold or HoldJob()).trace_dict(self.job.leveller)
