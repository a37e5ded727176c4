"""The calibration's ``[fit] rms_residual_sigma`` (optional, format 2): its round trip, old files
without it, bad values refused in one line naming the file and the key, and the warning a fit
above FIT_WARNING_SIGMA gets in the file, from ``fit_note`` and in the JSON report."""

from __future__ import annotations

import dataclasses

import pytest

from conftest import ROOT
from calibration_cases import assert_table_refused
from format_fingerprints import GOLDEN_CALIBRATION
from hexopt.calibration.file import FIT_WARNING_SIGMA, read
from hexopt.calibration.result import report

GOLDEN = ROOT / GOLDEN_CALIBRATION


def test_a_file_without_the_fit_still_loads_and_warns_of_nothing(model):
    cal = read(GOLDEN, model)
    assert cal.fit_rms_residual is None and cal.fit_note() is None
    assert "fit_rms_residual_sigma" not in report(cal)


@pytest.mark.parametrize("rms,warned", [(0.93, False), (FIT_WARNING_SIGMA, False), (1.71, True)])
def test_the_fit_round_trips_and_a_loose_one_says_so(model, tmp_path, rms, warned):
    cal = dataclasses.replace(read(GOLDEN, model), fit_rms_residual=rms)
    path = tmp_path / "cal.toml"
    cal.write(path)
    text = path.read_text(encoding="utf-8")
    assert "\n[fit]\n" in text and f"rms_residual_sigma = {rms:.4f}\n" in text
    assert ("# above 1.5 sigma: the model describes this robot only approximately" in text) == warned
    again = read(path, model)
    assert again.fit_rms_residual == pytest.approx(rms) and again.to_toml() == cal.to_toml()
    note = again.fit_note()
    assert (note is not None) == warned
    if warned:
        assert note.startswith("the calibration's fit left 1.71 sigma rms of residual (above 1.5)") and "\n" not in note
    r = report(again)
    assert r["fit_rms_residual_sigma"] == pytest.approx(rms) and r["fit_describes_robot"] is (not warned)


@pytest.mark.parametrize("table,match", [
    ("rms_residual_sigma = -0.1\n", r"cal\.toml: fit\.rms_residual_sigma = -0\.1 is outside \[0, 100\]"),
    ("rms_residual_sigma = \"1.2\"\n", r"cal\.toml: fit\.rms_residual_sigma: expected a finite number"),
    ("rms_residual_sigma = 1.2\nposes = 60\n", r"cal\.toml: \[fit\] must be a table with rms_residual_sigma alone"),
], ids=["negative", "string", "unknown-key"])
def test_bad_fit_refused_in_one_line(model, tmp_path, table, match):
    assert_table_refused(model, tmp_path, "[fit]\n" + table, match)
