"""Where a 3-DOF robot's feet go on the ground it stands on (hexopt.levelling.serial_placement),
checked by other code: the feet lie on the plane of the feet now and keep the placement's shape
(every pairwise distance), the joints found put each foot there by the forward kinematics and lie
inside their limits, and the verdict of ``levels`` agrees with IPOPT on the full levelling NLP
with the feet fixed (the stance does not level 33.5 deg at yaw 0, the placement does)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"
SLOPE, YAW = math.radians(33.5), 0.0


@pytest.fixture(scope="module")
def model():
    from hexopt.robot.model import load_model

    return load_model(FREENOVE)


@pytest.fixture(scope="module")
def case(model):
    """(stance joints, up on the slope, the NLP's placement there, frame L)."""
    from hexopt.levelling.serial_path import feet_of
    from hexopt.levelling.serial_reposition import solve_stance
    from hexopt.robot import tilt

    q0 = np.array([leg.stance for leg in model.legs])
    up = tilt.up_on_slope(SLOPE, YAW, tilt.fit_plane(feet_of(model, q0))[0])
    st = solve_stance(model, SLOPE, YAW)
    assert st.levelled
    return q0, up, st.feet


def test_the_feet_on_the_ground_keep_their_shape_and_are_reached(model, case):
    from hexopt.levelling.serial_placement import on_ground
    from hexopt.levelling.serial_path import feet_of
    from hexopt.robot import serial_leg as sl

    q0, up, level_feet = case
    p = on_ground(model, level_feet, up, q0)
    assert p.joints is not None and p.margin > 0.1  # within reach of the tilted body, with room
    now = feet_of(model, q0)
    n = np.cross(now[1] - now[0], now[2] - now[0])
    n /= np.linalg.norm(n)
    assert np.allclose((p.feet - now[0]) @ n, 0.0, atol=1e-9)  # on the plane of the feet now
    d = lambda f: np.linalg.norm(f[:, None] - f[None], axis=2)  # noqa: E731
    assert np.allclose(d(p.feet), d(level_feet), atol=1e-9)  # the placement's shape, moved rigidly
    for leg, q, f in zip(model.legs, p.joints, p.feet):
        assert np.allclose(sl.foot_position(leg, q), f, atol=1e-9)
        for joint, a in zip(leg.joint_names, q):
            lo, hi = leg.limits(joint)
            assert lo <= a <= hi
    assert 0.015 < np.linalg.norm(p.shift) < 0.04  # without the shift an uphill foot is out of reach


def test_levels_agrees_with_ipopt_on_the_feet_fixed_nlp(model, case):
    from hexopt.levelling.serial_nlp import solve_serial
    from hexopt.levelling.serial_placement import levels, on_ground

    q0, up, level_feet = case
    p = on_ground(model, level_feet, up, q0)
    for joints, expect in ((q0, False), (p.joints, True)):
        verdict, why = levels(model, joints, up)
        assert verdict is expect, why
        assert solve_serial(model, joints, up, method="ipopt").reachable is expect


def test_reach_margin_is_negative_out_of_reach(model):
    from hexopt.levelling.serial_placement import reach_margin
    from hexopt.levelling.serial_path import feet_of

    feet = feet_of(model, np.array([leg.stance for leg in model.legs]))
    assert reach_margin(model, feet)[0] > 0
    far = feet.copy()
    far[0] *= 3.0
    m, joints = reach_margin(model, far)
    assert m < 0 and joints is None
