"""The ground estimate with the feet's sag under load (the calibration file's ``[load]``):
the file's keys, the loaded plane against the unloaded one, and the twin as built.

The fast tests of the same code are in tests/unit/levelling/test_ground_sag.py."""

import math

import numpy as np
import pytest

from hexopt.levelling.ground import estimate_ground


def test_a_calibrated_one_shot_run_reports_the_ground_where_it_started(model):
    """On the calibrated as-built twin (build seed 0, 5 deg at yaw -21.8 deg) the summary's ground
    estimate is the one from the run's first still measurement at the pose it stood in then (the
    stance), with the calibration's [load] and the weight along gravity, and within 0.3 deg of
    the twin's slope; the stability margin stays the levelled pose's. Over the population the
    start's estimate is the better one (docs/benchmarks.md, "The ground estimate")."""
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
    seen = []
    original = figures_mod.standing_figures

    def spy(model_, knees, hips, up, stance=None, sag=None):
        out = original(model_, knees, hips, up, stance, sag=sag)
        seen.append(dict(knees=np.array(knees), hips=np.array(hips), up=np.array(up), sag=sag, out=out))
        return out

    figures_mod.standing_figures = spy
    try:
        s = run_on_twin(model, inclination=math.radians(5.0), yaw=math.radians(-21.8), build_seed=0,
                        calibration=cal).summary
    finally:
        figures_mod.standing_figures = original
    end, start = seen
    assert start["sag"] == cal.sag() == end["sag"]
    stance_knees, _ = model.stance()  # its pulses read through the calibration's knee tables
    assert np.abs(start["knees"] - stance_knees).max() < math.radians(2.5)
    assert np.abs(end["knees"] - start["knees"]).max() > math.radians(2.5)  # the levelling moved them
    assert (s.ground_inclination_deg, s.ground_yaw_deg) == start["out"][:2]
    assert s.stability_margin_mm == end["out"][2]
    assert abs(s.ground_inclination_deg - 5.0) <= 0.3
    assert abs(s.ground_yaw_deg + 21.8) <= 3.0
