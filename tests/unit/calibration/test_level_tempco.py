"""The level reference's temperature coefficient: the fit's two parameters on synthetic
measurements with a known coefficient (recovered within its σ, the σ as the stand sessions'
difference says; at its prior without a spread of temperature), the calibration file's keys
(round trip, files without them, bad values) and what a run does with them (the reference at
the run's temperature, the drift bound)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hexopt.calibration import estimate as es
from hexopt.calibration import observation as ob
from hexopt.calibration import plan as pl
from hexopt.calibration.file import (ZERO_G_CURVATURE_MG_PER_C2, ZERO_G_TEMPCO_MG_PER_C, Calibration,
                                     CalibrationFileError, read)
from hexopt.calibration.result import calibration_from

from test_calibration import synthetic, truth_vector

D = math.radians
NOISE_DEG = 0.01
#: The true coefficient, rad/°C (0.02 and −0.015 °/°C: within the datasheet's 0.029).
TEMPCO = np.radians([0.02, -0.015])
T0 = 25.0  # the temperature the truth's level reference is given at, °C


def _truth():
    th = truth_vector(4)
    th[ob.STAND_SLOPE] = np.radians([0.3, -0.2])
    th[ob.PLATE] = np.radians([0.02, -0.01])
    return th


def _at(m, temperature_c):
    """``m`` read at ``temperature_c``: its level reference moved by the true coefficient."""
    d = TEMPCO * (temperature_c - T0)
    return dataclasses.replace(m, roll=m.roll + d[0], pitch=m.pitch + d[1], temperature_c=temperature_c)


def _measurements(model, stand_temperatures, floor_c=26.5, seed=0):
    """The plan's floor poses at ``floor_c`` and one stand reversal (both headings) at each of
    ``stand_temperatures``, noise :data:`NOISE_DEG` per axis."""
    th, rng = _truth(), np.random.default_rng(seed)
    out = [_at(m, floor_c) for m in synthetic(model, th, noise_deg=NOISE_DEG, seed=seed)]
    knees, hips = model.stance()
    for t in stand_temperatures:
        for heading in pl.HEADINGS:
            r, p = ob.stand_reading(model, heading, list(th))
            m = es.Measurement(knees, hips, heading, r + rng.normal(0, D(NOISE_DEG)), p + rng.normal(0, D(NOISE_DEG)),
                               D(NOISE_DEG), (False,) * 6, on_stand=True)
            out.append(_at(m, t))
    return out


@pytest.fixture(scope="module")
def warm_fit(model):
    return es.estimate(model, _measurements(model, (25.5, 28.5)), stop_point_noise=False)


def test_the_coefficient_is_recovered_within_its_sigma(model, warm_fit):
    """Two stand reversals 3 °C apart: the coefficient within 2σ on both axes, its σ what the
    difference of the two sessions' level references alone gives (each session the mean of two
    readings, σ/√2; their difference over 3 °C: 0.01° / 3 = 0.0033°/°C), well inside the prior."""
    c = warm_fit.tempco[0]
    sigma = warm_fit.fit_sigma[warm_fit.tempco_index:warm_fit.tempco_index + 2]  # no hands' errors here
    assert np.all(np.abs(c - TEMPCO) < 2 * sigma), (np.degrees(c), np.degrees(sigma))
    expected = D(NOISE_DEG) / 3.0
    assert sigma == pytest.approx([expected, expected], rel=0.15)
    assert np.all(sigma < es.TEMPCO_PRIOR_SIGMA / 5)
    assert warm_fit.rms_residual < 1.5


def test_the_level_reference_is_the_one_at_the_file_temperature(model, warm_fit):
    """The file's level reference at 25 °C is the truth's there (within 2σ), whatever the
    median temperature the fit holds it at; at 31 °C the file's reference moves by c × 6 and is
    the fit's own there, within its 2σ of the truth."""
    cal = calibration_from(model, warm_fit, temperature_c=T0, method=es.METHOD)
    th = _truth()
    assert np.all(np.abs(np.array(cal.imu_level) - th[ob.LEVEL]) < 2 * np.array(cal.imu_level_sigma))
    assert cal.imu_level_tempco == pytest.approx(tuple(warm_fit.tempco[0]), abs=1e-15)
    moved = np.array(cal.level_at(31.0)) - np.array(cal.imu_level)
    assert moved == pytest.approx(6.0 * np.array(cal.imu_level_tempco), abs=1e-15)
    at31, sigma31 = warm_fit.level_at(ob.LEVEL, 31.0)
    assert np.array(cal.level_at(31.0)) == pytest.approx(at31, abs=1e-12)
    assert np.all(np.abs(at31 - (th[ob.LEVEL] + 6.0 * TEMPCO)) < 2 * sigma31)


def test_without_a_temperature_spread_it_stays_at_its_prior(model):
    """Every measurement at one temperature: the coefficient stays at 0 ± the prior (the
    datasheet's 0.5 mg/°C), and the rest of the fit is the fit without temperatures."""
    ms = _measurements(model, (26.5, 26.5), floor_c=26.5)
    est = es.estimate(model, ms, stop_point_noise=False)
    c, sigma = est.tempco
    assert c == pytest.approx([0.0, 0.0], abs=1e-12)
    assert sigma == pytest.approx([es.TEMPCO_PRIOR_SIGMA] * 2, rel=1e-9)
    plain = es.estimate(model, [dataclasses.replace(m, temperature_c=math.nan) for m in ms], stop_point_noise=False)
    assert plain.tempco is None and plain.theta.size == est.theta.size - 2
    k = est.tempco_index
    assert np.delete(est.theta, [k, k + 1]) == pytest.approx(plain.theta, rel=1e-6, abs=1e-10)
    assert calibration_from(model, plain, temperature_c=26.5, method=es.METHOD).imu_level_tempco is None


def _file_calibration(model, **extra) -> Calibration:
    legs = model.leg_names
    return Calibration(
        model_sha256=model.sha256, model_name=model.name, date="2026-12-24T00:00:00+00:00",
        method="written by the test", temperature_c=27.0, imu_level=(D(0.5), D(-0.25)),
        imu_level_sigma=(D(0.01), D(0.01)), knee_gain={n: 1.0 for n in legs},
        knee_gain_sigma={n: 0.01 for n in legs}, knee_offset={n: 0.0 for n in legs},
        knee_offset_sigma={n: D(0.1) for n in legs}, **extra)


def test_the_file_round_trip_keeps_the_coefficient(model, tmp_path):
    cal = _file_calibration(model, imu_level_tempco=(D(0.0123), D(-0.0045)),
                            imu_level_tempco_sigma=(D(0.0041), D(0.0052)))
    path = tmp_path / "cal.toml"
    cal.write(path)
    text = path.read_text()
    assert "level_roll_tempco_deg_per_C = 0.012300" in text
    assert "level_pitch_tempco_sigma_deg_per_C = 0.005200" in text
    back = read(path, model)
    assert back.imu_level_tempco == pytest.approx(cal.imu_level_tempco, abs=1e-9)
    assert back.imu_level_tempco_sigma == pytest.approx(cal.imu_level_tempco_sigma, abs=1e-9)
    assert back.level_at(30.0) == pytest.approx((D(0.5 + 3 * 0.0123), D(-0.25 - 3 * 0.0045)), abs=1e-9)
    bound = 3.0 * D(0.0052) + math.atan(ZERO_G_CURVATURE_MG_PER_C2 * 1e-3 * 9.0)
    assert back.reference_drift_bound(30.0) == pytest.approx(bound, rel=1e-9)
    assert back.reference_drift_bound(24.0) == pytest.approx(bound, rel=1e-9)


def test_a_file_without_the_coefficient_loads_as_before(model, tmp_path):
    path = tmp_path / "cal.toml"
    _file_calibration(model).write(path)
    assert "tempco" not in path.read_text()
    back = read(path, model)
    assert back.imu_level_tempco is None and back.imu_level_tempco_sigma is None
    assert back.level_at(35.0) == back.imu_level
    assert np.array_equal(back.imu_correction(model, 35.0), back.imu_correction(model))
    assert back.reference_drift_bound(33.0) == pytest.approx(math.atan(ZERO_G_TEMPCO_MG_PER_C * 1e-3 * 6.0))


@pytest.mark.parametrize("edit,message", [
    (lambda t: t.replace("level_pitch_tempco_sigma_deg_per_C = 0.005200\n", ""),
     "imu.level_pitch_tempco_sigma_deg_per_C is missing"),
    (lambda t: t.replace("level_roll_tempco_sigma_deg_per_C = 0.004100", "level_roll_tempco_sigma_deg_per_C = 0"),
     "imu.level_roll_tempco_sigma_deg_per_C = 0.0: expected above 0"),
    (lambda t: t.replace("level_roll_tempco_deg_per_C = 0.012300", "level_roll_tempco_deg_per_C = 0.5"),
     "imu.level_roll_tempco_deg_per_C = 0.5: expected within +-0.3 deg/C"),
], ids=["one-missing", "zero-sigma", "too-large"])
def test_bad_coefficients_are_refused(model, tmp_path, edit, message):
    cal = _file_calibration(model, imu_level_tempco=(D(0.0123), D(-0.0045)),
                            imu_level_tempco_sigma=(D(0.0041), D(0.0052)))
    path = tmp_path / "cal.toml"
    path.write_text(edit(cal.to_toml()))
    with pytest.raises(CalibrationFileError, match=message.replace("+", r"\+").replace(".", r"\.")):
        read(path, model)
