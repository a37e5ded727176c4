"""The ``hexopt`` command line: sub-commands exist, expected faults give one line and no
traceback.

The tests that run the twin are in tests/twin/test_cli_twin.py."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import MODEL_PATH, ROOT, one_error_line


def hexopt(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "hexopt", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


def test_help_lists_every_command():
    r = hexopt("--help")
    assert r.returncode == 0
    for cmd in ("level", "plot", "envelope", "plot-leg", "codegen", "bench", "imu", "servo"):
        assert cmd in r.stdout


@pytest.mark.slow
def test_plot_leg(tmp_path):
    out = tmp_path / "leg.png"
    r = hexopt("plot-leg", str(MODEL_PATH), "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_bytes()[:4] == b"\x89PNG" and out.stat().st_size > 20_000
    assert "stroke  55.9 mm" in r.stdout and "full extension at knee 37.0 deg" in r.stdout


@pytest.mark.slow
def test_plot_leg_of_a_3dof_robot(tmp_path):
    """A 3-DOF leg in its plane and the legs from above; the reach printed from the model
    file's numbers (femur 90 mm, tibia 110 mm: 20-200 mm from the femur joint; the stance's
    foot 90 sin 20° - 110 sin 80° below the mount)."""
    import math

    out = tmp_path / "leg.png"
    r = hexopt("plot-leg", "models/freenove_big_hexapod.toml", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_bytes()[:4] == b"\x89PNG" and out.stat().st_size > 20_000
    below = 110 * math.sin(math.radians(80)) - 90 * math.sin(math.radians(20))
    assert "LF: span [  20.0,  200.0] mm" in r.stdout and f"{below:5.1f} mm below its mount" in r.stdout


@pytest.mark.parametrize("args,match", [
    (["plot-leg", "models/nope.toml"], "cannot read model file"),
    (["envelope", "tests/conftest.py"], "not a valid TOML"),
    (["level", "--port", "/dev/does-not-exist", "--i2c-bus", "97"], "I2C bus 97"),
    (["plot", "tests/conftest.py"], "not a hexopt run log"),
], ids=["missing-model", "bad-model", "robot-without-hardware", "not-a-log"])
def test_expected_faults_are_one_line(args, match):
    r = hexopt(*args)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.startswith("error:") and match in r.stderr


# -- every expected fault: one error: line, exit 2, and a record -------------------------------

@pytest.mark.parametrize("args,fragment", [
    (["level", "--sim", "--tolerance", "inf"], "--tolerance: must be a finite number"),
    (["level", "--sim", "--tolerance", "nan"], "--tolerance: must be a finite number"),
    (["level", "--sim", "--tolerance", "0"], "--tolerance: must be in (0, 10]"),
    (["level", "--sim", "--tolerance", "10.5"], "--tolerance: must be in (0, 10]"),
    (["level", "--sim", "--slope", "inf"], "--slope: must be a finite number"),
    (["level", "--sim", "--slope", "46"], "--slope: must be in [0, 45]"),
    (["level", "--sim", "--slope", "-1"], "--slope: must be in [0, 45]"),
    (["level", "--sim", "--seed", "-1"], "--seed: must be an integer >= 0"),
    (["level", "--sim", "--seed", "1.5"], "--seed: not an integer"),
    (["level", "--sim", "--yaw", "nan"], "--yaw: must be a finite number"),
    (["level", "--port", "/dev/null", "--imu-address", "0x50"], "--imu-address: an MPU-6050 answers on 0x68"),
    (["level", "--port", "/dev/null", "--i2c-bus", "-2"], "--i2c-bus: must be an integer >= 0"),
    (["level"], "one of the arguments --sim --port is required"),
    (["servo", "--us", "nan", "--channel", "0"], "--us: must be a finite number"),
    (["servo", "--us", "inf", "--channel", "0"], "--us: must be a finite number"),
    (["servo", "--status", "--limits", "0", "5000"], "--limits: must be in [64, 4080] us"),
    (["servo", "--us", "1500", "--channel", "0", "--limits", "2000", "1000"], "MIN_US must be below MAX_US"),
    (["servo", "--us", "1500", "--channel", "30"], "--channel 30: a Maestro's channels are 0..23"),
    (["servo", "--us", "1500", "--channel", "-1"], "--channel: must be an integer >= 0"),
    (["imu", "--address", "0x50"], "--address: an MPU-6050 answers on 0x68"),
    (["imu", "--count", "0"], "--count: must be an integer >= 1"),
    (["nosuchcommand"], "invalid choice"),
    (["level", "--sim", "--build-family", "bogus"], "--build-family: invalid choice: 'bogus'"),
    (["level", "--sim", "--build-family", "validation", "--ground-motion", "tilt:0.2:1"],
     "the twin's turning ground is a flat slab"),
    (["twin-bench", "--build-family", "standard,bogus"], "--build-family: expected a comma list"),
    (["calibrate", "--sim", "--model", "models/paper_hexapod_pca9685.toml", "--deadbands", "-o", "x.toml"],
     "--deadbands: the servos' dead bands cannot be measured on PCA9685 boards"),
    (["twin-bench", "--scenario", "hold", "--build-family", "validation"], "turns the ground, a flat slab"),
    (["twin-bench", "--scenario", "ground", "--build-family", "standard,validation"],
     "one family for --scenario ground"),
], ids=lambda v: "_".join(v) if isinstance(v, list) else None)
def test_bad_arguments_are_one_line(args, fragment):
    one_error_line(hexopt(*args), fragment)


def test_a_maestro_that_cannot_be_opened_still_leaves_summary_and_log(tmp_path, capsys, level_i2c_bus):
    """The robot's path, in process: the I2C bus opens (an emulated MPU-6050 in its place), the
    Maestro port does not. One error line naming the port; summary and log written."""
    import csv
    import json

    from hexopt.cli import main

    level_i2c_bus(accel_noise_std_m_s2=0.03, gyro_noise_std_rad_s=0.001)
    summary, log = tmp_path / "run.json", tmp_path / "run.csv"
    port = str(tmp_path / "ttyACM7")
    code = main(["level", "--port", port, "--i2c-bus", "3", "--model", str(MODEL_PATH),
                 "--summary", str(summary), "--log", str(log)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: cannot open Maestro port")
    assert port in err
    doc = json.loads(summary.read_text())
    assert doc["outcome"] == "fault" and port in doc["message"]
    with open(log, newline="") as f:
        assert [row["event"] for row in csv.DictReader(f)] == ["start", "fault", "end"]
