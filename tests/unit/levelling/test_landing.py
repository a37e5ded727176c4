"""Where a correction lands: the stop points' scatter (hexopt.levelling.landing) against
independent answers — uniform draws of the stop points through the full (nonlinear) six-foot
model, and the feet's least-squares plane from NumPy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexopt.calibration.estimate import nominal_sag
from hexopt.levelling import landing
from hexopt.levelling.response import tilt_vector
from hexopt.levelling.sag_aim import predicted_up
from hexopt.robot import kinematics as kin
from hexopt.robot.tilt import Z


def _sigmas(model):
    return np.array([landing.stop_sigma(leg.servo("knee").deadband_us, leg.servo("knee").us_per_rad)
                     for leg in model.legs])


@pytest.mark.parametrize("band_us, us_per_rad", [(5.0, 573.0), (8.0, -600.0), (2.0, 1000.0)])
def test_stop_sigma_is_a_uniform_draw_over_the_band(band_us, us_per_rad):
    rng = np.random.default_rng(1)
    stops_us = rng.uniform(-0.5 * band_us, 0.5 * band_us, 200_000)
    assert landing.stop_sigma(band_us, us_per_rad) == pytest.approx(np.std(stops_us / abs(us_per_rad)), rel=0.01)


def test_tilt_sensitivity_of_rigid_legs_is_the_feet_planes_slope(model):
    """Standing level, a knee's turn tilts the body as the least-squares plane z = a x + b y + c
    through the six feet (body frame) tilts: the tilt vector (−a, −b)."""
    knees, hips = model.stance()
    J = landing.tilt_sensitivity(model, knees, hips, Z)
    for i in range(6):
        k1 = knees.copy()
        k1[i] += landing.STEP_RAD
        tips = kin.feet(model, k1, hips)
        (a, b, _), *_ = np.linalg.lstsq(np.column_stack([tips[:, 0], tips[:, 1], np.ones(6)]), tips[:, 2], rcond=None)
        assert J[:, i] == pytest.approx(np.array([-a, -b]) / landing.STEP_RAD, rel=0.02, abs=1e-4)
    # a left knee and its mirrored right one roll the body opposite ways
    assert np.sign(J[1, 1]) == -np.sign(J[1, 4]) and abs(J[1, 1]) > 0.01


@pytest.mark.parametrize("loaded", [False, True])
def test_landing_scatter_is_the_spread_of_drawn_stop_points(model, loaded):
    """Every knee stopping at a uniform draw inside its dead band: the body's tilt (the six-foot
    model itself, not its linearisation) spreads per axis as landing_scatter says."""
    sag = nominal_sag(model) if loaded else None
    knees, hips = model.stance()
    sigma = _sigmas(model)
    half = sigma * math.sqrt(3.0)  # a uniform draw of standard deviation sigma
    rng = np.random.default_rng(7)
    t0 = tilt_vector(Z)
    tilts = np.array([tilt_vector(predicted_up(model, knees, hips, knees + rng.uniform(-half, half), hips, Z, sag)) - t0
                      for _ in range(3000)])
    J = landing.tilt_sensitivity(model, knees, hips, Z, sag)
    expected = landing.landing_scatter(J, sigma)
    assert np.sqrt(np.mean(np.var(tilts, axis=0))) == pytest.approx(expected, rel=0.05)
    assert math.radians(0.02) < expected < math.radians(0.05)  # the paper's robot, 5 us bands


def test_landing_scatter_grows_with_the_bands_and_is_zero_without():
    J = np.array([[0.1, -0.2, 0.05], [0.3, 0.0, -0.1]])
    s = np.array([1e-3, 2e-3, 3e-3])
    assert landing.landing_scatter(J, 2 * s) == pytest.approx(2 * landing.landing_scatter(J, s))
    assert landing.landing_scatter(J, np.zeros(3)) == 0.0
    per_knee = [landing.landing_scatter(J[:, [i]], s[[i]]) for i in range(3)]
    assert landing.landing_scatter(J, s) == pytest.approx(math.sqrt(sum(p * p for p in per_knee)))


def test_the_feet_plane_sensitivity_of_rod_linkage_legs_is_the_rigid_prediction(model):
    """Two code paths for one quantity: the least-squares plane of the feet (any leg kind) and
    the rigid six-foot prediction of the rod-linkage legs."""
    knees, hips = model.stance()
    J_feet = landing.feet_sensitivity(lambda k: kin.feet(model, k, hips), knees)
    np.testing.assert_allclose(J_feet, landing.tilt_sensitivity(model, knees, hips, Z), rtol=0.02, atol=1e-4)


def test_a_3dof_robots_landing_scatter_is_the_spread_of_its_18_drawn_stop_points():
    from hexopt.levelling.serial_path import feet_of
    from hexopt.robot import serial_leg as sl
    from hexopt.robot.model import load_model
    from hexopt.robot.tilt import fit_plane

    model = load_model("models/freenove_big_hexapod.toml")
    q = sl.stance_joints(model)
    sigma = np.array([[landing.stop_sigma(leg.servo(j).deadband_us, leg.servo(j).us_per_rad) for j in model.joint_names]
                      for leg in model.legs])
    rng = np.random.default_rng(3)
    t0 = tilt_vector(fit_plane(feet_of(model, q))[0])
    half = sigma * math.sqrt(3.0)
    tilts = np.array([tilt_vector(fit_plane(feet_of(model, q + rng.uniform(-half, half)))[0]) - t0 for _ in range(3000)])
    expected = landing.landing_scatter(landing.feet_sensitivity(lambda x: feet_of(model, x), q), sigma.ravel())
    assert np.sqrt(np.mean(np.var(tilts, axis=0))) == pytest.approx(expected, rel=0.05)
