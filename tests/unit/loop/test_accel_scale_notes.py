"""A calibrated run whose still accelerometer's |a| contradicts the calibration's measured scale:
one ``calibration_notes`` entry (the first measurement outside the bound, in its ``measure``
row), and the run goes on; only an |a| no MPU-6050 within its datasheet reads is a fault. On the
scripted hardware interface (``scripted.py``); the twin's builds 11 and 13 are in
tests/twin/test_identity_twin.py."""

from __future__ import annotations

import csv
import math
import re

import numpy as np
import pytest

from hexopt.calibration.file import Calibration
from hexopt.loop.config import RunnerConfig
from hexopt.record import RunLog
from hexopt.runner import Runner

from scripted import ScriptedServo, rig, tilted_up

CONFIG = RunnerConfig(method="closed_form")
#: The calibration's measured |a| / 1 g of the scripted IMU (it reads 1 g), 1σ, poses' tilt.
SCALE = (1.0, 0.0002, math.radians(2.0))


def _calibration(model, *, accel_scale=None, **identity) -> Calibration:
    legs = model.leg_names
    return Calibration(
        model_sha256=model.sha256, model_name=model.name, date="2026-12-23T00:00:00+00:00",
        method="written by the test", temperature_c=25.0, imu_level=(0.0, 0.0), imu_level_sigma=(0.0, 0.0),
        knee_gain={n: 1.0 for n in legs}, knee_gain_sigma={n: 0.0 for n in legs},
        knee_offset={n: 0.0 for n in legs}, knee_offset_sigma={n: 0.0 for n in legs},
        accel_scale=accel_scale, **identity)


class UsbMaestro(ScriptedServo):
    """The scripted controller on a USB port with a serial number (None: a pty)."""

    serial_number: str | None = None

    def usb_serial_number(self):
        return self.serial_number


class ScaledImu:
    """The scripted IMU whose accelerometer reads ``factor`` × its specific force (another chip's
    scale), from the same plant."""

    def __init__(self, imu, factor: float):
        self.imu, self.factor = imu, factor
        self.sample_rate_hz = imu.sample_rate_hz

    def read_samples(self, n, period=None):
        out = self.imu.read_samples(n, period)
        for s in out:
            s.accel[:] = self.factor * np.asarray(s.accel)
        return out


def _run(model, cal, *, serial=None, factor=1.0, tilt_deg=4.0, tmp_path=None):
    servo, imu, servo_map, clock = rig(model, tilted_up(tilt_deg))
    usb = UsbMaestro(capabilities=servo.capabilities, pulses_us=servo.pulses_us)
    usb.serial_number = serial
    imu.servo = usb  # the plant follows the controller the run drives
    path = None if tmp_path is None else tmp_path / "run.csv"
    log = RunLog(path, model.leg_names)
    s = Runner(model, ScaledImu(imu, factor), usb, servo_map, config=CONFIG, log=log, now=clock.now,
               sleep=clock.sleep, calibration=cal).run()
    log.close()
    rows = [] if path is None else [r for r in csv.DictReader(path.open(newline="")) if r["event"] != "sample"]
    return s, rows


@pytest.mark.parametrize("factor,noted", [(1.0, False), (1.0003, False), (0.95, True), (1.06, True)],
                         ids=["its-own", "within-4-sigma", "5pc-low", "6pc-high"])
def test_an_accelerometer_that_contradicts_the_calibration_is_one_note(model, tmp_path, factor, noted):
    """The calibration says |a| = 1.0000 +- 0.0002 g; the IMU reads ``factor`` g. On the scripted
    plant at 4 deg and 25 C the bound is 4 sigma + 0.38/rad x (4 + 2 deg) = +-0.041 (the
    window's noise adds up to 0.003): 0.95 and
    1.06 are outside, the IMU's own scale and 1.5 sigma off are not. Outside, one note (the
    first measurement's: in its ``measure`` row) and the run levels on."""
    s, rows = _run(model, _calibration(model, accel_scale=SCALE), factor=factor, tmp_path=tmp_path)
    notes = [n for n in s.calibration_notes if n.startswith("the accelerometer reads |a|")]
    assert s.outcome == "done", s.message
    assert len(notes) == (1 if noted else 0), s.calibration_notes
    if noted:
        m = re.match(r"the accelerometer reads \|a\| = (\d\.\d{4}) g at rest, where the calibration's "
                     r"1\.0000 \+- 0\.0002 g allows (\d\.\d{4}) to (\d\.\d{4}) g", notes[0])
        assert m, notes[0]
        read, lo, hi = (float(v) for v in m.groups())
        assert abs(read - factor) < 0.001 and not lo <= read <= hi
        assert (lo, hi) == pytest.approx((1 - 0.042, 1 + 0.042), abs=0.003)
        first = next(r for r in rows if r["event"] == "measure")
        assert "warning: the accelerometer reads |a|" in first["detail"]
        assert sum("warning: the accelerometer" in r["detail"] for r in rows) == 1  # noted once


def test_the_bound_widens_with_the_tilt(model, tmp_path):
    """The same 4 % low is a contradiction at the first measurement on level ground, and not at
    the first on an 8 deg slope, where the datasheet's tilt rate (0.38/rad) allows +-0.067: there
    the first measurement near level, after the correction, shows it."""
    cal = _calibration(model, accel_scale=SCALE)
    flat, rows = _run(model, cal, factor=0.96, tilt_deg=0.02, tmp_path=tmp_path)
    measures = [r for r in rows if r["event"] == "measure"]
    assert flat.iterations == 0 and len(flat.calibration_notes) == 1
    assert "warning: the accelerometer" in measures[0]["detail"]
    steep, rows = _run(model, cal, factor=0.96, tilt_deg=8.0, tmp_path=tmp_path)
    measures = [r for r in rows if r["event"] == "measure"]
    assert steep.outcome == "done" and steep.iterations >= 1, steep.message
    assert len(steep.calibration_notes) == 1, steep.calibration_notes
    assert "warning" not in measures[0]["detail"] and "warning: the accelerometer" in measures[1]["detail"]


def test_an_accelerometer_beyond_the_datasheet_is_still_a_fault(model):
    """0.75 g at rest: no MPU-6050 within its datasheet reads it (0.818-1.182 g at 25 C)."""
    s, _ = _run(model, _calibration(model, accel_scale=SCALE), factor=0.75)
    assert s.outcome == "fault" and "accelerometer magnitude" in s.message
    assert "the MPU-6050 datasheet's worst case" in s.message


def test_without_a_measured_scale_nothing_is_judged(model):
    s, _ = _run(model, _calibration(model), factor=0.95)
    assert s.calibration_notes == [] and s.outcome == "done"
