"""The first correction's turn (:mod:`hexopt.bench.first_turn`): the fraction of the first tilt
a command took away and what it left across, from two IMU readings; the log sink that finds
those readings; the figures over a population."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexopt.bench import first_turn as ft


@pytest.mark.parametrize("before, after, fraction, across", [
    ((0.1, 0.0), (0.0, 0.0), 1.0, 0.0),        # all of it
    ((0.1, 0.0), (0.005, 0.0), 0.95, 0.0),     # 5 % short
    ((0.0, -0.1), (0.0, 0.005), 1.05, 0.0),    # 5 % past level
    ((0.1, 0.0), (0.0, 0.003), 1.0, 0.003),    # sideways, counter-clockwise of the tilt
    ((0.0, 0.1), (0.003, 0.0), 1.0, -0.003),   # clockwise
])
def test_turn_of_known_readings(before, after, fraction, across):
    f, x = ft.first_turn(before, after)
    assert f == pytest.approx(fraction) and x == pytest.approx(across, abs=1e-15)


def test_level_before_has_no_turn():
    assert ft.first_turn((0.0, 0.0), (0.01, 0.0)) is None


@given(st.floats(0.01, 0.3), st.floats(-math.pi, math.pi), st.floats(0.5, 1.5), st.floats(-0.01, 0.01))
def test_turn_is_the_same_at_every_heading(size, heading, fraction, across):
    """Readings made from a fraction and an across part give them back, whichever way the
    first tilt points."""
    u = np.array([math.cos(heading), math.sin(heading)])
    before = size * u
    after = (1.0 - fraction) * before + across * np.array([-u[1], u[0]])
    f, x = ft.first_turn(before, after)
    assert f == pytest.approx(fraction, abs=1e-9) and x == pytest.approx(across, abs=1e-12)


def _feed(sink, rows):
    for event, roll, pitch in rows:
        sink.write(0.0, roll, pitch, 0, (), (), event, "")


def test_sink_takes_the_readings_around_the_first_command():
    sink = ft.FirstMove()
    _feed(sink, [("levelling", math.nan, math.nan), ("measure", 0.12, 0.05), ("solve", 0.12, 0.05),
                 ("command", math.nan, math.nan), ("servos_stopped", math.nan, math.nan),
                 ("measure", 0.006, 0.0025), ("command", math.nan, math.nan), ("measure", 0.0, 0.0)])
    assert sink.before == (0.12, 0.05) and sink.after == (0.006, 0.0025)
    fig = sink.figures()
    assert fig["first_turn"] == pytest.approx(0.95) and fig["first_turn_across_deg"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("rows", [
    [("measure", 0.1, 0.0), ("done", 0.1, 0.0)],                                     # no command
    [("measure", 0.1, 0.0), ("command", 0, 0), ("fault", 0, 0)],                    # not measured
    [("measure", 0.1, 0.0), ("probe", 0, 0), ("command", 0, 0), ("measure", 0, 0)],  # probed first
    [("measure", 0.1, 0.0), ("command", 0, 0), ("probe", 0, 0), ("measure", 0, 0)],  # probed between
])
def test_sink_leaves_the_figure_out(rows):
    sink = ft.FirstMove()
    _feed(sink, rows)
    assert sink.figures() == {"first_turn": None, "first_turn_across_deg": None}


def test_population_figures_and_table():
    rows = [{"first_turn": f, "first_turn_across_deg": x} for f, x in
            [(0.9, 0.1), (1.0, -0.1), (1.1, 0.1), (1.0, -0.1)]] + [{"first_turn": None}]
    s = ft.summarise(rows)
    assert s["first_turn_runs"] == 4 and s["first_turn_median"] == pytest.approx(1.0)
    assert s["first_turn_p05"] == pytest.approx(np.percentile([0.9, 1.0, 1.0, 1.1], 5))
    assert s["first_turn_across_deg_rms"] == pytest.approx(0.1)
    table = ft.format_table({"as built": {"bands": {"0.3": s, "0.035": ft.summarise([])}}})
    assert "1.000 (0.915-1.085)" in table and "+-0.035" not in table
    assert ft.format_table({"as built": {"bands": {"0.3": ft.summarise([])}}}) == ""
