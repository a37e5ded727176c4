"""The pure parts of the 3-DOF walk (hexopt.walking.serial_walker) on the Freenove robot: the
timing for a speed (the speed recomputed from the gait's own period and stride), the choice
at the stride walked (against serial_choice's statics of the same gait), the ground from a
measured plane (against serial_gait.ground's), the placement swing (its feet by forward
kinematics), the tick-step refusal naming leg, joint and tick, the Maestro speed limit, the
log's joint columns; and the shared tick shell's trim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT
from hexopt.robot import serial_leg as sl
from hexopt.robot import tilt
from hexopt.robot.model import load_model
from hexopt.walking import serial_gait as sg
from hexopt.walking import serial_walker as sw
from hexopt.walking.serial_choice import gait_statics
from hexopt.walking.serial_plan import SerialGaitError, max_tick_step
from hexopt.walking.walk_shell import trim_turn

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"


@pytest.fixture(scope="module")
def model():
    return load_model(FREENOVE)


@pytest.mark.parametrize("pattern", sg.PATTERNS, ids=[p.name for p in sg.PATTERNS])
@pytest.mark.parametrize("speed", [0.01, 0.02, 0.0537, 0.15])
def test_the_timing_walks_at_the_speed_asked_within_the_stride(pattern, speed):
    g = sw.timed_gait(pattern, speed, 0.06, 0.02)
    # speed from the gait's own definition: a stride per stance, a stance = duty x period
    assert g.stride_m / (pattern.duty * g.period_s) == pytest.approx(speed, rel=1e-12)
    assert g.stride_m <= 0.06 + 1e-12
    one_more = speed * (pattern.slots - 1) * (g.ticks_per_slot + 1) * sg.TICK_S
    assert one_more > 0.06  # the longest stride within the limit


@pytest.mark.parametrize("incl,yaw", [(0.0, 0.0), (5.0, 0.0), (5.0, 90.0)])
def test_the_choice_is_the_first_pattern_whose_statics_pass_at_its_own_stride(model, incl, yaw):
    grnd = sg.ground(model, math.radians(incl), math.radians(yaw))
    gait, choice = sw.choose_timed(model, grnd, 0.02)
    expected = [gait_statics(model, sw.timed_gait(p, 0.02, sw.STRIDE_M, sg.default_step_height(model)), grnd)
                for p in sg.PATTERNS]
    first = next(p for p, st in zip(sg.PATTERNS, expected) if st.ok)
    assert gait.pattern == first == choice.chosen
    assert [st.fraction for st in choice.statics] == pytest.approx([st.fraction for st in expected])


def test_the_choice_falls_back_when_the_servos_are_weaker(model):
    import dataclasses

    grnd = sg.ground(model, math.radians(5.0), 0.0)
    weak = dataclasses.replace(model, stall_torque=model.stall_torque * 0.9)
    gait, choice = sw.choose_timed(weak, grnd, 0.02)
    assert gait.pattern.name == "tetrapod" and not choice.statics[0].ok


@pytest.mark.parametrize("incl,yaw,heading", [(5.0, 0.0, 0.0), (5.0, 120.0, 30.0), (3.0, -45.0, 180.0)])
def test_the_ground_of_a_measured_plane_is_the_drawn_one(model, incl, yaw, heading):
    drawn = sg.ground(model, math.radians(incl), math.radians(yaw), math.radians(heading))
    # the plane through three points of the drawn ground, given with its normal down
    pts = np.array([drawn.neutral(xy) for xy in ((0.1, 0.0), (-0.05, 0.08), (-0.05, -0.08))])
    n = np.cross(pts[2] - pts[0], pts[1] - pts[0])
    measured = sg.ground_of_plane(n, float(n @ pts[0]), math.radians(heading))
    assert measured.normal == pytest.approx(drawn.normal, abs=1e-12)
    assert measured.offset == pytest.approx(drawn.offset, abs=1e-12)
    assert measured.direction == pytest.approx(drawn.direction, abs=1e-12)
    assert math.remainder(measured.yaw - drawn.yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_the_placement_swing_ends_on_its_foot_and_lifts_along_the_normal(model):
    grnd = sg.ground(model, math.radians(5.0), 0.0)
    leg = model.legs[0]
    start = sg.neutral_feet(model, grnd)[0]
    end = start + 0.03 * grnd.direction
    path = sw.place_path(leg, start, end, grnd.normal, 0.025, 20)
    feet = np.array([np.asarray(sl.foot_position(leg, q), float) for q in path])
    assert feet[-1] == pytest.approx(end, abs=1e-9)
    heights = (feet - start) @ grnd.normal
    assert heights.max() == pytest.approx(0.025, abs=2e-4)  # 64 s^3 (1 - s)^3 peaks at 1, s = 1/2
    assert int(np.argmax(heights)) == 9


def test_a_tick_step_beyond_the_servo_is_refused_naming_leg_joint_and_tick(model):
    before = np.array([leg.stance for leg in model.legs], float)
    after = before.copy()
    allowed = max_tick_step(model)
    after[4, 2] += 1.01 * allowed
    sw.check_step(model, before, before + 0.99 * allowed, allowed, 7)
    with pytest.raises(SerialGaitError, match=r"^RM\.tibia at tick 7: turns") as e:
        sw.check_step(model, before, after, allowed, 7)
    assert (e.value.leg, e.value.joint, e.value.tick, e.value.reason) == ("RM", "tibia", 7, "speed")


def test_a_walk_too_fast_is_refused_with_the_fastest_speed(model):
    grnd = sg.ground(model, math.radians(5.0), 0.0)
    with pytest.raises(SerialGaitError, match=r"at --speed 0\.2 m/s; the tripod walks at most 0\.1\d\d m/s"):
        sw.walk_plan(model, grnd, 0.2)
    walk, _ = sw.walk_plan(model, grnd, 0.1)
    assert walk.max_step <= walk.allowed_step


def test_the_maestro_speed_limit_is_the_servos_no_load_speed(model):
    units = sw.walk_servo_speed(model, 80)
    us_per_rad = max(abs(leg.servo(j).us_per_rad) for leg in model.legs for j in leg.joint_names)
    deg_s = 60.0 / model.servo_speed_s_per_60deg  # 0.17 s per 60 deg
    assert units == math.ceil(deg_s * math.pi / 180 * us_per_rad * 4 / 100)  # 0.25 us per 10 ms
    assert sw.walk_servo_speed(model, 10_000) == 10_000


def test_the_trim_turns_up_towards_z_by_gain_dt():
    up = tilt.from_rotation_vector(np.array([0.02, -0.01, 0.0])) @ tilt.Z
    turn, error = trim_turn(up, 2.0, 0.02)
    assert tilt.angle_between(turn @ up, tilt.Z) == pytest.approx((1 - 0.04) * tilt.angle_between(up, tilt.Z))
    assert np.linalg.norm(error) == pytest.approx(tilt.angle_between(up, tilt.Z))
