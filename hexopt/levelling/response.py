"""Did the body turn as the solve predicted? The judgement after every command, pure
(docs/design.md §10.3).

The loop keeps an :class:`Expectation` from each command it sends — gravity-up before it, the
residual tilt the solve predicts after it — and hands it, with the next measurement, to
:func:`judge`, which returns the scale of the next correction (:class:`Response`) or raises
:class:`BodyResponseError`. Both tilts are :func:`tilt_vector` changes (the body's tilt as a
2-vector in the body's x-y): *predicted*, from the measurement before the command to the
solution's residual tilt along the same direction (level, when reachable); *measured*, from that
measurement to the next. The *progress* is the measured change's component along the predicted
one (1 = as commanded; a calibration error over- or undershoots a little), the *shortfall* the
predicted change minus that component.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.errors import HexoptError
from hexopt.robot import tilt
from hexopt.robot.leg_kinds import SERIAL_3DOF

#: "The body did not respond as commanded" when BOTH the progress is below this fraction AND
#: the shortfall exceeds :data:`RESPONSE_SHORTFALL_RAD`. Measured on the twin (7.6 deg slope,
#: the twin benchmark's 20 yaws, bands 0.3 and 0.035 deg; 281 checks on the robot as drawn
#: and on four as-built robots run with the nominal, uncalibrated model): every correction
#: over 2 deg made >= 98 % progress (as-built robots overshoot by up to 24 %), and no shortfall
#: exceeded 0.62 deg (small corrections that went the wrong way). A knee stalled halfway on the
#: first move (Fig. 7 placement) makes 72 % progress, 2.1 deg short; every servo stopping
#: halfway makes ~52 %, 3.6 deg short.
RESPONSE_FRACTION = 0.85
#: See :data:`RESPONSE_FRACTION`: the least shortfall that counts, rad (1 deg: over 1.6 times
#: the largest miss of a healthy robot, 0.62 deg, and over 3 times the widest default band).
RESPONSE_SHORTFALL_RAD = math.radians(1.0)


@dataclass(frozen=True)
class ResponseBound:
    """When a command's response is a fault: the progress below ``fraction`` of the predicted
    turn AND the shortfall over ``shortfall_rad`` (rad), both at once."""

    fraction: float
    shortfall_rad: float


#: The bound for a prediction from the model file alone (:data:`RESPONSE_FRACTION`).
UNCALIBRATED_BOUND = ResponseBound(RESPONSE_FRACTION, RESPONSE_SHORTFALL_RAD)
#: The bound for a 3-DOF robot whose prediction comes from its calibration: its turns follow
#: the joints' kinematics, so once the servos' gains, offsets and the IMU are fitted the first
#: correction of a 7.6 deg slope turns 1.012 +- 0.015 of its prediction (3200 runs of the twin
#: benchmark's population, both build families, both controllers, 18-30 C; least 0.965,
#: docs/faults.md "A calibrated 3-DOF robot is judged tighter"): 95 % is 4 standard deviations
#: below that. The shortfall counts from 0.4 deg: over six times the noise of the two
#: measurements around a command (about 0.065 deg), so a correction smaller than that is never
#: judged a fault. A rod-linkage robot keeps the wider bound: its calibrated first correction
#: spreads 0.96-1.13 (its sag and, on the validation family, its four-bars).
CALIBRATED_SERIAL_BOUND = ResponseBound(0.95, math.radians(0.4))


def response_bound(leg_kind: str, calibrated: bool) -> ResponseBound:
    """The :class:`ResponseBound` of a run: :data:`CALIBRATED_SERIAL_BOUND` for a calibrated
    ``serial-3dof`` robot, else :data:`UNCALIBRATED_BOUND`."""
    return CALIBRATED_SERIAL_BOUND if calibrated and leg_kind == SERIAL_3DOF else UNCALIBRATED_BOUND


#: Least scale of a damped correction. A progress p > 1 overshot (servo gains above their
#: calibration, the support changing to other legs), so the next correction is scaled by
#: 1/p — the same loop gain would then land on target — but by no less than this (a very
#: large apparent overshoot of a small correction is mostly measurement noise; halving still
#: converges geometrically instead of rocking).
DAMPING_MIN = 0.5
#: A progress is only trusted for damping when the predicted turn was at least this many
#: standard errors of the measurements that bracket it (below, noise decides the ratio).
DAMPING_MIN_SIGMAS = 4.0


class BodyResponseError(HexoptError):
    """The body did not turn as the solve predicted after a command: a stalled, slipping or
    unpowered servo, a leg off the ground, or a calibration far off. The message gives the
    expected and the measured tilt change; ``predicted`` (rad) and ``fraction`` (of it
    measured), when set, the same in numbers."""

    def __init__(self, message: str, predicted: float | None = None, fraction: float | None = None):
        super().__init__(message)
        self.predicted, self.fraction = predicted, fraction


def tilt_vector(up_body) -> np.ndarray:
    """The body's tilt as a 2-vector, rad: the direction of gravity-up's horizontal part in the
    body frame (x, y), with the tilt angle (body z to up) as its length; 0 when level."""
    u = np.asarray(up_body, dtype=float)
    horizontal = float(np.hypot(u[0], u[1]))
    if horizontal == 0.0:
        return np.zeros(2)
    return u[:2] / horizontal * tilt.tilt_angle(u)


@dataclass(frozen=True)
class Expectation:
    """What a command is predicted to do, kept until the next measurement judges it.

    Attributes
    ----------
    up_before : (3,) array
        Gravity-up measured before the command (the leveller's frame).
    residual : float
        The tilt the solve predicts after the command, rad.
    stderr_before : float
        Standard error of ``up_before``, rad.
    pose_version : int
        The pose ledger's version when the command was sent: a pose changed behind the loop's
        back since (a re-sync) voids the prediction.
    rigid_after : (3,) array or None
        Gravity-up after the command as rigid legs predict it (the leveller's frame), when the
        command was aimed for the knees' sag (:mod:`hexopt.levelling.sag_aim`); None otherwise.
        A healthy body turns between the rigid and the loaded prediction (the sag's change over
        the move lies between none and the calibrated model's), so the fault test takes the
        lesser turn of the two (:func:`judge`).
    """

    up_before: np.ndarray
    residual: float
    stderr_before: float
    pose_version: int = 0
    rigid_after: np.ndarray | None = None


@dataclass(frozen=True)
class Response:
    """The verdict on one command: the scale of the next correction and why."""

    damping: float = 1.0
    note: str = ""


def judge(expect: Expectation, up_after, stderr_after: float, *, damping: bool = True,
          bound: ResponseBound = UNCALIBRATED_BOUND) -> Response | None:
    """The body's response to the command ``expect`` describes, measured as ``up_after``.

    Parameters
    ----------
    expect : Expectation
    up_after : (3,) array
        Gravity-up measured after the command (the leveller's frame).
    stderr_after : float
        Its standard error, rad.
    damping : bool
        Scale the next correction down after an overshoot (:data:`DAMPING_MIN`).
    bound : ResponseBound
        When the response is a fault (:func:`response_bound`).

    Returns
    -------
    Response or None
        None when the command predicted no turn at all (nothing to judge: keep the scale).

    Raises
    ------
    BodyResponseError
        The progress and the shortfall both beyond ``bound``.
    """
    before, after = tilt_vector(expect.up_before), tilt_vector(up_after)
    tilt_before = float(np.linalg.norm(before))
    predicted_after = before * (expect.residual / tilt_before) if tilt_before > 0 else before
    predicted, measured = predicted_after - before, after - before
    size = float(np.linalg.norm(predicted))
    if size <= 0:
        return None
    along = float(measured @ predicted) / size  # rad of the predicted turn that happened
    out = Response()
    noise = math.hypot(expect.stderr_before, stderr_after)
    if damping and along > size and size >= DAMPING_MIN_SIGMAS * noise:
        scale = max(DAMPING_MIN, size / along)
        out = Response(scale, f"; damped to {100 * scale:.0f} %: the last correction "
                              f"overshot ({100 * along / size:.0f} % of its predicted turn)")
    least, rigid = _least_turn(expect, before, predicted, size)
    if least - along > bound.shortfall_rad and along < bound.fraction * least:
        raise BodyResponseError(
            f"the body did not respond as commanded: the solve predicted a tilt change of "
            f"{math.degrees(size):.2f} deg (from {math.degrees(tilt_before):.2f} to "
            f"{math.degrees(expect.residual):.2f} deg{rigid}), the IMU measured {math.degrees(along):+.2f} deg "
            f"of it ({100 * along / least:.0f} %; tilt now "
            f"{math.degrees(float(np.linalg.norm(after))):.2f} deg): a stalled or unpowered servo, "
            f"a leg that slipped or lost the ground, or a calibration far off", least, along / least)
    return out


def _least_turn(expect: Expectation, before, predicted, size: float) -> tuple[float, str]:
    """The turn a healthy body makes at least, rad along ``predicted`` (the loaded
    prediction's change, ``size`` long): the lesser of it and the rigid legs' prediction
    (:attr:`Expectation.rigid_after`), and words naming the rigid one when it is the lesser."""
    if expect.rigid_after is None:
        return size, ""
    rigid = float((tilt_vector(expect.rigid_after) - before) @ predicted) / size
    if not 0.0 < rigid < size:
        return size, ""
    return rigid, f"; {math.degrees(rigid):.2f} deg with rigid legs"


def missing_turns(model, knees0, hips0, knees1, hips1, up_before, up_after, sag) -> np.ndarray:
    """How much of each knee's part of a command's predicted body turn did not happen, rad, per
    leg (``model.leg_names`` order): the evidence for which knee did not move.

    The command moved the pose from (knees0, hips0) to (knees1, hips1) (rad); ``up_before`` and
    ``up_after`` are the gravity-ups measured around it (body frame). Each knee's part ``p_i`` is
    the turn the model predicts (:func:`hexopt.levelling.sag_aim.predicted_up`, loaded with
    ``sag``) for that knee's move alone; the shortfall ``s`` is the whole move's predicted turn
    less the measured one. A knee that stayed where it was leaves ``s ≈ p_i``, so its entry,
    ``s · p_i / |p_i|``, is about ``|p_i|``; a knee that moved leaves about 0 (noise and the
    model's errors either way). A knee that hardly moved in the command has no evidence: 0.
    """
    from hexopt.levelling.sag_aim import predicted_up

    k0, k1, h0, h1 = (np.asarray(v, float) for v in (knees0, knees1, hips0, hips1))
    start = tilt_vector(up_before)
    predicted = tilt_vector(predicted_up(model, k0, h0, k1, h1, up_before, sag)) - start
    shortfall = predicted - (tilt_vector(up_after) - start)
    out = np.zeros(len(k0))
    for i in range(len(k0)):
        if abs(k1[i] - k0[i]) < 1e-9:
            continue
        alone = k0.copy()
        alone[i] = k1[i]
        part = tilt_vector(predicted_up(model, k0, h0, alone, h0, up_before, sag)) - start
        size = float(np.linalg.norm(part))
        out[i] = 0.0 if size == 0.0 else float(shortfall @ part) / size
    return out
