"""The layers that know only hips and knees refuse a 3-DOF model with one line
("serial-3dof legs: not yet supported by <what>"), exit 2, before anything would crash or
touch hardware; the servo map, which takes joints by name, drives it."""

from __future__ import annotations

import subprocess
import sys

import pytest

import hexopt
from conftest import ROOT, one_error_line
from hexopt.robot.leg_kinds import LegKindError, require_rod_linkage

FREENOVE = "models/freenove_big_hexapod.toml"


@pytest.mark.parametrize("argv,what", [
    (["-m", "hexopt", "plot-leg", FREENOVE, "-o", "{tmp}/leg.png"], "hexopt plot-leg"),
], ids=["plot-leg"])
def test_a_3dof_model_is_refused_with_one_line(tmp_path, argv, what):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    r = subprocess.run([sys.executable, *argv], capture_output=True, text=True, cwd=ROOT, timeout=120)
    one_error_line(r, f"serial-3dof legs: not yet supported by {what}", FREENOVE)
    assert not any(tmp_path.iterdir())  # nothing written


def test_the_refusal_lets_a_rod_linkage_model_through(model):
    require_rod_linkage(model, "anything")
    serial = hexopt.load_model(ROOT / FREENOVE)
    with pytest.raises(LegKindError, match="^serial-3dof legs: not yet supported by the test"):
        require_rod_linkage(serial, "the test")
    assert isinstance(LegKindError("x"), hexopt.ModelError)
