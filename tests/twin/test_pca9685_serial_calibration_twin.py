"""``hexopt calibrate --sim`` on the Freenove robot on its two PCA9685 boards, as built, on a build
whose clocks stand every joint far off the plan (build 2: 0x40 +3.0 %, 0x41 −3.5 %, every
femur and tibia 5-6° off before calibration), two ways:

- as the reference model wires it (``[controller] clock_probes``): each board's clock timed on
  its GPIO line before the first pose, the boards run at it, and the file's clock within
  1e-4 of the truth (the host's crystal, ±50 ppm, is most of it);
- without the probe wires (the same file less ``clock_probes``): the clocks fitted from the tilt
  alone; with the feet set down anew after each body move the fit describes the robot (under
  the residual gate, the file written) and finds each board's clock within 3σ, the two in the
  right order (without re-seating this robot was refused: 2.2σ at run seed 0, both clocks 7 %
  off, the wrong way: docs/calibration.md, "3-DOF legs on PCA9685 boards")."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from conftest import ROOT
from hexopt.calibration.estimate import RESIDUAL_GATE

PCA9685_MODEL = ROOT / "models" / "freenove_big_hexapod_pca9685.toml"

pytestmark = pytest.mark.slow


def _without_probes(tmp):
    text = PCA9685_MODEL.read_text()
    start = text.index("clock_probes = [")
    path = tmp / "freenove_big_hexapod_pca9685_unwired.toml"
    path.write_text(text[:start] + text[text.index("]\n", start) + 2:])
    return path


@pytest.fixture(scope="module", params=["timed", "fitted"])
def report(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(f"pca9685_cal_{request.param}")
    model = PCA9685_MODEL if request.param == "timed" else _without_probes(tmp)
    r = subprocess.run([sys.executable, "-m", "hexopt", "calibrate", "--sim", "--model", str(model),
                        "--build-seed", "2", "--seed", "100", "-o", str(tmp / "cal.toml"),
                        "--json", str(tmp / "cal.json")],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (tmp / "cal.toml").is_file()
    return request.param, json.loads((tmp / "cal.json").read_text()), r.stdout


def test_the_fit_describes_the_robot(report):
    rms = float(re.search(r"rms residual ([0-9.]+) sigma", report[2]).group(1))
    assert rms < RESIDUAL_GATE


def test_each_boards_clock_is_found(report):
    how, rep, out = report
    est, sig, truth = (rep[k]["clock_factor"] for k in ("estimate", "uncertainty", "truth"))
    assert len(est) == len(truth) == 2
    if how == "timed":
        assert "timed on /dev/gpiochip0 line 5" in out and "timed on /dev/gpiochip0 line 6" in out
        for e, s, t in zip(est, sig, truth):
            assert abs(e - t) < 1e-4 and s < 1e-4, (e, s, t)
        return
    assert "timed on" not in out
    for e, s, t in zip(est, sig, truth):
        assert abs(e - t) <= 3 * s, (e, s, t)
    # the boards' clocks differ by 6.5 %: the fit must at least order them
    assert (est[0] - est[1]) * (truth[0] - truth[1]) > 0
