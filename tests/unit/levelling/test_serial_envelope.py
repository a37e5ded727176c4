"""hexopt.levelling.serial_envelope: the steepest slope the 3-DOF NLP levels at a heading, its
mirror heading's the same, and the printed table."""

from __future__ import annotations

import io
import math

import pytest

import hexopt
from conftest import ROOT
from hexopt.levelling import serial_envelope as se

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"


@pytest.fixture(scope="module")
def model():
    return hexopt.load_model(FREENOVE)


@pytest.mark.slow
def test_edge_is_levelled_below_and_not_above(model):
    row = se.envelope_row(model, math.radians(30.0))
    assert math.radians(10.0) < row.max_inclination < se.MAX_INCLINATION
    joints, up = se.stance_up(model, row.max_inclination, row.yaw)
    assert se.solve_serial(model, joints, up).reachable
    joints, up = se.stance_up(model, row.max_inclination + 2 * se.RESOLUTION, row.yaw)
    assert not se.solve_serial(model, joints, up).reachable
    mirror = se.envelope_row(model, math.radians(150.0))  # the model is mirror symmetric (x -> -x)
    assert mirror.max_inclination == pytest.approx(row.max_inclination, abs=2 * se.RESOLUTION)
    assert "limit" in row.binding or row.binding in ("stability margin", "body clearance", "torque")


def test_print(model):
    out = io.StringIO()
    se.print_serial_envelope(model, n_yaws=2, file=out)
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 and "yaw    0.0 deg" in lines[1] and "yaw  180.0 deg" in lines[2]
