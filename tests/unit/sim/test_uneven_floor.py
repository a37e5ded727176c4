"""The validation family's floor, hand and plate without MuJoCo (hexopt.sim.terrain.UnevenFloor,
hexopt.sim.calibrate.draw_placements, hexopt.sim.stand.reseated): the bumps stay in their
bounds, differ between feet, seeds and spots 3 cm apart, their normals are the height's own
slope (finite differences), turning or shifting the robot on one floor is the same floor, and
the standard family gets none of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexopt.robot import tilt
from hexopt.robot.model import load_model
from hexopt.sim.as_built import AS_BUILT, VALIDATION, draw
from hexopt.sim.calibrate import (PLACEMENTS, calibration_floor, draw_placements, stance_feet)
from hexopt.sim.mjcf import ground_normal
from hexopt.sim.stand import reseat_tilt, reseated
from hexopt.sim.terrain import Bumps, Plane, Ramp, UnevenFloor, floor_for_run

MODELS = ["models/paper_hexapod.toml", "models/freenove_big_hexapod.toml"]
A = 2e-3  # VALIDATION.floor_unevenness_mm, m


@pytest.fixture(scope="module", params=MODELS, ids=["rod-linkage", "serial"])
def model(request):
    return load_model(request.param)


def _floor(seed, incl=0.1, yaw=0.3):
    return floor_for_run(None, draw(load_model(MODELS[0]), 3, VALIDATION), seed, incl, yaw)


def _points(n=2000, half=0.4, seed=5):
    return np.random.default_rng(seed).uniform(-half, half, (n, 2))


def test_the_bumps_stay_within_their_bounds_and_reach_near_them():
    floor = _floor(1)
    p = _points()
    b = floor.bump(p[:, 0], p[:, 1])
    assert np.all(np.abs(b) <= A)
    assert b.max() > 0.7 * A and b.min() < -0.7 * A
    assert np.all(np.abs(floor.bumps.heights) <= A)


def test_the_height_is_the_plane_plus_the_bumps():
    floor = _floor(2, incl=0.1, yaw=0.3)
    p = _points()
    n = ground_normal(0.1, 0.3)
    plane = -(n[0] * p[:, 0] + n[1] * p[:, 1]) / n[2]  # the plane through the origin, closed form
    np.testing.assert_allclose(floor.height(p[:, 0], p[:, 1]) - plane, floor.bump(p[:, 0], p[:, 1]),
                               atol=1e-15)


def test_the_normals_are_the_heights_own_slope():
    floor = _floor(3, incl=0.1, yaw=-1.2)
    p = _points(500)
    e = 1e-7
    gx = (floor.height(p[:, 0] + e, p[:, 1]) - floor.height(p[:, 0] - e, p[:, 1])) / (2 * e)
    gy = (floor.height(p[:, 0], p[:, 1] + e) - floor.height(p[:, 0], p[:, 1] - e)) / (2 * e)
    want = np.column_stack([-gx, -gy, np.ones(len(p))])
    want /= np.linalg.norm(want, axis=1)[:, None]
    got = floor.normals(np.column_stack([p, np.zeros(len(p))]))
    np.testing.assert_allclose(got, want, atol=1e-7)
    off_plane = np.degrees(np.arccos(got @ ground_normal(0.1, -1.2)))
    assert off_plane.max() > 2.0  # the bumps tilt the ground under a foot, not only the slope


def test_the_heights_under_the_feet_differ_between_feet_seeds_and_spots(model):
    tips = stance_feet(model)[:, :2]
    under = [_floor(s).bump(tips[:, 0], tips[:, 1]) for s in range(6)]
    for b in under:
        assert np.all(np.abs(b) <= A)
        assert np.ptp(b) > 0.3e-3  # each foot on its own height
    assert min(np.abs(a - b).max() for i, a in enumerate(under) for b in under[i + 1:]) > 0.1e-3
    floor = _floor(0)
    moved = floor.placed(floor.base, floor.yaw, (0.03, 0.0)).bump(tips[:, 0], tips[:, 1])
    assert np.abs(moved - under[0]).max() > 0.3e-3


def test_a_foot_moved_by_3_cm_stands_on_another_height():
    floor = _floor(4)
    p = _points(4000)
    d = floor.bump(p[:, 0] + 0.03, p[:, 1]) - floor.bump(p[:, 0], p[:, 1])
    assert np.sqrt(np.mean(d * d)) > 0.8e-3  # the cells are 3 cm: uncorrelated at that distance


def test_turning_or_shifting_the_robot_on_one_floor_is_the_same_floor():
    floor = _floor(5, yaw=0.4)
    p = _points(300)
    d = 0.7  # turned by d: the world point that was p is now Rz(-d) p
    turned = floor.placed(Plane(0.1, 0.4 + d), 0.4 + d)
    q = np.column_stack([np.cos(-d) * p[:, 0] - np.sin(-d) * p[:, 1],
                         np.sin(-d) * p[:, 0] + np.cos(-d) * p[:, 1]])
    np.testing.assert_allclose(turned.bump(q[:, 0], q[:, 1]), floor.bump(p[:, 0], p[:, 1]), atol=1e-15)
    s = np.array([0.02, -0.01])  # set down at floor point s: world p is floor point s + Rz(yaw) p
    shifted = floor.placed(floor.base, 0.4, s)
    back = np.array([[math.cos(0.4), math.sin(0.4)], [-math.sin(0.4), math.cos(0.4)]]) @ s  # Rz(-yaw) s
    np.testing.assert_allclose(shifted.bump(p[:, 0], p[:, 1]), floor.bump(p[:, 0] + back[0], p[:, 1] + back[1]),
                               atol=1e-15)


def test_the_height_field_data_is_the_floor_on_mujocos_grid():
    floor = _floor(7, 0.05, 0.2)
    small = floor.placed(Plane(0.05, 0.2, half_size_m=0.1), 0.2)
    asset, geom, data = small.mjcf("")
    xs, ys, _ = small.grid()
    n = len(xs)
    assert f'nrow="{n}" ncol="{n}"' in asset
    lo = float(geom.split('pos="')[1].split('"')[0].split()[2])
    span = float(asset.split('size="')[1].split('"')[0].split()[2])
    z = lo + span * data.reshape(n, n)  # row j at ys[j] (row 0 at -y), column i at xs[i]
    X, Y = np.meshgrid(xs, ys)
    np.testing.assert_allclose(z, small.height(X, Y), atol=1e-12)
    assert ys[0] < ys[-1] and xs[0] < xs[-1]


def test_the_standard_family_and_the_robot_as_drawn_keep_their_ground(model):
    ramp = Ramp.for_walk(0.1, 0.3, 0.0, 0.5)
    for build in (None, draw(model, 3), draw(model, 3, AS_BUILT)):
        assert floor_for_run(None, build, 1, 0.1, 0.3) is None
        assert floor_for_run(ramp, build, 1, 0.1, 0.3) is ramp
    assert calibration_floor(0, AS_BUILT) is None and calibration_floor(0, None) is None


def test_a_ramp_walk_gets_its_bumps_on_the_ramp_and_a_moving_ground_refuses_them():
    build = draw(load_model(MODELS[0]), 3, VALIDATION)
    ramp = Ramp.for_walk(0.1, 0.3, 0.5, 2.0)
    floor = floor_for_run(ramp, build, 1, 0.0, 0.3)
    assert isinstance(floor, UnevenFloor) and floor.base is ramp
    np.testing.assert_array_equal(floor.centre, ramp.centre)
    p = ramp.centre + _points(500, half=ramp.half_size_m)
    np.testing.assert_allclose(floor.height(p[:, 0], p[:, 1]) - ramp.height(p[:, 0], p[:, 1]),
                               floor.bump(p[:, 0], p[:, 1]), atol=1e-15)
    assert np.abs(floor.bump(p[:, 0], p[:, 1])).max() > 1e-3  # the field covers the walk's ground
    assert floor_for_run(floor, build, 2, 0.0, 0.3) is floor  # given: kept
    with pytest.raises(ValueError, match="moving ground"):
        floor_for_run(None, build, 1, 0.1, 0.3, ground_motion=object())


def test_one_seed_one_floor_another_seed_another():
    a, b, c = _floor(11), _floor(11), _floor(12)
    np.testing.assert_array_equal(a.bumps.heights, b.bumps.heights)
    assert not np.array_equal(a.bumps.heights, c.bumps.heights)
    np.testing.assert_array_equal(calibration_floor(3, VALIDATION).heights, calibration_floor(3, VALIDATION).heights)
    assert not np.array_equal(calibration_floor(3, VALIDATION).heights, calibration_floor(4, VALIDATION).heights)


def test_each_robot_its_own_floor_and_placements_under_one_run_seed():
    """A benchmark runs every robot with the same run seeds: each robot as built still stands on
    its own floor, and is calibrated on its own floor and placed by its own hand."""
    model = load_model(MODELS[0])
    one, other = draw(model, 3, VALIDATION), draw(model, 4, VALIDATION)
    a, b = floor_for_run(None, one, 11, 0.1, 0.3), floor_for_run(None, other, 11, 0.1, 0.3)
    assert not np.array_equal(a.bumps.heights, b.bumps.heights)
    assert not np.array_equal(calibration_floor(100, VALIDATION, 3).heights, calibration_floor(100, VALIDATION, 4).heights)
    turns = [[p.turn for p in draw_placements(100, VALIDATION, build_seed=bs)] for bs in (3, 4)]
    assert turns[0] != turns[1]
    assert [p.turn for p in draw_placements(100, VALIDATION, build_seed=3)] == turns[0]


def _angle_deg(R) -> float:
    return math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


@pytest.mark.parametrize("seed", [0, 1, 2, 9])
def test_the_hand_placements_stay_within_their_bounds(seed):
    placements = draw_placements(seed, VALIDATION)
    assert [(p.where, p.heading) for p in placements] == list(PLACEMENTS)
    for p in placements:
        assert abs(p.turn) <= math.radians(10.0)
        assert math.hypot(*p.spot) <= 0.030
        assert _angle_deg(p.reseat) <= 0.03 + 1e-9
        axis = tilt.unit(np.array([p.reseat[2, 1] - p.reseat[1, 2], p.reseat[0, 2] - p.reseat[2, 0],
                                   p.reseat[1, 0] - p.reseat[0, 1]]))
        assert abs(axis[2]) < 1e-9  # about a horizontal axis
    assert max(abs(p.turn) for p in placements) > math.radians(0.5)
    assert max(math.hypot(*p.spot) for p in placements) > 0.003


def test_the_hand_placements_fill_their_ranges():
    many = [p for s in range(200) for p in draw_placements(s, VALIDATION)]
    turns = np.degrees([p.turn for p in many])
    radii = np.array([math.hypot(*p.spot) for p in many])
    assert turns.min() < -9.0 and turns.max() > 9.0
    assert radii.max() > 0.029
    assert abs(np.mean(radii < 0.015) - 0.25) < 0.06  # uniform in the disc: a quarter within half the radius


def test_the_standard_family_is_placed_by_the_book():
    for spec in (AS_BUILT, None):
        for p, (where, heading) in zip(draw_placements(0, spec), PLACEMENTS):
            assert (p.where, p.heading, p.turn, p.spot) == (where, heading, 0.0, (0.0, 0.0))
            np.testing.assert_array_equal(p.reseat, np.eye(3))


def test_the_plate_reseats_on_top_of_its_own_tilt(model):
    build = draw(model, 3, VALIDATION)
    placements = [p for p in draw_placements(4, VALIDATION) if p.where == "stand"]
    plates = [reseated(build, p.reseat).plate_tilt for p in placements]
    for p, plate in zip(placements, plates):
        np.testing.assert_allclose(plate, p.reseat @ build.plate_tilt, atol=1e-15)
    between = _angle_deg(plates[0].T @ plates[1])
    assert 0 < between <= 2 * 0.03 + 1e-9
    again = reseated(build, placements[0].reseat)
    assert again.truth(model) == build.truth(model)  # the level reference is the body frame's
    np.testing.assert_array_equal(again.servo_offset, build.servo_offset)
    np.testing.assert_array_equal(reseat_tilt(np.random.default_rng(0), 0.0), np.eye(3))


def test_bumps_blend_their_nodes():
    heights = np.zeros((5, 5))
    heights[2, 2] = 1e-3
    b = Bumps(heights, 0.03)
    assert b.at(0.0, 0.0) == pytest.approx(1e-3)
    assert b.at(0.015, 0.0) == pytest.approx(0.5e-3)  # smooth step at half way: 1/2
    assert b.at(0.03, 0.0) == 0.0
    _, gx, gy = b.at(0.0, 0.0, gradient=True)
    assert gx == 0.0 and gy == 0.0  # flat on a node: no kink


def test_a_walks_plane_is_the_plane_geom_unless_the_floor_is_uneven(model):
    plane = Plane.for_walk(0.1, 0.3, 0.5, 3.0)
    assert plane.half_size_m == 2.0
    np.testing.assert_allclose(plane.centre, 1.5 * np.array([math.cos(0.5), math.sin(0.5)]))
    assert floor_for_run(plane, draw(model, 3), 1, 0.1, 0.3) is None
    assert floor_for_run(plane, None, 1, 0.1, 0.3) is None
    floor = floor_for_run(plane, draw(model, 3, VALIDATION), 1, 0.1, 0.3)
    assert floor.base is plane
    far = plane.centre + 0.9 * plane.half_size_m * np.array([math.cos(0.5), math.sin(0.5)])
    assert abs(floor.bump(*far)) > 0  # the bumps cover the walk's far end
    assert np.abs(floor.bump(far[0] + np.linspace(0, 0.3, 20), far[1])).max() > 0.3e-3
