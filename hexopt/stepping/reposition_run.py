"""``hexopt level --reposition``: measure the slope, choose hip angles that widen what can be
levelled, reach them by steps one leg at a time, then level with the normal loop.

:class:`RepositionJob` is the levelling job (:class:`hexopt.loop.level_job.LevelJob`) with the
repositioning before it (everything else — start-up, the record, faults, Ctrl-C — is the
session's); :class:`RepositionRunner` is the :class:`hexopt.runner.Runner` that runs it::

    1. look          gravity-up, still (the step primitive's look)
    2. ground        the slope and the heading on it from the six feet and up
                     (hexopt.levelling.ground.estimate_ground)            event "reposition"
    3. hips          the plan at that heading: the table written by the codegen step
                     (table_plan: build/<model>/reposition.npz, NumPy only; what hexopt level
                     uses with --method compiled or closed_form), or the repositioning NLP
                     live (nlp_plan, CasADi; hexopt level --method sqp or ipopt)
    3b. crouch       all knees to put each tip ``crouch_m`` above full extension (body lowered
                     parallel to the ground): a knee's lever |∂h/∂θ| falls from 75 mm/rad at
                     the 60° stance to ~45 mm/rad there, and so does the torque a lift puts on
                     the stance knees (hexopt.robot.statics: lifting LR on 9.5° at yaw 45°
                     loads LM to 134 % of an HS-311's stall at the stance, 95 % crouched)
    4. steps         one leg at a time, in the order that keeps the most loaded knee lowest
                     with every margin above the minimum (hexopt.stepping.order.plan_order),
                     each a hexopt.stepping.step.Stepper.step
    5. level         the levelling job's loop (measure, solve, command) from the new pose

The summary gets ``steps`` (the number of steps made) and, on the twin, ``max_foot_slip_mm``
from the stance-foot meter the caller passes as ``slip``.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from hexopt.levelling.ground import estimate_ground
from hexopt.robot import kinematics as kin
from hexopt.robot import tilt
from hexopt.loop.level_job import AroundLevel, LevelJob
from hexopt.loop.session import Session
from hexopt.runner import Runner, SessionFront
from hexopt.stepping.order import legs_to_move, plan_order
from hexopt.stepping.geometry import knee_at_height
from hexopt.stepping.step import StepConfig, Stepper

#: Crouch before stepping: each tip this far above its full extension, m. [assumed] 5 mm:
#: room for the contact search below the estimated plane (the body corner over a lifted leg
#: drops, so contact comes early: 0-5 mm below the plane on the twin), and the knees' lever
#: — the torque per newton of foot load — 40 % below the stance's.
CROUCH_M = 0.005
#: A slope measured beyond the steepest the hips can level at that heading is planned this far
#: below it, rad (0.1°: the margin mode then still has a little knee margin to maximise).
BELOW_STEEPEST_RAD = math.radians(0.1)


def nlp_plan(mode: str = "margin") -> Callable:
    """The default plan: ``plan(model, ground, knees, hips) -> hips (6,) rad`` from the
    repositioning NLP at the measured heading (:class:`hexopt.levelling.reposition.RepositionNlp`,
    built once per model; the model's minimum stability margin). ``mode`` "margin" (default):
    the hips that level the measured slope with the most knee margin
    (:meth:`RepositionNlp.solve_margin`: robust to the slope's measurement error and the
    knees' sag; a slope measured steeper than the steepest any hips level at that heading is
    planned :data:`BELOW_STEEPEST_RAD` below that), the steepest-slope hips when IPOPT fails;
    "steepest": the hips of the steepest levelable slope at that heading
    (:meth:`RepositionNlp.solve`). Measured on the as-built twin (build seed 0, calibrated,
    9.5° at yaw 45°, measured 9.80° at yaw 43.4°: beyond every hips' reach, 9.74° there):
    "steepest" gave up 0.23° short of reach (the measured slope is off by the IMU's and the
    kinematics' errors)."""
    cache = {}

    def plan(model, ground, knees, hips):
        from hexopt.levelling.reposition import RepositionNlp  # CasADi

        nlp = cache.get(model.sha256)
        if nlp is None:
            nlp = cache[model.sha256] = RepositionNlp(model)
        steepest = nlp.solve(ground.yaw, knees, hips)
        if mode == "margin":
            incl = min(ground.inclination, steepest.max_inclination - BELOW_STEEPEST_RAD)
            r = nlp.solve_margin(ground.yaw, incl, knees, hips)
            if r.status == "Solve_Succeeded":
                return r.hips
        return steepest.hips

    return plan


def table_plan(table, mode: str = "margin") -> Callable:
    """The plan from the table written ahead of time (no CasADi): ``plan(model, ground, knees,
    hips) -> (hips, note)`` (rad; the note goes into the record) by
    :func:`hexopt.levelling.plan_table.choose_hips` — the nearest grid entries, the first whose
    hips level the measured slope with the hips fixed; when none does (refused), the hips
    stay and the levelling goes on from them. ``table`` is a
    :class:`~hexopt.levelling.plan_table.PlanTable` checked against the model
    (:func:`~hexopt.levelling.plan_table.read_table`); ``mode`` as :func:`nlp_plan`'s."""
    from hexopt.levelling.plan_table import choose_hips

    def plan(model, ground, knees, hips):
        c = choose_hips(model, table, knees, ground.inclination, ground.yaw, mode)
        if c.hips is None:
            return np.asarray(hips, dtype=float), f"table ({mode}): refused, {c.note}; the hips stay"
        return c.hips, f"table ({mode}): {c.note}"

    return plan


class RepositionJob(AroundLevel):
    """Reposition the feet by steps (module doc), then level.

    Parameters
    ----------
    session : hexopt.loop.session.Session
    plan : callable, optional
        ``plan(model, ground, knees, hips) -> hips`` (rad), or ``(hips, note)`` (the note is
        recorded); default :func:`nlp_plan` (:func:`table_plan` needs no CasADi).
    step_config : StepConfig, optional
    feet : object, optional
        The twin's stance-foot meter (:class:`hexopt.sim.slip.StanceSlip`), for the steps'
        slip; None on a robot.
    crouch_m : float or None
        Crouch before stepping (:data:`CROUCH_M`); None: no crouch.
    """

    def __init__(self, session, *, plan: Callable | None = None, step_config: StepConfig = StepConfig(),
                 feet=None, crouch_m: float | None = CROUCH_M):
        self.level = LevelJob(session)
        self.crouch_m = crouch_m
        self.plan = plan or nlp_plan()
        self.stepper = Stepper(session, step_config, feet=feet)
        session.summary.steps = 0

    def run(self, session) -> None:
        self._reposition(session)
        # The first measurement starts from the gyro calibration's still samples
        # (Meter.measure_up): taken before the steps, they are stale now. Measure afresh.
        session.meter.forget_still_samples()
        self.level.run(session)

    def _reposition(self, session) -> None:
        model, led, rec, s = session.model, session.ledger, session.recorder, session.summary
        est = self.stepper.look()
        session.last_up = est.up_body
        g = estimate_ground(model, led.knees, led.hips, est.up_body,
                            sag=None if session.calibration is None else session.calibration.sag())
        if math.isnan(g.yaw):
            rec.event("reposition", f"ground {g.inclination_deg:.2f} deg: flat, no heading on it; "
                                    f"the hips stay")
            return
        target = self.plan(model, g, led.knees, led.hips)
        if isinstance(target, tuple):  # (hips, what the plan says of them)
            target, note = target
            rec.event("reposition", f"plan: {note}")
        target = np.asarray(target, dtype=float)
        lo, hi = model.limits_array("hip")
        target = np.clip(target, lo, hi)
        remaining = legs_to_move(model, led.hips, target)
        rec.event("reposition", f"ground {g.inclination_deg:.2f} deg at yaw {g.yaw_deg:.1f} deg "
                                f"(estimated); hips to "
                                + ", ".join(f"{n} {math.degrees(h):.1f}" for n, h in zip(model.leg_names, target))
                                + f" deg; {len(remaining)} leg(s) to step")
        if self.crouch_m is not None and remaining:
            self._crouch(session)
        order, worst, least = plan_order(model, led.knees, led.hips, target, session.last_up, remaining)
        if remaining:
            rec.event("reposition", f"step order {', '.join(order)}: most loaded knee "
                                    f"{100 * worst:.0f} % of stall, least five-foot margin "
                                    f"{1e3 * least:.1f} mm (predicted)")
        for leg in order:
            self.stepper.step(leg, float(target[model.leg_names.index(leg)]))
            s.steps += 1
            session.last_up = self.stepper.last_up

    def _crouch(self, session) -> None:
        """Every tip :attr:`crouch_m` above its full extension, the body lowered parallel."""
        model, led = session.model, session.ledger
        knees = np.array([knee_at_height(model, n, float(h), tilt.Z,
                                         float(kin.tip_height_interval(model, n)[0])
                                         + model.leg(n).hip_position[2] + self.crouch_m)[0]
                          for n, h in zip(model.leg_names, led.hips)])
        session.recorder.event("reposition", f"crouch: every tip {1e3 * self.crouch_m:g} mm above full "
                                             f"extension (knees " + ", ".join(
                                                 f"{n} {math.degrees(k):.1f}" for n, k in zip(model.leg_names, knees))
                                             + " deg)")
        session.commander.command(knees, led.hips)
        session.last_up = self.stepper.look().up_body


class RepositionRunner(Runner):
    """A :class:`~hexopt.runner.Runner` whose job is a :class:`RepositionJob`.

    Parameters
    ----------
    model, imu, maestro, servo_map, **kwargs
        As :class:`~hexopt.runner.Runner`.
    plan, step_config, feet, crouch_m
        As :class:`RepositionJob`.
    """

    def __init__(self, model, imu, maestro, servo_map, *, plan: Callable | None = None,
                 step_config: StepConfig = StepConfig(), feet=None, crouch_m: float | None = CROUCH_M,
                 **kwargs):
        session = Session(model, imu, maestro, servo_map, **kwargs)
        SessionFront.__init__(self, session, RepositionJob(session, plan=plan, step_config=step_config,
                                                           feet=feet, crouch_m=crouch_m))


def reposition_runner(model, imu, maestro, servo_map, **kwargs):
    """The ``--reposition`` runner for ``model``'s legs: a
    :class:`hexopt.stepping.serial_reposition_run.SerialRepositionRunner` for ``serial-3dof``
    ones (``plan``, ``feet`` and the runner's keywords; the rod-linkage step's ``step_config``
    and ``crouch_m`` do not apply), else a :class:`RepositionRunner`."""
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    if model.leg_kind == SERIAL_3DOF:
        from hexopt.stepping.serial_reposition_run import SerialRepositionRunner

        kwargs.pop("step_config", None)
        kwargs.pop("crouch_m", None)
        return SerialRepositionRunner(model, imu, maestro, servo_map, **kwargs)
    return RepositionRunner(model, imu, maestro, servo_map, **kwargs)
