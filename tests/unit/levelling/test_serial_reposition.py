"""hexopt.levelling.serial_reposition: the 3-DOF envelope with the feet repositioned is no
lower than the one with the feet where they stand, mirror symmetric as the model is, and the
placement at its edge meets every constraint when checked by other code: the closed-form
inverse kinematics, equilibrium of the loads, a finite-difference Jacobian, the convex hull's
support margin, the body box's corners."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import hexopt
from conftest import ROOT
from hexopt.levelling import serial_envelope as se
from hexopt.levelling import serial_problem as sp
from hexopt.levelling import serial_reposition as sr
from hexopt.levelling.stability import support_margin
from hexopt.robot import serial_leg as sl
from hexopt.robot.serial_statics import joint_torques_expr
from hexopt.robot.statics import robot_weight

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"
YAWS_DEG = (30.0, 150.0)  # mirror images of each other (the model is symmetric front to back)


@pytest.fixture(scope="module")
def model():
    return hexopt.load_model(FREENOVE)


@pytest.fixture(scope="module")
def rows(model):
    return {y: sr.reposition_row(model, math.radians(y)) for y in YAWS_DEG}


def test_repositioned_is_at_least_where_they_stand_and_symmetric(model, rows):
    for yaw in YAWS_DEG:
        fixed = se.envelope_row(model, math.radians(yaw))
        assert rows[yaw].max_inclination >= fixed.max_inclination - se.RESOLUTION, (yaw, rows[yaw], fixed)
    assert rows[30.0].max_inclination == pytest.approx(rows[150.0].max_inclination, abs=2 * se.RESOLUTION)
    assert 0 < rows[30.0].max_inclination < se.MAX_INCLINATION


def _fd_jacobian(leg, q, h=1e-7):
    q = np.asarray(q, float)
    cols = []
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        cols.append((sl.foot_position(leg, q + dq) - sl.foot_position(leg, q - dq)) / (2 * h))
    return np.column_stack(cols)


def test_the_edge_placement_checked_independently(model, rows):
    row = rows[30.0]
    st, incl, yaw = row.stance, row.max_inclination, row.yaw
    assert st.levelled
    # every foot reached by the closed-form inverse inside the joint limits, at the joints found
    for name, foot, q in zip(model.leg_names, st.feet, st.joints):
        assert np.allclose(sl.leg_angles(model.leg(name), foot), q, atol=1e-6)
    # the feet on one plane of the slope: normal cos θ z − sin θ (cos yaw, −sin yaw, 0)
    n = np.array([-math.sin(incl) * math.cos(yaw), math.sin(incl) * math.sin(yaw), math.cos(incl)])
    offsets = st.feet @ n
    assert np.ptp(offsets) < 1e-8
    # loads: the weight carried, no moment about the centre of mass, none pulling
    weight, com = robot_weight(model), np.asarray(model.com)
    assert st.loads.sum() == pytest.approx(weight, rel=1e-9)
    moment = sum(f * (p[:2] - com[:2]) for f, p in zip(st.loads, st.feet))
    assert np.allclose(moment, 0.0, atol=1e-9) and st.loads.min() >= -1e-9
    limit = sp.torque_limit(model)
    for name, q, f, tau in zip(model.leg_names, st.joints, st.loads, st.torques):
        leg = model.leg(name)
        by_fd = _fd_jacobian(leg, q).T @ (f * np.array([0.0, 0.0, 1.0]))
        by_statics = np.array(joint_torques_expr(leg, q, f, [0.0, 0.0, 1.0]), dtype=float)
        assert np.allclose(by_fd, tau, atol=1e-5) and np.allclose(by_statics, tau, atol=1e-9)
        assert np.all(np.abs(by_fd[1:]) <= limit * (1 + 1e-6))
    margin = support_margin(st.feet, com, [0.0, 0.0, 1.0]).margin
    assert margin >= model.min_stability_margin - 1e-7 and margin >= st.stability_margin - 1e-9
    sx, sy, sz = (s / 2 for s in model.body_size)
    corners = np.array([[ex * sx, ey * sy, -sz] for ex in (1, -1) for ey in (1, -1)])
    assert np.min(corners @ n - offsets.mean()) >= sp.DEFAULT_MIN_CLEARANCE_M - 1e-7
    for a, b in itertools.combinations(range(6), 2):  # every pair, not only the neighbours the NLP holds
        assert np.linalg.norm(st.feet[a] - st.feet[b]) >= sr.DEFAULT_FOOT_SPACING - 1e-7
    # and a little steeper nothing levels
    assert not sr.solve_stance(model, incl + 2 * se.RESOLUTION, yaw, st.x).levelled
    assert row.binding and "nearest" not in row.binding


def test_flat_floor_is_the_stance_at_mid_travel(model):
    st = sr.solve_stance(model, 0.0, 0.0)
    assert st.levelled and st.status == "Solve_Succeeded"
    assert np.ptp(st.feet[:, 2]) < 1e-9 and st.min_margin > 0.4


def test_json_and_envelope_forms(model, rows):
    ordered = [rows[y] for y in YAWS_DEG]
    doc = sr.as_json(model, ordered)
    assert doc["yaw_deg"] == pytest.approx(list(YAWS_DEG))
    assert len(doc["feet_mm"]) == 2 and np.asarray(doc["feet_mm"][0]).shape == (6, 3)
    env = sr.as_envelope(model, ordered)
    assert all(leg == "" or set(leg.split(",")) <= set(model.leg_names) for leg in env.binding_leg)
    assert np.all(env.stability_margin >= model.min_stability_margin - 1e-7)
