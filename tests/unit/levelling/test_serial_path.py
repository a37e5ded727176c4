"""The 3-DOF body's path (hexopt.levelling.serial_path): along it every foot stays where it
stood — checked by the forward kinematics of every pose, and of the straight joint-space
segments between two poses (what the servos do between steps) — its ends are the pose held
and the solver's, every step is within the joint step, and a path that would leave a joint's
or a pulse's limits is refused before anything is returned."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import ROOT
from hexopt.errors import UnreachableError
from hexopt.levelling.serial_closed_form import solve_serial_closed_form
from hexopt.levelling.serial_path import MAX_JOINT_STEP_RAD, body_path, feet_of
from hexopt.robot import tilt
from hexopt.robot.model import load_model
from hexopt.servo import ServoMap
from hexopt.servo.errors import ServoLimitError

DEG = math.pi / 180
FOOT_TOL_M = 0.1e-3


@pytest.fixture(scope="module")
def freenove():
    return load_model(ROOT / "models" / "freenove_big_hexapod.toml")


def _stance(model):
    return np.array([leg.stance for leg in model.legs])


def _up(deg, azimuth_deg):
    a, b = deg * DEG, azimuth_deg * DEG
    return np.array([math.sin(a) * math.cos(b), math.sin(a) * math.sin(b), math.cos(a)])


def _feet_kept(model, q0, R, t, poses, s_end=1.0):
    """Largest miss of any foot from where it stood (W), m, over the poses and the midpoints of
    the joint-space segments between them. A pose along the path belongs to a body pose of its
    own, which the midpoint's is interpolated from its neighbours'."""
    world = feet_of(model, q0)
    v = tilt.rotation_vector_of(R)
    chain = [q0, *poses]
    worst = 0.0
    n = len(poses)
    for k, pose in enumerate(chain):
        s = s_end * k / n
        Rk, tk = tilt.from_rotation_vector(s * v), s * np.asarray(t)
        feet_w = feet_of(model, pose) @ Rk.T + tk
        worst = max(worst, float(np.max(np.linalg.norm(feet_w - world, axis=1))))
        if k:
            sm = s_end * (k - 0.5) / n
            Rm, tm = tilt.from_rotation_vector(sm * v), sm * np.asarray(t)
            mid = 0.5 * (chain[k - 1] + pose)
            feet_m = feet_of(model, mid) @ Rm.T + tm
            worst = max(worst, float(np.max(np.linalg.norm(feet_m - world, axis=1))))
    return worst


def test_a_levelling_path_keeps_every_foot_and_ends_on_the_solution(freenove):
    q0 = _stance(freenove)
    res = solve_serial_closed_form(freenove, q0, _up(8.0, 30.0))
    assert res.reachable
    poses = body_path(freenove, q0, res.body_rotation, res.body_position, joints_end=res.joints)
    assert len(poses) > 1
    assert np.array_equal(poses[-1], res.joints)  # the end is the solver's, exactly
    assert _feet_kept(freenove, q0, res.body_rotation, res.body_position, poses) <= FOOT_TOL_M
    steps = np.abs(np.diff(np.concatenate([[q0], poses]), axis=0))
    assert steps.max() <= MAX_JOINT_STEP_RAD + 1e-12
    # the body at the end reads the target (level)
    assert tilt.angle_between(res.body_rotation.T @ _up(8.0, 30.0), tilt.Z) < 1e-9
    # what the check guards against: the joints sent straight from start to end, in as many
    # steps, drag the feet (measured: 0.87 mm here)
    n = len(poses)
    straight = [q0 + (k / n) * (res.joints - q0) for k in range(1, n + 1)]
    assert _feet_kept(freenove, q0, res.body_rotation, res.body_position, straight) > 2 * FOOT_TOL_M


def test_a_damped_path_stops_part_of_the_way_with_the_feet_kept(freenove):
    q0 = _stance(freenove)
    res = solve_serial_closed_form(freenove, q0, _up(6.0, -120.0))
    full = body_path(freenove, q0, res.body_rotation, res.body_position)
    half = body_path(freenove, q0, res.body_rotation, res.body_position, upto=0.5)
    assert _feet_kept(freenove, q0, res.body_rotation, res.body_position, half, s_end=0.5) <= FOOT_TOL_M
    moved_full = np.abs(full[-1] - q0).max()
    moved_half = np.abs(half[-1] - q0).max()
    assert 0.3 * moved_full < moved_half < 0.7 * moved_full
    with pytest.raises(ValueError, match="only for the whole path"):
        body_path(freenove, q0, res.body_rotation, res.body_position, upto=0.5, joints_end=res.joints)


def test_the_end_must_be_the_pose_that_keeps_the_feet(freenove):
    q0 = _stance(freenove)
    res = solve_serial_closed_form(freenove, q0, _up(5.0, 0.0))
    wrong = res.joints.copy()
    wrong[0, 1] += 0.01
    with pytest.raises(ValueError, match="not the same pose"):
        body_path(freenove, q0, res.body_rotation, res.body_position, joints_end=wrong)


def test_a_path_past_a_joint_limit_is_refused(freenove):
    """A body pose beyond reach (a 40 deg turn) raises UnreachableError naming leg and joint
    before any pose is returned."""
    q0 = _stance(freenove)
    R = tilt.axis_angle(np.array([1.0, 0.0, 0.0]), 40 * DEG)
    with pytest.raises(UnreachableError, match=r"(LF|LM|LR|RF|RM|RR): (coxa|femur|tibia)|reach"):
        body_path(freenove, q0, R, np.zeros(3))


def test_every_pose_is_checked_against_the_pulse_limits(freenove):
    """The servo map's check runs on every pose; one that fails stops the path (nothing to send)."""
    q0 = _stance(freenove)
    res = solve_serial_closed_form(freenove, q0, _up(5.0, 45.0))
    smap = ServoMap.from_model(freenove)
    seen = []

    def check(q):
        seen.append(q)
        smap.check(joints={j: q[:, k] for k, j in enumerate(freenove.joint_names)})
        if len(seen) == 3:
            smap.check(joints={"femur": np.full(6, 2.0)})  # outside: ServoLimitError

    with pytest.raises(ServoLimitError):
        body_path(freenove, q0, res.body_rotation, res.body_position, check=check)
    assert len(seen) == 3


@settings(max_examples=40, deadline=None)
@given(deg=st.floats(0.5, 12.0), azimuth=st.floats(-180.0, 180.0),
       dq=st.lists(st.floats(-0.1, 0.1), min_size=18, max_size=18))
def test_property_the_feet_stay_along_any_levelling_path(freenove, deg, azimuth, dq):
    """From stances near the nominal one, on tilts up to 12 deg at any heading: wherever the
    closed form levels, its path keeps every foot within 0.1 mm and ends on its joints."""
    q0 = _stance(freenove) + np.reshape(dq, (6, 3))
    res = solve_serial_closed_form(freenove, q0, _up(deg, azimuth))
    if not res.reachable:
        return
    poses = body_path(freenove, q0, res.body_rotation, res.body_position, joints_end=res.joints)
    assert np.array_equal(poses[-1], res.joints)
    assert _feet_kept(freenove, q0, res.body_rotation, res.body_position, poses) <= FOOT_TOL_M
