"""What knows only hips and knees refuses a 3-DOF model with one line ("serial-3dof legs: not
yet supported by <what>"), exit 2, before anything would crash or touch hardware
(``hexopt design``: tests/unit/cli/test_design_cli.py)."""

from __future__ import annotations

import pytest

import hexopt
from conftest import ROOT
from hexopt.robot.leg_kinds import LegKindError, require_rod_linkage

FREENOVE = "models/freenove_big_hexapod.toml"


def test_the_refusal_lets_a_rod_linkage_model_through(model):
    require_rod_linkage(model, "anything")
    serial = hexopt.load_model(ROOT / FREENOVE)
    with pytest.raises(LegKindError, match="^serial-3dof legs: not yet supported by the test"):
        require_rod_linkage(serial, "the test")
    assert isinstance(LegKindError("x"), hexopt.ModelError)
