"""The 3-DOF closed form with the body moved (hexopt.levelling.serial_reach), NumPy only: it
levels where the closed form about the feet's centroid leaves the limits, keeping the feet, the
limits and the body's clearance; beyond reach its most level attitude is close to the NLP's
(IPOPT, an independent solver) and never more level than it; and the decision falls back on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT
from hexopt.errors import SolverError
from hexopt.levelling import serial_problem as sp
from hexopt.levelling.leveller import COMMAND
from hexopt.levelling.serial_closed_form import closed_form_pose
from hexopt.levelling.serial_leveller import SerialLeveller
from hexopt.levelling.serial_path import feet_of
from hexopt.levelling.serial_reach import level_moved, most_level_moved
from hexopt.robot.model import load_model

DEG = math.pi / 180


@pytest.fixture(scope="module")
def freenove():
    return load_model(ROOT / "models" / "freenove_big_hexapod.toml")


def _stance(model):
    return np.array([leg.stance for leg in model.legs])


def _up(deg, azimuth_deg):
    a, b = deg * DEG, azimuth_deg * DEG
    return np.array([math.sin(a) * math.cos(b), math.sin(a) * math.sin(b), math.cos(a)])


def _check_pose(model, problem, res):
    moved = feet_of(model, res.joints) @ res.body_rotation.T + res.body_position
    assert np.max(np.linalg.norm(moved - problem.feet, axis=1)) < 1e-9
    for name, row in zip(model.leg_names, res.joints):
        for joint, a in zip(model.joint_names, row):
            lo, hi = model.leg(name).limits(joint)
            assert lo - 1e-9 <= a <= hi + 1e-9, (name, joint)
    assert res.clearance >= problem.min_clearance - 1e-9


@pytest.mark.parametrize("deg, azimuth", [(24.0, 30.0), (26.0, -135.0)])
def test_moving_the_body_levels_past_the_centroids_reach(freenove, deg, azimuth):
    problem = sp.make_problem(freenove, _stance(freenove), _up(deg, azimuth))
    assert not closed_form_pose(freenove, problem).feasible  # the centroid's pose cannot
    res = level_moved(freenove, problem)
    assert res is not None and res.reachable
    _check_pose(freenove, problem, res)
    pytest.importorskip("casadi")
    from hexopt.levelling.serial_nlp import solve_serial

    assert solve_serial(freenove, _stance(freenove), _up(deg, azimuth)).reachable  # the NLP agrees


@pytest.mark.parametrize("deg, azimuth", [(28.0, 30.0), (35.0, -135.0)])
def test_beyond_reach_the_most_level_attitude_is_near_the_nlps(freenove, deg, azimuth):
    """Measured: 1.69 deg against IPOPT's 1.48 at 28/30, 8.40 against 8.24 at 35/-135."""
    problem = sp.make_problem(freenove, _stance(freenove), _up(deg, azimuth))
    assert level_moved(freenove, problem) is None
    res = most_level_moved(freenove, problem)
    assert not res.reachable and res.residual_tilt < deg * DEG
    _check_pose(freenove, problem, res)
    pytest.importorskip("casadi")
    from hexopt.levelling.serial_nlp import solve_serial

    nlp = solve_serial(freenove, _stance(freenove), _up(deg, azimuth))
    assert nlp.residual_tilt - 1e-6 <= res.residual_tilt <= nlp.residual_tilt + 0.5 * DEG


def test_a_failed_solve_past_the_centroids_reach_still_levels(freenove):
    """The robot's compiled solver fails where the closed form about the centroid leaves the
    limits: the decision then commands the moved body's pose, level."""
    def failing(*_):
        raise SolverError("the C did not level")

    d = SerialLeveller(freenove, solve=failing).step(_up(24.0, 30.0), _stance(freenove))
    assert d.action == COMMAND and d.result.reachable
