"""How precisely a correction can land: the scatter its own servos' stop points add (docs/design.md §10.2).

A hobby servo that moves stops anywhere within half its dead band of its target
(:mod:`hexopt.servo.deadband`): a uniform draw over the band, ``band / √12`` standard deviation
as a joint angle (:func:`stop_sigma`). Every knee a correction moves adds that times its tilt
sensitivity — the body's tilt per radian of that knee, the feet on the ground
(:func:`tilt_sensitivity`) — to where the body lands; a correction moves all six, so
:func:`landing_scatter` is the root sum of the six, per tilt axis. On the paper's robot, 5 µs
bands: 0.012–0.022° a knee, 0.034° per axis for the six. A 3-DOF robot's 18 joints turn the
body through the plane of its feet (:func:`feet_sensitivity`): 0.039° on the Freenove robot.

What it is for: a measurement outside the band only needs to be precise enough for the
correction computed from it, and a correction cannot land more precisely than this scatter,
so averaging longer than a standard error of about it buys the next correction little and costs
robot time (:attr:`hexopt.levelling.band.Band.scatter`). It leaves out what the twin and a real
robot add on top (the feet's friction holding them while the knees move, the load's change, a
PCA9685's rounding of each pulse to its whole counts): the rule errs on the side of measuring
longer.
"""

from __future__ import annotations

import math

import numpy as np

from hexopt.levelling.response import tilt_vector
from hexopt.levelling.sag_aim import predicted_up
from hexopt.robot.tilt import fit_plane

#: Finite-difference step of :func:`tilt_sensitivity`, rad.
STEP_RAD = math.radians(0.5)


def stop_sigma(deadband_us, us_per_rad) -> np.ndarray:
    """Each servo's stop-point standard deviation, rad: a uniform draw over its full dead band
    ``deadband_us`` (µs), through ``us_per_rad`` (µs per rad of joint)."""
    return np.asarray(deadband_us, float) / np.abs(np.asarray(us_per_rad, float)) / math.sqrt(12.0)


def tilt_sensitivity(model, knees, hips, up, sag=None, step: float = STEP_RAD) -> np.ndarray:
    """(2, 6): the body's tilt vector (:func:`hexopt.levelling.response.tilt_vector`, rad) per
    rad of each knee at the pose ``knees, hips`` (rad) under gravity-up ``up`` (body frame), the
    six feet on the ground: rigid legs, or the loaded ones of ``sag``
    (:func:`hexopt.levelling.sag_aim.predicted_up`)."""
    knees = np.asarray(knees, float)
    t0 = tilt_vector(up)
    J = np.empty((2, len(knees)))
    for i in range(len(knees)):
        k1 = knees.copy()
        k1[i] += step
        J[:, i] = (tilt_vector(predicted_up(model, knees, hips, k1, hips, up, sag)) - t0) / step
    return J


def feet_sensitivity(feet_of, q, step: float = STEP_RAD) -> np.ndarray:
    """(2, n): the body's tilt vector (rad) per rad of each of the ``n`` joint angles ``q``
    (rad, flattened), the feet ``feet_of(q)`` ((6, 3), body frame, m) on level ground: the
    body turns as the least-squares plane through them does (rigid legs; any leg kind)."""
    q = np.asarray(q, float)
    flat = q.ravel()
    t0 = tilt_vector(fit_plane(feet_of(q))[0])
    J = np.empty((2, flat.size))
    for j in range(flat.size):
        q1 = flat.copy()
        q1[j] += step
        J[:, j] = (tilt_vector(fit_plane(feet_of(q1.reshape(q.shape)))[0]) - t0) / step
    return J


def landing_scatter(J, sigma) -> float:
    """The standard deviation, per tilt axis (rad), of where a correction moving every knee
    lands: ``√(Σ |J_i|² σ_i² / 2)`` for sensitivities ``J`` (2, n; :func:`tilt_sensitivity`,
    :func:`feet_sensitivity`) and
    stop-point sigmas ``sigma`` (n,; :func:`stop_sigma`, rad)."""
    J, sigma = np.asarray(J, float), np.asarray(sigma, float)
    return float(math.sqrt(np.sum(np.sum(J * J, axis=0) * sigma * sigma) / 2.0))
