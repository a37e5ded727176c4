"""The robot's identity on the twin: each build's MPU-6050 serves its own self-test trim
(drawn on its own build stream), ``hexopt calibrate`` stores it, and a run with another
robot's calibration warns and goes on (the same robot's does not)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from hexopt.calibration.file import Calibration
from hexopt.sim.as_built import draw, draw_self_test


def _calibration(model, build_seed, accel_scale=None) -> Calibration:
    """A calibration written by hand (servos as the model says) carrying build ``build_seed``'s
    IMU fingerprint, as ``hexopt calibrate --sim --build-seed`` stores it."""
    legs = model.leg_names
    return Calibration(
        model_sha256=model.sha256, model_name=model.name, date="2026-12-23T00:00:00+00:00",
        method="written by the test", temperature_c=25.0, imu_level=(0.0, 0.0), imu_level_sigma=(0.0, 0.0),
        knee_gain={n: 1.0 for n in legs}, knee_gain_sigma={n: 0.0 for n in legs},
        knee_offset={n: 0.0 for n in legs}, knee_offset_sigma={n: 0.0 for n in legs},
        imu_self_test=draw(model, build_seed).imu_self_test, accel_scale=accel_scale)


def test_each_build_has_its_own_self_test_trim_on_its_own_stream(model):
    """The trim is a pure function of the build seed, differs between builds 11 and 13, packs
    5-bit fields as RM §4.1 does (SELF_TEST_A bits 7:6 reserved), and drawing it leaves every
    other figure of the robot as it was (its own stream)."""
    a, b = draw(model, 11), draw(model, 13)
    assert a.imu_self_test == draw_self_test(11) != b.imu_self_test
    assert all(0 <= v <= 255 for v in a.imu_self_test) and a.imu_self_test[3] & 0xC0 == 0
    bare = dataclasses.replace(a, imu_self_test=(0, 0, 0, 0))
    assert bare.accel_offset.tolist() == a.accel_offset.tolist()


def test_the_twins_imu_serves_its_builds_trim(model):
    from hexopt.imu import MPU6050
    from hexopt.sim import Twin

    build = draw(model, 13)
    with Twin(model, inclination=0.0, yaw=0.0, seed=0, build=build) as twin:
        imu = MPU6050(twin.i2c_bus, time_source=twin.clock.now, sleep=twin.clock.sleep, retry_delay_s=0.0)
        assert imu.read_self_test() == build.imu_self_test
    with Twin(model, inclination=0.0, yaw=0.0, seed=0, build=None) as twin:  # --ideal: reset value
        imu = MPU6050(twin.i2c_bus, time_source=twin.clock.now, sleep=twin.clock.sleep, retry_delay_s=0.0)
        assert imu.read_self_test() == (0, 0, 0, 0) == draw_self_test(None)


@pytest.mark.parametrize("calibrated_on", [11, 13], ids=["another-robot", "the-same-robot"])
def test_another_robots_calibration_warns_and_the_run_goes_on(model, calibrated_on):
    """Build 11's calibration on build 13's twin: one ``calibration_notes`` entry naming both
    trims, one for the accelerometer's |a| against the file's (build 11's 1.0580 g, what
    ``hexopt calibrate --sim --build-seed 11`` measures; build 13 reads 9 % less), and the run
    goes on without a fault; build 13's own: no note."""
    from hexopt.runner import RunnerConfig
    from hexopt.sim.level_run import run_on_twin

    scale = (1.05799, 0.00020, math.radians(2.67)) if calibrated_on == 11 else None
    run = run_on_twin(model, inclination=math.radians(7.6), yaw=math.radians(30.0), build_seed=13,
                      calibration=_calibration(model, calibrated_on, scale),
                      config=RunnerConfig(tolerance=math.radians(0.3)))
    notes = [n for n in run.summary.calibration_notes if "another robot" in n]
    scale_notes = [n for n in run.summary.calibration_notes if n.startswith("the accelerometer reads |a|")]
    if calibrated_on == 13:
        assert notes == [] and scale_notes == []
    else:
        hexes = lambda bs: " ".join(f"0x{v:02X}" for v in bs)  # noqa: E731
        assert len(notes) == 1 and notes[0].startswith(
            "the calibration was made on another robot: IMU self-test trim")
        assert f"{hexes(draw(model, 13).imu_self_test)} differs from the calibration's " \
               f"{hexes(draw(model, 11).imu_self_test)}" in notes[0]
        assert len(scale_notes) == 1 and "the calibration's 1.0580 +- 0.0002 g" in scale_notes[0]
    assert run.summary.outcome != "fault", run.summary.message


@pytest.fixture(scope="module")
def own_calibrations(tmp_path_factory):
    """What ``hexopt calibrate --sim --build-seed N`` writes for builds 11 and 13 (the twin's
    Maestro is a pty: no USB serial number stored)."""
    import contextlib
    import io

    from hexopt.cli import main

    out = {}
    for build in (11, 13):
        path = tmp_path_factory.mktemp(f"build{build}") / "cal.toml"
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            assert main(["calibrate", "--sim", "--build-seed", str(build), "-o", str(path)]) == 0
        assert "Maestro USB serial number none (the port is no USB device" in printed.getvalue()
        out[build] = path
    return out


@pytest.mark.slow
@pytest.mark.parametrize("calibrated_on,identity", [(11, True), (11, False), (13, True)],
                         ids=["build-11s-file", "build-11s-file-without-identity", "its-own-file"])
def test_the_accelerometers_magnitude_tells_another_robots_calibration(model, own_calibrations,
                                                                       calibrated_on, identity):
    """The calibrations ``hexopt calibrate`` makes of builds 11 and 13, on build 13 at the paper's
    Fig. 7 placement: build 11's contradicts the |a| build 13 reads at rest (0.96 g against
    1.0580 +- 0.0002 g) — a note, whether the file has the IMU trim or not (without it the
    accelerometer is all that tells), and the run goes on; build 13's own gives none (the test
    fails either way: a bound too tight notes the robot's own file, one too wide misses 11's)."""
    from hexopt.calibration.file import read
    from hexopt.runner import RunnerConfig
    from hexopt.sim.level_run import run_on_twin

    cal = read(own_calibrations[calibrated_on], model)
    assert cal.maestro_serial_number is None
    if not identity:
        cal = dataclasses.replace(cal, imu_self_test=None)
    run = run_on_twin(model, inclination=math.radians(7.6), yaw=math.radians(-57.6), build_seed=13,
                      calibration=cal, config=RunnerConfig(tolerance=math.radians(0.3)))
    s = run.summary
    scale_notes = [n for n in s.calibration_notes if n.startswith("the accelerometer reads |a|")]
    trim_notes = [n for n in s.calibration_notes if "IMU self-test trim" in n]
    assert s.outcome != "fault", s.message
    if calibrated_on == 13:
        assert scale_notes == [] and trim_notes == [], s.calibration_notes
    else:
        assert len(scale_notes) == 1, s.calibration_notes
        assert "where the calibration's 1.0580 +- 0.0002 g allows" in scale_notes[0]
        assert len(trim_notes) == (1 if identity else 0)
