"""The 3-DOF robot's per-joint log columns on its twin (``run_on_twin`` writing its own log,
as ``hexopt level --sim`` does): at the end of a run the logged pulses are the ones the
twin's Maestro emulator holds, and the servos of the robot as drawn stand where those pulses
put them; ``hexopt level --log --mcap`` writes the columns and the ``/servo_pulses`` stream."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from conftest import ROOT  # noqa: E402

LEGS = ("LF", "LM", "LR", "RF", "RM", "RR")
JOINTS = ("coxa", "femur", "tibia")


def test_the_last_row_is_what_the_twins_maestro_holds_and_its_joints_stand_at(tmp_path, freenove_build):
    from hexopt.robot.model import load_model
    from hexopt.sim.faults import observe
    from hexopt.sim.level_run import run_on_twin

    model = load_model(ROOT / "models" / "freenove_big_hexapod.toml")
    with observe() as installed:
        run = run_on_twin(model, inclination=math.radians(7.6), yaw=math.radians(-57.6), ideal=True,
                          log_path=str(tmp_path / "run.csv"))
    assert run.summary.outcome == "done", run.summary.message
    twin = installed[0].twin
    with (tmp_path / "run.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    last = rows[-1]
    assert last["event"] == "end" and last["knee_LF_deg"] == "nan"
    held = twin.maestro.targets_us()
    logged = [float(last[f"{j}_{n}_us"]) for n in LEGS for j in JOINTS]
    assert logged == pytest.approx([held[model.servo(n, j).channel] for n in LEGS for j in JOINTS], abs=0.005)
    # the servos as drawn stop at their dead band's edge: each shaft within half of its 5 us
    # (0.25 deg) of the logged pulse's angle
    pulse_angles = np.array([[model.servo(n, j).angle_rad(float(last[f"{j}_{n}_us"])) for j in JOINTS]
                             for n in LEGS])
    assert np.max(np.abs(twin.servo_angles() - pulse_angles)) <= math.radians(0.25) + 1e-6
    angles = np.radians([[float(last[f"{j}_{n}_deg"]) for j in JOINTS] for n in LEGS])
    assert np.max(np.abs(angles - np.array([leg.stance for leg in model.legs]))) > math.radians(3.0)  # it moved


def test_hexopt_level_writes_the_3dof_columns_and_the_pulses_stream(tmp_path, freenove_build):
    """``hexopt level --sim --log --mcap`` of the 3-DOF robot: the CSV's coxa, femur and tibia
    columns after the 2-DOF ones, and one ``/servo_pulses`` message per sample row with the
    same pulses."""
    pytest.importorskip("mcap_ros2")
    from hexopt.cli import main
    from mcap_reading import read_mcap

    log, mcap = tmp_path / "run.csv", tmp_path / "run.mcap"
    assert main(["level", "--sim", "--ideal", "--model", str(ROOT / "models" / "freenove_big_hexapod.toml"),
                 "--log", str(log), "--mcap", str(mcap)]) == 0
    with log.open(newline="") as f:
        reader = csv.DictReader(f)
        header, rows = reader.fieldnames, list(reader)
    i = header.index("detail")
    assert header[:i + 1] == (["t_s", "roll_deg", "pitch_deg", "iteration"] + [f"knee_{n}_deg" for n in LEGS]
                              + [f"hip_{n}_deg" for n in LEGS] + ["event", "detail"])  # as they always were
    assert header[i + 1:] == [f"{j}_{n}_deg" for j in JOINTS for n in LEGS] + \
        [f"{j}_{n}_us" for j in JOINTS for n in LEGS]
    samples = [r for r in rows if r["event"] == "sample"]
    _, _, _, msgs = read_mcap(mcap)
    pulses = msgs["/servo_pulses"]
    assert len(pulses) == len(samples) > 0
    want = [float(samples[-1][f"{j}_{n}_us"]) for j in JOINTS for n in LEGS]
    assert list(pulses[-1][1].position) == pytest.approx(want, abs=0.0051)
