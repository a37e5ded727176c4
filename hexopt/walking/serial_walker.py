r"""``hexopt walk`` for 3-DOF serial legs, over the real drivers (docs/walking.md, "Walking a
3-DOF robot").

:class:`SerialWalkJob` is a job of the loop's session, as :class:`hexopt.walking.walker.WalkJob`
is for rod-linkage legs, and composes the same tick shell
(:class:`hexopt.walking.walk_shell.WalkShell`: the IMU read, the fall and tilt watch, the
tick's cost, Get Errors, the log's gait columns, the figures)::

    1. plan       a still look; the ground: the plane of the six feet the servos hold,
                  turned by the rotation that takes the measured gravity-up onto body z; per
                  pattern (tripod, tetrapod, wave: fastest first) the timing that walks at
                  --speed with strides up to stride_m, the first whose statics pass
                  (hexopt.walking.serial_choice.gait_statics); one cycle of ticks planned and
                  checked (joint, pulse and servo-speed limits, the standing joints' loaded
                  speed): SerialGaitError or WalkPlanError, nothing has moved
    2. level      the session's leg-kind moves (hexopt.loop.leg_moves.SerialMoves): still
                  measurements, the 3-DOF leveller's decisions, the body's path with the feet
                  where they stand, until the --tolerance band; then step 1 again from the
                  levelled pose: the plan walked                                event "walk"
    3. place      each leg in turn swings from where it stands to its foot at the plan's
                  first tick, the five others' stability margin checked first  event "place"
    4. walk       one tick per TICK_SAMPLES IMU samples: the trim turns the plan's feet about
                  the ground point under the body, the 18 joints by the closed-form inverse,
                  checked against their joint and pulse limits and the servo's turn in a tick
                  (SerialGaitError: the walk stops with the last pose held), one Set Target per
                  servo, no wait; until the gait's odometry has covered the distance (whole
                  slots: the last swing lands)
    5. look       a still look: the summary's final roll, pitch, ground and margin

**The trim** is the rod-linkage walk's (an integral controller on the measured tilt,
:func:`~hexopt.walking.walk_shell.trim_turn`), applied as a 3-DOF leg applies it: the feet are
turned about the point of the ground under the body origin, so the body turns the other way
over feet that stay where they are (a rod-linkage leg can only turn the plane its knees follow).
The rod-linkage walk's pre-turn (what its knees give at each lift) and its height replanning
(the ramp) are not done here.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hexopt.levelling.leveller import DONE, GIVE_UP
from hexopt.levelling.serial_path import feet_of
from hexopt.levelling.stability import StabilityError, support_margin
from hexopt.loop.session import Session
from hexopt.robot import tilt
from hexopt.robot.leg_kinds import SERIAL_3DOF
from hexopt.robot.servo import servo_speed_rad_s
from hexopt.walking import serial_gait as sg
from hexopt.walking.legs import WalkPlanError
from hexopt.walking.serial_choice import GaitChoice, check_loaded_steps, gait_statics
from hexopt.walking.serial_plan import SerialGaitError, leg_joints, plan
from hexopt.walking.walk_shell import TICK_SAMPLES, SleepMeter, WalkFront, WalkShell, trim_turn
from hexopt.walking.walker import WalkConfig, WalkSummary

#: The longest stride a 3-DOF walk takes, m: 60 mm, where the tripod's worst femur carries
#: 77.6 % of the MG996R's stall on 5 deg (docs/walking.md: the tripod passes up to 85 mm, so
#: a robot somewhat heavier than drawn still walks the tripod).
STRIDE_M = 0.060
#: A placement swing moves its foot at most this fast, m/s, and takes at least PLACE_MIN_TICKS
#: ticks; longer when a joint needs it (up to PLACE_MAX_TICKS).
PLACE_SPEED_M_S = 0.05
PLACE_MIN_TICKS, PLACE_MAX_TICKS = 15, 400
#: Feet closer than this to their place are not moved, m.
PLACE_MIN_M = 0.001
#: A still look: IMU samples (0.5 s at 100 Hz) and the longest wait for them, s (the rod-linkage
#: walk's step look, :class:`hexopt.stepping.step.StepConfig`).
LOOK_SAMPLES, LOOK_TIMEOUT_S = 50, 5.0


def walk_servo_speed(model, floor: int) -> int:
    """The Maestro speed limit of a 3-DOF walk, (0.25 µs)/(10 ms): the servos' no-load speed
    (``[servos] speed_s_per_60deg``) on the steepest µs-per-degree channel, never below
    ``floor``, so the controller never slows a tick the plan allows (80 % of that speed)."""
    us_per_rad = max(abs(leg.servo(j).us_per_rad) for leg in model.legs for j in leg.joint_names)
    return max(int(floor), math.ceil(servo_speed_rad_s(model.servo_speed_s_per_60deg) * us_per_rad / 25.0))


def timed_gait(pattern: sg.GaitPattern, speed_m_s: float, stride_m: float, step_height_m: float) -> sg.SerialGait:
    """``pattern`` timed for ``speed_m_s`` exactly: at that speed the stride grows with the
    slot, so the slot is the most whole ticks whose stride is within ``stride_m`` (one tick at
    least)."""
    travel = pattern.slots - 1  # stride = speed * duty * period = speed * (slots - 1) * slot
    ticks = max(1, math.floor(stride_m / (speed_m_s * travel * sg.TICK_S) + 1e-9))
    return sg.SerialGait(pattern, speed_m_s * travel * ticks * sg.TICK_S, ticks, step_height_m)


def choose_timed(model, grnd: sg.Ground, speed_m_s: float, stride_m: float = STRIDE_M,
                 step_height_m: float | None = None) -> tuple[sg.SerialGait | None, GaitChoice]:
    """(the fastest pattern's timed gait whose statics pass, every pattern's statics); None
    when none passes. Each pattern is judged at the stride it walks."""
    height = sg.default_step_height(model) if step_height_m is None else step_height_m
    gaits = [timed_gait(p, speed_m_s, stride_m, height) for p in sg.PATTERNS]
    found = tuple(gait_statics(model, g, grnd) for g in gaits)
    chosen = next((g for g, st in zip(gaits, found) if st.ok), None)
    return chosen, GaitChoice(None if chosen is None else chosen.pattern, found)


def walk_plan(model, grnd: sg.Ground, speed_m_s: float, stride_m: float = STRIDE_M,
              step_height_m: float | None = None):
    """(the checked plan of one cycle, the choice) of a walk at ``speed_m_s`` on ``grnd``.

    Raises
    ------
    WalkPlanError
        No pattern's statics pass (every pattern's worst torque and margin said).
    SerialGaitError
        A tick outside a joint's or servo's limits, or faster than a servo turns (with the
        fastest speed the chosen pattern walks at, when that is what fails).
    """
    gait, choice = choose_timed(model, grnd, speed_m_s, stride_m, step_height_m)
    if gait is None:
        raise WalkPlanError(f"no gait is within the servos: {'; '.join(s.describe() for s in choice.statics)}")
    try:
        walk = plan(model, gait, grnd)
        check_loaded_steps(model, walk)
    except SerialGaitError as e:
        if e.reason != "speed":
            raise
        from hexopt.walking.serial_speed import fastest_timing

        try:
            best = fastest_timing(model, gait.pattern, stride_m, grnd, gait.step_height_m).speed_m_s
            hint = f"; the {gait.pattern.name} walks at most {best:.3f} m/s here (--speed)"
        except SerialGaitError:
            hint = ""
        raise SerialGaitError(f"{e} at --speed {speed_m_s:g} m/s{hint}", e.leg, e.joint, e.tick, e.reason) from None
    return walk, choice


def place_path(leg, start, end, normal, height: float, ticks: int, first_tick: int = 0) -> np.ndarray:
    """The joints (ticks, 3) of ``leg``'s swing from foot ``start`` to ``end`` (body frame, m)
    in ``ticks`` ticks: a smooth step along the line, lifted ``height`` m · 64 s³(1 − s)³ along
    ``normal``; every tick within the joint and pulse limits (SerialGaitError)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    out = np.empty((ticks, 3))
    for k in range(1, ticks + 1):
        s = k / ticks
        foot = start + (3 * s**2 - 2 * s**3) * (end - start) + height * 64.0 * s**3 * (1 - s) ** 3 * normal
        out[k - 1] = leg_joints(leg, foot, first_tick + k)
    return out


def check_step(model, before, after, allowed: float, tick: int) -> None:
    """SerialGaitError naming leg, joint and ``tick`` where a joint turns from ``before`` to
    ``after`` ((6, 3) rad) by more than ``allowed`` rad (a servo's turn in a tick)."""
    steps = np.abs(np.asarray(after) - np.asarray(before))
    i, j = np.unravel_index(int(np.argmax(steps)), steps.shape)
    if steps[i, j] > allowed:
        leg = model.legs[i]
        raise SerialGaitError(f"{leg.name}.{leg.joint_names[j]} at tick {tick}: turns "
                              f"{math.degrees(steps[i, j]):.2f} deg in a tick, more than the "
                              f"{math.degrees(allowed):.2f} deg its servo turns in one", leg.name,
                              leg.joint_names[j], tick, "speed")


class SerialWalkJob:
    """Walk a 3-DOF robot (module doc): the session's job for ``hexopt walk``.

    Parameters
    ----------
    session : hexopt.loop.session.Session
    walk : WalkConfig
        Distance, heading, speed, the trim's gain and the tilt and Get Errors watch (its
        rod-linkage fields — amplitude, lift, knee margin, pre-turn — are not used).
    stride_m : float
        The longest stride, m (:func:`timed_gait`).
    step_height_m : float, optional
        A swing's peak lift, m (default :func:`hexopt.walking.serial_gait.default_step_height`).
    feet : object, optional
        The twin's stance-foot meter (``lift(i)``, ``land(i)``, ``restart()``); None on a robot.
    sleep_meter : SleepMeter, optional
        The ``sleep`` the IMU driver was given, for the ticks' cost.
    """

    def __init__(self, session, walk: WalkConfig = WalkConfig(), stride_m: float = STRIDE_M,
                 step_height_m: float | None = None, feet=None, sleep_meter: SleepMeter | None = None):
        self.session, self.walk, self.feet = session, walk, feet
        self.stride_m, self.step_height_m = stride_m, step_height_m
        self.shell = WalkShell(session, walk, sleep_meter)
        self.plan = self.choice = self.leveller = None
        #: The leveller's word on the level start (the ``walk`` event's first part).
        self.levelled = ""
        self._standing = np.ones(len(session.model.leg_names), bool)

    @property
    def gait(self):
        return None if self.plan is None else self.plan.gait

    def iterations(self) -> int:
        return 0 if self.leveller is None else self.leveller.iterations

    def interrupted(self, session) -> bool:
        return False

    def finish(self, session, summary) -> None:
        """Nothing: the walk's figures are made as the walk ends (:meth:`run`)."""

    def _cycle_m(self):
        return None if self.gait is None else self.gait.speed_m_s * self.gait.period_s

    def run(self, session) -> None:
        s = session.summary
        try:
            self._look()
            self._plan(s, announce=False)  # refused before anything moves
            self._level()
            self._plan(s, announce=True)
            self._place()
            self._tick_loop(s)
            self.shell.phase_name = "end"
            self.shell.end(s, self._look(), self._cycle_m())
        finally:  # a fault's row keeps the phase it struck in
            self.shell.figures(s, self._cycle_m())

    def _look(self):
        """A still look, remembered as the session's last up."""
        est = self.session.meter.look(LOOK_SAMPLES, LOOK_TIMEOUT_S, "walk")
        self.session.last_up = est.up_body
        return est

    # -- 1. plan, 2. level, 3. place ----------------------------------------------------------

    def _level(self) -> None:
        """Step 2: level with the session's leg-kind moves until the band (the rod-linkage
        walk levels its feet onto the plane it walks on; a 3-DOF body levels as ``hexopt
        level`` does, the feet where they stand).

        Raises
        ------
        WalkPlanError
            The leveller gave up (beyond reach, the iteration limit): nothing walks.
        """
        ses = self.session
        self.shell.phase_name = "level"
        self.leveller = ses.leveller(ses.band, ses.config.max_iterations)
        while True:
            m = ses.meter.measure_up(ses.band, ses.frame, self.leveller, ses.commander.resync)
            ses.last_up = m.up_body
            decision = ses.moves.decide(self.leveller, m.est.up_body)
            if decision.action == DONE:
                self.levelled = decision.reason
                return
            if decision.action == GIVE_UP:
                raise WalkPlanError(f"the body is not levelled before walking (the walk does not start): "
                                    f"{decision.reason}")
            ses.recorder.iteration = decision.iteration
            ses.recorder.event("solve", decision.reason + decision.result.note)
            ses.moves.correct(decision, 1.0, m.window_rate)

    def _ground(self) -> sg.Ground:
        """The ground in the body frame of the level body: the plane of the feet the servos
        hold, turned by the rotation that takes the last measured gravity-up onto body z."""
        ses = self.session
        n, c = tilt.fit_plane(feet_of(ses.model, ses.ledger.q))
        turn = tilt.rotation_between(ses.last_up, tilt.Z)
        return sg.ground_of_plane(turn @ n, c, self.walk.heading)

    def _plan(self, s, announce: bool) -> None:
        """Step 1 (module doc): the ground, the gait, one cycle of ticks checked; the summary's
        plan, and with ``announce`` the ``walk`` event."""
        grnd = self._ground()
        self.plan, self.choice = walk_plan(self.session.model, grnd, self.walk.speed_m_s, self.stride_m,
                                           self.step_height_m)
        g = self.gait
        s.heading_deg, s.body_height_mm = math.degrees(self.walk.heading), -1e3 * grnd.offset
        s.lift_mm, s.stride_mm, s.period_s = 1e3 * g.step_height_m, 1e3 * g.stride_m, g.period_s
        groups = " / ".join(", ".join(grp) for grp in g.pattern.groups)
        statics = "; ".join(st.describe() for st in self.choice.statics)
        if not announce:
            return
        self.session.recorder.event(
            "walk", f"levelled {self.levelled}; heading {s.heading_deg:.1f} deg, {self.walk.distance_m:g} m at {100 * g.speed_m_s:.2f} cm/s: "
                    f"{g.pattern.name} gait ({groups}), stride {s.stride_mm:.1f} mm every {g.period_s:.2f} s "
                    f"({g.ticks_per_slot} ticks a slot), body {s.body_height_mm:.1f} mm over the ground "
                    f"({math.degrees(grnd.inclination):.1f} deg), step height {s.lift_mm:.1f} mm; largest "
                    f"joint step {math.degrees(self.plan.max_step):.2f} of {math.degrees(self.plan.allowed_step):.2f} "
                    f"deg a tick; statics: {statics}")

    def _place(self) -> None:
        """Step 3: each leg swings to its foot at the plan's first tick, the five others'
        stability margin checked before it lifts (StabilityError: that leg stays down)."""
        ses, model = self.session, self.session.model
        self.shell.phase_name = "place"
        target = self.plan.feet[0]
        for name in (n for grp in self.gait.pattern.groups for n in grp):
            i = model.leg_names.index(name)
            feet = feet_of(model, ses.ledger.q)
            if np.linalg.norm(target[i] - feet[i]) < PLACE_MIN_M:
                continue
            self._check_lift(name, feet)
            ses.recorder.event("place", f"{name}: foot moved {1e3 * np.linalg.norm(target[i] - feet[i]):.1f} mm "
                                        f"to its place in the gait")
            self._swing_to(i, feet[i], target[i])
        self._look()

    def _check_lift(self, name: str, feet) -> None:
        """The five other feet's stability margin before ``name`` lifts, with the body level."""
        model = self.session.model
        others = [k for k, n in enumerate(model.leg_names) if n != name]
        m = support_margin(feet[others], model.com, tilt.Z, [model.leg_names[k] for k in others])
        if m.margin < model.min_stability_margin:
            raise StabilityError(f"lifting {name} to place it refused (the walk does not start): the "
                                 f"stability margin of the other five feet would be {1e3 * m.margin:.1f} mm, "
                                 f"under the minimum {1e3 * model.min_stability_margin:g} mm")

    def _swing_to(self, i: int, start, end) -> None:
        """One placement swing, tick by tick, slow enough for every joint; then the servos and
        the body are waited for."""
        ses, model, g = self.session, self.session.model, self.gait
        leg, q0 = model.legs[i], ses.ledger.q.copy()
        ticks = max(PLACE_MIN_TICKS, math.ceil(np.linalg.norm(end - start) / (PLACE_SPEED_M_S * g.tick_s)))
        while True:
            path = place_path(leg, start, end, self.plan.ground.normal, g.step_height_m, ticks)
            steps = np.abs(np.diff(np.vstack([q0[i], path]), axis=0))
            if steps.max() <= self.plan.allowed_step or ticks >= PLACE_MAX_TICKS:
                break  # a path still too fast is refused tick by tick below
            ticks *= 2
        self._lift(i)
        self.shell.swing_leg = leg.name
        prev = q0
        for k, joints in enumerate(path, start=1):
            ses.meter.read(TICK_SAMPLES)
            q = prev.copy()
            q[i] = joints
            check_step(model, prev, q, self.plan.allowed_step, k)
            ses.commander.send_joints(q)
            prev = q
        self.shell.swing_leg = ""
        self._land(i)
        ses.commander.wait_for_servos("a placement swing")
        ses.commander.settle()

    def _lift(self, i: int) -> None:
        self._standing[i] = False
        if self.feet is not None:
            self.feet.lift(i)

    def _land(self, i: int) -> None:
        self._standing[i] = True
        if self.feet is not None:
            self.feet.land(i)

    # -- 4. walk ----------------------------------------------------------------------------

    def _tick_loop(self, s) -> None:
        """Step 4: the ticks of whole slots until the odometry covers the distance."""
        ses, g = self.session, self.gait
        if self.feet is not None:
            self.feet.restart()
        self.shell.begin()
        slots = max(1, math.ceil(self.walk.distance_m / (g.speed_m_s * g.swing_s) - 1e-9))
        trim, prev = np.eye(3), ses.ledger.q.copy()
        pivot = self.plan.ground.neutral((0.0, 0.0))
        for k in range(1, slots * g.ticks_per_slot + 1):
            _, dt, up = self.shell.read(s)
            turn, _ = trim_turn(up, self.walk.trim_gain, dt)
            trim = turn @ trim
            row = k % g.ticks_per_cycle
            self._stance(self.plan.stance[row])
            feet = pivot + (self.plan.feet[row] - pivot) @ trim.T
            q = np.array([leg_joints(leg, f, k) for leg, f in zip(ses.model.legs, feet)])
            check_step(ses.model, prev, q, self.plan.allowed_step, k)
            ses.commander.send_joints(q)
            prev = q
            self.shell.odometry = s.odometry_m = g.speed_m_s * k * g.tick_s
            self.shell.ticked(s)
        self._stance(np.ones(len(ses.model.leg_names), bool))
        self.shell.finish_ticks(s)
        ses.commander.wait_for_servos("the last swing")
        ses.commander.settle()

    def _stance(self, standing) -> None:
        """The feet that land and lift at this tick (the twin's slip meter told), and the log's
        ``swing_leg``: the legs in the air, joined by "+"."""
        for i in np.flatnonzero(standing != self._standing):
            (self._land if standing[i] else self._lift)(int(i))
        names = self.session.model.leg_names
        self.shell.swing_leg = "+".join(names[i] for i in np.flatnonzero(~self._standing))


class SerialWalkRunner(WalkFront):
    """The front of a 3-DOF walk: a session running a :class:`SerialWalkJob`.

    Parameters
    ----------
    model, imu, maestro, servo_map, **kwargs
        As :class:`~hexopt.runner.Runner`; the config's Maestro speed limit is raised to the
        servos' own (:func:`walk_servo_speed`).
    walk, stride_m, step_height_m, feet, sleep_meter
        As :class:`SerialWalkJob`.
    """

    def __init__(self, model, imu, maestro, servo_map, *, walk: WalkConfig = WalkConfig(),
                 stride_m: float = STRIDE_M, step_height_m: float | None = None, feet=None,
                 sleep_meter: SleepMeter | None = None, **kwargs):
        from hexopt.loop.config import RunnerConfig

        config = kwargs.pop("config", RunnerConfig())
        config = dataclasses.replace(config, servo_speed=walk_servo_speed(model, config.servo_speed))
        session = Session(model, imu, maestro, servo_map, summary=WalkSummary(), config=config, **kwargs)
        super().__init__(session, SerialWalkJob(session, walk, stride_m, step_height_m, feet, sleep_meter))



def walk_runner(model, *args, **kwargs):
    """The walk's front for ``model``'s legs: :class:`SerialWalkRunner` for 3-DOF ones, else
    :class:`hexopt.walking.walker.WalkRunner` (3-DOF legs take no ``step_config``)."""
    if model.leg_kind == SERIAL_3DOF:
        kwargs.pop("step_config", None)
        return SerialWalkRunner(model, *args, **kwargs)
    from hexopt.walking.walker import WalkRunner

    return WalkRunner(model, *args, **kwargs)
