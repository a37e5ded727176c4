"""A calibrated run on an IMU away from the calibration's die temperature: with the file's
temperature coefficient the runner corrects the level reference for the gyro-bias window's
temperature (and says so in its ``gyro_bias`` row), its drift bound becomes what the
coefficient's 1σ and the curvature leave; without the coefficient nothing changes. On the
scripted hardware interface (``scripted.py``), whose IMU here reads a level body as its level
reference at 31 °C, not the calibration's 25 °C."""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np
import pytest

from hexopt.calibration.file import ZERO_G_CURVATURE_MG_PER_C2, ZERO_G_TEMPCO_MG_PER_C, Calibration, level_up_imu
from hexopt.loop.config import RunnerConfig
from hexopt.record import RunLog
from hexopt.robot import tilt
from hexopt.runner import Runner

from scripted import rig, tilted_up

D = math.radians
CONFIG = RunnerConfig(method="closed_form", tolerance=D(0.1))
#: The calibration's level reference at 25 °C, its coefficient and 1σ (°, °/°C), and the run's die
#: temperature: 6 °C warmer, the reference 0.30° / −0.24° off the calibration's.
LEVEL0_DEG, TEMPCO_DEG, TEMPCO_SIGMA_DEG, RUN_C = (0.4, -0.3), (0.05, -0.04), (0.004, 0.006), 31.0


def _calibration(model, tempco=True) -> Calibration:
    legs = model.leg_names
    extra = dict(imu_level_tempco=tuple(D(v) for v in TEMPCO_DEG),
                 imu_level_tempco_sigma=tuple(D(v) for v in TEMPCO_SIGMA_DEG)) if tempco else {}
    return Calibration(
        model_sha256=model.sha256, model_name=model.name, date="2026-12-24T00:00:00+00:00",
        method="written by the test", temperature_c=25.0, imu_level=tuple(D(v) for v in LEVEL0_DEG),
        imu_level_sigma=(0.0, 0.0), knee_gain={n: 1.0 for n in legs}, knee_gain_sigma={n: 0.0 for n in legs},
        knee_offset={n: 0.0 for n in legs}, knee_offset_sigma={n: 0.0 for n in legs}, **extra)


class WarmImu:
    """The scripted IMU at die temperature :data:`RUN_C` whose level body reads the level
    reference ``level0 + c (31 − 25)``: every accelerometer vector turned by the rotation
    taking a perfectly mounted IMU's level reading onto that one."""

    def __init__(self, model, imu):
        self.imu, self.sample_rate_hz = imu, imu.sample_rate_hz
        level = [D(a + c * (RUN_C - 25.0)) for a, c in zip(LEVEL0_DEG, TEMPCO_DEG)]
        self.turn = tilt.rotation_between(model.imu_rotation.T @ tilt.Z, level_up_imu(level))

    def read_samples(self, n, period=None):
        out = self.imu.read_samples(n, period)
        return [dataclasses.replace(s, accel=self.turn @ np.asarray(s.accel, float), temp_c=RUN_C) for s in out]


def _run(model, cal, tmp_path):
    servo, imu, servo_map, clock = rig(model, tilted_up(3.0))
    path = tmp_path / "run.csv"
    log = RunLog(path, model.leg_names)
    s = Runner(model, WarmImu(model, imu), servo, servo_map, config=CONFIG, log=log, now=clock.now,
               sleep=clock.sleep, calibration=cal).run()
    log.close()
    rows = [r for r in csv.DictReader(path.open(newline="")) if r["event"] == "gyro_bias"]
    true_tilt = math.degrees(tilt.angle_between(imu.up_body(), tilt.Z))
    return s, rows[0]["detail"], true_tilt


def test_the_coefficient_levels_the_body_at_its_temperature(model, tmp_path):
    """With the coefficient the body ends level within the ±0.1° band; the row says by how
    much the reference moved (+0.30 / −0.24°); the bound is 6 × 0.006°/°C + 0.01 mg/°C² × 36."""
    s, detail, true_tilt = _run(model, _calibration(model), tmp_path)
    assert s.outcome == "done", s.message
    assert true_tilt < 0.1 + 0.02, true_tilt
    assert "level reference corrected by +0.3000 -0.2400 deg for +6.0 C" in detail
    bound = 6.0 * 0.006 + math.degrees(math.atan(ZERO_G_CURVATURE_MG_PER_C2 * 1e-3 * 36.0))
    assert s.imu_reference_drift_bound_deg == pytest.approx(bound, rel=1e-9)


def test_without_the_coefficient_the_run_keeps_the_old_reference(model, tmp_path):
    """The same IMU and the file without the coefficient: the reference stays the 25 °C one and
    the body ends about 0.38° off (hypot(0.30, 0.24)), the datasheet's bound and its warning."""
    s, detail, true_tilt = _run(model, _calibration(model, tempco=False), tmp_path)
    assert "level reference corrected" not in detail
    assert true_tilt == pytest.approx(math.hypot(0.30, 0.24), abs=0.1)
    assert s.imu_reference_drift_bound_deg == pytest.approx(
        math.degrees(math.atan(ZERO_G_TEMPCO_MG_PER_C * 1e-3 * 6.0)), rel=1e-9)
    assert any("may have drifted by up to" in n for n in s.calibration_notes)
