"""The tilt sensitivity's prior from the accelerometer's magnitude at rest, against MPU-6050s drawn
within their datasheet (the twin's model of the sensor: each axis's zero-g offset, sensitivity
and cross-axis error, the mounting): each IMU's true tilt gain — the derivative of the paper's
roll and pitch of what it reads against the body's true tilt — is about 1 − |a| / 1 g at rest on
the diagonal, to the horizontal axes' own sensitivity (the prior's 1σ), where without the
magnitude it spreads twice the sensitivities' 2.4 % the prior allowed."""

from __future__ import annotations

import numpy as np
import pytest

import hexopt
from conftest import ROOT
from hexopt.calibration.estimate import (PRIOR_SIGMA, TILT_GAIN_PRIOR_SIGMA, _measured_priors, layout, prior,
                                         tilt_gain_prior)
from hexopt.robot import tilt
from hexopt.sim.as_built import draw

G = 9.80665


def _tilt_gain(model, build, temperature_c=25.0, h=1e-3):
    """The 2×2 gain of the paper's (roll, pitch) read by ``build``'s IMU against a perfect one's,
    minus I (the fit's E), by central differences about level."""
    R = model.imu_rotation
    built, perfect = [], []
    for ax in range(2):
        d = np.zeros(2)
        d[ax] = h
        ups = [np.array([s * d[1], -s * d[0], 1.0]) for s in (1, -1)]
        ups = [u / np.linalg.norm(u) for u in ups]
        read = [np.array(tilt.paper_roll_pitch(build.accel_reading(model, u, temperature_c))) for u in ups]
        true = [np.array(tilt.paper_roll_pitch(R.T @ u)) for u in ups]
        built.append((read[0] - read[1]) / (2 * h))
        perfect.append((true[0] - true[1]) / (2 * h))
    return np.array(built).T @ np.linalg.inv(np.array(perfect).T) - np.eye(2)


@pytest.mark.parametrize("name", ["paper_hexapod", "freenove_big_hexapod"])
def test_the_magnitude_at_rest_gives_the_tilt_gain(name):
    model = hexopt.load_model(ROOT / "models" / f"{name}.toml")
    diag, resid = [], []
    for seed in range(60):
        build = draw(model, seed)
        E = _tilt_gain(model, build)
        m = float(np.linalg.norm(build.accel_reading(model, np.array([0.0, 0.0, 1.0]), 25.0))) / G
        gain = tilt_gain_prior([(m, 1e-4, None), (m, 1e-4, None)])
        diag += [E[0, 0], E[1, 1]]
        resid += [E[0, 0] - gain, E[1, 1] - gain]
    diag, resid = np.array(diag), np.array(resid)
    assert np.std(diag) > 1.5 * PRIOR_SIGMA[layout(model).IMU_SCALE.start]  # the datasheet's 2.4 %: too narrow
    assert 0.5 * TILT_GAIN_PRIOR_SIGMA < np.sqrt(np.mean(resid ** 2)) < 1.3 * TILT_GAIN_PRIOR_SIGMA


def test_the_fit_centres_the_diagonal_there_and_keeps_the_rest(model):
    mean, sigma = prior(model)
    windows = [(0.96, 1e-4, (0.0, 0.0, 1.0)), (0.962, 1e-4, (0.0, 0.0, 1.0))]
    m2, s2 = _measured_priors(model, mean.copy(), sigma.copy(), windows, None)
    at = layout(model).IMU_SCALE.start
    assert m2[at] == m2[at + 3] == pytest.approx(0.039) and s2[at] == s2[at + 3] == TILT_GAIN_PRIOR_SIGMA
    assert m2[at + 1] == mean[at + 1] and s2[at + 1] == sigma[at + 1]  # the cross terms as they were
    others = np.ones(mean.size, bool)
    others[[at, at + 3]] = False
    assert np.array_equal(m2[others], mean[others]) and np.array_equal(s2[others], sigma[others])
    assert tilt_gain_prior(windows[:1]) is None and tilt_gain_prior(None) is None
