"""The ground estimate with the feet's sag under load (the calibration file's ``[load]``):
the file's keys, the loaded plane against the unloaded one, and the twin as built.

The fast tests of the same code are in tests/unit/levelling/test_ground_sag.py."""

import math

import numpy as np
import pytest

from hexopt.levelling.ground import estimate_ground


def test_the_sag_takes_out_most_of_the_as_built_robots_ground_error(model):
    """On the calibrated as-built twin (build seed 0) the rigid-leg estimate reads the slope
    0.35-0.85 deg too shallow (the loaded knees sag); with the calibration's [load] it is
    within 0.3 deg."""
    pytest.importorskip("mujoco")
    import hexopt.levelling.stability as figures_mod  # the session's closing figures, looked up when made
    from hexopt.calibration.estimate import METHOD, estimate
    from hexopt.calibration.result import calibration_from
    from hexopt.sim.calibrate import calibrate_on_twin
    from hexopt.sim.level_run import run_on_twin

    run = calibrate_on_twin(model, seed=100, build_seed=0)
    cal = calibration_from(model, estimate(model, run.recording.measurements),
                           temperature_c=run.recording.temperature_c, method=METHOD)
    assert cal.sag() is not None and cal.knee_compliance > 0
    seen = {}
    original = figures_mod.standing_figures

    def spy(model_, knees, hips, up, stance=None, sag=None):
        seen.update(knees=np.array(knees), hips=np.array(hips), up=np.array(up), sag=sag)
        return original(model_, knees, hips, up, stance, sag=sag)

    figures_mod.standing_figures = spy
    try:
        s = run_on_twin(model, inclination=math.radians(5.0), yaw=math.radians(-21.8), build_seed=0,
                        calibration=cal).summary
    finally:
        figures_mod.standing_figures = original
    assert seen["sag"] == cal.sag()
    rigid = estimate_ground(model, seen["knees"], seen["hips"], seen["up"])
    assert abs(s.ground_inclination_deg - 5.0) <= 0.3
    assert abs(s.ground_inclination_deg - 5.0) < abs(rigid.inclination_deg - 5.0)
