"""The level reference's temperature coefficient on the twin: a calibration started straight
after power-on with a 10 min warm step (``hexopt calibrate --warm-step 10``) sees its stand's
reversal 2.6 °C apart and finds the coefficient of build 0 within 3σ of the truth (the twin's
zero-g drift, :attr:`hexopt.sim.as_built.AsBuilt.accel_tempco`, as the level reference's slope
with the die temperature), its σ from the data a fifth of the datasheet's prior (the file's,
which carries a person's turns and the plate's seats, between the two); the unit tests of the fit
are in tests/unit/calibration/test_level_tempco.py."""

from __future__ import annotations

import numpy as np
import pytest

from hexopt.calibration.estimate import TEMPCO_PRIOR_SIGMA, check_fit, estimate, method_of
from hexopt.calibration.result import calibration_from

pytestmark = pytest.mark.slow


def test_the_warm_step_finds_the_coefficient(model):
    from hexopt.sim.calibrate import calibrate_on_twin, level_tempco_deg_per_c
    from hexopt.sim.level_run import twin_build

    run = calibrate_on_twin(model, seed=100, build_seed=0, warm_step_s=600.0, powered_for_s=0.0)
    stand = [m.temperature_c for m in run.recording.measurements if m.on_stand]
    assert len(stand) == 4 and stand[2] - stand[0] > 2.0, stand  # the second reversal, warmer
    est = estimate(model, run.recording.measurements)
    check_fit(model, est)
    cal = calibration_from(model, est, temperature_c=run.recording.temperature_c, method=method_of(model))
    truth = np.radians(level_tempco_deg_per_c(model, twin_build(model, 0, False, "standard"), cal.temperature_c))
    assert truth == pytest.approx(np.radians(run.truth["imu_level_tempco_deg_per_C"]), abs=1e-12)
    # the twin's turns are exact and its plate seats alike: the data's own σ covers the error
    c, sigma = np.array(cal.imu_level_tempco), est.fit_sigma[est.tempco_index:est.tempco_index + 2]
    assert np.all(sigma < TEMPCO_PRIOR_SIGMA / 4), np.degrees(sigma)
    assert np.all(np.abs(c - truth) < 3 * sigma), (np.degrees(c), np.degrees(truth), np.degrees(sigma))
    # the file's carries a person's turns and seats at both reversals (hexopt.calibration.handling)
    stated = np.array(cal.imu_level_tempco_sigma)
    assert np.all(stated > sigma) and np.all(stated < TEMPCO_PRIOR_SIGMA), np.degrees(stated)
