"""The validation family's floor, hand and plate on the twin: a validation robot settles with each
foot on the floor's bump under it (the tip's height over the plane, from MuJoCo's contacts,
against the floor's own closed form), the standard family's twin is the plane's as before (a
short run's pose and its MJCF text as recorded before the floor existed), and the calibration's placements use
their hand turn, spot and plate re-seat."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from hexopt.robot.model import load_model
from hexopt.sim import Twin
from hexopt.sim.as_built import VALIDATION, draw
from hexopt.sim.calibrate import FLOOR_INCLINATION, calibration_floor, draw_placements, placement_twin, stance_feet
from hexopt.sim.mjcf import ground_normal
from hexopt.sim.stand import Stand
from hexopt.sim.terrain import UnevenFloor

MODELS = ["models/paper_hexapod.toml", "models/freenove_big_hexapod.toml"]

#: The body's qpos[:7] after settle(0.3) of Twin(model, inclination=0.1, yaw=0.3, seed=1,
#: build=draw(model, 3)), recorded at the commit before the uneven floor (2da3e6a).
STANDARD_POSE = {
    "paper_hexapod": [-0.010674950557380339, 0.0036029548242136247, 0.0871670352406735, 0.9982142163790458,
                -0.018221032032723596, -0.056884405730662425, -0.0007325265184178442],
    "freenove_big_hexapod": [-0.008790442124944403, 0.0025544001521278998, 0.07948634110765214, 0.9987267650234353,
                -0.014339285374983513, -0.048365529965190855, -9.608300551124677e-05],
}


#: sha256 of the same twin's MJCF text, recorded there too.
STANDARD_MJCF_SHA256 = {
    "paper_hexapod": "1ebfe53669acd0b47d4d3f61996039758144d98e7a34b31fdba7b865d3a8aa79",
    "freenove_big_hexapod": "b124be9b28638d7a49611e5c1a0172156ea1dfda193d91c250747258d899b6ac",
}


@pytest.fixture(scope="module", params=MODELS, ids=["rod-linkage", "serial"])
def model(request):
    return load_model(request.param)


def _heights_over_plane(twin, incl, yaw, floor):
    """(each tip's height over the plane less the foot's radius, the floor's bump under it
    along the plane's normal), m."""
    n = ground_normal(incl, yaw)
    P = twin.foot_positions_world()
    return P @ n - twin.config.foot_radius_m, floor.bump(P[:, 0], P[:, 1]) * n[2]


def test_a_validation_robot_stands_on_the_bumps(model):
    with Twin(model, inclination=0.1, yaw=0.3, seed=1, build=draw(model, 3, VALIDATION)) as twin:
        assert isinstance(twin.terrain, UnevenFloor) and "<hfield" in twin.xml
        twin.settle(1.0)
        h, bump = _heights_over_plane(twin, 0.1, 0.3, twin.terrain)
        assert np.ptp(bump) > 1.0e-3  # on the plane, some foot would be > 0.5 mm off its bump
        np.testing.assert_allclose(h, bump, atol=0.3e-3)
        np.testing.assert_allclose(twin.ground_normal(), ground_normal(0.1, 0.3), atol=1e-15)
        P = twin.foot_positions_world()
        under = twin.ground_normals_at(P)
        np.testing.assert_allclose(under, twin.terrain.normals(P), atol=1e-15)
        assert np.degrees(np.arccos(under @ ground_normal(0.1, 0.3))).max() > 0.5
        assert not twin.body_touches_ground()


def test_another_run_seed_another_floor(model):
    build = draw(model, 3, VALIDATION)
    with Twin(model, inclination=0.1, yaw=0.3, seed=1, build=build) as a, \
            Twin(model, inclination=0.1, yaw=0.3, seed=2, build=build) as b:
        assert not np.array_equal(a.terrain.bumps.heights, b.terrain.bumps.heights)
        assert not np.array_equal(a.mj_model.hfield_data, b.mj_model.hfield_data)


def test_the_standard_family_stands_on_the_plane_as_before(model):
    with Twin(model, inclination=0.1, yaw=0.3, seed=1, build=draw(model, 3)) as twin:
        assert twin.terrain is None and "hfield" not in twin.xml
        assert hashlib.sha256(twin.xml.encode()).hexdigest() == STANDARD_MJCF_SHA256[model.name]
        twin.settle(0.3)
        np.testing.assert_allclose(twin.mj_data.qpos[:7], STANDARD_POSE[model.name], rtol=0, atol=1e-9)


def _angle_deg(R) -> float:
    return math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def test_the_calibration_places_the_robot_by_its_hand_draws(model):
    build = draw(model, 3, VALIDATION)
    placements = draw_placements(2, VALIDATION)
    bumps = calibration_floor(2, VALIDATION)
    stand = Stand.for_feet(model, stance_feet(model))
    floor_yaw = 0.4
    plates = []
    for k, p in enumerate(placements):
        with placement_twin(model, build, p, floor_yaw, 2 + 1000 * k, stand, bumps) as twin:
            assert twin.yaw == pytest.approx(floor_yaw + p.heading + p.turn, abs=1e-15)
            assert abs(twin.yaw - floor_yaw - p.heading) > 1e-4  # off its nominal heading
            assert twin.terrain.bumps is bumps and twin.terrain.spot == p.spot  # one floor, shifted
            assert twin.inclination == FLOOR_INCLINATION
            if p.where == "stand":
                assert twin.stand is stand
                plates.append(twin.build.plate_tilt)
                np.testing.assert_array_equal(twin.build.servo_offset, build.servo_offset)
            else:
                assert twin.build is build and twin.stand is None
    assert len(plates) == 2
    between = _angle_deg(plates[0].T @ plates[1])
    assert 0.0 < between <= 2 * VALIDATION.plate_reseat_deg + 1e-9
    assert max(_angle_deg(P.T @ build.plate_tilt) for P in plates) > 0.002


def test_a_calibration_floor_placement_stands_on_the_shifted_bumps(model):
    build = draw(model, 3, VALIDATION)
    p = max((q for q in draw_placements(5, VALIDATION) if q.where == "floor"), key=lambda q: math.hypot(*q.spot))
    assert math.hypot(*p.spot) > 0.01
    bumps = calibration_floor(5, VALIDATION)
    with placement_twin(model, build, p, -1.0, 5, None, bumps) as twin:
        twin.settle(1.0)
        h, bump = _heights_over_plane(twin, FLOOR_INCLINATION, twin.yaw, twin.terrain)
        assert np.ptp(bump) > 0.5e-3
        np.testing.assert_allclose(h, bump, atol=0.3e-3)
        unshifted = twin.terrain.placed(twin.terrain.base, twin.yaw)
        P = twin.foot_positions_world()
        assert np.abs(unshifted.bump(P[:, 0], P[:, 1]) - twin.terrain.bump(P[:, 0], P[:, 1])).max() > 0.3e-3


def test_mujocos_height_field_is_the_floor(model):
    """Rays straight down beside the robot hit MuJoCo's height field at the floor's closed-form
    height, within its triangles' error (grid points: float32 data only)."""
    mujoco = pytest.importorskip("mujoco")
    from hexopt.sim.terrain import GRID_M

    with Twin(model, inclination=0.1, yaw=0.3, seed=4, build=draw(model, 3, VALIDATION)) as twin:
        m, d, floor = twin.mj_model, twin.mj_data, twin.terrain
        ground = m.geom("ground").id
        rng = np.random.default_rng(0)
        xy = np.column_stack([rng.uniform(-0.6, 0.6, 40), rng.choice([-1, 1], 40) * rng.uniform(0.35, 0.6, 40)])
        nodes = np.round(xy / GRID_M) * GRID_M  # on the grid's points the triangles meet the field
        for points, tol in ((nodes, 2e-7), (xy, 0.1e-3)):
            for x, y in points:
                hit = np.zeros(1, np.int32)
                dist = mujoco.mj_ray(m, d, np.array([x, y, 1.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, hit)
                assert hit[0] == ground, (x, y)
                assert 1.0 - dist == pytest.approx(float(floor.height(x, y)), abs=tol), (x, y)
        assert np.abs(floor.bump(xy[:, 0], xy[:, 1])).max() > 1e-3  # the rays see bumps, not the plane
