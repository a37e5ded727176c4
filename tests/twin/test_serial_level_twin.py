"""``hexopt level --sim`` on the 3-DOF robot (models/freenove_big_hexapod.toml): the command
line, the real Maestro and MPU-6050 drivers, the 3-DOF twin. As drawn it levels the paper's
7.6 deg slope in one iteration with the body truly level within the band; as built and
uncalibrated it reaches the band by the IMU (the true tilt is the IMU's own error, and the
note says how to calibrate);
beyond the envelope it probes every leg, then reports the slope beyond reach and exits 1; in hold mode it keeps the
body level while the ground steepens; with ``--reposition`` it steps its feet to where they let
the body level on a slope beyond the feet-fixed envelope, and levels it."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import ROOT

FREENOVE = "models/freenove_big_hexapod.toml"


def level(tmp_path, *args, timeout=300):
    out = tmp_path / "summary.json"
    r = subprocess.run([sys.executable, "-m", "hexopt", "level", "--sim", "--model", FREENOVE, "--log",
                        str(tmp_path / "run.csv"), "--summary", str(out), *args],
                       capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    return r, (json.loads(out.read_text()) if out.exists() else None)


def test_as_drawn_it_levels_the_paper_slope_in_one_iteration(tmp_path, freenove_build):
    r, s = level(tmp_path, "--ideal")
    assert r.returncode == 0, r.stderr
    assert s["outcome"] == "done" and s["iterations"] == 1
    assert s["true_tilt_deg"] < 0.3  # the twin's truth, not the IMU's word
    assert s["max_foot_slip_mm"] < 2.0  # the feet stayed where they stood


def test_as_built_uncalibrated_it_reaches_the_band_by_its_imu(tmp_path, freenove_build):
    r, s = level(tmp_path, "--build-seed", "0")
    assert r.returncode == 0, r.stderr
    assert f"hexopt calibrate --sim --build-seed 0 --model {FREENOVE} -o cal.toml" in r.stdout  # how to fix it
    assert s["outcome"] == "done" and s["iterations"] <= 2
    assert s["build_seed"] == 0 and s["true_tilt_deg"] > 0.3  # the uncalibrated IMU's own error


def test_beyond_the_envelope_it_says_so(tmp_path, freenove_build):
    """38 deg: "beyond reach" after every leg's probe moved the body (each a foot 3 mm down,
    its femur 2 deg: none under 30 % of its predicted turn), the pose back before the give-up's."""
    import csv

    r, s = level(tmp_path, "--ideal", "--slope", "38")
    assert r.returncode == 1, r.stderr
    assert s["outcome"] == "gave_up" and "beyond reach" in s["message"]
    with open(tmp_path / "run.csv", newline="") as f:
        rows = [row for row in csv.DictReader(f) if row["event"] != "sample"]
    probes = [row["detail"] for row in rows if row["event"] == "probe"]
    assert sorted(p.split()[0] for p in probes) == sorted(f"{n}.femur" for n in
                                                           ("LF", "LM", "LR", "RF", "RM", "RR"))
    assert min(float(p.split("(")[-1].split("%")[0]) for p in probes) >= 30.0, probes
    give_up = next(row for row in rows if row["event"] == "give_up")
    assert "not probed" not in give_up["detail"]
    events = [row["event"] for row in rows]
    back = events.index("give_up") - 1
    assert events[back] == "command" and "the pose before the probes" in rows[back]["detail"]


def test_it_holds_the_body_level_on_ground_that_steepens(tmp_path, freenove_build):
    r, s = level(tmp_path, "--ideal", "--hold", "12", "--ground-motion", "tilt:0.2:2")
    assert r.returncode == 0, r.stderr
    assert s["outcome"] == "done" and s["relevels"] >= 2  # the ground added 2 deg under it
    assert s["hold_true_tilt_max_deg"] < 0.45 and s["true_tilt_deg"] < 0.3  # the twin's truth


def test_with_its_feet_repositioned_it_levels_beyond_the_fixed_feet_envelope(tmp_path, freenove_build):
    """33.5 deg facing uphill: beyond the feet-fixed envelope there (32.47 deg; the closed form
    and IPOPT with the feet fixed leave it tilted), within the repositioned one (34.99 deg): the
    six feet stepped one at a time to the table's placement, then levelled, the body truly level."""
    import math

    import numpy as np

    from hexopt.levelling.serial_nlp import solve_serial
    from hexopt.levelling.serial_path import feet_of
    from hexopt.robot import tilt

    model, _ = freenove_build
    q = np.array([leg.stance for leg in model.legs])
    up = tilt.up_on_slope(math.radians(33.5), 0.0, tilt.fit_plane(feet_of(model, q))[0])
    assert not solve_serial(model, q, up, method="ipopt").reachable  # the feet where they stand: beyond reach
    r, s = level(tmp_path, "--ideal", "--slope", "33.5", "--yaw", "0", "--reposition")
    assert r.returncode == 0, r.stdout + r.stderr
    assert s["outcome"] == "done" and s["steps"] == 6
    assert s["true_tilt_deg"] < 0.3 and s["max_foot_slip_mm"] < 15.0  # the twin's truth
