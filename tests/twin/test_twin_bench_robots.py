"""``hexopt twin-bench`` runs the three robots in one run (reduced: 1 yaw, build seed 0)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def test_reduced_bench_has_the_three_robots(tmp_path):
    out = tmp_path / "bench.json"
    p = subprocess.run([sys.executable, "-m", "hexopt", "twin-bench", "--yaws", "1", "--build-seeds", "0",
                        "--jobs", "2", "--json", str(out)], capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    # the calibrated robot twice: its runs' ambient within --ambient-within of its calibration's,
    # and over the twin's whole 18-30 C population
    assert set(doc["robots"]) == {"as drawn", "as built", "as built calibrated", "as built calibrated, 18-30 C"}
    for robot in doc["robots"].values():
        assert set(robot["bands"]) == {"0.3", "0.035"}
        for band in robot["bands"].values():
            assert len(band["runs"]) == 1 and band["success_rate"] in (0.0, 1.0)
    calibrated = doc["robots"]["as built calibrated"]["bands"]["0.3"]["runs"][0]
    assert calibrated["calibration"] == doc["calibrations"]["0"]
    # the first correction, read from the run's own log rows: most of the 7.6 deg taken away
    # (readings before and after the command mixed up, or a later one taken, would give ~0)
    assert 0.8 < calibrated["first_turn"] < 1.2 and abs(calibrated["first_turn_across_deg"]) < 1.0
    assert "first correction" in p.stdout
    assert doc["bands"] == doc["robots"]["as built"]["bands"]  # the existing key, as before
    assert "faults" not in doc and "outcomes with --fault" not in p.stdout  # no --fault: as before
    assert all("counts" not in b and "message" not in b["runs"][0]
               for robot in doc["robots"].values() for b in robot["bands"].values())
    for line in ("as drawn", "as built", "as built calibrated"):
        assert line in p.stdout


def test_fault_reaches_every_run_and_is_counted(tmp_path):
    """``--fault servo-stall`` on the robot as drawn (1 yaw, build seed 0): every run gets the
    stall, and the JSON and the table count the outcomes with where each fault came from."""
    out = tmp_path / "stall.json"
    p = subprocess.run([sys.executable, "-m", "hexopt", "twin-bench", "--yaws", "1", "--build-seeds", "0",
                        "--robots", "drawn", "--fault", "servo-stall", "--json", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    assert doc["faults"] == ["servo-stall"]
    drawn = doc["robots"]["as drawn"]
    runs = [r for b in drawn["bands"].values() for r in b["runs"]]
    assert len(runs) == 2
    for r in runs:  # the stall fired in every run, and the loop saw it
        assert [f["fault"] for f in r["faults_injected"]] == ["servo-stall"]
        assert r["faults_injected"][0]["fired_at_s"] is not None
        assert r["outcome"] == "fault" and r["fault_source"] in ("probe", "response check")
    c = drawn["counts"]
    assert c["runs"] == 2 and c["fault"] == 2 and c["faults_fired"] == 2
    assert c["fault_probe"] + c["fault_response_check"] == 2
    assert drawn["bands"]["0.3"]["counts"]["runs"] == 1
    assert "outcomes with --fault servo-stall" in p.stdout
    assert any(line.split()[:4] == ["as", "drawn", "both", "2"] for line in p.stdout.splitlines())


def test_fault_source_and_counts():
    """Where a fault's message came from, and the counts of a band's rows."""
    from hexopt.bench.twin_bench import count_outcomes, fault_source

    assert fault_source("fault", "the body did not respond as commanded: probing the knees before giving up, "
                                 "LF.knee moved by …") == "probe"
    assert fault_source("fault", "the body did not respond as commanded: the solve predicted …") == "response check"
    assert fault_source("fault", "IMU data not updating") == "other"
    assert fault_source("done", "") is None
    c = count_outcomes([{"outcome": "done", "true_tilt_deg": 0.2}, {"outcome": "gave_up", "true_tilt_deg": 1.0,
                                                                    "unprobed": ["RF"]}])
    assert (c["done"], c["gave_up"], c["gave_up_unprobed"], c["done_true_tilt_deg_max"]) == (1, 1, 1, 0.2)


def test_unknown_fault_is_one_error_line():
    p = subprocess.run([sys.executable, "-m", "hexopt", "twin-bench", "--fault", "no-such-fault"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stdout == ""
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "no-such-fault" in lines[0]
    assert "servo-stall" in lines[0]


def test_two_models_side_by_side_in_one_run(tmp_path):
    """``--model`` twice: both leg kinds on the same yaw, each its own table and document, the
    side-by-side table with one column group per model; the stream one file per model."""
    out, stream = tmp_path / "both.json", tmp_path / "runs.jsonl"
    p = subprocess.run([sys.executable, "-m", "hexopt", "twin-bench", "--yaws", "1", "--robots", "drawn",
                        "--model", "models/paper_hexapod.toml", "--model", "models/freenove_big_hexapod.toml",
                        "--jobs", "2", "--json", str(out), "--stream", str(stream)],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())["models"]
    assert list(doc) == ["paper_hexapod", "freenove_big_hexapod"]
    assert doc["paper_hexapod"]["yaws_deg"] == doc["freenove_big_hexapod"]["yaws_deg"]  # like with like
    for d in doc.values():
        assert d["robots"]["as drawn"]["bands"]["0.3"]["success_rate"] == 1.0
    table = p.stdout.split("side by side")[1].splitlines()
    row = next(line for line in table if line.strip().startswith("as drawn") and "+-0.3" in line)
    assert row.count("|") == 2 and row.count("100%") == 2
    assert sorted(f.name for f in tmp_path.glob("runs.*.jsonl")) == ["runs.freenove_big_hexapod.jsonl",
                                                                    "runs.paper_hexapod.jsonl"]
