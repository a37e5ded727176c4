"""``hexopt twin-bench --scenario calibration``'s arithmetic on made-up reports: each error is
the estimate less the truth, "within" is |error| <= 2 sigma, a refused robot is counted (never
dropped) and the common mode of the gains is taken out where the table says so."""

from __future__ import annotations

import math

import pytest

from hexopt.bench import calibration_bench as cb

LEGS = ("LF", "LM", "LR", "RF", "RM", "RR")


def _report(level_est, level_true, gains_err, sigma_gain=0.02, offset_err=0.0, tempco=None):
    est = {"imu_level_offset_deg": list(level_est),
           "knee_gain": {n: 1.0 + e for n, e in zip(LEGS, gains_err)},
           "knee_offset_deg": {n: offset_err for n in LEGS}}
    sig = {"imu_level_offset_deg": [0.03, 0.03], "knee_gain": {n: sigma_gain for n in LEGS},
           "knee_offset_deg": {n: 1.0 for n in LEGS}}
    truth = {"imu_level_offset_deg": list(level_true), "knee_gain": {n: 1.0 for n in LEGS},
             "knee_offset_deg": {n: 0.0 for n in LEGS}}
    if tempco is not None:  # (estimate, sigma, truth), each [roll, pitch] deg/C
        est["imu_level_tempco_deg_per_C"], sig["imu_level_tempco_deg_per_C"] = list(tempco[0]), list(tempco[1])
        truth["imu_level_tempco_deg_per_C"] = list(tempco[2])
    return {"estimate": est, "uncertainty": sig, "truth": truth}


def test_errors_are_estimate_less_truth_and_judged_against_two_sigma():
    row = cb.compare(_report([1.05, -0.50], [1.00, -0.555], [0.01] * 6))
    assert row["level_error_deg"] == pytest.approx([0.05, 0.055])
    assert row["level_error_norm_deg"] == pytest.approx(math.hypot(0.05, 0.055))
    assert row["level_within"]  # 0.055 <= 2 x 0.03
    assert not cb.compare(_report([1.07, 0.0], [1.0, 0.0], [0.0] * 6))["level_within"]
    assert row["joints"]["knee"]["gain_error"]["RR"] == pytest.approx(0.01)


def test_summary_counts_refusals_and_separates_the_common_gain():
    common = cb.compare(_report([0.0, 0.0], [0.0, 0.0], [0.03] * 6,           # all six 3 % high
                                tempco=([0.010, -0.002], [0.004, 0.004], [0.001, -0.003])))
    spread = cb.compare(_report([0.0, 0.0], [0.01, 0.0], [0.03, -0.03] * 3, sigma_gain=0.01))  # +-3 %, no common part
    rows = [{"build_seed": 1, "build_family": "standard", "refused": False, "rms_residual_sigma": 0.9,
             "sim_time_s": 60.0, **common},
            {"build_seed": 2, "build_family": "standard", "refused": False, "rms_residual_sigma": 1.6,
             "sim_time_s": 62.0, **spread},
            {"build_seed": 3, "build_family": "standard", "refused": True, "rms_residual_sigma": 3.0,
             "sim_time_s": 61.0, "message": "error: build seed 3: ..."}]
    s = cb.summarise(rows)["standard"]
    assert (s["robots"], s["refused"], s["refused_seeds"]) == (3, 1, [3])
    assert s["level_within_share"] == 1.0 and s["level_within_share_all"] == pytest.approx(2 / 3)
    k = s["joints"]["knee"]
    assert k["gain_rms_error_median"] == pytest.approx(0.03)
    assert k["gain_rms_error_less_common_median"] == pytest.approx(0.015)  # medians of 0 and 3 %
    assert k["gain_within_share"] == pytest.approx(0.5)  # 3 % is 1.5 sigma of 2 %, but 3 sigma of 1 %
    assert s["rms_residual_sigma_max"] == 3.0
    assert s["warned"] == 1  # build 2's 1.6 sigma, written with the warning; the refused one is not counted
    table = cb.format_table("m", {"standard": s})
    assert "refused: build seeds 3" in table and "standard" in table
    assert "1 fit(s) written with the warning (residual above 1.5 sigma)" in table
    # the coefficient: roll 0.009 off against 2 x 0.004 (not covered), pitch 0.001 (covered)
    assert common["tempco_error_deg_per_C"] == pytest.approx([0.009, 0.001])
    assert s["tempco_within_share"] == pytest.approx(0.5)
    assert s["tempco_error_deg_per_C_median"] == pytest.approx(0.005)
    assert "temperature coefficient within 2 sigma: 50% of axes" in table


def test_the_observed_part_leaves_out_what_the_posterior_does_not_see():
    """A posterior that pins every reported parameter to a tenth of its prior σ but the knees'
    common gain (left at its prior): of a 3 % common gain error plus ±1 % alternating, the
    observed part is the ±1 % alone."""
    import numpy as np

    from hexopt.calibration.estimate import layout, prior, reported
    from hexopt.robot.model import load_model

    model = load_model("models/paper_hexapod.toml")
    rep = reported(model)
    names = [layout(model).parameter_names(model)[i] for i in rep]
    s = prior(model)[1][rep]
    common = np.array([n.startswith("knee_gain_") for n in names], float)
    common /= np.linalg.norm(common)
    white = 0.01 * np.eye(len(rep)) + (1.0 - 0.01) * np.outer(common, common)
    cov = np.zeros((len(prior(model)[1]),) * 2)
    cov[np.ix_(rep, rep)] = white * np.outer(s, s)

    class Est:
        covariance = cov

    alternating = [0.01, -0.01] * 3
    row = cb.compare(_report([0.0, 0.0], [0.0, 0.0], [0.03 + a for a in alternating]))
    seen = cb.observed_errors(model, Est, row)
    assert seen["knee_gain_rms"] == pytest.approx(0.01, rel=1e-9)
    assert seen["knee_offset_rms_deg"] == pytest.approx(0.0, abs=1e-12)
