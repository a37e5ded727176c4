"""``hexopt calibrate --sim`` on the 3-DOF robot (models/freenove_big_hexapod.toml), behind the
real Maestro and MPU-6050 drivers: the stand's reversal, then the body moved over its feet; the
file it writes corrects the femurs and tibias and the IMU's level reference, and with it the
robot as built levels the paper's slope with the body truly level, where uncalibrated it is
the IMU's own error off."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import pytest

from conftest import ROOT
from hexopt.calibration.file import read
from hexopt.robot.model import load_model

FREENOVE = "models/freenove_big_hexapod.toml"
BUILD = "3"


def hexopt(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "hexopt", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=timeout)


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory, freenove_build):
    tmp = tmp_path_factory.mktemp("serial_cal")
    r = hexopt("calibrate", "--sim", "--model", FREENOVE, "--build-seed", BUILD, "-o", str(tmp / "cal.toml"),
               "--json", str(tmp / "cal.json"))
    assert r.returncode == 0, r.stderr
    return tmp, r, json.loads((tmp / "cal.json").read_text())


def test_it_finds_the_level_reference_within_its_own_sigma(calibrated):
    _, r, rep = calibrated
    est, sig, truth = (rep[k]["imu_level_offset_deg"] for k in ("estimate", "uncertainty", "truth"))
    for e, s, t in zip(est, sig, truth):
        assert abs(e - t) < 3 * s + 0.01  # 0.01°: the twin's own temperature drift over the run
        assert s < 0.05
    assert abs(truth[0]) + abs(truth[1]) > 0.3  # an error worth finding
    assert "LF.femur: gain" in r.stdout and "LF.tibia: gain" in r.stdout and "coxa" not in r.stdout.split("fit:")[0]


def test_its_femur_gains_are_nearer_the_truth_than_none(calibrated):
    """The femurs' gains are observed (the tilted poses turn them by different amounts): the
    estimate beats assuming 1 on this robot."""
    _, _, rep = calibrated
    est, truth = rep["estimate"]["femur_gain"], rep["truth"]["femur_gain"]
    err = sum((est[k] - truth[k]) ** 2 for k in truth)
    none = sum((1.0 - truth[k]) ** 2 for k in truth)
    assert err < none


def test_the_file_corrects_femurs_and_tibias_only(calibrated):
    tmp, _, _ = calibrated
    model = load_model(ROOT / FREENOVE)
    cal = read(tmp / "cal.toml", model)
    assert {k.split(".")[1] for k in cal.joints} == {"femur", "tibia"}
    assert cal.knee_compliance is None  # the 3-DOF loop does not aim for sag


def test_with_it_the_robot_as_built_levels_truly(calibrated, tmp_path):
    tmp, _, _ = calibrated
    out = {}
    for name, extra in (("uncalibrated", []), ("calibrated", ["--calibration", str(tmp / "cal.toml")])):
        summary = tmp_path / f"{name}.json"
        r = hexopt("level", "--sim", "--model", FREENOVE, "--build-seed", BUILD, "--yaw", "40",
                   "--summary", str(summary), *extra)
        assert r.returncode == 0, r.stderr
        out[name] = json.loads(summary.read_text())
    cal = out["calibrated"]
    assert cal["outcome"] == "done" and cal["iterations"] <= 2
    # by the twin's truth each axis is inside the band but for what the run itself states its
    # level reference may have drifted since the calibration (this run is 5.8 C from it, no
    # warm step: up to 0.18 deg) and three of the reference's own sigma (the file's, 0.03 deg)
    imu = tomllib.loads((tmp / "cal.toml").read_text())["imu"]
    bound = 0.3 + cal["imu_reference_drift_bound_deg"] + 3 * max(imu["level_roll_sigma_deg"], imu["level_pitch_sigma_deg"])
    assert abs(cal["true_roll_deg"]) <= bound and abs(cal["true_pitch_deg"]) <= bound, (cal, bound)
    assert out["uncalibrated"]["true_tilt_deg"] > 2 * cal["true_tilt_deg"]


def test_loaded_servos_leave_the_gains_and_tilt_sensitivity_unbiased(monkeypatch):
    """A robot built exactly as drawn but for servos that give under load (the twin's torque
    servos, proportional band and dead band; every other figure perfect): the fit's femur and
    tibia gains and the accelerometer's tilt sensitivity are the truth (1, 1, 0) within 1 %.
    Without the feet set down anew after each body move, the strain the feet keep from the
    sag's change along the path makes the femurs' common gain 2 % low and the sensitivity 1.1-
    1.3 % low together, and the calibrated robot turns 3 % past level."""
    import dataclasses

    import numpy as np

    from hexopt.bench.twin_job import fit_on_twin
    from hexopt.calibration import serial_observation as so
    from hexopt.sim import as_built as ab

    monkeypatch.setitem(ab.FAMILIES, "loaded_servos", dataclasses.replace(ab.AsBuiltSpec.perfect(), rigid_servos=False))
    fit = fit_on_twin(load_model(ROOT / FREENOVE), 0, "loaded_servos")
    assert fit.error is None, fit.error
    theta = fit.estimate.theta
    femur, tibia = theta[so.GAIN][:6].mean(), theta[so.GAIN][6:].mean()
    sensitivity = theta[so.IMU_SCALE]
    assert abs(femur - 1.0) < 0.01 and abs(tibia - 1.0) < 0.01, (femur, tibia)
    assert abs(sensitivity[0]) < 0.01 and abs(sensitivity[3]) < 0.01, sensitivity
