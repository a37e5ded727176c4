"""A builder's geometry calibrates on the twin: the 56 mm thigh (models/paper_hexapod_long_thigh.toml),
whose knees hold 74 % of their stall torque at the stance, fits under the residual gate with
its level reference within the 2σ its fit states.

Its plan's fully extended level pose, as planned for the reference linkage, had four knees at
stall and sagged 10–15° on this build (rms 5.9σ, refused); the plan now keeps that pose where
the knees' lever does not grow as they give way (hexopt.calibration.knee_load), which is what
this test would catch going back. The fast tests of the rule are in
tests/unit/calibration/test_knee_load.py."""

from __future__ import annotations

import math

import numpy as np

import hexopt
from conftest import ROOT
from hexopt.calibration import observation as ob
from hexopt.calibration import plan as pl
from hexopt.calibration.estimate import RESIDUAL_GATE, check_fit, estimate
from hexopt.sim.calibrate import calibrate_on_twin

LONG_THIGH = ROOT / "models" / "paper_hexapod_long_thigh.toml"
#: The build whose extended pose collapsed (the worst of builds 0-5 and 21 before the rule).
BUILD_SEED = 5


def test_the_long_thigh_calibrates_within_the_gate_and_its_stated_sigma():
    model = hexopt.load_model(LONG_THIGH)
    assert min(p.height_fraction for p in pl.plan(model)) > 0.1  # the rule moved the extended pose
    run = calibrate_on_twin(model, seed=0, build_seed=BUILD_SEED)
    est = estimate(model, run.recording.measurements)
    check_fit(model, est)
    assert est.rms_residual < 0.75 * RESIDUAL_GATE, est.rms_residual
    level = np.degrees(est.theta[ob.LEVEL])
    sigma = np.degrees(est.fit_sigma[ob.LEVEL])
    truth = np.array(run.truth["imu_level_offset_deg"])
    assert np.all(np.abs(level - truth) <= 2 * sigma), (level - truth, sigma)
    assert np.all(sigma < 0.05), sigma  # the level reference stays as well observed as the reference robot's
    assert math.isfinite(est.theta[ob.COMPLIANCE]) and est.theta[ob.COMPLIANCE] > 0
