"""The levelling trace plot (hexopt/plotting/trace.py): the knee probes of a run that gave up
are drawn as probes (not as iterations), the title says the outcome and the tilt left, and a
twin run draws the twin's true attitude. The figure's artists are checked, not its pixels.

The fast tests of the same code are in tests/unit/plotting/test_trace_plot.py."""

from __future__ import annotations

import json

import math

import pytest

pytest.importorskip("matplotlib")

from hexopt.plotting.trace import trace_figure  # noqa: E402

LEGS = ("LF", "LM", "LR", "RF", "RM", "RR")
RAD = math.radians


def gids(ax, gid):
    return [a for a in ax.get_children() if a.get_gid() == gid]


def test_level_on_the_twin_plots_its_probes_outcome_and_truth(tmp_path, monkeypatch):
    """``hexopt level --sim --plot`` on the default robot (beyond its reach: it probes the knees
    its give-up budget allows, makes its two edge attempts and gives up): the figure gets the
    run's summary and the twin's truth."""
    pytest.importorskip("mujoco")
    import hexopt.plotting.trace as trace
    from hexopt.cli import main

    figures = []
    monkeypatch.setattr(trace, "plot_trace", lambda log, out, title="", **kw: figures.append(
        trace_figure(log, title, **kw)))
    code = main(["level", "--sim", "--plot", str(tmp_path / "p.png"), "--summary", str(tmp_path / "s.json")])
    assert code == 1 and len(figures) == 1
    s = json.loads((tmp_path / "s.json").read_text())
    fig = figures[0]
    title = fig._suptitle.get_text()
    assert (f"gave up after 3 iterations and 3 knee probes: {s['residual_tilt_deg']:.3f} deg of tilt left "
            f"(true tilt {s['true_tilt_deg']:.3f} deg, twin)") in title
    for ax in fig.axes:
        assert len(gids(ax, "probe")) == 3 and len(gids(ax, "command")) == 3
        (truth,) = gids(ax, "truth")
        assert len(truth.get_xdata()) > 500  # every 10 ms of the ~5.6 s run
