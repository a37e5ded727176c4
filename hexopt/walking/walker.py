r"""``hexopt walk``: walk on the slope with the body kept level, over the real drivers.

:class:`WalkJob` is a job of the loop's session (:mod:`hexopt.loop.session`: start-up — the
pose read back, the servos' speed limits, the gyro bias —, the record, faults, Ctrl-C and
SIGTERM are the session's); :class:`WalkRunner` is its front, as :class:`hexopt.runner.Runner`
is the levelling job's::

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

**Faults** (all end the walk with nothing more sent; the tick's watch and the figures below
are the tick shell's, :mod:`hexopt.walking.walk_shell`, which the 3-DOF walk shares): the
session's driver faults; a Maestro error seen by the periodic Get Errors (``maestro_check_s``:
with "On error: Go to" the servos may have gone home, so no pose is trusted); the body tilting by more than ``max_tilt_rad`` for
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

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from hexopt.robot import tilt
from hexopt.robot.servo import STANDARD_SERVO_S_PER_60DEG, servo_speed_rad_s
from hexopt.robot.tilt import tilt_angle
from hexopt.loop.config import LevelSummary
from hexopt.loop.session import Session
from hexopt.stepping.order import MIN_HIP_MOVE_RAD
from hexopt.stepping.step import StepConfig, Stepper, lift_checks
from hexopt.walking import legs as wl
from hexopt.walking.gait import WaveGait, swing_height
from hexopt.walking.poses import GaitPoses, check_tick_steps
from hexopt.walking.walk_shell import (FALL_TILT_RAD, LOG_COLUMNS, PHASES, TICK_SAMPLES, WALK_DLPF,  # noqa: F401
                                       SleepMeter, WalkFault, WalkFront, WalkShell, trim_turn)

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
        follows the window as the ground steepens or flattens: :meth:`WalkJob._replan_height`;
        5 mm/s: 2.6 times what the ramp's 0.2 m transition to 5° needs at 2 cm/s).
    sag_prior : float
        Each leg's first pre-turn, as a share of what the calibration's sag model predicts
        its lift turns the loaded feet's plane by (:meth:`WalkJob._sag_turn`). [measured on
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


@dataclass
class _Ticks:
    """The tick loop's running state: the swings to make, the knees of the last tick, the
    leg in the air."""

    t0: float
    total: int
    knees: np.ndarray
    swinging: str | None = None


class WalkJob:
    """Walk (module doc): the session's job for ``hexopt walk``.

    Parameters
    ----------
    session : hexopt.loop.session.Session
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

    def __init__(self, session, walk: WalkConfig = WalkConfig(), step_config: StepConfig = StepConfig(),
                 feet=None, sleep_meter: SleepMeter | None = None):
        self.session, self.walk, self.feet = session, walk, feet
        self.stepper = Stepper(session, step_config, feet=None)
        #: The tick's shell: the IMU read and the tilt watch, the tick's cost, Get Errors, the
        #: log's gait columns, the figures (:mod:`hexopt.walking.walk_shell`).
        self.shell = WalkShell(session, walk, sleep_meter)
        self.poses = self.plane = self.centre = None
        self.feedforward, self._swing_error, self._height_target = {}, (np.zeros(3), 0.0), None
        #: Without a controller speed limit: the plan's largest joint step of a tick
        #: (:class:`hexopt.walking.poses.TickStep`), the tick (s) and a servo's turn in it (rad).
        self.tick_step = self.tick_s = self.tick_reach = None

    @property
    def gait(self):
        return None if self.poses is None else self.poses.gait

    def iterations(self) -> int:
        return 0

    def interrupted(self, session) -> bool:
        return False

    def finish(self, session, summary) -> None:
        """Nothing: the walk's figures are made as the walk ends (:meth:`run`)."""

    # -- planning ---------------------------------------------------------------------------

    def _plan(self, up) -> None:
        """Steps 2-3 of the module doc: the plane, the height, the lift, the gait."""
        ses, w = self.session, self.walk
        model = ses.model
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
        self.poses = GaitPoses(model, w.heading, WaveGait.for_speed(w.speed_m_s, stride), lift)
        c = self.poses.lightest_height(normal, lo, hi_full - lift, ses.ledger.knees)
        self.plane = wl.Plane(normal, c)
        s = ses.summary
        s.heading_deg, s.body_height_mm, s.lift_mm = math.degrees(w.heading), -1e3 * c, 1e3 * lift
        s.stride_mm, s.period_s = 1e3 * stride, self.gait.period_s
        self.poses.dry_run(self.plane, ses.ledger.knees, ses.servo_map.check,
                           lambda leg, knees, hips: self._check_lift(leg, knees, hips, tilt.Z, planned=True))
        if not ses.commander.can.speed:
            self._check_tick_steps()

    def _check_tick_steps(self) -> None:
        """A controller without a speed limit of its own takes each tick's pose at once
        (:meth:`hexopt.loop.commander.Commander.send_pose`): every tick's joint step of the plan
        must be one a servo makes within the tick (:func:`hexopt.walking.poses.check_tick_steps`;
        the servo's speed from ``[servos] speed_s_per_60deg``, else the standard servo's).
        Remembered in :attr:`tick_step` and said in the "walk" event."""
        ses, model = self.session, self.session.model
        given = model.servo_speed_s_per_60deg
        speed_from = (f"{given:g} s per 60 deg, model {model.path}: [servos] speed_s_per_60deg" if given is not None
                      else f"the standard servo's {STANDARD_SERVO_S_PER_60DEG:g} s per 60 deg: model "
                           f"{model.path} gives no [servos] speed_s_per_60deg")
        self.tick_s = TICK_SAMPLES / ses.meter.imu.sample_rate_hz
        self.tick_reach = servo_speed_rad_s(given) * self.tick_s
        self.tick_step = check_tick_steps(self.poses, self.plane, ses.ledger.knees, ses.ledger.hips,
                                          self.tick_s, servo_speed_rad_s(given), ses.commander.name(), speed_from)

    def _tick_note(self) -> str:
        """The "walk" event's word on the tick steps (only without a controller speed limit)."""
        if self.tick_step is None:
            return ""
        k = self.tick_step
        return (f"; each tick's pose sent at once: largest step {math.degrees(k.step):.2f} deg ({k.leg} "
                f"{k.joint}) of the {math.degrees(self.tick_reach):.2f} deg a servo turns in a "
                f"{1e3 * self.tick_s:g} ms tick")

    def _level_normal(self, up) -> np.ndarray:
        """The ground's normal in the body frame once the body is level: the plane the feet
        stand on in the pose held now (with the calibration's sag), turned by the rotation
        that takes the measured gravity-up ``up`` onto body z."""
        from hexopt.levelling.ground import feet_normal

        ses = self.session
        sag = None if ses.calibration is None else ses.calibration.sag()
        n_feet = feet_normal(ses.model, ses.ledger.knees, ses.ledger.hips, sag=sag)
        return tilt.rotation_between(up, tilt.Z) @ n_feet

    def _check_lift(self, leg: str, knees, hips, up, planned: bool = False) -> None:
        """The step's checks before a lift (:func:`hexopt.stepping.step.lift_checks`: the five
        other feet's stability margin, the knee loads), from the pose and ``up`` given."""
        when = ("refused before anything moves (the walk does not start)" if planned
                else "refused while walking (the walk stops with that leg down)")
        lift_checks(self.session.model, knees, hips, up, leg, when=when)

    # -- the walk ---------------------------------------------------------------------------

    def run(self, session) -> None:
        s = session.summary
        try:
            self._start(s)
            self._tick_loop(s)
            self._end(s)
        finally:  # a fault's row keeps the phase it struck in
            self.shell.figures(s, self._cycle_m())

    def _look(self):
        """A still look, remembered as the session's last up."""
        est = self.stepper.look()
        self.session.last_up = est.up_body
        return est

    def _start(self, s) -> None:
        """Steps 1-5 of the module doc: look, plan, level on the plane, place the legs."""
        ses, led = self.session, self.session.ledger
        est = self._look()
        self._plan(est.up_body)
        self.shell.phase_name = "level"
        ses.recorder.event("walk", f"heading {s.heading_deg:.1f} deg, {self.walk.distance_m:g} m at "
                                   f"{100 * self.gait.speed_m_s:.2f} cm/s: stride {s.stride_mm:.1f} mm every "
                                   f"{self.gait.period_s:.2f} s (wave gait {', '.join(self.gait.order)}), body "
                                   f"{s.body_height_mm:.1f} mm over the ground, lift {s.lift_mm:.1f} mm"
                                   + self._tick_note())
        # 4. level: the feet onto the plane at the current hips, a look, the plane corrected
        for it in range(self.walk.level_iterations + 1):
            knees = np.array([wl.knee_at_height(ses.model, n, float(h), self.plane.normal, self.plane.offset)[0]
                              for n, h in zip(ses.model.leg_names, led.hips)])
            ses.commander.command(knees, led.hips)
            est = self._look()
            if it == self.walk.level_iterations or tilt_angle(est.up_body) <= 0.5 * ses.config.tolerance:
                break
            # the ground from the pose the servos hold now (read back: a controller that sent
            # them home behind our back is resynchronised by the command) and the tilt measured
            self.plane = wl.Plane(self._level_normal(est.up_body), self.plane.offset)
        # 5. place the legs where the gait has them at t = 0, one swing each
        self.shell.phase_name = "place"
        _, start_h = self.poses.pose_at(self.plane, 0.0, led.knees)
        for name in self.gait.order:
            i = ses.model.leg_names.index(name)
            h_to = start_h[i]  # order[0] at its lift-off, the others along their stance
            if abs(h_to - led.hips[i]) < MIN_HIP_MOVE_RAD:
                continue
            self._check_lift(name, led.knees, led.hips, ses.last_up)
            ses.recorder.event("place", f"{name}: hip {math.degrees(led.hips[i]):.1f} -> {math.degrees(h_to):.1f} deg")
            self._timed_swing(i, name, float(led.hips[i]), float(h_to))
        ses.last_up = self.stepper.look().up_body

    def _end(self, s) -> None:
        """Step 7: a still look, the summary's figures, ``done``."""
        self.shell.phase_name = "end"
        self.shell.end(s, self._look(), self._cycle_m())

    def _cycle_m(self):
        """The body's travel per gait cycle, m (None before the plan)."""
        return None if self.gait is None else self.gait.speed_m_s * self.gait.period_s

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
        lo, hi = wl.height_window(self.session.model, self.plane.normal, self.centre, w.amplitude, 0.0,
                                  w.knee_margin_m, samples=5)
        lift = min(w.lift_m, hi - lo)
        if lift < self.stepper.config.min_clearance_m:
            ground = math.degrees(tilt.angle_between(self.plane.normal, tilt.Z))
            raise WalkFault(f"the ground under the robot has steepened to {ground:.1f} deg: over a "
                            f"stride the knees leave {1e3 * max(hi - lo, 0.0):.1f} mm to lift a foot "
                            f"with the body level ({1e3 * self.stepper.config.min_clearance_m:g} mm needed)")
        self.poses = dataclasses.replace(self.poses, lift=lift)
        self._height_target = min(max(self._height_target, lo), hi - lift)

    def _sag_turn(self, leg: str) -> np.ndarray:
        """The turn (rotation vector, body frame, rad) the loaded feet's plane makes when
        ``leg`` lifts, from the calibration's sag (:func:`hexopt.levelling.ground.feet_normal`
        with ``sag``: the loaded plane of the six feet and of the five left), turned back; zero
        without a calibration that carries the sag."""
        ses = self.session
        sag = None if ses.calibration is None else ses.calibration.sag()
        if sag is None:
            return np.zeros(3)
        from hexopt.levelling.ground import feet_normal

        stance = np.array([n != leg for n in ses.model.leg_names])
        n6 = feet_normal(ses.model, ses.ledger.knees, ses.ledger.hips, sag=sag)
        n5 = feet_normal(ses.model, ses.ledger.knees, ses.ledger.hips, stance, sag=sag)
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
        """One leg's swing in the gait's swing time, tick by tick (the placement); then the
        servos and the body are waited for (no resync: the controller's ramp may still be
        running on the last tick's targets)."""
        ses, led = self.session, self.session.ledger
        if self.feet is not None:
            self.feet.lift(i)
        self.shell.swing_leg = name
        t0 = ses.now()
        while True:
            ses.meter.read(TICK_SAMPLES)
            s = min((ses.now() - t0) / self.gait.swing_s, 1.0)
            k, h = self.poses.swing_pose(self.plane, name, s, hip_from, hip_to)
            knees, hips = led.knees.copy(), led.hips.copy()
            knees[i], hips[i] = k, h
            ses.commander.send_pose(knees, hips)
            if s >= 1.0:
                break
        self.shell.swing_leg = ""
        if self.feet is not None:
            self.feet.land(i)
        ses.commander.wait_for_servos("a placement swing")
        ses.commander.settle()

    # -- the control loop -------------------------------------------------------------------

    def _tick_loop(self, s) -> None:
        """Step 6 of the module doc: one tick per :data:`TICK_SAMPLES` IMU samples until the
        gait's odometry has covered the distance and the last swing has landed."""
        ses, w, g = self.session, self.walk, self.gait
        if self.feet is not None:
            self.feet.restart()
        t0 = self.shell.begin()
        self.feedforward, self._swing_error = {}, (np.zeros(3), 0.0)
        self._height_target = self.plane.offset
        # swings to make: the body moves speed * swing_s (stride / 5) per swing
        ticks = _Ticks(t0=t0, total=math.ceil(w.distance_m / (g.speed_m_s * g.swing_s) - 1e-9),
                       knees=ses.ledger.knees.copy())
        while self._tick(s, ticks):
            pass
        self.shell.finish_ticks(s)
        ses.commander.wait_for_servos("the last swing")
        ses.commander.settle()

    def _tick(self, s, k: _Ticks) -> bool:
        """One tick: read, watch the tilt, trim, the gait's pose sent; False after the last."""
        ses, w, g = self.session, self.walk, self.gait
        now, dt, up = self.shell.read(s)
        t = now - k.t0
        # the trim: the plane turned by trim_gain*dt of the rotation taking up onto z
        turn, error = trim_turn(up, w.trim_gain, dt)
        self.plane = wl.Plane(turn @ self.plane.normal, self.plane.offset)
        swings_done = int(t / g.swing_s)
        if swings_done >= k.total:
            t = k.total * g.swing_s  # the last swing lands
        leg = g.swinging(t) if swings_done < k.total else None
        if leg != k.swinging:
            self._next_swing(k, leg, up)
        self.shell.swing_leg = leg or ""
        k.knees, hips = self._tick_pose(t, leg, error, dt, k.knees)
        ses.commander.send_pose(k.knees, hips)
        self.shell.odometry = g.speed_m_s * min(t, k.total * g.swing_s)
        s.odometry_m = self.shell.odometry
        self.shell.ticked(s)
        return swings_done < k.total

    def _next_swing(self, k: _Ticks, leg, up) -> None:
        """The swing leg changes: the last one lands (its pre-turn learns), the next one's lift
        is checked and its height window re-planned."""
        ses = self.session
        names = ses.model.leg_names
        if k.swinging is not None and self.feet is not None:
            self.feet.land(names.index(k.swinging))
        self._learn(k.swinging)
        if leg is not None:
            self._replan_height()
            self._check_lift(leg, ses.ledger.knees, ses.ledger.hips, up)
            if leg not in self.feedforward:
                self.feedforward[leg] = self.walk.sag_prior * self._sag_turn(leg)
            if self.feet is not None:
                self.feet.lift(names.index(leg))
        k.swinging = leg

    def _tick_pose(self, t: float, leg, error, dt: float, knees):
        """The gait's pose at ``t`` on the plane as trimmed, the body height rate-limited and
        the swing's pre-turn applied."""
        step = self.walk.height_rate_m_s * dt  # the body height follows the window, rate-limited
        c = self.plane.offset + min(max(self._height_target - self.plane.offset, -step), step)
        self.plane = base = wl.Plane(self.plane.normal, c)
        w_ff = self._feedforward_weight(leg, t)
        plane = base
        if w_ff > 0:
            plane = wl.Plane(tilt.from_rotation_vector(w_ff * self.feedforward[leg]) @ base.normal, base.offset)
            self._swing_error = (self._swing_error[0] + w_ff * error, self._swing_error[1] + w_ff)
        return self.poses.pose_at(plane, t, knees)


class WalkRunner(WalkFront):
    """The front of a walk: a session running a :class:`WalkJob`.

    Parameters
    ----------
    model, imu, maestro, servo_map, **kwargs
        As :class:`~hexopt.runner.Runner` (``solve`` defaults to none: the walk's legs are
        closed forms).
    walk, step_config, feet, sleep_meter
        As :class:`WalkJob`.
    """

    def __init__(self, model, imu, maestro, servo_map, *, walk: WalkConfig = WalkConfig(),
                 step_config: StepConfig = StepConfig(), feet=None, sleep_meter: SleepMeter | None = None,
                 **kwargs):
        kwargs.setdefault("solve", _no_levelling_solve)  # the walk's legs are closed forms
        session = Session(model, imu, maestro, servo_map, summary=WalkSummary(), **kwargs)
        super().__init__(session, WalkJob(session, walk, step_config, feet, sleep_meter))

