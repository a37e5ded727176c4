r"""``hexopt walk``: walk on the slope with the body kept level, over the real drivers.

:class:`WalkRunner` is a :class:`hexopt.runner.Runner` whose main job is a walk (start-up — the
pose read back, the servos' speed limits, the gyro bias —, the record, faults, Ctrl-C and
SIGTERM are the runner's)::

    1. look       gravity-up averaged while still (the step primitive's look)
    2. ground     the ground plane in the body frame once the body is level: the feet's
                  plane turned by the rotation that takes up onto body z (the feet's sag
                  from the calibration file when there is one) -> n
    3. plan       the sweep centre for the heading (hexopt.walking.legs.sweep_centre), the
                  body height over the ground and the lift that fit every leg's knee over
                  the whole stride (height_window: the middle of the window, the lift
                  shrunk down to StepConfig.min_clearance_m when the window is narrow), then
                  a dry run of one whole cycle: every pose inside the joint and pulse limits,
                  every lift's five-foot stability margin and knee loads (WalkPlanError,
                  StabilityError, KneeLoadError, ServoLimitError: nothing has moved)
    4. level      all six feet onto the plane at that height (one command, waited for), a
                  look, the plane turned by what is left (twice at most)        event "walk"
    5. place      each leg in turn swings (lift, hip, lower) to where the gait has it at
                  t = 0                                                          event "place"
    6. walk       the control loop, one tick per TICK_SAMPLES IMU samples (50 Hz at the
                  driver's 100 Hz): the IMU samples (logged; the complementary filter's
                  gravity-up), the trim, the gait's pose, one Set Target per servo, no wait.
                  Before each lift the stance's margin and knee loads are checked again from
                  the pose and the attitude then (refused: a fault, the swing leg still down).
                  Until the gait's odometry has covered the distance; the last swing lands.
    7. look       a still look: the summary's final roll, pitch, ground and margin

**The trim** (IMU feedback for what the model misses: sag, link errors, a ground that is not
one plane): every tick the plane's normal ``n`` is turned by ``trim_gain · dt`` of the rotation
that takes the measured gravity-up onto body z — an integral controller on the body's tilt,
time constant 1 / trim_gain. A rotation of the plane the knees follow turns the body by it
within a servo's response (tens of ms) and the filter sees that turn through the gyro at once,
so the loop is an integrator with a short delay.

**The pre-turn** (what the trim is too slow for: a lift moves a sixth of the weight onto the
five other feet, whose knees give under it, and the body dips towards the lifted corner,
~1° on the as-built twin at 5°, every 0.37 s): while a leg swings, the plane the others stand
on is turned by that leg's own pre-turn (faded in over the first third of the lift, out as it
lands), and after the swing the pre-turn learns from what the IMU saw — ``learn_gain`` of the
weighted mean tilt error during the swing is added (a repetitive controller, one memory per
leg). The first pre-turn of each leg is ``sag_prior`` of what the calibration's sag model
predicts (zero without a calibration).

**Faults** (all end the walk with nothing more sent): the runner's driver faults; a Maestro
error seen by the periodic Get Errors (``maestro_check_s``: with "On error: Go to" the servos
may have gone home, so no pose is trusted); the body tilting by more than ``max_tilt_rad`` for
``max_tilt_s`` (a stalled servo, a foot off an edge); a tilt beyond :data:`FALL_TILT_RAD`: the
robot fell (``fell`` in the summary).

Figures (the summary, :class:`WalkSummary`): ``distance_m`` and ``speed_m_s`` — on a robot the
gait's odometry (its speed × the time walked, no slip counted); on the twin the body's true displacement —,
``roll_rms_deg``, ``pitch_rms_deg``, ``tilt_max_deg`` (the IMU's attitude over the walk),
``fell``, ``max_foot_slip_mm``, the tick's cost (``tick_ms_median`` / ``tick_ms_max``: the
wall time of a tick — the IMU read, the trim, the gait, the closed forms, the limits, the Set
Targets — less the time the IMU driver slept waiting for its samples (:class:`SleepMeter`),
and ``late_ticks``: ticks whose whole period took longer than 1.5 periods of wall time; on the
twin the simulator runs inside those sleeps, so ``late_ticks`` is only meaningful on a robot).
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field

import numpy as np

from hexopt.errors import HexoptError
from hexopt.imu.attitude import tilt_angle
from hexopt.robot import statics, tilt
from hexopt.runner import LevelSummary, Runner
from hexopt.stepping.order import MIN_HIP_MOVE_RAD
from hexopt.stepping.step import StepConfig, Stepper, lift_checks
from hexopt.walking import legs as wl
from hexopt.walking.gait import WaveGait, swing_height, swing_progress

#: IMU samples per control tick: 2 at the driver's 100 Hz -> a 50 Hz loop.
TICK_SAMPLES = 2
#: The MPU-6050's DLPF_CFG while walking: 6, 5 Hz bandwidth (19 ms delay). Why: the servos move
#: in the Maestro's 20 ms pulse steps, in step with a 50 Hz loop that samples the IMU at fixed
#: phases of each jolt, so the jolts do not average out; measured on the twin (5 deg slope, up,
#: as drawn), the accelerometer's mean then pointed 1.5 deg off the vertical with the 44 Hz
#: default (DLPF_CFG 3), 0.3 deg with 10 Hz (5), 0.15 deg with 5 Hz (6), and the trim levelled
#: the body to that error. The drivers take it as ``MPU6050(..., dlpf=WALK_DLPF)``.
WALK_DLPF = 6
#: A body tilted beyond this has fallen (rad): the issue's 30 deg.
FALL_TILT_RAD = math.radians(30.0)
#: The walk's columns of the log (:class:`hexopt.record.RunLog` ``columns``): the gait phase
#: (one of :data:`PHASES`), the leg in the air ("" when none) and the gait's odometry (m).
LOG_COLUMNS = ("gait_phase", "swing_leg", "odometry_m")
#: Gait phase column values of the log.
PHASES = ("stand", "level", "place", "walk", "end")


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


@dataclass(frozen=True)
class WalkConfig:
    """What walk to make (m, rad, s).

    Attributes
    ----------
    distance_m : float
        How far to walk (the gait's odometry), m.
    heading : float
        Walking direction relative to the body, rad from body x, counter-clockwise (0:
        forward; π: backward).
    speed_m_s : float
        Body speed the gait is timed for, m/s.
    amplitude : float
        Half the hip sweep of a stride, rad (20°: a 37 mm stride for the reference robot's
        54 mm reach).
    lift_m : float
        Swing foot height over the ground plane, m (shrunk to fit, never below
        ``StepConfig.min_clearance_m``).
    knee_margin_m : float
        Tip travel kept free at both ends of every knee's range over the stride, m (the
        trim's room).
    trim_gain : float
        1/s: see the module doc.
    max_tilt_rad, max_tilt_s : float
        A tilt (IMU) beyond ``max_tilt_rad`` for longer than ``max_tilt_s`` is a fault.
    maestro_check_s : float
        Get Errors at least this often while walking, s.
    level_iterations : int
        Plane corrections before the walk starts (step 4).
    learn_gain : float
        Of each swing's pre-turn: the share of the tilt error seen during a leg's swing added
        to that leg's pre-turn for its next swing (module doc).
    height_rate_m_s : float
        Fastest change of the body's height over the ground while walking, m/s (the height
        follows the window as the ground steepens or flattens: :meth:`WalkRunner._replan_height`;
        5 mm/s: 2.6 times what the ramp's 0.2 m transition to 5° needs at 2 cm/s).
    sag_prior : float
        Each leg's first pre-turn, as a share of what the calibration's sag model predicts
        its lift turns the loaded feet's plane by (:meth:`WalkRunner._sag_turn`). [measured on
        the twin, a prior only] The model's rule for five loaded feet over-predicts the turn
        (build 0, 5° up: the full prediction made the first cycles worse than none, true tilt
        max 2.0° against 1.2°; half of it 0.8°); the learning corrects any prior within about
        two cycles, so this only shapes the walk's first 10 cm.
    """

    distance_m: float = 1.0
    heading: float = 0.0
    speed_m_s: float = 0.02
    amplitude: float = math.radians(20.0)
    lift_m: float = 0.012
    knee_margin_m: float = 0.002
    trim_gain: float = 2.0
    max_tilt_rad: float = math.radians(3.0)
    max_tilt_s: float = 0.5
    maestro_check_s: float = 1.0
    level_iterations: int = 2
    learn_gain: float = 0.5
    sag_prior: float = 0.5
    height_rate_m_s: float = 0.005

    def __post_init__(self):
        for name in ("distance_m", "speed_m_s", "amplitude", "lift_m", "trim_gain"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be finite and > 0, got {v!r}")
        if not math.isfinite(self.heading):
            raise ValueError(f"heading: must be finite, got {self.heading!r}")


@dataclass
class WalkSummary(LevelSummary):
    """The runner's summary plus the walk's figures (module doc).

    Attributes
    ----------
    distance_m, speed_m_s : float
        See the module doc (odometry on a robot; the twin replaces them with the truth and
        keeps the odometry in ``odometry_m``).
    odometry_m : float
        Strides walked × stride, m.
    walk_s : float
        Time from the first tick to the last landing, s.
    roll_rms_deg, pitch_rms_deg, tilt_max_deg : float or None
        The IMU's attitude (the filter's, the paper's roll and pitch) over the walk's ticks.
    fell : bool
    strides : float
        Cycles walked (each leg swung once per cycle; the body moves stride / duty = 6/5 of a
        stride per cycle).
    heading_deg, body_height_mm, lift_mm, stride_mm, period_s : float or None
        The walk as planned.
    tick_ms_median, tick_ms_max : float or None
        Cost of a tick (module doc), wall ms.
    ticks, late_ticks : int
    """

    distance_m: float = 0.0
    speed_m_s: float = 0.0
    odometry_m: float = 0.0
    walk_s: float = 0.0
    roll_rms_deg: float | None = None
    pitch_rms_deg: float | None = None
    tilt_max_deg: float | None = None
    fell: bool = False
    strides: float = 0.0
    heading_deg: float | None = None
    body_height_mm: float | None = None
    lift_mm: float | None = None
    stride_mm: float | None = None
    period_s: float | None = None
    tick_ms_median: float | None = None
    tick_ms_max: float | None = None
    ticks: int = 0
    late_ticks: int = 0
    tick_ms: list = field(default_factory=list)

    def as_json(self) -> dict:
        return {k: v for k, v in super().as_json().items() if k != "tick_ms"}


def _no_levelling_solve(*_args):
    raise AssertionError("a walk does not use the levelling solver")


class WalkRunner(Runner):
    """A :class:`~hexopt.runner.Runner` that walks (module doc).

    Parameters
    ----------
    *args, **kwargs
        As :class:`~hexopt.runner.Runner`.
    walk : WalkConfig
    step_config : StepConfig, optional
        The step primitive's settings (its look, its least clearance).
    feet : object, optional
        The twin's stance-foot meter (:class:`hexopt.sim.slip.StanceSlip`: ``lift(i)``,
        ``land(i)``); None on a robot.
    sleep_meter : SleepMeter, optional
        The ``sleep`` the IMU driver was given, for the ticks' cost (None: the cost includes
        the waits).
    """

    def __init__(self, *args, walk: WalkConfig = WalkConfig(), step_config: StepConfig = StepConfig(),
                 feet=None, sleep_meter: SleepMeter | None = None, **kwargs):
        kwargs.setdefault("solve", _no_levelling_solve)  # the walk's legs are closed forms
        super().__init__(*args, **kwargs)
        self.walk = walk
        self.stepper = Stepper(self, step_config, feet=None)
        self.feet = feet
        self.sleep_meter = sleep_meter
        self.summary = WalkSummary(**vars(self.summary))
        self.phase_name = "stand"
        self.swing_leg = ""
        self.gait = None
        self.plane = None
        #: The attitude trace over the walk: (t, up body) per tick.
        self.walk_trace = []
        self.t_walk0 = self.t_walk1 = None
        self.odometry = 0.0
        if hasattr(self.log, "set_source"):
            self.log.set_source("gait_phase", lambda: self.phase_name)
            self.log.set_source("swing_leg", lambda: self.swing_leg)
            self.log.set_source("odometry_m", lambda: float(self.odometry))

    # -- planning ---------------------------------------------------------------------------

    def _plan(self, up) -> None:
        """Steps 2-3 of the module doc: the plane, the height, the lift, the gait."""
        model, w = self.model, self.walk
        normal = self._level_normal(up)
        self.centre = wl.sweep_centre(model, w.heading, w.amplitude)
        lo, hi_full = wl.height_window(model, normal, self.centre, w.amplitude, 0.0, w.knee_margin_m)
        lift = min(w.lift_m, hi_full - lo)
        if lift < self.stepper.config.min_clearance_m:
            room = (f"the knees leave {1e3 * (hi_full - lo):.1f} mm to lift a foot" if hi_full >= lo else
                    f"no body height keeps every foot on the ground within its knee's travel "
                    f"({1e3 * (lo - hi_full):.1f} mm short)")
            raise wl.WalkPlanError(
                f"slope too steep to walk at this heading: with the body level, over a stride of "
                f"+-{math.degrees(w.amplitude):.0f} deg of hip {room} "
                f"({1e3 * self.stepper.config.min_clearance_m:g} mm of lift needed, "
                f"{1e3 * w.knee_margin_m:g} mm kept at each end of the knees' travel; "
                f"hexopt.walking.legs.steepest_walkable gives the steepest slope at each heading)")
        reach = wl.reach(model, model.leg_names[0], model.stance()[0][0])
        stride = 2.0 * reach * math.sin(w.amplitude)
        self.gait = WaveGait.for_speed(w.speed_m_s, stride)
        self.lift = lift
        c = self._lightest_height(normal, lo, hi_full - lift)
        self.plane = wl.Plane(normal, c)
        s = self.summary
        s.heading_deg, s.body_height_mm, s.lift_mm = math.degrees(w.heading), -1e3 * c, 1e3 * lift
        s.stride_mm, s.period_s = 1e3 * stride, self.gait.period_s
        self._dry_run()

    def _level_normal(self, up) -> np.ndarray:
        """The ground's normal in the body frame once the body is level: the plane the feet
        stand on in the pose held now (with the calibration's sag), turned by the rotation
        that takes the measured gravity-up ``up`` onto body z."""
        from hexopt.levelling.ground import feet_normal

        sag = None if self.calibration is None else self.calibration.sag()
        n_feet = feet_normal(self.model, self.knees, self.hips, sag=sag)
        return tilt.rotation_between(up, tilt.Z) @ n_feet

    def _lift_loads(self, plane) -> float:
        """The most loaded stance knee (fraction of stall) over the six lifts of a cycle with
        the body level on ``plane``."""
        saved, self.plane = self.plane, plane
        try:
            worst, knees = 0.0, self.knees.copy()
            for k, leg in enumerate(self.gait.order):
                knees, hips = self._pose_at(k * self.gait.swing_s, knees)
                stance = np.array([n != leg for n in self.model.leg_names])
                loads = statics.knee_loads(self.model, knees, hips, tilt.Z, stance)
                worst = max(worst, loads.worst(self.model.leg_names)[1])
            return worst
        finally:
            self.plane = saved

    def _lightest_height(self, normal, lo: float, hi: float, samples: int = 9) -> float:
        """The plane offset in [lo, hi] (m) whose lifts load the knees least (a lower body
        shortens the knees' lever, :func:`hexopt.robot.statics.knee_levers`), ties to the
        middle of the window."""
        best = None
        mid = 0.5 * (lo + hi)
        for c in np.linspace(lo, hi, samples):
            load = self._lift_loads(wl.Plane(normal, float(c)))
            key = (round(load, 3), abs(float(c) - mid))
            if best is None or key < best[0]:
                best = (key, float(c))
        return best[1]

    def _dry_run(self) -> None:
        """Every pose of one cycle inside the joint and pulse limits (12 instants per swing);
        every lift's five-foot margin and knee loads at the instant it starts, the body
        level."""
        g = self.gait
        knees = self.knees.copy()
        for t in np.linspace(0.0, g.period_s, 12 * len(g.order), endpoint=False):
            knees, hips = self._pose_at(float(t), knees)
            self.servo_map.check(knees, hips)
        for k, leg in enumerate(g.order):
            knees, hips = self._pose_at(k * g.swing_s, knees)
            self._check_lift(leg, knees, hips, tilt.Z, planned=True)

    def _check_lift(self, leg: str, knees, hips, up, planned: bool = False) -> None:
        """The step's checks before a lift (:func:`hexopt.stepping.step.lift_checks`: the five
        other feet's stability margin, the knee loads), from the pose and ``up`` given."""
        when = ("refused before anything moves (the walk does not start)" if planned
                else "refused while walking (the walk stops with that leg down)")
        lift_checks(self.model, knees, hips, up, leg, when=when)

    # -- the gait's pose --------------------------------------------------------------------

    def _stance_pose(self, name: str, along: float, knee_guess: float) -> tuple[float, float]:
        knee, hip, _ = wl.leg_pose(self.model, name, self.walk.heading, along, self.plane, knee_guess)
        return knee, hip

    def _swing_pose(self, name: str, s: float, hip_from: float, hip_to: float) -> tuple[float, float]:
        """Lift, move the hip (smoothstep), lower: over the plane by the lift profile."""
        hip = hip_from + (hip_to - hip_from) * swing_progress(s)
        knee, _ = wl.knee_at_height(self.model, name, hip, self.plane.normal,
                                    self.plane.offset + self.lift * swing_height(s))
        return knee, hip

    def _pose_at(self, t: float, knees) -> tuple[np.ndarray, np.ndarray]:
        """The gait's pose ``t`` s into the walk (``knees``: the last, for the reach)."""
        g = self.gait
        half = 0.5 * g.stride_m
        k_out, h_out = np.empty(6), np.empty(6)
        for i, name in enumerate(self.model.leg_names):
            ph = g.phase(name, t)
            if ph.swing:
                _, h0 = self._stance_pose(name, -half, knees[i])
                _, h1 = self._stance_pose(name, half, knees[i])
                k_out[i], h_out[i] = self._swing_pose(name, ph.s, h0, h1)
            else:
                k_out[i], h_out[i] = self._stance_pose(name, g.along(ph), knees[i])
        return k_out, h_out

    # -- the walk ---------------------------------------------------------------------------

    def _level(self, s) -> None:
        try:
            self._walk(s)
        finally:  # a fault's row keeps the phase it struck in
            self._walk_figures(s)

    def _walk(self, s) -> None:
        est = self.stepper.look()
        self.last_up = est.up_body
        self._plan(est.up_body)
        self.phase_name = "level"
        self._event("walk", f"heading {s.heading_deg:.1f} deg, {self.walk.distance_m:g} m at "
                            f"{100 * self.gait.speed_m_s:.2f} cm/s: stride {s.stride_mm:.1f} mm every "
                            f"{self.gait.period_s:.2f} s (wave gait {', '.join(self.gait.order)}), body "
                            f"{s.body_height_mm:.1f} mm over the ground, lift {s.lift_mm:.1f} mm")
        # 4. level: the feet onto the plane at the current hips, a look, the plane corrected
        for it in range(self.walk.level_iterations + 1):
            knees = np.array([wl.knee_at_height(self.model, n, float(h), self.plane.normal,
                                                self.plane.offset)[0]
                              for n, h in zip(self.model.leg_names, self.hips)])
            self.command(knees, self.hips)
            est = self.stepper.look()
            self.last_up = est.up_body
            if it == self.walk.level_iterations or tilt_angle(est.up_body) <= 0.5 * self.config.tolerance:
                break
            # the ground from the pose the servos hold now (read back: a Maestro that sent them
            # home behind our back is resynchronised by the command) and the tilt measured
            self.plane = wl.Plane(self._level_normal(est.up_body), self.plane.offset)
        # 5. place the legs where the gait has them at t = 0, one swing each
        self.phase_name = "place"
        _, start_h = self._pose_at(0.0, self.knees)
        for name in self.gait.order:
            i = self.model.leg_names.index(name)
            h_to = start_h[i]  # order[0] at its lift-off, the others along their stance
            if abs(h_to - self.hips[i]) < MIN_HIP_MOVE_RAD:
                continue
            self._check_lift(name, self.knees, self.hips, self.last_up)
            self._event("place", f"{name}: hip {math.degrees(self.hips[i]):.1f} -> {math.degrees(h_to):.1f} deg")
            self._timed_swing(i, name, float(self.hips[i]), float(h_to))
        self.last_up = self.stepper.look().up_body
        # 6. walk
        self._tick_loop(s)
        self.phase_name = "end"
        est = self.stepper.look()
        self.last_up = est.up_body
        roll, pitch = tilt.paper_roll_pitch(self.model.imu_rotation.T @ est.up_body)
        s.final_roll_deg, s.final_pitch_deg = math.degrees(roll), math.degrees(pitch)
        s.success, s.outcome = True, "done"
        self._walk_figures(s)
        s.message = (f"walked {s.odometry_m:.3f} m (odometry) in {s.walk_s:.1f} s; IMU tilt rms "
                     f"roll {s.roll_rms_deg:.2f} / pitch {s.pitch_rms_deg:.2f} deg, max {s.tilt_max_deg:.2f} deg")
        self._event("done", s.message, roll, pitch)

    def _replan_height(self) -> None:
        """At each lift: the height window for the plane as the trim has turned it (a ground
        that steepens under the robot — ``--terrain ramp`` — needs the body higher over it,
        the downhill feet lower); the body's target height moves into it by the least change,
        and the next swing's lift shrinks to what fits (never below the step's least
        clearance).

        Raises
        ------
        WalkFault
            No height leaves the least clearance: the ground ahead is steeper than the knees
            can walk level on.
        """
        w = self.walk
        lo, hi = wl.height_window(self.model, self.plane.normal, self.centre, w.amplitude, 0.0,
                                  w.knee_margin_m, samples=5)
        lift = min(w.lift_m, hi - lo)
        if lift < self.stepper.config.min_clearance_m:
            ground = math.degrees(tilt.angle_between(self.plane.normal, tilt.Z))
            raise WalkFault(f"the ground under the robot has steepened to {ground:.1f} deg: over a "
                            f"stride the knees leave {1e3 * max(hi - lo, 0.0):.1f} mm to lift a foot "
                            f"with the body level ({1e3 * self.stepper.config.min_clearance_m:g} mm needed)")
        self.lift = lift
        self._height_target = min(max(self._height_target, lo), hi - lift)

    def _sag_turn(self, leg: str) -> np.ndarray:
        """The turn (rotation vector, body frame, rad) the loaded feet's plane makes when
        ``leg`` lifts, from the calibration's sag (:func:`hexopt.levelling.ground.feet_normal`
        with ``sag``: the loaded plane of the six feet and of the five left), turned back; zero
        without a calibration that carries the sag."""
        sag = None if self.calibration is None else self.calibration.sag()
        if sag is None:
            return np.zeros(3)
        from hexopt.levelling.ground import feet_normal

        stance = np.array([n != leg for n in self.model.leg_names])
        n6 = feet_normal(self.model, self.knees, self.hips, sag=sag)
        n5 = feet_normal(self.model, self.knees, self.hips, stance, sag=sag)
        return tilt.rotation_vector(n5, n6)

    def _feedforward_weight(self, leg, t: float) -> float:
        """How much of a swing's pre-turn applies at ``t``: in full once the foot is a third of
        the lift up, faded in and out with it; 0 with no leg in the air."""
        if leg is None:
            return 0.0
        ph = self.gait.phase(leg, t)
        return min(1.0, 3.0 * swing_height(ph.s)) if ph.swing else 0.0

    def _learn(self, leg: str) -> None:
        """After ``leg``'s swing: its pre-turn moves by ``learn_gain`` of the weighted mean
        tilt error (the trim's rotation vector) the IMU saw during the swing."""
        acc, wsum = self._swing_error
        if leg is not None and wsum > 0:
            self.feedforward[leg] = self.feedforward[leg] + self.walk.learn_gain * acc / wsum
        self._swing_error = (np.zeros(3), 0.0)

    def _timed_swing(self, i: int, name: str, hip_from: float, hip_to: float) -> None:
        """One leg's swing in the gait's swing time, tick by tick (the placement)."""
        if self.feet is not None:
            self.feet.lift(i)
        self.swing_leg = name
        t0 = self.now()
        while True:
            self._read(TICK_SAMPLES)
            s = min((self.now() - t0) / self.gait.swing_s, 1.0)
            k, h = self._swing_pose(name, s, hip_from, hip_to)
            knees, hips = self.knees.copy(), self.hips.copy()
            knees[i], hips[i] = k, h
            self._send_pose(knees, hips)
            if s >= 1.0:
                break
        self.swing_leg = ""
        if self.feet is not None:
            self.feet.land(i)
        self._settle_quietly()

    def _settle_quietly(self) -> None:
        """Wait for the servos and the body after a placement swing (no resync: the Maestro's
        ramp may still be running on the last tick's targets)."""
        self._wait_for_servos("a placement swing")
        self._wait_for_body()

    def _send_pose(self, knees, hips) -> None:
        """Limits checked (ServoLimitError: nothing sent), then one Set Target per servo."""
        targets = self.servo_map.targets(knees, hips)
        self._send(targets)
        self.knees, self.hips = np.asarray(knees, float), np.asarray(hips, float)
        if self._compensator is not None:
            self._compensator.reset(self._held_us)

    def _tick_loop(self, s) -> None:
        w, g, model = self.walk, self.gait, self.model
        R_imu = model.imu_rotation
        self.filter.reset(R_imu.T @ self.last_up)
        self.phase_name = "walk"
        if self.feet is not None:
            self.feet.restart()
        t0 = self.now()
        self.t_walk0 = t0
        period = TICK_SAMPLES / self.imu.sample_rate_hz
        next_check = t0 + w.maestro_check_s
        tilted_since = None
        swinging = None
        self.feedforward, self._swing_error = {}, (np.zeros(3), 0.0)
        self._height_target = self.plane.offset
        # swings to make: the body moves speed * swing_s (stride / 5) per swing
        total = math.ceil(w.distance_m / (g.speed_m_s * g.swing_s) - 1e-9)
        knees = self.knees.copy()
        slept = (lambda: 0.0) if self.sleep_meter is None else (lambda: self.sleep_meter.slept)
        wall_prev, slept_prev = time.perf_counter(), slept()
        last_t = t0
        while True:
            self._read(TICK_SAMPLES)
            now = self.now()
            t = now - t0
            dt, last_t = now - last_t, now
            up = R_imu @ self.filter.up_imu()
            self.walk_trace.append((now, up))
            a = tilt_angle(up)
            if a > FALL_TILT_RAD:
                s.fell = True
                raise WalkFault(f"the robot fell: the body is tilted {math.degrees(a):.1f} deg")
            if a > w.max_tilt_rad:
                tilted_since = now if tilted_since is None else tilted_since
                if now - tilted_since > w.max_tilt_s:
                    raise WalkFault(f"the body tilted {math.degrees(a):.2f} deg (over "
                                    f"{math.degrees(w.max_tilt_rad):g} deg for {w.max_tilt_s:g} s) while "
                                    f"walking: a stalled servo, a foot that lost the ground or slipped")
            else:
                tilted_since = None
            # the trim: the plane turned by trim_gain*dt of the rotation taking up onto z
            error = tilt.rotation_vector(up, tilt.Z)
            turn = tilt.from_rotation_vector(min(w.trim_gain * dt, 1.0) * error)
            self.plane = wl.Plane(turn @ self.plane.normal, self.plane.offset)
            swings_done = int(t / g.swing_s)
            if swings_done >= total:
                t = total * g.swing_s  # the last swing lands
            leg = g.swinging(t) if swings_done < total else None
            if leg != swinging:
                if swinging is not None and self.feet is not None:
                    self.feet.land(model.leg_names.index(swinging))
                self._learn(swinging)
                if leg is not None:
                    self._replan_height()
                    self._check_lift(leg, self.knees, self.hips, up)
                    if leg not in self.feedforward:
                        self.feedforward[leg] = self.walk.sag_prior * self._sag_turn(leg)
                    if self.feet is not None:
                        self.feet.lift(model.leg_names.index(leg))
                swinging = leg
            self.swing_leg = leg or ""
            step = w.height_rate_m_s * dt  # the body height follows the window, rate-limited
            c = self.plane.offset + min(max(self._height_target - self.plane.offset, -step), step)
            self.plane = wl.Plane(self.plane.normal, c)
            base = self.plane
            w_ff = self._feedforward_weight(leg, t)
            if w_ff > 0:
                self.plane = wl.Plane(tilt.from_rotation_vector(w_ff * self.feedforward[leg]) @ base.normal,
                                      base.offset)
                self._swing_error = (self._swing_error[0] + w_ff * error, self._swing_error[1] + w_ff)
            try:
                knees, hips = self._pose_at(t, knees)
            finally:
                self.plane = base
            self._send_pose(knees, hips)
            self.odometry = g.speed_m_s * min(t, total * g.swing_s)
            s.odometry_m = self.odometry
            wall_done, slept_done = time.perf_counter(), slept()
            s.tick_ms.append(((wall_done - wall_prev) - (slept_done - slept_prev)) * 1e3)
            s.late_ticks += (wall_done - wall_prev) > 1.5 * period
            wall_prev, slept_prev = wall_done, slept_done
            s.ticks += 1
            if now >= next_check:
                next_check = now + w.maestro_check_s
                errors = self._note_maestro_errors("while walking")
                if errors:
                    raise WalkFault(f"{self._maestro_name()} reported {'; '.join(errors)} while walking: "
                                    f"its servos may have gone to their error positions, so no pose is "
                                    f"trusted; walking stopped")
            if swings_done >= total:
                break
        self.t_walk1 = self.now()
        s.walk_s = self.t_walk1 - t0
        self.swing_leg = ""
        self._wait_for_servos("the last swing")
        self._wait_for_body()

    def _walk_figures(self, s) -> None:
        if self.t_walk0 is not None and self.t_walk1 is None:  # ended by a fault or a signal
            s.walk_s = self.now() - self.t_walk0
        if s.tick_ms:
            s.tick_ms_median, s.tick_ms_max = statistics.median(s.tick_ms), max(s.tick_ms)
        if self.gait is not None:
            s.strides = s.odometry_m / (self.gait.speed_m_s * self.gait.period_s)  # cycles
        s.distance_m = s.odometry_m
        if s.walk_s > 0:
            s.speed_m_s = s.distance_m / s.walk_s
        if self.walk_trace:
            rp = np.array([tilt.paper_roll_pitch(self.model.imu_rotation.T @ u) for _, u in self.walk_trace])
            s.roll_rms_deg = math.degrees(float(np.sqrt(np.mean(rp[:, 0] ** 2))))
            s.pitch_rms_deg = math.degrees(float(np.sqrt(np.mean(rp[:, 1] ** 2))))
            s.tilt_max_deg = math.degrees(max(tilt_angle(u) for _, u in self.walk_trace))
