"""``hexopt envelope`` on a serial-3dof model: the steepest slope levelled with the feet where
they stand at each heading, printed, in the JSON, mirror symmetric as the model is, each edge
checked against IPOPT on its own; with --reposition the envelope with the feet repositioned
beside it, no lower at any heading; the 2-DOF-only options refused with one line."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

import hexopt
from conftest import ROOT, one_error_line
from hexopt.cli import main
from hexopt.levelling import serial_envelope as se
from hexopt.levelling.serial_nlp import solve_serial

FREENOVE = "models/freenove_big_hexapod.toml"


def test_the_envelope_of_a_3dof_model(tmp_path, capsys, freenove_build):
    out = tmp_path / "env.json"
    assert main(["envelope", FREENOVE, "--step", "90", "--json", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "steepest slope levelled with the feet where they stand" in printed
    doc = json.loads(out.read_text())
    assert doc["leg_kind"] == "serial-3dof" and doc["method"] == "nlp"
    assert doc["yaw_deg"] == [0.0, 90.0, 180.0, 270.0] and len(doc["binding"]) == 4
    incl = doc["max_inclination_deg"]
    # the model is mirror symmetric front to back and left to right
    assert incl[0] == pytest.approx(incl[2], abs=0.02) and incl[1] == pytest.approx(incl[3], abs=0.02)
    assert all(5.0 < i < math.degrees(se.MAX_INCLINATION) for i in incl)
    assert all(m > 0 for m in doc["stability_margin_mm"])
    model = hexopt.load_model(ROOT / FREENOVE)
    edge = math.radians(incl[1])  # the compiled path's edge, judged by IPOPT alone
    assert solve_serial(model, *se.stance_up(model, edge, math.pi / 2)).reachable
    assert not solve_serial(model, *se.stance_up(model, edge + 3 * se.RESOLUTION, math.pi / 2)).reachable


@pytest.mark.slow
def test_the_envelope_with_the_feet_repositioned(tmp_path, capsys, freenove_build):
    out = tmp_path / "env.json"
    assert main(["envelope", FREENOVE, "--step", "90", "--reposition", "--json", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "feet where they stand | feet repositioned" in printed and "feet repositioned (stepping first)" in printed
    doc = json.loads(out.read_text())
    moved = doc["reposition"]
    assert moved["yaw_deg"] == doc["yaw_deg"] == [0.0, 90.0, 180.0, 270.0]
    assert all(m >= f - math.degrees(se.RESOLUTION)
               for m, f in zip(moved["max_inclination_deg"], doc["max_inclination_deg"]))
    # uphill and downhill, left and right mirror each other (as the model does)
    incl = moved["max_inclination_deg"]
    assert incl[0] == pytest.approx(incl[2], abs=0.02) and incl[1] == pytest.approx(incl[3], abs=0.02)
    assert len(moved["feet_mm"][0]) == 6 and all(m >= 20.0 for m in moved["stability_margin_mm"])


@pytest.mark.parametrize("flag", [["--method", "fast"], ["--bench"]])
def test_the_rod_linkage_options_are_refused_with_one_line(flag):
    r = subprocess.run([sys.executable, "-m", "hexopt", "envelope", FREENOVE, *flag], capture_output=True,
                       text=True, cwd=ROOT, timeout=120)
    one_error_line(r, flag[0], FREENOVE)
