"""``hexopt calibrate`` on the PCA9685 twin (models/paper_hexapod_pca9685.toml, as built, build
seed 0: its board's clock 4.9 % fast), and ``hexopt level`` with what it wrote.

The procedure drives the boards through their capabilities (no speed limit: the host ramps;
no moving flag: a move ends with the ramp; :mod:`hexopt.calibration.procedure`), inside the
pulse limits shrunk by the uncalibrated clock's ±5 %. The fit finds the board's clock
(``[controller] clock_factor``), and the calibrated run drives the board at it (docs/pca9685.md,
"Calibrating a PCA9685 robot")."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import pytest

import hexopt
from conftest import ROOT
from hexopt.calibration.file import read

PCA_MODEL = ROOT / "models" / "paper_hexapod_pca9685.toml"


def hexopt_cli(*args):
    return subprocess.run([sys.executable, "-m", "hexopt", *args], capture_output=True, text=True,
                          cwd=ROOT, stdin=subprocess.DEVNULL, timeout=600)


@pytest.fixture(scope="module")
def pca_calibration(tmp_path_factory):
    """``hexopt calibrate --sim`` on the PCA9685 model: (the file, the run's stdout)."""
    pytest.importorskip("mujoco")
    out = tmp_path_factory.mktemp("pca") / "p.toml"
    r = hexopt_cli("calibrate", "--sim", "--model", str(PCA_MODEL), "-o", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout


@pytest.mark.slow
def test_hexopt_calibrate_writes_a_calibration_of_the_pca9685_twin(pca_calibration):
    """No refusal: the whole plan on the boards, a fit that explains its measurements to their
    noise, and a file that reads back against the PCA9685 model. The clock (4.9 % fast) is found
    within 2σ, σ under 1 %; the knees' own gains are left (the truth's are within 5 % of 1)."""
    out, stdout = pca_calibration
    fit = re.search(r"fit: (\d+) poses, rms residual ([\d.]+) sigma", stdout)
    assert fit, stdout
    assert int(fit.group(1)) == 24
    assert float(fit.group(2)) < 1.5
    assert "not yet supported" not in stdout
    assert "note: PCA9685 clock uncalibrated" in stdout and "PCA9685 board 0 (0x40): clock factor" in stdout
    cal = read(out, hexopt.load_model(PCA_MODEL))
    assert cal.model_name == "paper_hexapod_pca9685"
    (k,), (sigma,) = cal.clock_factor, cal.clock_factor_sigma
    assert abs(k - 1.0488587) < 2 * sigma and sigma < 0.01
    assert all(0.93 < g < 1.07 for g in cal.knee_gain.values())


@pytest.mark.slow
def test_hexopt_level_on_the_pca9685_twin_uses_the_calibration(pca_calibration, pca9685_model, tmp_path):
    """The Fig. 7 run with the calibration: it is named in the summary, the board runs at its
    clock and the limits shrink by its 3σ only, and the body levels within the band in one
    iteration — the band is on roll and on pitch, and the twin's true roll and pitch are each
    inside it (build seed 0: −0.21°, −0.23°, 0.31° of tilt) —; uncalibrated the ±5 % cuts the
    knees' range and it gives up (3.60°): docs/pca9685.md."""
    out, _ = pca_calibration
    tilts = {}
    for name, extra in (("calibrated", ("--calibration", str(out))), ("uncalibrated", ())):
        summary = tmp_path / f"{name}.json"
        r = hexopt_cli("level", "--sim", "--model", str(PCA_MODEL), *extra, "--summary", str(summary))
        s = json.loads(summary.read_text())
        assert s["outcome"] in ("done", "gave_up"), r.stdout + r.stderr
        tilts[name] = s["true_tilt_deg"]
        if name == "calibrated":
            assert s["calibration"] == str(out)
            assert s["outcome"] == "done" and s["iterations"] == 1
            assert abs(s["true_roll_deg"]) < 0.3 and abs(s["true_pitch_deg"]) < 0.3, s
            assert not any("uncalibrated" in n for n in s["calibration_notes"])
        else:
            assert any("PCA9685 clock uncalibrated" in n for n in s["calibration_notes"])
    assert tilts["calibrated"] < 0.3 * math.sqrt(2) and 10 * tilts["calibrated"] < tilts["uncalibrated"]
