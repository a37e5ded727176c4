"""``hexopt walk`` on the twin of the Freenove 3-DOF robot (hexopt.walking.serial_walker): the
command line walks it on the flat and on 5 deg, as drawn and as built, the distance the twin's
truth measured against the gait's odometry, the body upright and its true tilt; every logged
tick's 18 joints inside their limits and turning no more than a servo does in a tick; the
refusals in one line before anything moves; a fault struck while the legs walk stops the walk
there. Each walk is 2-5 s of simulated walking at 6 cm/s.

The 2-DOF walk's tests are tests/twin/test_walking_twin.py."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math

import numpy as np
import pytest

from conftest import ROOT, one_error_line

FREENOVE = "models/freenove_big_hexapod.toml"

pytestmark = pytest.mark.slow


def hexopt_cli(*args):
    """``hexopt ARGS`` in process from the repository root: (exit code, stdout, stderr)."""
    from hexopt.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(ROOT), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code
    return type("R", (), {"returncode": code, "stdout": out.getvalue(), "stderr": err.getvalue()})()


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _joints(model, row) -> np.ndarray:
    """A log row's joints, (6, 3) rad."""
    return np.radians([[float(row[f"{j}_{n}_deg"]) for j in model.joint_names] for n in model.leg_names])


@pytest.mark.parametrize("slope,built", [(0.0, False), (5.0, False), (5.0, True)],
                         ids=["flat-as-drawn", "5deg-as-drawn", "5deg-as-built"])
def test_the_cli_walks_the_3dof_twin_upright_and_level(freenove_build, tmp_path, slope, built):
    pytest.importorskip("mujoco")
    from hexopt.walking.serial_plan import max_tick_step

    model, _ = freenove_build
    log, summary = tmp_path / "w.csv", tmp_path / "w.json"
    r = hexopt_cli("walk", "--sim", "--model", FREENOVE, "--slope", slope, "--speed", 0.06, "--distance", 0.12,
                   "--log", log, "--summary", summary, *(() if built else ("--ideal",)))
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads(summary.read_text())
    assert s["outcome"] == "done" and not s["fell"] and not s["body_touched_ground"], s["message"]
    assert s["odometry_m"] == pytest.approx(0.12)
    # the twin's truth against the gait's odometry: the feet do not slide the walk away
    assert 0.9 * s["odometry_m"] <= s["distance_m"] <= 1.02 * s["odometry_m"], s["distance_m"]
    assert s["stride_mm"] == pytest.approx(60.0) and s["period_s"] == pytest.approx(2.0)
    assert s["tilt_max_deg"] < 1.5  # what the IMU saw
    # as drawn the body is level in truth; as built the uncalibrated IMU's level reference is
    # off by ~2 deg on this build (hexopt level leaves 2.1 deg too: no 3-DOF calibration yet)
    assert s["true_tilt_max_deg"] < (3.0 if built else 0.5), s["true_tilt_max_deg"]
    rows = _rows(log)
    walk = [r for r in rows if r["event"] == "walk"]
    assert len(walk) == 1 and "tripod gait" in walk[0]["detail"]
    ticks = [_joints(model, r) for r in rows if r["gait_phase"] == "walk" and r["event"] == "sample"]
    assert len(ticks) > 100
    q = np.array(ticks)
    for i, leg in enumerate(model.legs):
        for k, j in enumerate(leg.joint_names):
            lo, hi = leg.limits(j)
            assert lo - 1e-6 <= q[:, i, k].min() and q[:, i, k].max() <= hi + 1e-6, (leg.name, j)
    assert np.abs(np.diff(q, axis=0)).max() <= max_tick_step(model) + 1e-6
    assert {r["swing_leg"] for r in rows if r["gait_phase"] == "walk"} >= {"LF+LR+RM", "LM+RF+RR"}  # model order
    assert [r["event"] for r in rows][-2:] == ["done", "end"]
    from hexopt.record import EVENTS

    assert {r["event"] for r in rows} - {"sample"} <= set(EVENTS)  # every event a documented one


def test_a_3dof_walk_refuses_the_ramp_and_a_speed_beyond_its_servos(freenove_build, tmp_path):
    pytest.importorskip("mujoco")
    r = hexopt_cli("walk", "--sim", "--model", FREENOVE, "--terrain", "ramp", "--log", tmp_path / "ramp.csv")
    one_error_line(r, "--terrain ramp: not for serial-3dof legs", FREENOVE)
    assert not (tmp_path / "ramp.csv").exists()
    log = tmp_path / "fast.csv"
    r = hexopt_cli("walk", "--sim", "--model", FREENOVE, "--speed", 0.2, "--log", log)
    one_error_line(r, "turns", "in a tick, more than the", "at --speed 0.2 m/s; the tripod walks at most")
    events = [row["event"] for row in _rows(log) if row["event"] != "sample"]
    assert events[-2:] == ["fault", "end"] and "command" not in events  # nothing moved


@pytest.mark.parametrize("fault, said", [("maestro-home", "reported Serial protocol error while walking"),
                                         ("maestro-unplug", "Maestro")], ids=["maestro-home", "maestro-unplug"])
def test_a_fault_while_the_3dof_legs_walk_stops_the_walk(freenove_build, tmp_path, monkeypatch, fault, said):
    """Struck 7 s after the first move (past the levelling and the placing, in the ticks)."""
    pytest.importorskip("mujoco")
    import hexopt.sim.faults as faults

    monkeypatch.setattr(faults, "MID_RUN_DELAY_S", 7.0)
    log, summary = tmp_path / "w.csv", tmp_path / "w.json"
    r = hexopt_cli("walk", "--sim", "--ideal", "--model", FREENOVE, "--speed", 0.06, "--distance", 0.3,
                   "--fault", fault, "--log", log, "--summary", summary)
    one_error_line(r, said)
    s = json.loads(summary.read_text())
    assert s["outcome"] == "fault" and not s["fell"], s["message"]
    assert 0.0 < s["odometry_m"] < 0.3 and s["walk_s"] > 0
    rows = _rows(log)
    fault_row = next(r for r in rows if r["event"] == "fault")
    assert fault_row["gait_phase"] == "walk"
    assert [r["event"] for r in rows][-1] == "end"
    assert math.isfinite(float(fault_row["tibia_RR_deg"]))
