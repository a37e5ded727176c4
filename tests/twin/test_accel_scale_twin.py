"""Every robot within the datasheets works: the robots whose accelerometer reads 0.90 or 1.10 g
at rest (build seeds 12 and 22) calibrate and level on the twin; the calibration measures the
scale; a calibration whose scale is wrong is a note, and the run goes on."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

import hexopt
from conftest import MODEL_PATH, ROOT
from hexopt.calibration.file import read
from hexopt.imu import plausibility as pl

pytest.importorskip("mujoco")


def hexopt_cli(*args):
    return subprocess.run([sys.executable, "-m", "hexopt", *args], capture_output=True, text=True,
                          cwd=ROOT, stdin=subprocess.DEVNULL, timeout=600)


def _level_magnitude(build_seed):
    from hexopt.sim.as_built import draw

    model = hexopt.load_model(MODEL_PATH)
    robot = draw(model, build_seed)
    return float(np.linalg.norm(robot.accel_reading(model, [0.0, 0.0, 1.0], 25.0))) / 9.80665, robot


def test_the_plausibility_uses_the_twins_datasheet_figures():
    from hexopt.sim.as_built import AS_BUILT

    assert tuple(1e-3 * v for v in AS_BUILT.accel_offset_mg) == pytest.approx(pl.ZERO_G_TOLERANCE_G)
    assert AS_BUILT.accel_sensitivity_error == pl.SENSITIVITY_TOLERANCE
    assert AS_BUILT.accel_cross_axis == pl.CROSS_AXIS_TOLERANCE
    assert tuple(1e-3 * v for v in AS_BUILT.accel_offset_tempco_mg_per_c) == pytest.approx(
        pl.ZERO_G_TEMPCO_G_PER_C, rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("build_seed", [12, 22])
def test_a_robot_beyond_ten_percent_calibrates_and_levels(tmp_path, build_seed):
    h, _ = _level_magnitude(build_seed)
    assert abs(h - 1.0) > 0.09  # the robots the 10 % check refused
    cal_path = tmp_path / "cal.toml"
    r = hexopt_cli("calibrate", "--sim", "--build-seed", str(build_seed), "-o", str(cal_path))
    assert r.returncode == 0, r.stdout + r.stderr
    cal = read(cal_path, hexopt.load_model(MODEL_PATH))
    scale, sigma, _ = cal.accel_scale
    assert abs(scale - h) < 0.01 and sigma < 0.002
    r = hexopt_cli("level", "--sim", "--build-seed", str(build_seed), "--calibration", str(cal_path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "outcome:        done" in r.stdout
    r = hexopt_cli("level", "--sim", "--build-seed", str(build_seed))
    assert r.returncode == 0 and "outcome:        done" in r.stdout, r.stdout + r.stderr


@pytest.mark.slow
def test_a_calibration_with_a_wrong_scale_is_noted_and_the_run_goes_on(tmp_path):
    """Build 12 reads about 1.10 g; a file that says 1.00 g: the calibrated run prints one
    calibration line naming the file's scale and what this accelerometer reads, and levels on
    (the datasheet's worst case, which 1.10 g is within, stays the fault)."""
    from hexopt.sim.calibrate import calibrate_on_twin  # noqa: F401 (the twin is importable)

    model = hexopt.load_model(MODEL_PATH)
    cal_path = tmp_path / "cal.toml"
    r = hexopt_cli("calibrate", "--sim", "--build-seed", "12", "-o", str(cal_path))
    assert r.returncode == 0, r.stdout + r.stderr
    cal = read(cal_path, model)
    wrong = tmp_path / "wrong.toml"
    dataclasses.replace(cal, accel_scale=(1.00, cal.accel_scale[1], cal.accel_scale[2])).write(wrong)
    r = hexopt_cli("level", "--sim", "--build-seed", "12", "--calibration", str(wrong))
    assert r.returncode == 0, r.stdout + r.stderr
    lines = [ln for ln in r.stdout.splitlines() if "the accelerometer reads |a| = 1.1" in ln]
    assert len(lines) == 1 and lines[0].startswith("  calibration:    "), r.stdout
    assert "where the calibration's 1.0000 +- " in lines[0]
    assert "outcome:        done" in r.stdout
