"""The joint probes before "beyond reach" on the 3-DOF twin (models/freenove_big_hexapod.toml,
as drawn, 38 deg): a femur jammed where it stands is found by its leg's probes and the run is a
fault naming it, every other leg's probe moving the body, the pose back where it was before
the probes.

``--fault servo-stall`` cannot jam a femur here: it jams the joint whose own turn in the first
move raises its foot most, and the first move is the first probe, which turns one femur alone
and down (docs/faults.md). The jam here is the test's own fault, registered beside the twin's
for this test only: LR's femur, blocked at the first move where it stands (what
``servo-stall`` does to a femur on a body path's first step), probed last (the most level
pose moves it least)."""

from __future__ import annotations

import csv
import math

import pytest

from conftest import ROOT
from hexopt.robot.model import load_model
from hexopt.sim import faults as twin_faults

JAMMED = "LR.femur"


class _FemurJam(twin_faults.Fault):
    """:data:`JAMMED` blocked where it stands from the first move on."""

    name = "femur-jam"

    def step(self, twin, fs):
        if self.fired_at is not None or fs.first_move_t is None:
            return
        bank = twin.servos
        i = next(k for k, cal in enumerate(bank.calibrations) if cal.name == JAMMED)
        bank.blocked[i] = True
        self._fire(twin.time, f"{JAMMED} jammed at {math.degrees(bank.angle[i]):.2f} deg")


@pytest.fixture
def femur_jam(monkeypatch):
    spec = twin_faults.FaultSpec("femur-jam", f"{JAMMED} jammed at the first move", _FemurJam, "fault",
                                 ("servo",))
    monkeypatch.setitem(twin_faults.FAULTS, "femur-jam", spec)
    return "femur-jam"


def test_a_jammed_femur_is_found_by_the_probes_and_named(tmp_path, freenove_build, femur_jam):
    from hexopt.sim.level_run import run_on_twin

    model = load_model(ROOT / "models" / "freenove_big_hexapod.toml")
    log = tmp_path / "run.csv"
    run = run_on_twin(model, inclination=math.radians(38.0), yaw=math.radians(-57.6), seed=0, ideal=True,
                      faults=(femur_jam,), log_path=str(log))
    assert run.faults[0]["detail"].startswith(JAMMED)
    s = run.summary
    assert s.outcome == "fault", s.message
    assert f"probing the joints before giving up, {JAMMED} moved by" in s.message
    with open(log, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["event"] != "sample"]
    probes = [r["detail"] for r in rows if r["event"] == "probe"]
    assert sorted(p.split()[0] for p in probes) == sorted(f"{n}.femur" for n in model.leg_names)
    fractions = {p.split()[0]: float(p.split("(")[-1].split("%")[0]) for p in probes}
    assert fractions.pop(JAMMED) < 10.0 and min(fractions.values()) >= 30.0, probes
    commands = [r["detail"] for r in rows if r["event"] == "command"]
    assert "the pose before the probes" in commands[-1]  # back where it was, nothing after
    assert [r["event"] for r in rows][-2:] == ["fault", "end"]
