"""Design exploration of a 3-DOF model: its keys and their ties, its figures against
independent answers (the torques by virtual work over finite differences, the loads by least
squares, the model file's own numbers); a candidate's envelope against the 3-DOF envelope of
its written model file: tests/unit/cli/test_design_cli.py."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from conftest import ROOT
from hexopt.design import serial_score as ss
from hexopt.design import space
from hexopt.design.evaluate import Problem, evaluate
from hexopt.design.run import base_values
from hexopt.levelling.serial_path import feet_of
from hexopt.robot import serial_leg as sl
from hexopt.robot.leg_kinds import SERIAL_3DOF
from hexopt.robot.model import load_model

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"
DOC = tomllib.loads(FREENOVE.read_text())


def problem(texts, headings=4):
    base = load_model(FREENOVE)
    return Problem(FREENOVE.read_text(), str(FREENOVE), tuple(space.parse_vary(t) for t in texts),
                   ss.default_limits(base), headings=headings, leg_kind=SERIAL_3DOF)


@pytest.mark.parametrize("key", ["linkage.AB_mm=20:28", "legs.knee_limits_deg[0]=30:40", "legs.LF.hip_mm[0]=100:140",
                                 "stance.knee_deg=50:70"])
def test_a_key_of_the_rod_linkage_is_refused_naming_what_to_vary(key):
    with pytest.raises(space.DesignSpaceError, match="a rod-linkage-2dof key, and this model's legs are serial-3dof") as exc:
        space.check(DOC, space.parse_vary(key))
    assert "linkage.femur_mm" in str(exc.value) and "legs.femur_limits_deg" in str(exc.value)


def test_mounts_that_differ_in_magnitude_are_varied_a_leg_at_a_time():
    with pytest.raises(space.DesignSpaceError, match="the legs' values differ"):
        space.check(DOC, space.parse_vary("legs.mount_mm[1]=50:90"))
    space.check(DOC, space.parse_vary("legs.LF.mount_mm[1]=50:90"))


def test_a_3dof_key_on_a_rod_linkage_model_is_refused():
    paper = tomllib.loads((ROOT / "models" / "paper_hexapod.toml").read_text())
    with pytest.raises(space.DesignSpaceError, match="linkage.femur_mm: a serial-3dof key"):
        space.check(paper, space.parse_vary("linkage.femur_mm=80:100"))


def test_a_joint_limit_carries_its_pulse_limits_with_the_files_margin():
    """The file keeps 50 us beyond each joint limit (its comments): LF's femur (direction -1,
    1750 us at 0 deg, 572.958 us/rad) from -50 to 80 deg is 2250..950 us, so 900..2300 us."""
    varies = (space.parse_vary("legs.femur_limits_deg[0]=-55:-45"),)
    for v in varies:
        space.check(DOC, v)
    doc = space.apply(DOC, varies, [-50.0])
    lf, rf = doc["legs"]["LF"], doc["legs"]["RF"]
    assert lf["femur_limits_deg"] == [-50.0, 80.0] and rf["femur_limits_deg"] == [-50.0, 80.0]
    assert (lf["femur_servo"]["min_us"], lf["femur_servo"]["max_us"]) == pytest.approx((900.0, 2300.0), abs=0.01)
    assert (rf["femur_servo"]["min_us"], rf["femur_servo"]["max_us"]) == pytest.approx((1200.0, 2600.0), abs=0.01)


def test_mount_positions_keep_their_mirror_signs():
    varies = (space.parse_vary("legs.mount_mm[0]=60:90"),)
    doc = space.apply(DOC, varies, [80.0])
    assert [doc["legs"][n]["mount_mm"][0] for n in space.LEG_NAMES] == [80.0, 0.0, -80.0, 80.0, 0.0, -80.0]


def test_the_leg_chain_ends_at_the_foot():
    m = load_model(FREENOVE)
    for q in ((0.1, 0.3, 1.7), (-0.3, -0.5, 0.9)):
        for name in m.leg_names:
            assert ss.leg_chain(m.leg(name), q)[-1] == pytest.approx(sl.foot_position(m.leg(name), q), abs=1e-12)


def test_the_stance_torques_are_the_virtual_work_of_the_least_squares_loads():
    """Standing level, each foot's load along z is the minimum-norm solution of the three
    equilibrium equations (least squares here), and a joint's torque is that force's work per
    radian of the joint (finite differences of the foot, not the Jacobian)."""
    m = load_model(FREENOVE)
    q = sl.stance_joints(m)
    feet = feet_of(m, q)
    weight = m.body_mass * 9.80665
    a = np.vstack([np.ones(6), feet[:, 0] - m.com[0], feet[:, 1] - m.com[1]])
    loads = np.linalg.lstsq(a, [weight, 0.0, 0.0], rcond=None)[0]
    h = 1e-6
    expected = np.zeros((6, 3))
    for i, name in enumerate(m.leg_names):
        for j in range(3):
            dq = np.zeros(3)
            dq[j] = h
            d = (sl.foot_position(m.leg(name), q[i] + dq) - sl.foot_position(m.leg(name), q[i] - dq)) / (2 * h)
            expected[i, j] = loads[i] * d[2]
    got = ss.support_torques(m, q, np.array([0.0, 0.0, 1.0]), np.ones(6, bool))
    assert got == pytest.approx(expected, abs=1e-6)
    six, lift = ss.load_fractions(m, q)
    assert six == pytest.approx(np.max(np.abs(expected[:, 1:])) / m.stall_torque, abs=1e-6)
    assert lift > six  # five feet carry what six did


def test_the_base_design_scores_as_the_freenove_robot():
    """Its stance from the file: coxa 0 within +-25 deg (25 deg of margin); body 40 mm high over
    feet 77.5 mm below the mounts (57.5 mm of clearance)."""
    p = problem(["linkage.femur_mm=80:100"])
    row = evaluate(p, -1, base_values(p))
    assert row["valid"], row["reasons"]
    assert row["joint_margin_deg"] == pytest.approx(25.0, abs=1e-9)
    assert row["ground_clearance_mm"] == pytest.approx(57.5, abs=0.1)
    for key in ("transmission_margin_deg", "assembly_reach_deg", "crank_margin_deg"):
        assert key not in row  # the rod linkage's figures only


def test_a_stance_joint_too_near_its_limit_is_a_reason():
    """A femur limit of 18 deg under a 20 deg stance femur does not load; 22 deg leaves 2 deg."""
    p = problem(["legs.femur_limits_deg[1]=15:30"])
    row = evaluate(p, 0, [22.0])
    assert row["joint_margin_deg"] == pytest.approx(2.0, abs=1e-9)
    assert not row["valid"] and any("stance joint 2.0 deg from its limit" in r for r in row["reasons"])
    row = evaluate(p, 1, [18.0])
    assert not row["valid"] and row["reasons"][0].startswith("does not load")


@pytest.mark.slow
def test_repositioning_the_feet_levels_at_least_the_fixed_feet_edge():
    """--reposition-top on 3-DOF legs: the feet placed on the slope first (the search starts at
    the fixed-feet edge, so it can only be at or above it): on the Freenove robot 1 to 2.6 deg more."""
    from hexopt.design.run import reposition_task

    p = problem(["linkage.femur_mm=80:100"])
    row = evaluate(p, 0, [90.0])
    moved = reposition_task((p, 0, [90.0], row["envelope_deg"]))
    gain = np.array(moved["reposition_deg"]) - np.array(row["envelope_deg"])
    assert np.all(gain >= 0.5) and np.all(gain <= 3.0), gain
    assert moved["reposition_min_deg"] == pytest.approx(min(moved["reposition_deg"]), abs=1e-3)


# -- the refinement NLP --------------------------------------------------------------------

REFINED_KEYS = ["linkage.coxa_mm=28:38", "legs.mount_mm[0]=70:82", "legs.LF.mount_mm[1]=50:60",
                "legs.tibia_limits_deg[1]=140:160", "stance.femur_deg=15:25", "legs.LR.mount_yaw_deg=140:150"]


def test_the_refinements_design_is_the_loaders_at_any_values():
    """The symbolic design (affine in each key, from models the loader made at x0 +- delta),
    evaluated at other values, equals the model the loader makes there, field by field; keys
    that move the body or the servos are held."""
    from hexopt.design import serial_optimise as so

    p = problem([*REFINED_KEYS, "body.mass_kg=1.5:2.5", "servos.stall_torque_Nm=0.8:1.1"])
    lin = so.linearise(p, base_values(p))
    assert lin.keys == tuple(t.split("=")[0] for t in REFINED_KEYS)
    assert lin.held == ("body.mass_kg", "servos.stall_torque_Nm")
    rng = np.random.default_rng(3)
    for _ in range(3):
        values = [rng.uniform(v.lo, v.hi) for v in p.varies]
        x = values[:len(REFINED_KEYS)]
        held = base_values(p)[len(REFINED_KEYS):]
        expected = so.leg_fields(p.candidate_model(x + held))
        np.testing.assert_allclose(np.array(lin.fields(x)), expected, rtol=0, atol=1e-12)
    # a mirrored key moves the front and rear mounts, not the middle ones
    col = so.FIELDS.index("mount_x")
    names = load_model(FREENOVE).leg_names
    moved = {n: lin.slopes[1, i, col] for i, n in enumerate(names)}
    assert moved == pytest.approx({"LF": 1e-3, "LM": 0.0, "LR": -1e-3, "RF": 1e-3, "RM": 0.0, "RR": -1e-3}, abs=1e-12)


@pytest.mark.slow
def test_the_refinement_raises_the_envelope_and_the_ordinary_scoring_confirms_it():
    """From the base design, the femur's lower limit binding at the edge: the refined design
    levels at least 2 deg more (the 3-DOF envelope by bisection with the levelling NLP says
    so, not the refinement), its own prediction agrees with that to 0.05 deg, and no corner of
    the box the sweep could have drawn levels more."""
    from itertools import product

    from hexopt.design import serial_optimise as so

    p = problem(["linkage.femur_mm=80:100", "linkage.tibia_mm=100:120", "legs.femur_limits_deg[0]=-70:-50"],
                headings=8)
    start = evaluate(p, 0, base_values(p))
    refined = so.refine(p, start)
    assert refined["status"] == "Solve_Succeeded" and refined["valid"], refined["reasons"]
    assert refined["refined_keys"] == [v.key for v in p.varies]
    assert refined["envelope_min_deg"] > start["envelope_min_deg"] + 2.0
    assert refined["predicted_min_deg"] == pytest.approx(refined["envelope_min_deg"], abs=0.05)
    for v in p.varies:
        assert v.lo <= refined["params"][v.key] <= v.hi
    corners = [evaluate(p, k, list(c)) for k, c in enumerate(product(*[(v.lo, v.hi) for v in p.varies]))]
    best_corner = max(r["envelope_min_deg"] for r in corners if r.get("valid"))
    assert best_corner <= refined["envelope_min_deg"] + 0.02
