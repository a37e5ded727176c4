"""``python -m hexopt.bench.joint_probe``: its table from made-up results (a judged fraction
printed, one too small to judge in brackets, a leg with no end inside its limits a dash, the
judged range over the judged ones only) and its bad input as one ``error:`` line, exit 2,
before any twin runs. No MuJoCo."""

from __future__ import annotations

import math

import pytest

from conftest import ROOT
from hexopt.bench import joint_probe as jp
from hexopt.robot.model import load_model


def _probe(fraction, size_deg=0.3, stderr_deg=0.03):
    size = math.radians(size_deg)
    return {"leg": "?", "joint": "tibia", "steps": (0.1, -0.1), "foot_z": (-1e-3, 1e-3),
            "along": fraction * size, "size": size, "fraction": fraction, "stderr": math.radians(stderr_deg)}


def test_the_table_judges_as_the_femur_probes_do():
    model = load_model(ROOT / "models" / "freenove_big_hexapod.toml")
    probes = [_probe(0.74), _probe(0.55, size_deg=0.1), None, _probe(-0.22), _probe(0.4), _probe(1.2, size_deg=0.05)]
    done = jp.BuildResult(3, None, "done", 0.2, "", [jp.ProbeRound(8.0, probes, 12.7, 26.8)])
    fault = jp.BuildResult(0, "servo-stall", "fault", None, "servo-stall: RR.tibia stalled")
    lines = jp.table(model, "tibia", [done, fault]).splitlines()
    assert "a femur probe below 30 % is a jam" in lines[0]
    row = lines[2].split()
    assert row[:3] == ["3", "-", "8.0"]
    # 0.1 deg and 0.05 deg predicted against 5 x 0.03 deg: too small to judge
    assert row[3:9] == ["74", "(55)", "-", "-22", "40", "(120)"]
    assert " ".join(row[9:]) == "-22 .. 74 12.7 -> 26.8"
    assert "ended fault, no probes" in lines[3] and "RR.tibia stalled" in lines[4]


@pytest.mark.parametrize("argv, says", [
    (["--model", "models/paper_hexapod.toml"], "probes serial-3dof legs"),
    (["--joint", "knee"], "joints are coxa, femur, tibia"),
    (["--steps", "2,x"], "--steps"),
    (["--steps", "25"], "at most 20 deg"),
    (["--build-seeds", "-3"], "--build-seeds"),
    (["--fault", "pca9685-stuck"], "twin takes"),
    (["--model", "models/no_such_robot.toml"], "no_such_robot"),
])
def test_bad_input_is_one_error_line(argv, says, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(jp, "run_build", lambda *a, **k: pytest.fail("a twin ran on bad input"))
    assert jp.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and says in err[0], err


def test_a_refused_calibration_is_one_error_line(capsys, monkeypatch):
    import hexopt.bench.twin_job as tj

    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(tj, "calibrate_builds", lambda ex, robots: ["error: the fit's residual is too large"
                                                                    for _ in robots])
    monkeypatch.setattr(jp, "run_build", lambda *a, **k: pytest.fail("a twin ran without a calibration"))
    assert jp.main(["--build-seeds", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: build seed 2's calibration: the fit's residual is too large"]
