"""The 3-DOF repositioning's steps planned before anything moves (hexopt.stepping.serial_steps),
checked by other code: a lift's loads balance the weight with no moment about the centre of mass
and its torques are Jᵀ f with J by finite differences; the margin of a middle leg's lift on level
ground is the distance from the centre of mass to the line of its neighbours' feet; the order is
the best of every permutation (brute force); a swing starts and ends where it should and lifts
along the normal, its joints a degree a tick at most."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from conftest import ROOT

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"


@pytest.fixture(scope="module")
def model():
    from hexopt.robot.model import load_model

    return load_model(FREENOVE)


@pytest.fixture(scope="module")
def stance(model):
    from hexopt.levelling.serial_path import feet_of

    q = np.array([leg.stance for leg in model.legs])
    return q, feet_of(model, q)


def _fd_jacobian(leg, q, h=1e-7):
    from hexopt.robot import serial_leg as sl

    cols = []
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = h
        cols.append((sl.foot_position(leg, q + dq) - sl.foot_position(leg, q - dq)) / (2 * h))
    return np.array(cols).T


def test_a_lift_balances_and_its_torques_are_j_transpose_f(model, stance):
    from hexopt.levelling.serial_problem import robot_weight
    from hexopt.robot import tilt
    from hexopt.robot.serial_statics import min_norm_loads_expr
    from hexopt.stepping.serial_steps import lift_figures

    q, feet = stance
    up = tilt.up_on_slope(math.radians(20.0), math.radians(30.0))
    lifted = model.leg_names.index("LF")
    f = lift_figures(model, feet, q, up, lifted)
    idx = [i for i in range(6) if i != lifted]
    loads = np.array(min_norm_loads_expr([feet[i] for i in idx], model.com, up, robot_weight(model)), float)
    assert loads.sum() == pytest.approx(robot_weight(model))
    moment = sum(np.cross(feet[i] - model.com, load * up) for i, load in zip(idx, loads))
    assert np.allclose(moment - (moment @ up) * up, 0.0, atol=1e-9)  # no tipping moment
    worst = max(np.max(np.abs(_fd_jacobian(model.legs[i], q[i]).T @ (load * up))[1:])
                for i, load in zip(idx, loads)) / model.stall_torque
    assert f.fraction == pytest.approx(worst, rel=1e-5)


def test_a_middle_lift_margin_is_the_neighbours_line(model, stance):
    from hexopt.robot import tilt
    from hexopt.stepping.serial_steps import lift_figures

    q, feet = stance
    i, a, b = (model.leg_names.index(n) for n in ("LM", "LF", "LR"))
    f = lift_figures(model, feet, q, tilt.Z, i)
    p, u = np.asarray(model.com)[:2], feet[b, :2] - feet[a, :2]
    w = p - feet[a, :2]
    d = abs(u[0] * w[1] - u[1] * w[0]) / np.linalg.norm(u)
    assert f.margin == pytest.approx(d, abs=1e-9)


def test_the_order_is_the_best_permutation(model, stance):
    from hexopt.levelling.serial_placement import on_ground
    from hexopt.robot import tilt
    from hexopt.stepping.serial_steps import lift_error, lift_figures, plan_order

    q, feet = stance
    up = tilt.up_on_slope(math.radians(25.0), math.radians(20.0))
    rng = np.random.default_rng(3)
    target = on_ground(model, feet + rng.uniform(-0.02, 0.02, feet.shape), up, q)  # a reachable placement
    legs = [0, 2, 3, 5]
    order, worst, least = plan_order(model, feet, target.feet, q, target.joints, up, legs)
    brute = []
    for perm in itertools.permutations(legs):
        fs, qs, fr, ok = feet.copy(), q.copy(), 0.0, True
        for i in perm:
            lf = lift_figures(model, fs, qs, up, i)
            ok = ok and lift_error(model, lf) is None
            fr = max(fr, lf.fraction)
            fs[i], qs[i] = target.feet[i], target.joints[i]
        if ok:
            brute.append(fr)
    assert worst == pytest.approx(min(brute), rel=1e-12)
    assert sorted(order) == sorted(model.leg_names[i] for i in legs) and least > model.min_stability_margin


def test_no_order_within_the_margin_is_a_stability_error(model, stance):
    from hexopt.levelling.stability import StabilityError
    from hexopt.robot import tilt
    from hexopt.stepping.serial_steps import plan_order

    q, feet = stance
    strict = dataclasses.replace(model, min_stability_margin=0.2)
    with pytest.raises(StabilityError, match="stability margin"):
        plan_order(strict, feet, feet, q, q, tilt.Z, [0, 1])


def test_a_swing_lifts_along_the_normal_a_degree_a_tick(model, stance):
    from hexopt.errors import UnreachableError
    from hexopt.robot import serial_leg as sl
    from hexopt.stepping.serial_steps import MAX_TICK_STEP_RAD, STEP_HEIGHT_M, swing_path

    q, feet = stance
    leg, n = model.legs[1], np.array([0.0, 0.0, 1.0])
    end = feet[1] + np.array([0.03, -0.02, 0.0])
    path = swing_path(leg, feet[1], end, n, q[1])
    tips = np.array([sl.foot_position(leg, j) for j in path])
    assert np.allclose(tips[-1], end, atol=1e-9)
    assert np.max(np.abs(np.diff(np.vstack([q[1], path]), axis=0))) <= MAX_TICK_STEP_RAD + 1e-12
    s = np.arange(1, len(path) + 1) / len(path)
    lift = (tips - feet[1]) @ n
    along = (tips - feet[1]) @ (end - feet[1]) / np.linalg.norm(end - feet[1]) ** 2
    assert np.allclose(lift, STEP_HEIGHT_M * 64 * s**3 * (1 - s) ** 3, atol=1e-9)  # 30 mm at s = 1/2
    assert np.all(np.diff(along) > 0) and along[-1] == pytest.approx(1.0)  # on along the line, no return
    with pytest.raises(UnreachableError):
        swing_path(leg, feet[1], feet[1] * 3.0, n, q[1])
