"""The per-joint log columns of a 3-DOF run (the CSV's ``coxa_<LEG>_deg … tibia_<LEG>_us`` and
the MCAP's ``/joint_states`` and ``/servo_pulses``), on the scripted 3-DOF plant of
``scripted.py``: one-shot and in hold mode, every 2-DOF key still there, each row's pulses the
ones the controller was sent, the angles those pulses by the model file's own numbers."""

from __future__ import annotations

import csv
import math
import tomllib

import numpy as np
import pytest

from conftest import ROOT
from hexopt.loop.config import RunnerConfig
from hexopt.loop.level_job import LevelJob
from hexopt.loop.session import Session
from hexopt.record import RunLog
from hexopt.robot.model import load_model

from scripted import serial_rig, tilted_up

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"
LEGS = ("LF", "LM", "LR", "RF", "RM", "RR")
JOINTS = ("coxa", "femur", "tibia")
#: The 2-DOF log's columns, every one of which a 3-DOF log keeps (NaN knees and hips).
TWO_DOF_HEADER = (["t_s", "roll_deg", "pitch_deg", "iteration"] + [f"knee_{n}_deg" for n in LEGS]
                  + [f"hip_{n}_deg" for n in LEGS] + ["event", "detail"])


@pytest.fixture(scope="module")
def freenove():
    return load_model(FREENOVE)


@pytest.fixture(scope="module")
def servo_tables():
    """``{(leg, joint): servo table}`` of the model file read as plain TOML."""
    doc = tomllib.loads(FREENOVE.read_text())
    return {(n, j): doc["legs"][n][f"{j}_servo"] for n in LEGS for j in JOINTS}


def _run(model, tmp_path, *, hold_s=None, mcap=False, **plant):
    """A closed-form run from 4 deg; (summary, CSV header, CSV rows, every pulse set the
    controller held (its start, then after each send; µs by channel), MCAP path or None)."""
    servo, imu, servo_map, clock = serial_rig(model, tilted_up(4.0), **plant)
    held = [dict(servo.pulses_us)]
    sinks, mcap_path = [], None
    if mcap:
        from hexopt.record_mcap import McapSink

        mcap_path = tmp_path / "run.mcap"
        sinks.append(McapSink(mcap_path, model.leg_names, joint_names=model.joint_names))
    log = RunLog(tmp_path / "run.csv", model.leg_names, sinks=sinks, joint_names=model.joint_names)
    ses = Session(model, imu, servo, servo_map,
                  config=RunnerConfig(method="closed_form", hold_s=hold_s), log=log, now=clock.now,
                  sleep=clock.sleep)
    summary = ses.run(LevelJob(ses))
    log.close()
    for sent in servo.sent:
        held.append({**held[-1], **{ch: q / 4 for ch, q in sent.items()}})
    with (tmp_path / "run.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        header, rows = reader.fieldnames, list(reader)
    return summary, header, rows, held, mcap_path


def _pulses(row):
    """A row's pulse columns, coxa LF … tibia RR, µs."""
    return tuple(float(row[f"{j}_{n}_us"]) for j in JOINTS for n in LEGS)


def test_a_3dof_level_log_has_every_2dof_column_then_coxa_femur_tibia_angles_and_pulses(freenove, tmp_path):
    s, header, rows, held, _ = _run(freenove, tmp_path)
    assert s.outcome == "done", s.message
    assert header == TWO_DOF_HEADER + [f"{j}_{n}_deg" for j in JOINTS for n in LEGS] \
        + [f"{j}_{n}_us" for j in JOINTS for n in LEGS]
    assert all(r[f"knee_{n}_deg"] == r[f"hip_{n}_deg"] == "nan" for r in rows for n in LEGS)
    # the first row, before the pose is read: the stance's angles (as a 2-DOF log's knees and
    # hips), no pulse yet; from the pose row on, every cell
    assert rows[0]["event"] == "start" and all(math.isnan(v) for v in _pulses(rows[0]))
    assert [float(rows[0][f"{j}_{n}_deg"]) for j in JOINTS for n in LEGS] == pytest.approx(
        [math.degrees(freenove.leg(n).stance_angle(j)) for j in JOINTS for n in LEGS], abs=1e-4)
    pose = next(k for k, r in enumerate(rows) if r["event"] == "pose")
    assert all(r[c] != "nan" for r in rows[pose:] for c in header[len(TWO_DOF_HEADER):])
    # each row's pulses are a set the controller held (its start, or after one of the sends),
    # the last row's the last sent
    order = [freenove.servo(n, j).channel for j in JOINTS for n in LEGS]
    sets = [tuple(round(h[ch], 2) for ch in order) for h in held]
    logged = [_pulses(r) for r in rows[pose:]]
    assert set(logged) <= set(sets) and len(set(logged)) >= 3  # the start, two steps of the path
    assert logged[0] == sets[0] and logged[-1] == sets[-1] and len(held) > 2


def test_the_logged_angles_are_the_logged_pulses_by_the_model_files_servo_tables(freenove, servo_tables, tmp_path):
    """angle = neutral + (pulse - neutral_us) / (direction us_per_rad): within the dead-band
    compensation's half band (2.5 us: 0.25 deg) and the quarter-µs."""
    s, _, rows, _, _ = _run(freenove, tmp_path)
    assert s.outcome == "done", s.message
    worst = 0.0
    for r in rows:
        if r[f"coxa_{LEGS[0]}_us"] == "nan":
            continue
        for (n, j), t in servo_tables.items():
            us = float(r[f"{j}_{n}_us"])
            deg = t["neutral_deg"] + math.degrees((us - t["neutral_us"]) / (t["direction"] * t["us_per_rad"]))
            worst = max(worst, abs(deg - float(r[f"{j}_{n}_deg"])))
    assert 0.0 < worst <= (t["deadband_us"] / 2 + 0.125) / t["us_per_rad"] * 180 / math.pi + 1e-4


def test_a_hold_log_carries_the_joints_of_every_relevel(freenove, tmp_path):
    s, _, rows, held, _ = _run(freenove, tmp_path, hold_s=4.0, ground_rate=np.array([0.0, 0.4 * math.pi / 180, 0.0]))
    assert s.outcome == "done" and s.relevels >= 1, s.message
    relevel = max(k for k, r in enumerate(rows) if r["event"] == "relevel")
    after = [r for r in rows[relevel:] if r["event"] == "servos_stopped"]
    assert after, "a relevel whose move never ended"
    before = rows[relevel]
    moved = [c for c in (f"{j}_{n}_deg" for j in JOINTS for n in LEGS)
             if abs(float(after[0][c]) - float(before[c])) > 1e-3]
    assert moved  # the re-level's pose is in the columns
    order = [freenove.servo(n, j).channel for j in JOINTS for n in LEGS]
    assert _pulses(rows[-1]) == pytest.approx([held[-1][ch] for ch in order], abs=0.005)


def test_the_mcap_carries_the_3dof_joints_and_pulses_as_the_csv_does(freenove, tmp_path):
    pytest.importorskip("mcap_ros2")
    from mcap_reading import read_mcap

    s, _, rows, _, path = _run(freenove, tmp_path, mcap=True)
    assert s.outcome == "done", s.message
    summary, _, _, msgs = read_mcap(path)
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics["/servo_pulses"] == topics["/joint_states"] == "sensor_msgs/msg/JointState"
    samples = [r for r in rows if r["event"] == "sample"]
    states, pulses = msgs["/joint_states"], msgs["/servo_pulses"]
    assert len(states) == len(pulses) == len(samples) > 0
    names = [f"{n}_{j}" for j in JOINTS for n in LEGS]
    for row, (_, js), (_, ps) in zip(samples, states, pulses):
        assert list(js.name) == [f"{n}_knee" for n in LEGS] + [f"{n}_hip" for n in LEGS] + names
        assert all(math.isnan(v) for v in js.position[:12])
        assert [math.degrees(v) for v in js.position[12:]] == pytest.approx(
            [float(row[f"{j}_{n}_deg"]) for j in JOINTS for n in LEGS], abs=5.1e-5, nan_ok=True)
        assert list(ps.name) == names
        assert list(ps.position) == pytest.approx(_pulses(row), abs=0.0051, nan_ok=True)
