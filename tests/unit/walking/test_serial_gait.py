"""The 3-DOF gait (hexopt.walking.serial_gait, serial_plan, serial_choice, serial_speed) on the
Freenove robot: stance feet fixed in the world and swing feet lifted, both from the plan's
joints by forward kinematics; joints, pulses and tick steps within their limits; the statics
recomputed here (finite-difference Jacobians, a least-squares load split); the choice falling
back as the stall torque is lowered; refusals naming leg, joint and tick."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import ROOT, one_error_line
from hexopt.robot import serial_leg as sl
from hexopt.robot.model import load_model
from hexopt.walking import serial_choice as sc
from hexopt.walking import serial_gait as sg
from hexopt.walking import serial_plan as sp

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"
G = 9.80665


@pytest.fixture(scope="module")
def model():
    return load_model(FREENOVE)


def _fk(model, joints):
    """Feet (T, 6, 3) of joints (T, 6, 3) by forward kinematics."""
    return np.array([[np.asarray(sl.foot_position(leg, q), float) for leg, q in zip(model.legs, tick)]
                     for tick in joints])


def _runs(mask):
    """(start, end) index pairs, end inclusive, of each run of True in ``mask``."""
    out, start = [], None
    for k, v in enumerate(list(mask) + [False]):
        if v and start is None:
            start = k
        elif not v and start is not None:
            out.append((start, k - 1))
            start = None
    return out


def _walk(model, pattern, stride, incl_deg, yaw_deg, ticks=30, height=None):
    grnd = sg.ground(model, math.radians(incl_deg), math.radians(yaw_deg))
    gait = sg.SerialGait(pattern, stride, ticks, sg.default_step_height(model) if height is None else height)
    return sp.plan(model, gait, grnd, cycles=2), grnd


PATTERN = st.sampled_from(sg.PATTERNS)


@settings(max_examples=12, deadline=None)
@given(PATTERN, st.floats(0.02, 0.07), st.floats(0.0, 8.0), st.floats(-180.0, 180.0))
def test_stance_feet_fixed_in_the_world_and_swings_clear(model, pattern, stride, incl, yaw):
    walk, grnd = _walk(model, pattern, stride, incl, yaw)
    feet = _fk(model, walk.joints)  # the joints' own feet, not the plan's targets
    world = feet + walk.body[:, None, :]
    # the body moves at the gait's speed along the ground: v t d, |d| = 1, d on the ground
    t = np.arange(len(walk.body)) * walk.gait.tick_s
    assert np.allclose(np.linalg.norm(walk.body, axis=1), walk.gait.speed_m_s * t, atol=1e-12)
    # the ground: the plane through the standing feet of tick 0, fitted here
    pts = feet[0][walk.stance[0]]
    normal = np.linalg.svd(pts - pts.mean(axis=0))[2][-1]
    normal *= np.sign(normal[2])
    if walk.stance[0].sum() >= 4:
        assert math.degrees(math.acos(normal[2])) == pytest.approx(incl, abs=1e-6)
    normal, offset = grnd.normal, grnd.offset
    runs = 0
    for i in range(6):
        for a, b in _runs(walk.stance[:, i]):
            drift = np.linalg.norm(world[a:b + 1, i] - world[a, i], axis=1).max()
            assert drift < 1e-4, (model.leg_names[i], a, b, drift)
            assert np.all(np.abs(feet[a:b + 1, i] @ normal - offset) < 1e-9)
            runs += 1
        for a, b in _runs(~walk.stance[:, i]):
            lift = feet[a:b + 1, i] @ normal - offset
            assert lift.min() >= -1e-9
            if b - a + 1 == walk.gait.ticks_per_slot:  # a whole swing (from s = 0): its middle tick is s = 1/2
                assert lift.max() == pytest.approx(walk.gait.step_height_m, abs=1e-9)
    assert runs >= 6


def test_swing_leaves_and_lands_without_a_velocity_jump(model):
    walk, _ = _walk(model, sg.TRIPOD, 0.06, 5.0, 30.0, ticks=20)
    world = _fk(model, walk.joints) + walk.body[:, None, :]
    step = np.linalg.norm(np.diff(world, axis=0), axis=2)  # (T-1, 6) per-tick moves in W
    for i in range(6):
        for a, b in _runs(~walk.stance[:, i]):
            if a == 0 or b == len(walk.stance) - 1:
                continue
            moves = step[a - 1:b + 1, i]  # from the last stance tick to the touch-down
            # standing, the foot does not move; the first and last swing ticks move it by a
            # small fraction of the swing's largest step (a linear swing would move it by
            # about the mean step from the first tick on)
            assert moves[0] < 0.1 * moves.max() and moves[-1] < 0.1 * moves.max(), moves


def test_joints_pulses_and_steps_within_limits(model):
    walk, _ = _walk(model, sg.TRIPOD, 0.07, 5.0, 0.0, ticks=22)
    for i, leg in enumerate(model.legs):
        for j, joint in enumerate(leg.joint_names):
            lo, hi = leg.limits(joint)
            q = walk.joints[:, i, j]
            assert q.min() >= lo - 1e-9 and q.max() <= hi + 1e-9
            pulses = leg.servo(joint).pulse_us(q)
            s = leg.servo(joint)
            assert pulses.min() >= s.min_us and pulses.max() <= s.max_us
    steps = np.abs(np.diff(walk.joints, axis=0))
    turn = 0.8 * (math.pi / 3) / model.servo_speed_s_per_60deg * 0.02
    assert steps.max() <= turn + 1e-12 and walk.max_step == pytest.approx(steps.max())
    # a periodic plan: the last tick is the first's pose, the steps across the cycle continue
    assert np.allclose(walk.joints[-1], walk.joints[0], atol=1e-9)


def _statics_here(model, feet, stance, joints):
    """(|torque| / stall (6, 2) femur and tibia, loads) by a least-squares load split and a
    finite-difference Jacobian, with the body level (gravity along body z)."""
    idx = np.flatnonzero(stance)
    W = model.body_mass * G
    A = np.vstack([np.ones(len(idx)), feet[idx, 0], feet[idx, 1]])
    loads = np.linalg.lstsq(A, W * np.array([1.0, model.com[0], model.com[1]]), rcond=None)[0]
    frac = np.zeros((6, 2))
    for i, load in zip(idx, loads):
        leg, q = model.legs[i], joints[i]
        for c, j in enumerate((1, 2)):
            dq = np.zeros(3)
            dq[j] = 1e-6
            dz = (sl.foot_position(leg, q + dq)[2] - sl.foot_position(leg, q - dq)[2]) / 2e-6
            frac[i, c] = abs(dz * load) / model.stall_torque
    return frac, loads


@pytest.mark.parametrize("pattern", sg.PATTERNS, ids=lambda p: p.name)
def test_torque_check_recomputed(model, pattern):
    grnd = sg.ground(model, math.radians(5.0), math.radians(60.0))
    gait = sg.SerialGait(pattern, 0.06, 1, 0.02)
    per_joint = {}
    for slot in range(pattern.slots):
        for s in np.linspace(0.0, 1.0 - 1e-9, sc.SAMPLES_PER_SLOT):
            feet, stance = sg.feet_at(model, gait, grnd, slot + float(s))
            joints = np.array([sl.leg_angles(leg, f) for leg, f in zip(model.legs, feet)])
            assert np.allclose(_fk(model, joints[None])[0], feet, atol=1e-9)
            frac, loads = _statics_here(model, feet, stance, joints)
            assert loads.sum() == pytest.approx(model.body_mass * G)
            for (i, c), f in np.ndenumerate(frac):
                key = (model.leg_names[i], ("femur", "tibia")[c])
                per_joint[key] = max(per_joint.get(key, 0.0), f)
    got = sc.gait_statics(model, gait, grnd)
    assert got.fraction == pytest.approx(max(per_joint.values()), rel=1e-6)
    assert per_joint[(got.leg, got.joint)] == pytest.approx(got.fraction, rel=1e-6)  # mirrored legs may tie
    assert got.allowed == pytest.approx(sc.TORQUE_MARGIN * model.max_knee_load_fraction)


def test_choice_falls_back_as_the_stall_torque_drops(model):
    grnd = sg.ground(model, math.radians(5.0), 0.0)
    full = sc.choose(model, 0.06, grnd)
    assert full.chosen is sg.TRIPOD
    fractions = {s.pattern: s.fraction for s in full.statics}
    assert fractions["tripod"] > fractions["tetrapod"] > fractions["wave"]  # more feet, less load
    seen = []
    for stall in np.linspace(model.stall_torque, 0.5 * model.stall_torque, 12):
        weaker = dataclasses.replace(model, stall_torque=float(stall))
        choice = sc.choose(weaker, 0.06, grnd)
        # the choice is the first pattern whose worst torque is within the margin, from the
        # full model's torques scaled by the stall torque here
        expect = next((n for n in ("tripod", "tetrapod", "wave")
                       if fractions[n] * model.stall_torque / stall <= sc.TORQUE_MARGIN), None)
        assert (choice.chosen.name if choice.chosen else None) == expect
        seen.append(expect)
        assert choice.describe().startswith(f"gait: {expect}" if expect else "gait: none")
    assert {"tripod", "tetrapod", "wave", None} <= set(seen)


def test_refused_beyond_a_joint_limit_names_leg_joint_and_tick(model):
    grnd = sg.ground(model)
    with pytest.raises(sp.SerialGaitError) as e:
        sp.plan(model, sg.SerialGait(sg.TRIPOD, 0.14, 20, 0.02), grnd)
    assert e.value.leg in model.leg_names and e.value.joint == "coxa" and e.value.tick is not None
    assert f"{e.value.leg}.coxa at tick {e.value.tick}" in str(e.value)


def test_refused_beyond_a_pulse_limit(model):
    leg = model.leg("RM")
    servo = dataclasses.replace(leg.tibia_servo, max_us=float(leg.tibia_servo.pulse_us(leg.stance_tibia)) + 1.0)
    legs = tuple(lg.with_joint("tibia", servo=servo) if lg.name == "RM" else lg for lg in model.legs)
    narrow = dataclasses.replace(model, legs=legs)
    with pytest.raises(sp.SerialGaitError) as e:
        sp.plan(narrow, sg.SerialGait(sg.TRIPOD, 0.05, 20, 0.02), sg.ground(narrow))
    assert (e.value.leg, e.value.joint, e.value.reason) == ("RM", "tibia", "pulse")
    assert "pulse limits" in str(e.value) and f"tick {e.value.tick}" in str(e.value)


def test_refused_faster_than_the_servos(model):
    with pytest.raises(sp.SerialGaitError) as e:
        sp.plan(model, sg.SerialGait(sg.TRIPOD, 0.06, 5, 0.03), sg.ground(model))
    assert e.value.reason == "speed" and "in a tick" in str(e.value)
    k, i, j = e.value.tick, model.leg_names.index(e.value.leg), ("coxa", "femur", "tibia").index(e.value.joint)
    # the named step recomputed from the same gait's ticks
    gait = sg.SerialGait(sg.TRIPOD, 0.06, 5, 0.03)
    q = [sp.leg_joints(model.legs[i], sg.feet_at(model, gait, sg.ground(model), t / 5)[0][i]) for t in (k - 1, k)]
    assert abs(q[1][j] - q[0][j]) > sp.max_tick_step(model)


def test_loaded_steps_refused_when_the_servo_is_at_stall(model):
    walk, _ = _walk(model, sg.TRIPOD, 0.06, 0.0, 0.0)
    assert sc.check_loaded_steps(model, walk) <= 1.0
    weak = dataclasses.replace(model, stall_torque=0.4)  # below what a tripod femur holds
    with pytest.raises(sp.SerialGaitError) as e:
        sc.check_loaded_steps(weak, walk)
    assert e.value.reason == "speed" and e.value.joint in ("femur", "tibia")


def test_bench_refuses_a_rod_linkage_model():
    r = subprocess.run([sys.executable, "-m", "hexopt.bench.serial_walk_speed", str(ROOT / "models" / "paper_hexapod.toml")],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    one_error_line(r, "not a serial-3dof model")


def test_fastest_timing_is_the_shortest_slot_that_passes(model):
    from hexopt.walking import serial_speed as ss

    grnd = sg.ground(model, math.radians(5.0), 0.0)
    gait = ss.fastest_timing(model, sg.TRIPOD, 0.06, grnd, 0.025)
    sc.check_loaded_steps(model, sp.plan(model, gait, grnd))
    quicker = dataclasses.replace(gait, ticks_per_slot=gait.ticks_per_slot - 1)
    with pytest.raises(sp.SerialGaitError) as e:
        sc.check_loaded_steps(model, sp.plan(model, quicker, grnd))
    assert e.value.reason == "speed"
    assert gait.speed_m_s == pytest.approx(0.06 / (0.5 * 2 * gait.ticks_per_slot * 0.02))
