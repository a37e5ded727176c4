"""The PCA9685 boards' clocks in the calibration: the measurement model's clock term against the
pulse arithmetic done by hand, the fit finding a board's clock from the knees' offsets, the
``[controller]`` table of the file (round trip, old files, bad values), and what the driver is
given for it (:mod:`hexopt.calibration.clock`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hexopt
from conftest import ROOT
from hexopt.calibration import clock
from hexopt.calibration import observation as ob
from hexopt.calibration import plan as pl
from hexopt.calibration.estimate import Measurement, estimate
from hexopt.calibration.file import CalibrationFileError, read
from hexopt.calibration.result import calibration_from

PCA = ROOT / "models" / "paper_hexapod_pca9685.toml"


@pytest.fixture(scope="module")
def pca():
    return hexopt.load_model(PCA)


@pytest.mark.parametrize("error", [-0.05, 0.03])
def test_the_clock_term_is_the_pulse_emitted_shorter_by_the_clock(pca, error):
    """A pulse p commanded through a board whose clock runs (1 + e) times fast comes out as
    p / (1 + e): the angle that pulse stands for, by the servo's own calibration."""
    theta = ob.nominal_parameters(pca)
    theta[ob.CLOCK] = error
    for leg in pca.legs:
        for cal in (leg.knee_servo, leg.hip_servo):
            for angle in (cal.neutral_angle - 0.3, cal.neutral_angle, cal.neutral_angle + 0.2):
                emitted = cal.pulse_us(angle) / (1 + error)
                assert ob.commanded_through_clock(pca, cal, angle, theta) == pytest.approx(cal.angle_rad(emitted), abs=1e-12)


def test_a_maestro_model_has_no_clock_term(model):
    assert ob.clock_boards(model) == 0 and len(ob.nominal_parameters(model)) == ob.N_PARAMS
    assert ob.parameter_names(model) == ob.PARAMETERS
    cal = model.legs[0].knee_servo
    assert ob.commanded_through_clock(model, cal, 1.1, ob.nominal_parameters(model) + [0.05]) == 1.1


def _measurements(model, theta):
    """Noise-free readings of the whole plan (stand and floor, both headings), 0.01 deg each."""
    se = math.radians(0.01)
    out = [Measurement(*model.stance(), h, *ob.stand_reading(model, h, theta), se, (False,) * 6, on_stand=True)
           for h in pl.HEADINGS]
    for h in pl.HEADINGS:
        for p in pl.plan(model):
            out.append(Measurement(p.knees, p.hips, h, *ob.predicted_reading(model, p.knees, p.hips, h, theta, p.support),
                                   se, p.support))
    return out


def test_the_fit_finds_a_boards_clock_from_the_knees_offsets(pca):
    """A board 4 % fast and small knee errors of the servos' own: the fit's clock is within 2σ
    of it and its σ under 1 %, far inside the ±5 % prior; the knees' own offsets come out small
    (without the clock term they would be the clock's 5.7 deg)."""
    truth = np.array(ob.nominal_parameters(pca))
    truth[ob.CLOCK] = 0.04
    truth[ob.OFFSET] = np.radians([0.5, -0.3, 0.2, -0.6, 0.4, 0.1])
    truth[ob.GAIN] = [1.02, 0.99, 1.01, 0.98, 1.0, 1.01]
    truth[ob.LEVEL] = np.radians([0.8, -1.1])
    est = estimate(pca, _measurements(pca, truth), stop_point_noise=False)
    e, sigma = est.theta[ob.CLOCK], est.sigma[ob.CLOCK]
    assert abs(e - 0.04) < 2 * sigma and sigma < 0.01
    assert np.abs(np.degrees(est.theta[ob.OFFSET])).max() < 2.5
    cal = calibration_from(pca, est, temperature_c=25.0, method="test")
    assert cal.clock_factor == pytest.approx((1 + e,)) and cal.clock_factor_sigma == pytest.approx((sigma,))


def _calibration(pca, factor=1.045, sigma=0.006):
    from hexopt.calibration.file import Calibration

    legs = pca.leg_names
    return Calibration(pca.sha256, pca.name, "2026-12-23T00:00:00+00:00", "test", 25.0, (0.01, -0.02),
                       (0.001, 0.001), {n: 1.0 for n in legs}, {n: 0.02 for n in legs}, {n: 0.0 for n in legs},
                       {n: 0.01 for n in legs}, clock_factor=(factor,), clock_factor_sigma=(sigma,))


def test_the_clock_round_trips_and_a_file_without_it_loads(pca, tmp_path):
    cal = _calibration(pca)
    path = tmp_path / "c.toml"
    cal.write(path)
    assert "[controller]\n" in path.read_text()
    back = read(path, pca)
    assert back.clock_factor == pytest.approx((1.045,)) and back.clock_factor_sigma == pytest.approx((0.006,))
    old = dataclasses.replace(cal, clock_factor=None, clock_factor_sigma=None)
    assert "[controller]" not in old.to_toml()
    path.write_text(old.to_toml())
    assert read(path, pca).clock_factor is None


@pytest.mark.parametrize("table,words", [
    ("clock_factor = [1.5]\nclock_factor_sigma = [0.006]", ["controller.clock_factor = 1.5 is outside [0.8, 1.2]"]),
    ("clock_factor = [1.04, 1.0]\nclock_factor_sigma = [0.006, 0.006]", ["controller.clock_factor", "expected 1 number"]),
    ("clock_factor = [1.04]", ["controller.clock_factor_sigma", "got None"]),
    ("clock_factor = [1.04]\nclock_factor_sigma = [-0.1]", ["controller.clock_factor_sigma = -0.1 is outside"]),
    ('clock_factor = ["fast"]\nclock_factor_sigma = [0.006]', ["controller.clock_factor", "finite number"]),
    ("clock_factor = [1.04]\nclock_factor_sigma = [0.006]\noscillator_hz = 26e6", ["controller.oscillator_hz: unknown key"]),
])
def test_a_bad_clock_is_one_error_naming_the_file_and_the_key(pca, tmp_path, table, words):
    text = _calibration(pca).to_toml()
    start = text.index("[controller]")
    end = text.index("\n[", start + 1)
    path = tmp_path / "bad.toml"
    path.write_text(text[:start] + "[controller]\n" + table + "\n" + text[end:])
    with pytest.raises(CalibrationFileError) as info:
        read(path, pca)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    for w in words:
        assert w in message


def test_a_clock_for_a_maestro_model_is_refused(model, pca, tmp_path):
    text = _calibration(pca).to_toml()
    path = tmp_path / "m.toml"
    path.write_text(text.replace(pca.sha256, model.sha256))
    with pytest.raises(CalibrationFileError, match="controller.clock_factor: model 'paper_hexapod' has no PCA9685"):
        read(path, model)


def test_the_driver_runs_a_calibrated_board_at_its_clock_and_knows_how_well(pca):
    assert clock.driver_clock(pca) == {"oscillator_hz": [25e6], "clock_tolerance": [0.05]}
    got = clock.driver_clock(pca, _calibration(pca, 1.045, 0.006))
    assert got["oscillator_hz"] == pytest.approx([25e6 * 1.045])
    assert got["clock_tolerance"] == pytest.approx([3 * 0.006 / 1.045])


def test_an_uncalibrated_clock_cuts_the_knee_range_and_says_so(pca):
    """±5 % on the reference robot's [1220, 1780] us knee limits leaves [1281, 1691] us: full
    extension (37 deg: 1270 us on the left, 1730 us on the right) cannot be commanded."""
    kw = clock.driver_clock(pca)
    limited, cut = clock.clock_limited(pca, kw["clock_tolerance"], kw["oscillator_hz"])
    knee = limited.leg("LF").knee_servo
    count = 1e6 * 122 / 25e6
    assert knee.min_us == pytest.approx(math.ceil(1220 * 1.05 / count) * count)
    assert knee.max_us == pytest.approx(math.floor(1780 * 0.95 / count) * count)
    lo, hi = limited.knee_limits("RR")
    assert math.degrees(lo) > 40.0 and limited.knee_limits("LF")[0] > pca.knee_limits("LF")[0]
    note = clock.clock_note(pca, kw["clock_tolerance"], cut)
    assert "uncalibrated" in note and "LF.knee to [" in note and "hexopt calibrate" in note and "\n" not in note
    calibrated = _calibration(pca)
    kw = clock.driver_clock(pca, calibrated)
    limited, cut = clock.clock_limited(pca, kw["clock_tolerance"], kw["oscillator_hz"])
    assert all(limited.knee_limits(n)[0] == pca.knee_limits(n)[0] for n in pca.leg_names)  # full extension kept


def test_a_run_notes_the_cut_before_anything_moves_on_a_pca9685_only(model, pca):
    assert clock.run_note(model) is None  # a Maestro: a crystal
    assert clock.run_note(pca).startswith("PCA9685 clock uncalibrated (its oscillator known to +-5 %)")
    assert clock.run_note(pca, _calibration(pca, 1.0, 0.0005)) is None
