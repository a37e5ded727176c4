"""The 3-DOF levelling NLP (hexopt.levelling.serial_nlp) on the Freenove model: the feet stay,
the body levels, every constraint holds, the smallest normalised margin is no worse than the
closed form's, and the pose agrees with an independent rigid fit of the feet (NumPy, here);
beyond reach, the most level attitude; bad input named by leg and joint."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hexopt
from conftest import MODEL_PATH, ROOT
from hexopt.levelling import serial_problem as sp
from hexopt.levelling.attitude import up_from_paper_roll_pitch
from hexopt.levelling.serial_closed_form import closed_form_pose
from hexopt.levelling.kkt import within
from hexopt.levelling.serial_nlp import KKT_ACCEPT, _Solvers, solve_serial
from hexopt.levelling.stability import support_margin
from hexopt.robot import serial_leg as sl
from hexopt.robot import statics, tilt
from hexopt.robot.leg_kinds import LegKindError

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"
DEG = math.pi / 180
SLOPES_DEG = (2.0, 4.0, 6.0, 8.0, 10.0)
YAWS_DEG = tuple(range(0, 360, 45))


@pytest.fixture(scope="module")
def model():
    return hexopt.load_model(FREENOVE)


@pytest.fixture(scope="module")
def stance(model):
    return np.array([model.leg(n).stance for n in model.leg_names])


def rigid_fit(body: np.ndarray, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising Σ |R b_i + t − w_i|² (Kabsch, with the reflection excluded)."""
    cb, cw = body.mean(axis=0), world.mean(axis=0)
    u, _, vt = np.linalg.svd((body - cb).T @ (world - cw))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, cw - rot @ cb


def body_feet(model, joints) -> np.ndarray:
    return np.array([sl.foot_position(model.leg(n), q) for n, q in zip(model.leg_names, joints)])


def check_solution(model, joints_now, up, r, target=(0.0, 0.0, 1.0)):
    """Everything a solution must satisfy, checked without the NLP's own expressions."""
    up = tilt.unit(up)
    world_before = body_feet(model, joints_now)
    feet = body_feet(model, r.joints)
    rot, pos = rigid_fit(feet, world_before)
    # (a) the feet stay where they stood, by the returned pose and by the fit
    assert np.abs(feet @ r.body_rotation.T + r.body_position - world_before).max() < 1e-6
    assert np.abs(feet @ rot.T + pos - world_before).max() < 1e-6
    # (e) the fit is the returned pose
    assert np.abs(rot - r.body_rotation).max() < 1e-6 and np.abs(pos - r.body_position).max() < 1e-6
    up_new = rot.T @ up
    # the body turned about a horizontal axis only: its yaw about gravity is unchanged
    assert abs(tilt.rotation_vector_of(rot) @ up) < 1e-9
    # (c) limits, torques J^T f with statics.py's loads, the support polygon, the clearance
    for name, q in zip(model.leg_names, r.joints):
        for joint, a in zip(model.joint_names, q):
            lo, hi = model.leg(name).limits(joint)
            assert lo - 1e-9 <= a <= hi + 1e-9, (name, joint)
    loads = statics.vertical_loads(feet, model.com, up_new, statics.robot_weight(model))
    limit = model.max_knee_load_fraction * model.stall_torque
    for name, q, load in zip(model.leg_names, r.joints, loads):
        tau = sl.jacobian(model.leg(name), q).T @ (load * up_new)
        assert np.abs(tau[1:]).max() <= limit * (1 + 1e-9), name
    np.testing.assert_allclose(loads, r.loads, atol=1e-9)
    assert support_margin(feet, model.com, up_new).margin >= model.min_stability_margin - 1e-9
    sx, sy, sz = (s / 2 for s in model.body_size)
    corners = np.array([[ex * sx, ey * sy, -sz] for ex in (1, -1) for ey in (1, -1)])
    normal, offset = tilt.fit_plane(world_before)
    assert ((corners @ rot.T + pos) @ normal - offset).min() >= sp.DEFAULT_MIN_CLEARANCE_M - 1e-9
    return up_new


@pytest.mark.parametrize("slope", SLOPES_DEG)
@pytest.mark.parametrize("yaw", YAWS_DEG)
def test_levels_on_slopes_with_the_feet_where_they_stand(model, stance, slope, yaw):
    up = tilt.up_on_slope(slope * DEG, yaw * DEG)
    r = solve_serial(model, stance, up)
    assert r.reachable and r.status == "levelled"
    up_new = check_solution(model, stance, up, r)
    # (b) level to 1e-6 rad, measured from the independent fit
    assert tilt.angle_between(up_new, tilt.Z) < 1e-6
    # (d) it maximises the smallest margin: no worse than the closed form, which it starts from
    cf = closed_form_pose(model, sp.make_problem(model, stance, up))
    assert cf.feasible
    assert r.min_margin >= cf.min_margin - 1e-9
    margins = [min(q - lo, hi - q) / (hi - lo) for name, qs in zip(model.leg_names, r.joints)
               for q, (lo, hi) in zip(qs, (model.leg(name).limits(j) for j in model.joint_names))]
    assert min(margins) == pytest.approx(r.min_margin, abs=1e-12)


def test_closed_form_is_a_feasible_level_pose(model, stance):
    """The warm start keeps the feet at the target attitude, pivoting about the centroid."""
    up = tilt.up_on_slope(6 * DEG, 20 * DEG)
    problem = sp.make_problem(model, stance, up)
    cf = closed_form_pose(model, problem)
    feet = body_feet(model, cf.joints)
    np.testing.assert_allclose(feet @ cf.rotation.T + cf.position, problem.feet, atol=1e-12)
    assert tilt.angle_between(cf.rotation.T @ tilt.unit(up), tilt.Z) < 1e-12
    centroid = problem.feet.mean(axis=0)
    np.testing.assert_allclose(cf.rotation @ centroid + cf.position, centroid, atol=1e-15)


def test_beyond_reach_returns_the_most_level_attitude(model, stance):
    up = tilt.up_on_slope(40 * DEG, 0.0)
    r = solve_serial(model, stance, up)
    assert not r.reachable and r.status == "beyond reach"
    up_new = check_solution(model, stance, up, r)
    assert r.residual_tilt == pytest.approx(tilt.angle_between(up_new, tilt.Z), abs=1e-9)
    assert 0.5 * DEG < r.residual_tilt < 40 * DEG
    # the most level: its own attitude is reachable, one 5 % nearer level is not
    assert solve_serial(model, stance, up, target_up=up_new).reachable
    nearer = tilt.rotation_between(up_new, tilt.Z)
    partway = tilt.from_rotation_vector(0.05 * tilt.rotation_vector_of(nearer)) @ up_new
    assert not solve_serial(model, stance, up, target_up=partway).reachable


def test_commanded_attitude(model, stance):
    target = up_from_paper_roll_pitch(2 * DEG, -1.5 * DEG)
    up = tilt.up_on_slope(5 * DEG, 60 * DEG)
    r = solve_serial(model, stance, up, target_up=target)
    assert r.reachable
    up_new = check_solution(model, stance, up, r)
    assert tilt.angle_between(up_new, target) < 1e-6


@pytest.mark.parametrize("slope, yaw", [(4.0, 0.0), (8.0, 45.0), (10.0, 120.0)])
def test_sqp_agrees_with_ipopt_inside_the_envelope(model, stance, slope, yaw):
    up = tilt.up_on_slope(slope * DEG, yaw * DEG)
    a, b = solve_serial(model, stance, up, method="ipopt"), solve_serial(model, stance, up, method="sqp")
    assert b.reachable
    check_solution(model, stance, up, b)
    assert b.min_margin == pytest.approx(a.min_margin, abs=1e-6)


@pytest.mark.parametrize("slope, yaw", [(20.0, 60.0), (25.0, 30.0), (25.0, 150.0), (30.0, 90.0),
                                         (33.0, 135.0), (36.0, 60.0), (40.0, 60.0)])
def test_sqp_agrees_with_ipopt_beyond_the_closed_form_and_beyond_reach(model, stance, slope, yaw):
    """Where the closed form about the centroid leaves the limits (the most-level phase runs)
    and beyond reach: the same verdict, residual and margin as IPOPT's, every constraint held.
    (Started from the pose held now with the exact Hessian, sqpmethod's most-level phase ended
    short of its test in each of these.)"""
    up = tilt.up_on_slope(slope * DEG, yaw * DEG)
    assert not closed_form_pose(model, sp.make_problem(model, stance, up)).feasible or slope == 20.0
    a, b = solve_serial(model, stance, up, method="ipopt"), solve_serial(model, stance, up, method="sqp")
    assert b.status == a.status
    assert b.residual_tilt == pytest.approx(a.residual_tilt, abs=1e-7)
    check_solution(model, stance, up, b)
    if a.reachable:
        assert b.min_margin == pytest.approx(a.min_margin, abs=1e-5)


def test_the_kkt_check_takes_an_optimum_and_refuses_a_feasible_point_short_of_it(model, stance):
    """The acceptance of a point the solver stopped at short of its own test: IPOPT's level
    optimum with its multipliers passes; the closed form's pose (feasible, on the feet, its
    margin not the largest) fails with zero multipliers and with the optimum's."""
    up = tilt.up_on_slope(8 * DEG, 45 * DEG)
    problem = sp.make_problem(model, stance, up)
    nlp, solver, _, kkt = _Solvers.get(model, "ipopt")
    p = problem.parameters(0.0, 1.0)
    x0 = closed_form_pose(model, problem).decision()
    sol = solver(x0=x0, p=p, lbx=nlp.lbx_level, ubx=nlp.ubx_level, lbg=nlp.lbg, ubg=nlp.ubg)
    x, lam_x, lam_g = (np.array(sol[k]).ravel() for k in ("x", "lam_x", "lam_g"))
    assert within(kkt[True], {"x": x, "lam_x": lam_x, "lam_g": lam_g}, p, KKT_ACCEPT)
    assert x[sp.X_S] > x0[sp.X_S] + 1e-3  # the closed form's margin is not the optimum's
    assert not within(kkt[True], {"x": x0, "lam_x": 0 * lam_x, "lam_g": 0 * lam_g}, p, KKT_ACCEPT)
    assert not within(kkt[True], {"x": x0, "lam_x": lam_x, "lam_g": lam_g}, p, KKT_ACCEPT)


@settings(max_examples=40, deadline=None)
@given(dq=st.lists(st.floats(-0.15, 0.15), min_size=18, max_size=18),
       slope=st.floats(0.0, 12.0), yaw=st.floats(-180.0, 180.0))
def test_random_feasible_stances(model, stance, dq, slope, yaw):
    """Random stances within the limits on random slopes: a solution satisfies everything, and
    is level whenever it says it is reachable."""
    joints = stance + np.reshape(dq, (6, 3))
    up = tilt.up_on_slope(slope * DEG, yaw * DEG)
    r = solve_serial(model, joints, up)
    up_new = check_solution(model, joints, up, r)
    assert (tilt.angle_between(up_new, tilt.Z) < 1e-6) == r.reachable
    cf = closed_form_pose(model, sp.make_problem(model, joints, up))
    if cf.feasible:
        assert r.reachable and r.min_margin >= cf.min_margin - 1e-9


@pytest.mark.parametrize("mutate, match, leg, joint", [
    (lambda q: q[:5], r"joints: expected shape \(6, 3\)", None, None),
    (lambda q: np.where(np.arange(18).reshape(6, 3) == 4, np.nan, q), "LM femur is not finite", "LM", "femur"),
    (lambda q: q + np.where(np.arange(18).reshape(6, 3) == 17, 1.0, 0.0), "RR tibia = .* outside its limits",
     "RR", "tibia"),
])
def test_bad_joints_name_the_leg_and_joint(model, stance, mutate, match, leg, joint):
    with pytest.raises(sp.SerialInputError, match=match) as info:
        solve_serial(model, mutate(stance.copy()), (0.0, 0.0, 1.0))
    assert (info.value.leg, info.value.joint) == (leg, joint)


@pytest.mark.parametrize("up, target, match", [
    ((0.0, 0.0, 0.0), None, "up: zero vector"),
    ((1.0, 0.0, 0.5), None, "the robot has fallen"),
    ((0.0, math.inf, 1.0), None, "up: not finite"),
    ((0.0, 1.0), None, r"up: expected a \(3,\) vector"),
    ((0.0, 0.0, 1.0), (math.nan, 0.0, 1.0), "target_up: not finite"),
])
def test_bad_up_and_target(model, stance, up, target, match):
    with pytest.raises(sp.SerialInputError, match=match):
        solve_serial(model, stance, up, target_up=target)


def test_accepts_eighteen_angles_and_refuses_other_kinds(model, stance):
    r = solve_serial(model, stance.ravel(), tilt.up_on_slope(3 * DEG, 0.0))
    assert r.joints.shape == (6, 3) and r.leg_names == model.leg_names
    with pytest.raises(LegKindError, match="serial-3dof"):
        solve_serial(hexopt.load_model(MODEL_PATH), stance, (0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="method"):
        solve_serial(model, stance, (0.0, 0.0, 1.0), method="compiled")
