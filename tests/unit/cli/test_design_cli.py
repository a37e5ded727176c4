"""``hexopt design`` on the command line: bad input as one error line, the files it writes
(the model file loads and ``hexopt envelope`` takes it), and a sweep resumed after an
interruption giving what an uninterrupted one gives."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import MODEL_PATH, ROOT
from hexopt.cli import main
from hexopt.robot.model import load_model

SMALL = [str(MODEL_PATH), "--vary", "linkage.EG_mm=44:58", "--vary", "legs.knee_limits_deg[0]=32:42",
         "--samples", "12", "--headings", "12", "--jobs", "1", "--chunk", "4"]


@pytest.mark.parametrize("argv, says", [
    (["--vary", "linkage.FD_mm=40:60"], "derived key; vary linkage.EG_mm"),
    (["--vary", "linkage.nope_mm=1:2"], "no key linkage.nope_mm"),
    (["--vary", "linkage.EG_mm=60:40"], "LO < HI"),
    (["--vary", "linkage.EG_mm=40:60", "--vary", "linkage.EG_mm=41:61"], "given twice"),
    (["--vary", "linkage.EG_mm=40:60", "--resume"], "--resume goes on with a --stream FILE"),
    (["--vary", "linkage.EG_mm=40:60", "--jobs", "0"], "--jobs"),
])
def test_bad_input_is_one_error_line(argv, says, capsys):
    assert main(["design", str(MODEL_PATH), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and says in err[0], err


def test_a_model_file_that_does_not_load_is_one_error_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(MODEL_PATH.read_text().replace("EG_mm = 50.0", "EG_mm = -50.0"))
    assert main(["design", str(bad), "--vary", "linkage.GH_mm=40:50"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "linkage.EG_mm" in err and len(err.strip().splitlines()) == 1


def test_writes_every_candidate_and_a_model_every_command_takes(tmp_path, capsys):
    out = tmp_path / "d.json"
    best = tmp_path / "best.toml"
    csv = tmp_path / "d.csv"
    png = tmp_path / "d.png"
    code = main(["design", *SMALL, "--json", str(out), "--csv", str(csv), "--write-model", str(best),
                 "--plot", str(png)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert code == (0 if data["best"] is not None else 1)
    assert [r["index"] for r in data["candidates"]] == list(range(12))
    assert len(csv.read_text().strip().splitlines()) == 13
    assert set(data["front"]) <= {r["index"] for r in data["candidates"] if r["valid"]}
    assert f"candidates: 12 (2 keys" in printed
    if data["best"] is not None:
        model = load_model(best)
        assert model.name == "best"
        row = data["candidates"][data["best"]]
        assert 1e3 * model.linkage.EG == pytest.approx(row["params"]["linkage.EG_mm"])
        assert main(["envelope", str(best), "--json", str(tmp_path / "env.json")]) == 0
        env = json.loads((tmp_path / "env.json").read_text())
        by_yaw = dict(zip((round(y) for y in env["yaw_deg"]), env["max_inclination_deg"]))
        # the sweep's 12 headings are every 30 deg, among the envelope command's 72
        assert [by_yaw[30 * k] for k in range(12)] == pytest.approx(row["envelope_deg"], abs=0.01)


def test_an_interrupted_sweep_resumes_to_the_same_result(tmp_path, capsys):
    stream = tmp_path / "s.jsonl"
    full, resumed = tmp_path / "full.json", tmp_path / "resumed.json"
    assert main(["design", *SMALL, "--stream", str(stream), "--json", str(full)]) in (0, 1)
    lines = stream.read_text().splitlines()
    assert len(lines) == 1 + 3  # the header and three chunks of four
    stream.write_text("\n".join(lines[:2]) + "\n" + lines[2][: len(lines[2]) // 2])  # killed mid-write
    capsys.readouterr()
    assert main(["design", *SMALL, "--stream", str(stream), "--resume", "--json", str(resumed)]) in (0, 1)
    assert len(stream.read_text().splitlines()) == 4
    a, b = json.loads(full.read_text()), json.loads(resumed.read_text())
    assert a["candidates"] == b["candidates"] and a["front"] == b["front"] and a["best"] == b["best"]


FREENOVE = str(ROOT / "models" / "freenove_big_hexapod.toml")
SERIAL_SMALL = [FREENOVE, "--vary", "linkage.femur_mm=80:100", "--vary", "linkage.tibia_mm=100:120",
                "--samples", "2", "--headings", "4", "--jobs", "1"]


@pytest.mark.parametrize("model, argv, says", [
    (FREENOVE, ["--vary", "linkage.AB_mm=20:28"], "--vary linkage.AB_mm: a rod-linkage-2dof key"),
    (str(MODEL_PATH), ["--vary", "linkage.tibia_mm=100:120"], "--vary linkage.tibia_mm: a serial-3dof key"),
    (FREENOVE, ["--vary", "linkage.femur_mm=80:100", "--min-crank-deg", "4"], "--min-crank-deg: a limit of rod-linkage-2dof legs"),
    (str(MODEL_PATH), ["--vary", "linkage.EG_mm=44:58", "--min-joint-margin-deg", "4"],
     "--min-joint-margin-deg: a limit of serial-3dof legs"),
])
def test_a_key_or_flag_of_the_other_leg_kind_is_one_error_line(model, argv, says, capsys):
    assert main(["design", model, *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and says in err[0], err


@pytest.mark.slow
def test_a_3dof_design_writes_a_model_whose_envelope_is_the_candidates(tmp_path, capsys):
    """Two candidates through the sweep executor, one a streamed task; the model written loads,
    has the candidate's lengths, and its own 3-DOF envelope is the candidate's."""
    from hexopt.levelling.serial_envelope import serial_envelope

    out, best, stream = tmp_path / "d.json", tmp_path / "best.toml", tmp_path / "s.jsonl"
    csv = tmp_path / "d.csv"
    code = main(["design", *SERIAL_SMALL, "--json", str(out), "--csv", str(csv), "--write-model", str(best),
                 "--stream", str(stream)])
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert code == 0 and data["best"] is not None, printed
    assert len(stream.read_text().splitlines()) == 1 + 2  # the header and a line a candidate
    assert "candidates: 2 (2 keys" in printed
    header = csv.read_text().splitlines()[0].split(",")
    assert header[3:5] == ["valid", "envelope_min_deg"] and "joint_margin_deg" in header and "crank_margin_deg" not in header
    assert data["limits"]["min_joint_margin_deg"] == 5.0 and "min_crank_deg" not in data["limits"]
    row = data["candidates"][data["best"]]
    model = load_model(best)
    assert model.leg_kind == "serial-3dof" and model.name == "best"
    assert 1e3 * model.leg("RR").links.tibia == pytest.approx(row["params"]["linkage.tibia_mm"])
    rows = serial_envelope(model, np.radians([0.0, 90.0, 180.0, 270.0]))
    assert [round(math.degrees(r.max_inclination), 4) for r in rows] == row["envelope_deg"]
    assert row["stability_margin_mm"] == pytest.approx(1e3 * min(r.stability_margin for r in rows))


@pytest.mark.slow
def test_a_3dof_design_optimised_writes_the_refined_model(tmp_path, capsys):
    """--optimise on 3-DOF legs: the best candidate refined by its NLP, the refined design
    written (it beats the sweep: the femur's lower limit binds at the edge), and the written
    file's own 3-DOF envelope is the refined row's."""
    from hexopt.levelling.serial_envelope import serial_envelope

    out, best = tmp_path / "d.json", tmp_path / "best.toml"
    code = main(["design", FREENOVE, "--vary", "linkage.femur_mm=80:100", "--vary", "legs.femur_limits_deg[0]=-70:-50",
                 "--samples", "2", "--headings", "4", "--jobs", "1", "--optimise", "1",
                 "--json", str(out), "--write-model", str(best)])
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert code == 0, printed
    [refined] = data["optimised"]
    assert refined["refined_keys"] == ["linkage.femur_mm", "legs.femur_limits_deg[0]"] and refined["valid"]
    assert refined["envelope_min_deg"] > data["candidates"][data["best"]]["envelope_min_deg"]
    assert f"optimised from #{refined['start']}: envelope min {refined['envelope_min_deg']:.2f} deg (valid)" in printed
    model = load_model(best)
    assert math.degrees(model.leg("LF").femur_limits[0]) == pytest.approx(refined["params"]["legs.femur_limits_deg[0]"])
    rows = serial_envelope(model, np.radians([0.0, 90.0, 180.0, 270.0]))
    assert [round(math.degrees(r.max_inclination), 4) for r in rows] == refined["envelope_deg"]
