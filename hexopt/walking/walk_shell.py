r"""The shell every walk shares, whatever its legs: the tick's IMU read and its watch for a fall
or a lasting tilt, the tick's cost, the controller's periodic Get Errors, the log's gait
columns, the walk's figures and its last look (s, rad; body frame).

:class:`WalkShell` is composed into each walk job (:class:`hexopt.walking.walker.WalkJob` for
rod-linkage legs, :class:`hexopt.walking.serial_walker.SerialWalkJob` for 3-DOF ones): the job
decides the pose of each tick, the shell does the rest of the tick around it::

    now, dt, up = shell.read(s)     # TICK_SAMPLES IMU samples, the filter's gravity-up,
                                    # the fall and tilt watch (WalkFault)
    ...                             # the job's trim, pose, checks and Set Targets
    shell.ticked(s)                 # the tick's cost, Get Errors when due (WalkFault)

**Faults** (all end the walk with nothing more sent): a Maestro error seen by the periodic Get
Errors (``maestro_check_s``: with "On error: Go to" the servos may have gone home, so no pose
is trusted); the body tilting by more than ``max_tilt_rad`` for ``max_tilt_s`` (a stalled
servo, a foot off an edge); a tilt beyond :data:`FALL_TILT_RAD`: the robot fell (``fell`` in
the summary).

**The tick's cost** (``tick_ms_median`` / ``tick_ms_max``): the wall time of a tick less the
time the IMU driver slept waiting for its samples (:class:`SleepMeter`); ``late_ticks``: ticks
whose whole period took longer than 1.5 periods of wall time (on the twin the simulator runs
inside those sleeps, so ``late_ticks`` is only meaningful on a robot).
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from hexopt.errors import HexoptError
from hexopt.robot import tilt
from hexopt.runner import SessionFront
from hexopt.robot.tilt import tilt_angle

#: IMU samples per control tick: 2 at the driver's 100 Hz -> a 50 Hz loop.
TICK_SAMPLES = 2
#: The MPU-6050's DLPF_CFG while walking: 6, 5 Hz bandwidth (19 ms delay). Why: the servos move
#: in the Maestro's 20 ms pulse steps, in step with a 50 Hz loop that samples the IMU at fixed
#: phases of each jolt, so the jolts do not average out; measured on the twin (5 deg slope, up,
#: as drawn), the accelerometer's mean then pointed 1.5 deg off the vertical with the 44 Hz
#: default (DLPF_CFG 3), 0.3 deg with 10 Hz (5), 0.15 deg with 5 Hz (6), and the trim levelled
#: the body to that error. The drivers take it as ``MPU6050(..., dlpf=WALK_DLPF)``.
WALK_DLPF = 6
#: A body tilted beyond this has fallen (rad): 30 deg, far past any slope the robot can walk
#: level on (hexopt.walking.legs.steepest_walkable: under 10 deg), so no walk reaches it upright.
FALL_TILT_RAD = math.radians(30.0)
#: The walk's columns of the log (:class:`hexopt.record.RunLog` ``columns``): the gait phase
#: (one of :data:`PHASES`), the leg in the air ("" when none; legs swinging together joined
#: by "+") and the gait's odometry (m).
LOG_COLUMNS = ("gait_phase", "swing_leg", "odometry_m")
#: Gait phase column values of the log.
PHASES = ("stand", "level", "place", "walk", "end")


class WalkFront(SessionFront):
    """A walk's runner front (either leg kind): the session's, with the walk's trace and its
    walking phase's start and end read from the job's shell (:class:`WalkShell`)."""

    @property
    def walk_trace(self) -> list:
        return self.job.shell.walk_trace

    @property
    def t_walk0(self):
        return self.job.shell.t_walk0

    @property
    def t_walk1(self):
        return self.job.shell.t_walk1


class SleepMeter:
    """A ``sleep`` that counts how long it slept (s, :attr:`slept`): passed to the IMU driver
    and the runner, it lets a tick's cost leave out the wait for the IMU's next samples (on a
    robot the loop's pacing; on the twin the simulator, which runs inside the sleeps)."""

    def __init__(self, sleep):
        self._sleep = sleep
        self.slept = 0.0

    def __call__(self, seconds: float) -> None:
        t0 = time.perf_counter()
        try:
            self._sleep(seconds)
        finally:
            self.slept += time.perf_counter() - t0


class WalkFault(HexoptError):
    """The walk stopped on a fault of its own (a tilt beyond the limit, a fall, a Maestro
    error while walking): the message says what was seen."""


def trim_turn(up, gain: float, dt: float) -> np.ndarray:
    """The trim's turn of a tick (3, 3): ``gain · dt`` (at most all) of the rotation that takes
    the measured gravity-up ``up`` (body frame) onto body z, and that rotation's vector (rad):
    an integral controller on the body's tilt, time constant 1 / gain."""
    error = tilt.rotation_vector(up, tilt.Z)
    return tilt.from_rotation_vector(min(gain * dt, 1.0) * error), error


class WalkShell:
    """The tick's shell of a walk (module doc).

    Parameters
    ----------
    session : hexopt.loop.session.Session
    walk : object
        The walk's settings: ``max_tilt_rad``, ``max_tilt_s``, ``maestro_check_s``.
    sleep_meter : SleepMeter, optional
        The ``sleep`` the IMU driver was given, for the ticks' cost (None: the cost includes
        the waits).

    Attributes
    ----------
    phase_name, swing_leg : str
        The log's ``gait_phase`` and ``swing_leg``.
    odometry : float
        The gait's odometry, m (the log's ``odometry_m``).
    walk_trace : list
        ``(t, up body)`` at every tick.
    t_walk0, t_walk1 : float or None
        The first tick and the end of the last (session clock, s).
    """

    def __init__(self, session, walk, sleep_meter: SleepMeter | None = None):
        self.session, self.walk, self.sleep_meter = session, walk, sleep_meter
        self.phase_name, self.swing_leg, self.odometry = "stand", "", 0.0
        self.walk_trace = []
        self.t_walk0 = self.t_walk1 = None
        self._last_t = self._next_check = self._tilted_since = None
        self._wall_prev = self._slept_prev = self.period = None
        log = session.recorder.log
        if hasattr(log, "set_source"):
            log.set_source("gait_phase", lambda: self.phase_name)
            log.set_source("swing_leg", lambda: self.swing_leg)
            log.set_source("odometry_m", lambda: float(self.odometry))

    def _slept(self) -> float:
        return 0.0 if self.sleep_meter is None else self.sleep_meter.slept

    def begin(self) -> float:
        """The ticks begin: the filter started from the last still look, phase "walk", the
        clocks of the tick's cost and the checks; returns the first tick's time (s)."""
        ses = self.session
        ses.meter.filter.reset(ses.model.imu_rotation.T @ ses.last_up)
        self.phase_name = "walk"
        t0 = ses.now()
        self.t_walk0 = self._last_t = t0
        self._next_check = t0 + self.walk.maestro_check_s
        self._tilted_since = None
        self._wall_prev, self._slept_prev = time.perf_counter(), self._slept()
        self.period = TICK_SAMPLES / ses.meter.imu.sample_rate_hz
        return t0

    def read(self, s) -> tuple[float, float, np.ndarray]:
        """A tick's samples: ``(now s, dt s since the last tick, gravity-up body frame)``, kept
        in :attr:`walk_trace`; a fall or a lasting tilt raises :class:`WalkFault`."""
        ses = self.session
        ses.meter.read(TICK_SAMPLES)
        now = ses.now()
        dt, self._last_t = now - self._last_t, now
        up = ses.model.imu_rotation @ ses.meter.filter.up_imu()
        self.walk_trace.append((now, up))
        self._watch_tilt(s, up, now)
        return now, dt, up

    def _watch_tilt(self, s, up, now: float) -> None:
        """A fall, or a tilt beyond the limit for too long, is a fault."""
        w = self.walk
        a = tilt_angle(up)
        if a > FALL_TILT_RAD:
            s.fell = True
            raise WalkFault(f"the robot fell: the body is tilted {math.degrees(a):.1f} deg")
        if a > w.max_tilt_rad:
            self._tilted_since = now if self._tilted_since is None else self._tilted_since
            if now - self._tilted_since > w.max_tilt_s:
                raise WalkFault(f"the body tilted {math.degrees(a):.2f} deg (over "
                                f"{math.degrees(w.max_tilt_rad):g} deg for {w.max_tilt_s:g} s) while "
                                f"walking: a stalled servo, a foot that lost the ground or slipped")
        else:
            self._tilted_since = None

    def ticked(self, s) -> None:
        """After the tick's pose went out: its cost, the tick count, Get Errors when due."""
        wall_done, slept_done = time.perf_counter(), self._slept()
        s.tick_ms.append(((wall_done - self._wall_prev) - (slept_done - self._slept_prev)) * 1e3)
        s.late_ticks += (wall_done - self._wall_prev) > 1.5 * self.period
        self._wall_prev, self._slept_prev = wall_done, slept_done
        s.ticks += 1
        now = self._last_t
        if now >= self._next_check:
            self._next_check = now + self.walk.maestro_check_s
            self.check_controller()

    def check_controller(self) -> None:
        """The controller's errors, read every ``maestro_check_s``: any is a fault."""
        ses = self.session
        errors = ses.commander.note_errors("while walking")
        if errors:
            raise WalkFault(f"{ses.commander.name()} reported {'; '.join(errors)} while walking: "
                            f"its servos may have gone to their error positions, so no pose is "
                            f"trusted; walking stopped")

    def finish_ticks(self, s) -> None:
        """The last tick is over: the walk's time, no leg in the air."""
        self.t_walk1 = self.session.now()
        s.walk_s = self.t_walk1 - self.t_walk0
        self.swing_leg = ""

    def end(self, s, est, cycle_m: float | None) -> None:
        """Step "end": from the still look ``est``, the summary's final roll and pitch, the
        walk's figures, outcome ``done`` and its event (``cycle_m``: the body's travel per gait
        cycle, m)."""
        self.phase_name = "end"
        roll, pitch = tilt.paper_roll_pitch(self.session.model.imu_rotation.T @ est.up_body)
        s.final_roll_deg, s.final_pitch_deg = math.degrees(roll), math.degrees(pitch)
        s.success, s.outcome = True, "done"
        self.figures(s, cycle_m)
        s.message = (f"walked {s.odometry_m:.3f} m (odometry) in {s.walk_s:.1f} s; IMU tilt rms "
                     f"roll {s.roll_rms_deg:.2f} / pitch {s.pitch_rms_deg:.2f} deg, max {s.tilt_max_deg:.2f} deg")
        self.session.recorder.event("done", s.message, roll, pitch)

    def figures(self, s, cycle_m: float | None) -> None:
        """The summary's walk figures (also after a fault or a signal): the walk's time, the
        tick's cost, the cycles walked (``cycle_m`` m each; None: unknown), distance and speed
        by odometry, the IMU's attitude over the ticks."""
        if self.t_walk0 is not None and self.t_walk1 is None:  # ended by a fault or a signal
            s.walk_s = self.session.now() - self.t_walk0
        if s.tick_ms:
            s.tick_ms_median, s.tick_ms_max = statistics.median(s.tick_ms), max(s.tick_ms)
        if cycle_m is not None:
            s.strides = s.odometry_m / cycle_m
        s.distance_m = s.odometry_m
        if s.walk_s > 0:
            s.speed_m_s = s.distance_m / s.walk_s
        if self.walk_trace:
            R = self.session.model.imu_rotation
            rp = np.array([tilt.paper_roll_pitch(R.T @ u) for _, u in self.walk_trace])
            s.roll_rms_deg = math.degrees(float(np.sqrt(np.mean(rp[:, 0] ** 2))))
            s.pitch_rms_deg = math.degrees(float(np.sqrt(np.mean(rp[:, 1] ** 2))))
            s.tilt_max_deg = math.degrees(max(tilt_angle(u) for _, u in self.walk_trace))
