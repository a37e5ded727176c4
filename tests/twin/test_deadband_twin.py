"""Each servo's dead band measured on the twin (hexopt.calibration.deadband_run, through the
real Maestro and MPU-6050 drivers), against the band the twin drew for it.

A validation-family robot (:data:`hexopt.sim.as_built.VALIDATION`: each servo its own band,
2-8 µs) stands on its feet; two knees with bands 3.3 µs apart are measured. The twin's band is
an angle (``deadband_us`` over the model's µs per rad), and its servo turns ``gain`` times the
model's angle per µs, so in pulse µs, which is what stepping the pulse measures, the band is
``drawn / gain`` (±5 %); the comparison is with that, and with the drawn figure itself within
the gain's 5 % more."""

from __future__ import annotations

import math

import pytest

from conftest import ROOT

PAPER = ROOT / "models" / "paper_hexapod.toml"
#: Build 0's LF knee (4.57 µs drawn) and RF knee (7.88 µs).
SERVOS = ("LF.knee", "RF.knee")


@pytest.fixture(scope="module")
def measured():
    """(the build, {name: ServoBand}, the simulated time it took, s)."""
    pytest.importorskip("mujoco")
    from hexopt.calibration.procedure import Calibrator
    from hexopt.imu import MPU6050
    from hexopt.robot.model import load_model
    from hexopt.servo import ServoMap
    from hexopt.sim import Twin
    from hexopt.sim.as_built import VALIDATION, draw
    from hexopt.sim.session import servo_driver

    model = load_model(PAPER)
    build = draw(model, 0, VALIDATION)
    with Twin(model, inclination=math.radians(0.5), yaw=0.3, seed=3, build=build) as twin:
        twin.settle()
        imu = MPU6050(twin.bus, bus_id="twin", time_source=twin.clock.now, sleep=twin.clock.sleep)
        with servo_driver(model, twin, ServoMap(model)) as (maestro, _):
            cal = Calibrator(model, imu, maestro, ServoMap(model), now=twin.clock.now, sleep=twin.clock.sleep)
            t0 = twin.clock.now()
            bands = cal.run_deadbands(SERVOS)
            took = twin.clock.now() - t0
    return model, build, {b.name: b for b in bands}, took, cal.recording


def _truth(model, build, name):
    """(the drawn band, the band in pulse µs: drawn / gain)."""
    k = [s.name for s in model.servos].index(name)
    return build.deadband_us(k), build.deadband_us(k) / float(build.servo_gain[k])


@pytest.mark.parametrize("name", SERVOS)
def test_measured_band_is_the_drawn_one_within_its_uncertainty(measured, name):
    model, build, bands, _, _ = measured
    drawn, in_pulse = _truth(model, build, name)
    est = bands[name].estimate
    assert est is not None, bands[name].note
    assert 0.05 < est.sigma_us < 1.0
    assert abs(est.band_us - in_pulse) < 2.5 * est.sigma_us, (est, in_pulse)
    assert abs(est.band_us - drawn) < 2.5 * est.sigma_us + 0.05 * drawn, (est, drawn)


def test_the_two_bands_are_told_apart(measured):
    """The knees' drawn bands differ by 3.3 µs: the measured ones by more than 3 combined σ."""
    _, _, bands, _, _ = measured
    a, b = (bands[n].estimate for n in SERVOS)
    assert b.band_us - a.band_us > 3 * math.hypot(a.sigma_us, b.sigma_us)


def test_it_takes_under_45_s_a_servo_and_logs_each(measured):
    _, _, bands, took, recording = measured
    assert took < 45 * len(SERVOS)
    assert sum(1 for line in recording.log if line.startswith("dead band ")) == len(SERVOS)
    assert recording.deadbands == list(bands.values())
