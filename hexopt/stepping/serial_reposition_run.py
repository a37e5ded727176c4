"""``hexopt level --reposition`` on a 3-DOF robot: measure the slope, choose where each foot
stands so the body can stand level on it, step the feet there one leg at a time, then level
with the feet fixed where they stand (docs/stepping.md, "`hexopt level --reposition` on a 3-DOF
robot").

:class:`SerialRepositionJob` is the levelling job (:class:`hexopt.loop.level_job.LevelJob`:
the 3-DOF moves, the feet where they stand) with the repositioning before it::

    1. look       gravity-up, still
    2. ground     the slope and the heading on it: the plane of the feet the joints hold and
                  up (hexopt.levelling.ground.ground_from_normal)             event "reposition"
    3. feet       the plan at that slope: the table the codegen step wrote (serial_table_plan:
                  build/<model>/serial_reposition.npz, NumPy only; --method compiled or
                  closed_form), or the repositioning NLP live (serial_nlp_plan, CasADi; sqp or
                  ipopt); the placement put on the ground the robot stands on, every foot
                  within reach of the tilted body (hexopt.levelling.serial_placement)
    4. check      before anything moves: the order of the lifts whose most loaded standing
                  joint is least with every five-foot margin and torque within the model's
                  limits (hexopt.stepping.serial_steps.plan_order: StabilityError or
                  KneeLoadError), and every tick of every swing inside the joint and pulse
                  limits (UnreachableError, ServoLimitError)
    5. steps      each leg in turn: lifted, moved and placed along its swing, one pose a tick;
                  the servos and the body waited for                     events "step", "step_end"
    6. level      the levelling job's loop, measuring afresh, from the feet where they stand

The summary gets ``steps``; on the twin ``max_foot_slip_mm`` is the standing feet's slip.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from hexopt.levelling.ground import ground_from_normal
from hexopt.levelling.serial_path import feet_of
from hexopt.levelling.serial_placement import levels, on_ground
from hexopt.loop.level_job import AroundLevel, LevelJob
from hexopt.loop.session import Session
from hexopt.robot import tilt
from hexopt.runner import Runner, SessionFront
from hexopt.stepping.serial_steps import plan_order, swing_path

#: A still look: IMU samples (0.5 s at 100 Hz) and the longest wait for them, s.
LOOK_SAMPLES, LOOK_TIMEOUT_S = 50, 5.0
#: IMU samples read between two ticks of a swing (20 ms at 100 Hz; 1° a tick is 50°/s).
TICK_SAMPLES = 2
#: Feet closer than this to their place are not moved, m.
MOVE_MIN_M = 0.002
#: A slope measured beyond the edge at its heading is planned this far below the edge, rad
#: (:data:`hexopt.levelling.serial_plan_table.BELOW_EDGE`).
BELOW_EDGE_RAD = math.radians(0.1)


def serial_nlp_plan() -> Callable:
    """The live plan: ``plan(model, ground, joints, up) -> (Placement or None, note)`` from
    :func:`hexopt.levelling.serial_reposition.solve_stance` at the measured slope (CasADi); a
    slope beyond the edge at that heading is planned :data:`BELOW_EDGE_RAD` below the edge
    (:func:`~hexopt.levelling.serial_reposition.reposition_row`)."""

    def plan(model, ground, joints, up):
        from hexopt.levelling.serial_reposition import reposition_row, solve_stance  # CasADi

        st, note = solve_stance(model, ground.inclination, ground.yaw), ""
        if not st.levelled:
            row = reposition_row(model, ground.yaw)
            if row.stance is None:
                return None, "the NLP levels nothing at that heading; the feet stay"
            edge = row.max_inclination
            st = solve_stance(model, max(edge - BELOW_EDGE_RAD, 0.0), ground.yaw, row.stance.x)
            st = st if st.levelled else row.stance
            note = f" (beyond the edge there, {math.degrees(edge):.2f} deg: planned at {math.degrees(st.inclination):.2f})"
        p = on_ground(model, st.feet, up, joints)
        if p.joints is None:
            return None, f"NLP live{note}: a foot out of reach from the tilted body; the feet stay"
        return p, f"NLP live{note}: {levels(model, p.joints, up)[1]}"

    return plan


def serial_table_plan(table) -> Callable:
    """The plan from the table written ahead of time (no CasADi): ``plan(model, ground, joints,
    up) -> (Placement or None, note)`` by :func:`hexopt.levelling.serial_plan_table.choose_feet`;
    refused (None), the feet stay and the levelling goes on from them. ``table``: a
    :class:`~hexopt.levelling.serial_plan_table.FeetTable` checked against the model."""
    from hexopt.levelling.serial_plan_table import choose_feet

    def plan(model, ground, joints, up):
        c = choose_feet(model, table, joints, up, ground.inclination, ground.yaw)
        if c.placement is None:
            return None, f"table: refused, {c.note}; the feet stay"
        return c.placement, f"table: {c.note}"

    return plan


class SerialRepositionJob(AroundLevel):
    """Reposition a 3-DOF robot's feet by steps (module doc), then level.

    Parameters
    ----------
    session : hexopt.loop.session.Session
    plan : callable, optional
        ``plan(model, ground, joints, up) -> (Placement or None, note)``; default
        :func:`serial_nlp_plan` (:func:`serial_table_plan` needs no CasADi).
    feet : object, optional
        The twin's stance-foot meter (:class:`hexopt.sim.slip.StanceSlip`); None on a robot.
    """

    def __init__(self, session, *, plan: Callable | None = None, feet=None):
        self.level = LevelJob(session)
        self.plan = plan or serial_nlp_plan()
        self.feet = feet
        session.summary.steps = 0

    def run(self, session) -> None:
        self._reposition(session)
        # the gyro calibration's still samples were taken before the steps: measure afresh
        session.meter.forget_still_samples()
        self.level.run(session)

    def _look(self, session):
        est = session.meter.look(LOOK_SAMPLES, LOOK_TIMEOUT_S, "reposition")
        session.last_up = est.up_body
        return est.up_body

    def _reposition(self, session) -> None:
        model, rec = session.model, session.recorder
        up, q = self._look(session), session.ledger.q.copy()
        feet = feet_of(model, q)
        n, _ = tilt.fit_plane(feet)
        g = ground_from_normal(n, up)
        if math.isnan(g.yaw):
            rec.event("reposition", f"ground {g.inclination_deg:.2f} deg: flat, no heading on it; the feet stay")
            return
        placement, note = self.plan(model, g, q, up)
        rec.event("reposition", f"ground {g.inclination_deg:.2f} deg at yaw {g.yaw_deg:.1f} deg (estimated); "
                                f"plan: {note}")
        if placement is None:
            return
        legs = [i for i in range(len(model.legs))
                if np.linalg.norm(placement.feet[i] - feet[i]) >= MOVE_MIN_M]
        order, worst, least = plan_order(model, feet, placement.feet, q, placement.joints, up, legs)
        paths = self._check_paths(session, order, feet, placement, n)
        rec.event("reposition", "feet to " + ", ".join(
            f"{m} {1e3 * np.linalg.norm(placement.feet[i] - feet[i]):.0f} mm" for i, m in enumerate(model.leg_names))
            + f" (shifted {1e3 * np.linalg.norm(placement.shift):.0f} mm along the ground, joint margin "
              f"{100 * placement.margin:.1f} %); step order {', '.join(order) or '-'}: most loaded standing "
              f"joint {100 * worst:.0f} % of stall, least five-foot margin {1e3 * least:.1f} mm (predicted)")
        for name, path in zip(order, paths):
            self._step(session, model.leg_names.index(name), path, placement.feet)
            session.summary.steps += 1

    def _check_paths(self, session, order, feet, placement, normal) -> list:
        """Every swing's joints, tick by tick (:func:`~hexopt.stepping.serial_steps.swing_path`),
        each tick's pose checked against the servo map's joint and pulse limits, before
        anything moves (UnreachableError, ServoLimitError)."""
        model, q = session.model, session.ledger.q.copy()
        names = model.joint_names
        paths = []
        for name in order:
            i = model.leg_names.index(name)
            path = swing_path(model.legs[i], feet[i], placement.feet[i], normal, q[i])
            for joints in path:
                pose = q.copy()
                pose[i] = joints
                session.servo_map.check(joints={j: pose[:, k] for k, j in enumerate(names)})
            q[i] = path[-1]
            paths.append(path)
        return paths

    def _step(self, session, i: int, path, target) -> None:
        """Lift, move and place leg ``i`` along ``path`` (ticks, 3), one pose a tick, then wait
        for the servos and the body."""
        model, rec, com = session.model, session.recorder, session.commander
        name = model.leg_names[i]
        start = feet_of(model, session.ledger.q)[i]
        rec.event("step", f"{name}: lift, move {1e3 * np.linalg.norm(target[i] - start):.1f} mm and place "
                          f"in {len(path)} ticks")
        if self.feet is not None:
            self.feet.begin_step()
            self.feet.lift(i)
        for joints in path:
            session.meter.read(TICK_SAMPLES)
            q = session.ledger.q.copy()
            q[i] = joints
            com.send_joints(q)
        if self.feet is not None:
            self.feet.land(i)
        com.wait_for_servos(f"the step of {name}")
        com.settle()
        slip = "" if self.feet is None else f"; the standing feet slipped {1e3 * self.feet.step_slip():.2f} mm"
        up = self._look(session)
        rec.event("step_end", f"{name}: placed; tilt {math.degrees(tilt.tilt_angle(up)):.2f} deg{slip}")


class SerialRepositionRunner(Runner):
    """A :class:`~hexopt.runner.Runner` whose job is a :class:`SerialRepositionJob`.

    Parameters
    ----------
    model, imu, maestro, servo_map, **kwargs
        As :class:`~hexopt.runner.Runner`.
    plan, feet
        As :class:`SerialRepositionJob`.
    """

    def __init__(self, model, imu, maestro, servo_map, *, plan: Callable | None = None, feet=None, **kwargs):
        session = Session(model, imu, maestro, servo_map, **kwargs)
        SessionFront.__init__(self, session, SerialRepositionJob(session, plan=plan, feet=feet))
