"""Before giving up as "beyond reach": does every knee still move the body? (docs/design.md §10.3)

Each knee in turn is moved by :data:`PROBE_RAD` toward extension (or, at full extension, the
other way; every pulse checked like any command), the previous knee returning to its place in
the same command; when the body did not follow, the other way too (a knee at its torque limit
cannot push further down, and an unloaded foot moved up just leaves the ground: a working servo
moves the body in one of the two directions, a jammed one in neither). The body's turn,
averaged over :data:`PROBE_SAMPLES` still samples once the sway after the move has died down
(:data:`PROBE_SETTLE_RAD_S`), against the measurement the decision to give up was made on, is compared with the
turn the model predicts for that knee alone (:func:`hexopt.levelling.sag_aim.predicted_up`,
loaded with the calibration's sag, or without one with standard servos' compliance:
:func:`hexopt.calibration.estimate.nominal_sag`). Each probe is logged as a ``probe`` row.

The probes share the give-up's time budget (:data:`GIVE_UP_BUDGET_S` of robot time after the
deciding measurement, the most level pose and its measurement included): a knee is not started
when the longest probe so far would leave less than :data:`GIVE_UP_RESERVE_S` of it, and the
give-up then says which knees went unprobed. The knees whose commands left their part of the
body's turn missing are probed first, then those the most level pose moves most
(:func:`probe_order`).

A 3-DOF robot's legs are probed by :func:`probe_legs`: each femur down and up, judged on the
pair (:mod:`hexopt.levelling.serial_probe` says why), the same rows and thresholds, a budget of
:data:`SERIAL_GIVE_UP_BUDGET_S`; one joint's pair is measured by :func:`probe_pair` (also any
joint's, for ``python -m hexopt.bench.joint_probe``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.imu.errors import ImuError, NotStillError
from hexopt.levelling import sag_aim
from hexopt.levelling.response import BodyResponseError, tilt_vector
from hexopt.robot.kinematics import full_extension_knee

#: Each probe moves a knee by this much, toward extension (the foot pushes into the ground and
#: must lift the body: a foot moved up could just leave the ground — measured on the as-built
#: twin, retracting an uphill corner knee by 2° turned the body by 3 % of the prediction), or,
#: at full extension, toward retraction, rad. 2° of knee is 20 µs, four dead bands: a move every
#: servo makes for sure, which tilts the body by 0.1–0.5° (a corner leg most).
PROBE_RAD = math.radians(2.0)
#: A probe that turned the body by less than this fraction of its predicted turn (along it)
#: "did not move the body": a jammed servo, or its foot off the ground.
PROBE_FRACTION = 0.3
#: After a probe's move the body sways (on the as-built twin a ~0.4 s period, 0.3° at first);
#: the probe's window starts once the gyro rate is below this, rad/s — looser than the
#: levelling's settle (a probe's verdict needs its turn to 30 %, not a band to 0.035°): what
#: sways on averages out of the window.
PROBE_SETTLE_RAD_S = math.radians(0.5)
#: Samples of each probe's measurement (0.4 s at 100 Hz: ~0.03° of standard error per axis, a
#: third of the smallest predicted probe turn).
PROBE_SAMPLES = 40
#: A predicted turn under this many standard errors of the probe's measurement is too small
#: to judge.
PROBE_MIN_SIGMAS = 5.0
#: Robot time a give-up may spend after the measurement that decided it, s: the probes, the
#: most level pose and its measurement.
GIVE_UP_BUDGET_S = 5.0
#: :data:`GIVE_UP_BUDGET_S` of a 3-DOF robot, s: its probes measure twice a leg (down and up,
#: :func:`probe_legs`), ~1.2 s on the as-drawn twin, so six legs and the reserve need 9 s.
SERIAL_GIVE_UP_BUDGET_S = 9.0
#: Of :data:`GIVE_UP_BUDGET_S`, what the most level pose and its measurement need, s (a command
#: with its settle, ~0.8 s on the as-built twin, and a measurement far outside a band, 0.2 s).
GIVE_UP_RESERVE_S = 1.2


#: A knee whose commands left at least this much of its turn missing, rad, is probed before
#: the rest (0.1°: over three times a probe measurement's noise, under a tenth of what a knee
#: jammed through a first correction of a few degrees leaves).
SUSPECT_RAD = math.radians(0.1)


def probe_order(suspicion, moves) -> list:
    """The knees to probe, first to last (leg indices): those whose commands left a turn
    missing (``suspicion``, rad: :func:`hexopt.levelling.response.missing_turns` summed over the
    run) by at least :data:`SUSPECT_RAD`, most first; then by how far the give-up's pose moves
    them (``moves``, rad), most first: a jam matters most there."""
    suspicion, moves = np.asarray(suspicion, float), np.abs(np.asarray(moves, float))
    suspects = [int(i) for i in np.argsort(-suspicion, kind="stable") if suspicion[i] >= SUSPECT_RAD]
    rest = [int(i) for i in np.argsort(-moves, kind="stable") if int(i) not in suspects]
    return suspects + rest


def probe_knees(session, up_body, t_decided: float, order=None) -> list:
    """Probe every knee from the pose held (module doc).

    Parameters
    ----------
    session : hexopt.loop.session.Session
        Started; its pose, meter, commander and recorder are used.
    up_body : (3,) array
        Gravity-up of the measurement the run gives up on, body frame.
    t_decided : float
        When that measurement ended (the session's clock), s: the budget counts from it.
    order : sequence of int, optional
        Which knees to probe first (leg indices; default the model's order): the give-up
        passes :func:`probe_order`.

    Returns
    -------
    list of str
        The knees left unprobed when the budget ran out (empty: every knee was probed). The
        servos then hold the last probe's pose: the caller commands the next.

    Raises
    ------
    BodyResponseError
        A knee's probes turned the body by less than :data:`PROBE_FRACTION` of the
        prediction both ways: the message names the knee (the pose is back where it started).
    ImuError
        The body did not come to rest for a probe's measurement.
    """
    from hexopt.calibration.estimate import nominal_sag

    model = session.model
    sag = session.sag if session.sag is not None else nominal_sag(model)  # the servos are springs
    base, hips = session.ledger.knees.copy(), session.ledger.hips.copy()
    order = list(range(len(model.leg_names)) if order is None else order)
    longest = 0.0  # the longest probe so far, s: the next one is expected to take as long
    try:
        for k, i in enumerate(order):
            t0 = session.now()
            if t0 - t_decided + longest > GIVE_UP_BUDGET_S - GIVE_UP_RESERVE_S:
                return [model.leg_names[j] for j in order[k:]]
            name = model.leg_names[i]
            tried = _probe_knee(session, i, name, base, hips, up_body, sag)
            longest = max(longest, session.now() - t0)
            if tried:
                session.commander.command(base, hips, settle=False)
                raise BodyResponseError(
                    f"the body did not respond as commanded: probing the knees before giving "
                    f"up, {name}.knee moved by "
                    + " and by ".join(f"{math.degrees(t[0]):+.1f} deg turned the body by "
                                      f"{math.degrees(t[1]):+.3f} deg of the {math.degrees(t[2]):.3f} deg "
                                      f"predicted ({100 * t[3]:.0f} %)" for t in tried)
                    + ": a stalled or unpowered servo, a foot off the ground or a leg that "
                      "slipped (the robot does not stand as the model says)")
    except NotStillError as exc:
        raise ImuError(f"probing the knees: the body did not come to rest ({exc})") from None
    return []


def _probe_knee(session, i: int, name: str, base, hips, up0, sag) -> list:
    """Probe knee ``i`` (the other knees at ``base``): [] when the body followed it (or the
    prediction is too small to judge), else each try as (step rad, turn along rad, predicted
    rad, fraction)."""
    model, meter = session.model, session.meter
    lo, hi = model.knee_limits(name)
    start = tilt_vector(up0)
    down = math.copysign(PROBE_RAD, full_extension_knee(model, name) - base[i])
    tried = []
    for step in (down, -down):  # toward extension first, then the other way
        if not lo <= base[i] + step <= hi:
            continue
        probe = base.copy()
        probe[i] += step
        predicted = tilt_vector(sag_aim.predicted_up(model, base, hips, probe, hips, up0, sag)) - start
        size = float(np.linalg.norm(predicted))
        session.commander.command(probe, hips, settle=False)
        meter.settle(PROBE_SETTLE_RAD_S)
        after = meter.look(PROBE_SAMPLES, session.config.still_timeout, "probing the knees")
        along = float((tilt_vector(after.up_body) - start) @ predicted) / size if size > 0 else 0.0
        fraction = along / size if size > 0 else 1.0
        session.recorder.event("probe", f"{name}.knee by {math.degrees(step):+.1f} deg: the body turned "
                                        f"{math.degrees(along):+.3f} deg of the {math.degrees(size):.3f} deg "
                                        f"predicted ({100 * fraction:.0f} %)")
        tried.append((step, along, size, fraction))
        if size < PROBE_MIN_SIGMAS * after.stderr_rad or fraction >= PROBE_FRACTION:
            return []  # it moves the body (or the prediction is too small to judge)
    return tried


def probe_legs(session, up_body, t_decided: float, order=None,
               budget: float = SERIAL_GIVE_UP_BUDGET_S) -> list:
    """:func:`probe_knees` for a 3-DOF robot: each leg's femur turned by :data:`PROBE_RAD` down
    and then up from the pose held (:mod:`hexopt.levelling.serial_probe`: why both, and judged
    on the pair), the previous leg returning in the first one's command; judged against
    :data:`PROBE_FRACTION` and :data:`PROBE_MIN_SIGMAS`, within the give-up's budget as the
    knees' probes (``budget``, s, in place of :data:`GIVE_UP_BUDGET_S`), one ``probe`` row a
    leg; the pose held before the probes commanded again at the end (the give-up's path
    starts from it).

    Parameters
    ----------
    session, up_body, t_decided, order
        As :func:`probe_knees` (``order``: leg indices).

    Returns
    -------
    list of str
        The femurs left unprobed when the budget ran out (``"LF.femur"``, …).

    Raises
    ------
    BodyResponseError
        A femur's two probes turned the body by less than :data:`PROBE_FRACTION` of the turn
        predicted between them: the message names it (the pose is back where it started).
    ImuError
        The body did not come to rest for a probe's measurement.
    """
    names = session.model.leg_names
    base = session.ledger.q.copy()
    order = list(range(len(names)) if order is None else order)
    longest = 0.0
    try:
        for k, i in enumerate(order):
            t0 = session.now()
            if t0 - t_decided + longest > budget - GIVE_UP_RESERVE_S:
                send_joints(session, base, "the pose before the probes")
                return [f"{names[j]}.femur" for j in order[k:]]
            tried = _probe_leg(session, i, base, up_body)
            longest = max(longest, session.now() - t0)
            if tried:
                send_joints(session, base, "the pose before the probes")
                step, along, size, fraction = tried
                raise BodyResponseError(
                    f"the body did not respond as commanded: probing the joints before giving "
                    f"up, {names[i]}.femur moved by {_steps(step)} turned the body by "
                    f"{math.degrees(along):+.3f} deg between them of the {math.degrees(size):.3f} deg "
                    f"predicted ({100 * fraction:.0f} %): a stalled or unpowered servo, a foot off "
                    f"the ground or a leg that slipped (the robot does not stand as the model says)")
        send_joints(session, base, "the pose before the probes")
    except NotStillError as exc:
        raise ImuError(f"probing the joints: the body did not come to rest ({exc})") from None
    return []


def _probe_leg(session, i: int, base, up0):
    """Probe leg ``i``'s femur down and up (:func:`probe_pair`): None when the body followed
    (or the prediction is too small to judge, or neither end is within the limits), else (the
    two steps rad, turn along rad, predicted rad, fraction)."""
    pair = probe_pair(session, i, base, up0)
    if pair is None or pair.size < PROBE_MIN_SIGMAS * pair.stderr or pair.fraction >= PROBE_FRACTION:
        return None
    return pair.steps, pair.along, pair.size, pair.fraction


@dataclass(frozen=True)
class PairProbe:
    """One joint's two probes (:func:`probe_pair`) and the body's turn between them.

    Attributes
    ----------
    leg, joint : str
        What was turned (``"RR"``, ``"tibia"``).
    steps : (float, float)
        Its two steps from the pose held, rad (0: that end outside a limit, not sent).
    foot_z : (float, float)
        How far each step moves its foot along body z, m (the model's kinematics).
    along, size, fraction : float
        The body's measured turn between the two along the predicted one, rad; the predicted
        turn's size, rad; the fraction made (:func:`hexopt.levelling.serial_probe.turn_along`).
    stderr : float
        The standard error of the difference of the two measurements, rad.
    """

    leg: str
    joint: str
    steps: tuple
    foot_z: tuple
    along: float
    size: float
    fraction: float
    stderr: float


def probe_pair(session, i: int, base, up0, joint: str = "femur", step: float = PROBE_RAD):
    """Turn leg ``i``'s ``joint`` by ``step`` (rad) the way that moves its foot down, then the
    other way, from ``base`` (6, 3) rad (the other joints there; an end outside a joint's or a
    pulse's limits is ``base`` itself, not sent past them), measure the body after each and
    log one ``probe`` row: the :class:`PairProbe`, or None when neither end is within the
    limits. ``up0``: gravity-up at ``base``, body frame. No verdict: :func:`probe_legs`
    judges the femurs' (the servos are left at the second end: the caller commands the next
    pose)."""
    from hexopt.levelling import serial_probe as sp
    from hexopt.servo.errors import ServoLimitError

    model, meter = session.model, session.meter
    name = model.leg_names[i]
    down = sp.down_step(model, base, i, step, joint)
    ends = []
    for s in (down, -down):  # the foot down (it lifts the body's corner), then up
        probe, moved = sp.probe_pose(model, base, i, s, joint)
        try:
            session.servo_map.check(joints={j: probe[:, k] for k, j in enumerate(model.joint_names)})
        except ServoLimitError:
            probe, moved, s = base, np.zeros(3), 0.0
        ends.append((s, probe, moved))
    if all(s == 0.0 for s, _, _ in ends):
        return None
    measured = []
    for s, probe, _ in ends:
        send_joints(session, probe, f"probe: {name}.{joint} by {math.degrees(s):+.1f} deg")
        meter.settle(PROBE_SETTLE_RAD_S)
        measured.append(meter.look(PROBE_SAMPLES, session.config.still_timeout, "probing the joints"))
    (a, qa, ma), (b, qb, mb) = ends
    along, size, fraction = sp.turn_along(measured[0].up_body, measured[1].up_body,
                                          sp.predicted_up(model, base, qa, up0), sp.predicted_up(model, base, qb, up0))
    session.recorder.event("probe", f"{name}.{joint} by {_steps((a, b))} (its foot {ma[2] * 1e3:+.1f} and "
                                    f"{mb[2] * 1e3:+.1f} mm along body z): the body turned "
                                    f"{math.degrees(along):+.3f} deg between them of the "
                                    f"{math.degrees(size):.3f} deg predicted ({100 * fraction:.0f} %)")
    return PairProbe(name, joint, (a, b), (float(ma[2]), float(mb[2])), along, size, fraction,
                     math.hypot(measured[0].stderr_rad, measured[1].stderr_rad))


def _steps(steps) -> str:
    """"-2.0 deg and +2.0 deg" of a probe's two steps, rad."""
    return " and ".join(f"{math.degrees(s):+.1f} deg" for s in steps)


def send_joints(session, q, what: str) -> None:
    """Command the joints ``q`` (6, 3) rad in one move (limits checked: ServoLimitError sends
    nothing), wait for the servos, log it as a ``command`` row and re-sync: a probe's move is a
    few degrees of one leg, no body path."""
    com, ledger = session.commander, session.ledger
    names = session.model.joint_names
    com.send(session.servo_map.targets(joints={j: np.asarray(q)[:, k] for k, j in enumerate(names)}))
    ledger.set_q(q)
    com.wait_for_servos("the command")
    if com.compensator is not None:
        com.compensator.reset(ledger.held_us)
    session.recorder.event("command", f"iteration {session.recorder.iteration}: {what}")
    com.resync("after the move")
