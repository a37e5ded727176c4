"""The calibration's measured dead bands: the optional ``[deadband.<leg>.<joint>]`` tables of
format 2, their round trip, old files without them, bad values refused in one line naming the
file and the key, and what the runner plans with (:meth:`Calibration.apply`: the measured band
plus two σ on the measured servos, the model's figure on the others)."""

from __future__ import annotations

import dataclasses

import pytest

from conftest import ROOT
from calibration_cases import assert_table_refused
from format_fingerprints import GOLDEN_CALIBRATION
from hexopt.calibration.file import DEADBAND_MARGIN_SIGMAS, read

GOLDEN = ROOT / GOLDEN_CALIBRATION
BANDS = {"LF.knee": (4.52, 0.21), "RF.knee": (8.25, 0.55)}


def test_a_file_without_bands_still_loads_and_keeps_the_models(model):
    cal = read(GOLDEN, model)
    assert cal.deadbands is None and cal.deadband("LF", "knee") is None
    applied, _ = cal.apply(model)
    assert [s.deadband_us for s in applied.servos] == [s.deadband_us for s in model.servos]


def test_the_bands_round_trip(model, tmp_path):
    cal = dataclasses.replace(read(GOLDEN, model), deadbands=BANDS)
    path = tmp_path / "cal.toml"
    cal.write(path)
    text = path.read_text(encoding="utf-8")
    assert "format_version = 2" in text
    assert "[deadband.LF.knee]\nband_us = 4.520\nband_sigma_us = 0.210\n" in text
    again = read(path, model)
    assert again.deadbands == BANDS
    assert again.deadband("RF", "knee") == (8.25, 0.55) and again.deadband("RF", "hip") is None
    assert again.to_toml() == cal.to_toml()


def test_apply_gives_the_measured_servos_their_band_and_the_others_the_models(model):
    cal = dataclasses.replace(read(GOLDEN, model), deadbands=BANDS)
    applied, _ = cal.apply(model)
    got = {s.name: s.deadband_us for s in applied.servos}
    assert got["LF.knee"] == pytest.approx(4.52 + DEADBAND_MARGIN_SIGMAS * 0.21)
    assert got["RF.knee"] == pytest.approx(8.25 + DEADBAND_MARGIN_SIGMAS * 0.55)
    others = {s.name: s.deadband_us for s in model.servos if s.name not in BANDS}
    assert {n: got[n] for n in others} == others


def test_the_runners_backoff_uses_the_measured_band(model):
    """The runner's dead-band approach (hexopt.servo.deadband) backs a small correction off by
    two of the servo's bands: the calibrated one on a measured knee, the model's elsewhere."""
    import numpy as np

    from hexopt.servo import ServoMap
    from hexopt.servo.deadband import BACKOFF_BANDS, DeadbandApproach

    cal = dataclasses.replace(read(GOLDEN, model), deadbands=BANDS)
    applied, _ = cal.apply(model)
    smap = ServoMap(applied)
    knees, hips = applied.stance()
    comp = DeadbandApproach(smap, knees, hips)
    target = knees + np.radians(0.1)  # a 1 µs correction: smaller than any band
    back, final = comp.plan(target, hips)
    assert back is not None
    exact = smap.pulses_us(target, hips)
    for leg, i in (("LF", 0), ("RF", 3), ("LM", 1)):
        servo = applied.servo(leg, "knee")
        band = servo.deadband_us
        assert band == pytest.approx(BANDS[f"{leg}.knee"][0] + 2 * BANDS[f"{leg}.knee"][1]
                                     if f"{leg}.knee" in BANDS else model.servo(leg, "knee").deadband_us)
        ch = servo.channel
        assert abs(back[ch] / 4 - exact[ch]) == pytest.approx(BACKOFF_BANDS * band, abs=0.25)


_E = "[deadband.LF.knee]\n"
_OK = "band_us = 4.0\nband_sigma_us = 0.2\n"


@pytest.mark.parametrize("table,match", [
    (_E + "band_us = 4.0\n", r"cal\.toml: deadband\.LF\.knee\.band_sigma_us is missing"),
    (_E + "band_us = 60.0\nband_sigma_us = 0.2\n", r"cal\.toml: deadband\.LF\.knee\.band_us = 60\.0 is outside"),
    (_E + _OK + "width = 1\n", r"cal\.toml: deadband\.LF\.knee\.width: unknown key"),
    ("[deadband.XX.knee]\n" + _OK, r"cal\.toml: deadband\.XX: expected a leg"),
    ("[deadband.LF.femur]\n" + _OK, r"cal\.toml: deadband\.LF\.femur: expected a table for a joint"),
    (_E + "band_us = \"4\"\nband_sigma_us = 0.2\n", r"cal\.toml: deadband\.LF\.knee\.band_us: expected a finite number"),
], ids=["missing-sigma", "out-of-range", "unknown-key", "unknown-leg", "unknown-joint", "string"])
def test_bad_bands_refused_in_one_line(model, tmp_path, table, match):
    assert_table_refused(model, tmp_path, table, match)


def test_recorded_bands_reach_the_file(model):
    """calibration_from keeps the servos the recording measured, not the ones it could not."""
    from hexopt.calibration.deadband import BandEstimate
    from hexopt.calibration.deadband_run import ServoBand
    from hexopt.calibration.result import measured_deadbands

    bands = [ServoBand("LF.knee", BandEstimate(4.5, 0.2, 4000.0, 8, 4)), ServoBand("LM.knee", None, "no move seen")]
    assert measured_deadbands(bands) == {"LF.knee": (4.5, 0.2)}
    assert measured_deadbands([]) is None
