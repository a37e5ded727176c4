"""The 3-DOF levelling decision (hexopt.levelling.serial_leveller), pure: the band, the
iteration limit, "command" with the body's new pose, "beyond reach" with the most level
attitude and its residual, the edge of reach, the fallback of a failed solve, a commanded
attitude; and the closed form's most level pose along the geodesic against the NLP's."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conftest import ROOT
from hexopt.errors import SolverError
from hexopt.levelling.band import Band
from hexopt.levelling.frame import target_frame
from hexopt.levelling import serial_problem as sp
from hexopt.levelling.leveller import COMMAND, DONE, GIVE_UP
from hexopt.levelling.serial_closed_form import solve_serial_closed_form
from hexopt.levelling.serial_leveller import SerialLeveller
from hexopt.levelling.serial_path import feet_of
from hexopt.levelling.serial_reach import broken_row
from hexopt.robot import tilt
from hexopt.robot.model import load_model

DEG = math.pi / 180


@pytest.fixture(scope="module")
def freenove():
    return load_model(ROOT / "models" / "freenove_big_hexapod.toml")


def _stance(model):
    return np.array([leg.stance for leg in model.legs])


def _up(deg, azimuth_deg=30.0):
    a, b = deg * DEG, azimuth_deg * DEG
    return np.array([math.sin(a) * math.cos(b), math.sin(a) * math.sin(b), math.cos(a)])


def _kept(model, q0, result) -> float:
    """Largest miss of a foot from where it stood, m, for the result's body pose."""
    world = feet_of(model, q0)
    moved = feet_of(model, result.joints) @ result.body_rotation.T + result.body_position
    return float(np.max(np.linalg.norm(moved - world, axis=1)))


def test_inside_the_band_is_done_and_solves_nothing(freenove):
    calls = []
    lev = SerialLeveller(freenove, solve=lambda *a: calls.append(a))
    d = lev.step(_up(0.1), _stance(freenove))
    assert d.action == DONE and d.joints is None and d.result is None and not calls
    assert "inside the +-0.3 deg band" in d.reason


def test_a_tilt_is_a_command_that_levels_with_the_feet_kept(freenove):
    q0 = _stance(freenove)
    lev = SerialLeveller(freenove)
    d = lev.step(_up(5.0), q0)
    assert d.action == COMMAND and d.iteration == 1 and lev.iterations == 1
    assert d.result.reachable and d.result.residual_tilt < 1e-7
    assert np.array_equal(d.joints, d.result.joints)
    assert _kept(freenove, q0, d.result) < 1e-9
    # the new body reads level: its rotation undoes the measured tilt
    assert tilt.angle_between(d.result.body_rotation.T @ _up(5.0), tilt.Z) < 1e-9
    roll, pitch = tilt.paper_roll_pitch(freenove.imu_rotation.T @ _up(5.0))
    assert (d.roll, d.pitch) == (roll, pitch)


def test_the_iteration_limit_gives_up_with_nothing_to_hold(freenove):
    lev = SerialLeveller(freenove, max_iterations=1)
    lev.step(_up(5.0), _stance(freenove))
    d = lev.step(_up(2.0), _stance(freenove))
    assert d.action == GIVE_UP and d.joints is None and "iteration limit 1" in d.reason
    lev.reset()
    assert lev.step(_up(2.0), _stance(freenove)).action == COMMAND


def test_beyond_reach_gives_up_with_the_most_level_attitude(freenove):
    """35 deg: beyond the closed form's reach at this heading; the decision holds its most level
    pose along the geodesic, the feet kept, the residual in the reason and no larger than the
    tilt; a finer look (IPOPT, the NLP's both phases) is at most as tilted."""
    q0 = _stance(freenove)
    d = SerialLeveller(freenove).step(_up(35.0), q0)
    assert d.action == GIVE_UP and d.joints is not None
    res = d.result
    assert not res.reachable and 0 < res.residual_tilt < 35 * DEG
    assert f"{math.degrees(res.residual_tilt):.3f} deg of tilt" in d.reason
    assert _kept(freenove, q0, res) < 1e-8
    for name, row in zip(freenove.leg_names, res.joints):
        for joint, a in zip(freenove.joint_names, row):
            lo, hi = freenove.leg(name).limits(joint)
            assert lo - 1e-9 <= a <= hi + 1e-9
    pytest.importorskip("casadi")
    from hexopt.levelling.serial_nlp import solve_serial

    nlp = solve_serial(freenove, q0, _up(35.0))
    assert nlp.residual_tilt <= res.residual_tilt + 1e-9


def test_at_the_edge_of_reach_a_most_level_pose_inside_the_band_is_a_command(freenove):
    lev = SerialLeveller(freenove, band=Band(20 * DEG))
    d = lev.step(_up(35.0), _stance(freenove))
    assert d.action == COMMAND and not d.result.reachable
    assert "at the edge of reach" in d.reason


def _failing(*_):
    raise SolverError("stalled")


def test_a_failed_solve_falls_back_beyond_reach_and_within_it(freenove):
    """Beyond reach the give-up holds the NumPy search's most level pose; within reach (the
    compiled level phase failing its KKT check on a slope the robot can level, say) the
    decision commands the search's level pose, which meets every row of the NLP, the feet
    kept."""
    lev = SerialLeveller(freenove, solve=_failing)
    d = lev.step(_up(35.0), _stance(freenove))
    assert d.action == GIVE_UP and "the solver failed: stalled" in d.result.solver_status
    q0 = _stance(freenove)
    d = lev.step(_up(5.0), q0)
    assert d.action == COMMAND and d.result.reachable and "the solver failed: stalled" in d.result.solver_status
    assert "closed form, the body moved (the solver failed: stalled)" in d.reason  # the log's solve row
    assert _kept(freenove, q0, d.result) < 1e-9
    problem = sp.make_problem(freenove, q0, _up(5.0))
    assert broken_row(freenove, problem, d.result) is None
    pytest.importorskip("casadi")
    from hexopt.levelling.serial_nlp import level_constraints

    # every row of the NLP at the commanded pose, evaluated by the NLP's own expressions
    x = np.zeros(sp.N_X)
    x[sp.X_Q], x[sp.X_T] = d.result.joints.ravel(), d.result.body_position
    x[sp.X_S] = max(d.result.min_margin, 0.0)
    g, lbg, ubg = (np.array(v, float) for v in level_constraints(freenove, x, problem.parameters(0.0, 1.0)))
    assert np.all(g >= lbg - 1e-8) and np.all(g <= ubg + 1e-8)


@pytest.mark.parametrize("change, words", [
    ({"min_stability_margin": 0.5}, "stability margin"),
    ({"max_knee_load_fraction": 0.01}, r"N·m \(at most"),
])
def test_a_fallback_pose_that_breaks_a_row_is_a_fault_naming_it(freenove, change, words):
    """A model whose NLP rows the search's level pose cannot meet (a 0.5 m stability margin;
    servos allowed 1 % of their stall torque): the failed solve is a SolverError naming the
    row, never a command."""
    model = dataclasses.replace(freenove, **change)
    with pytest.raises(SolverError, match=f"stalled; the NumPy search's level pose .*{words}"):
        SerialLeveller(model, solve=_failing).step(_up(5.0), _stance(model))


def test_the_compiled_decision_agrees_with_the_closed_form_on_the_attitude(freenove_build):
    """The generated level phase (its own body pose: the margins maximised) and the closed form
    both level to the same attitude with the feet kept."""
    model, build = freenove_build
    from hexopt.solve import serial_solver_for

    q0 = _stance(model)
    solve = serial_solver_for(model, "compiled", build_dir=build)
    d = SerialLeveller(model, solve=solve).step(_up(6.0, -60.0), q0)
    ref = solve_serial_closed_form(model, q0, _up(6.0, -60.0))
    assert d.action == COMMAND and d.result.method == "compiled"
    assert tilt.angle_between(d.result.achieved_up, ref.achieved_up) < 1e-8
    assert _kept(model, q0, d.result) < 1e-8
    assert d.result.min_margin >= ref.min_margin - 1e-9  # the NLP's margin is no worse


def test_a_commanded_attitude_is_the_solve_target(freenove):
    """In the attitude frame the leveller turns up back to the body frame and asks the solve for
    the frame's target: the new body reads the target's gravity-up."""
    frame = target_frame((2.0 * DEG, -1.0 * DEG), freenove.imu_rotation)
    lev = SerialLeveller(freenove, frame=frame)
    up_body = _up(5.0)
    d = lev.step(frame.to_target(up_body), _stance(freenove))
    assert d.action == COMMAND and d.result.reachable
    assert tilt.angle_between(d.result.body_rotation.T @ up_body, frame.up_body) < 1e-9


def test_bad_input_is_named(freenove):
    q = _stance(freenove)
    q[2, 1] = 2.0
    with pytest.raises(ValueError, match="LR femur"):
        SerialLeveller(freenove).step(_up(5.0), q)


def test_just_beyond_reach_the_most_level_pose_is_an_attempt(freenove):
    """Half a degree beyond the reach along the 35 deg test's azimuth: the most level pose is
    commanded for the measurement to judge. On a robot that lands where predicted, the solve
    from each attempt's pose reaches further than the one from the stance did (the default
    solve turns the body about the feet's centroid along the geodesic): in band after the two
    attempts and one command at the edge."""
    q0 = _stance(freenove)
    far = SerialLeveller(freenove).step(_up(35.0), q0).result
    lev = SerialLeveller(freenove, band=Band(0.3 * DEG))
    d = lev.step(_up(35.0 - math.degrees(far.residual_tilt) + 0.5), q0)
    assert d.action == COMMAND and not d.result.reachable and lev.edge_attempts == 1
    assert 0.3 * DEG < d.result.residual_tilt <= 1.0 * DEG
    assert "beyond reach by the model" in d.reason and "attempt 1 of 2" in d.reason
    while d.action == COMMAND:
        d = lev.step(d.result.achieved_up, d.joints)  # the robot landed where predicted
    assert d.action == DONE and lev.edge_attempts == 2 and lev.iterations == 3
