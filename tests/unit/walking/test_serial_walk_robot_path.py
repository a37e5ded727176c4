"""``hexopt walk --port ... --i2c-bus ...`` with a 3-DOF model: the robot path of the 3-DOF walk,
in process, against the Maestro emulator on a pseudo-terminal (the Freenove robot's Mini
Maestro 24, set up as the README tells a builder) and an emulated MPU-6050 lying level, in real
time. No simulator: this is what runs on the robot (numpy, pyserial, smbus2)."""

from __future__ import annotations

import csv
import json

import pytest

from conftest import ROOT, sent_targets

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"


@pytest.mark.slow
def test_the_3dof_robot_path_walks_over_the_real_drivers(tmp_path, capsys, level_i2c_bus):
    """One slot of a tripod on the robot path: done (exit 0), the odometry one slot's travel;
    the log's walking rows carry the three legs in the air and the 18 joints; every target the
    Maestro executed lies inside its servo's pulse limits, and while walking every tick sent all
    eighteen channels."""
    from hexopt.cli import main
    from hexopt.clock import RealClock
    from hexopt.emulators import MaestroEmulator, PtyMaestroServer
    from hexopt.emulators.maestro_settings import builder_settings
    from hexopt.robot.model import load_model
    from hexopt.servo import ServoMap

    model = load_model(FREENOVE)
    level_i2c_bus(accel_noise_std_m_s2=0.03, gyro_noise_std_rad_s=0.001)
    emu = MaestroEmulator(clock=RealClock(), settings=builder_settings(model))
    summary, log = tmp_path / "walk.json", tmp_path / "walk.csv"
    with PtyMaestroServer(emu) as server:
        got = main(["walk", "--port", server.port_path, "--i2c-bus", "3", "--model", str(FREENOVE),
                    "--distance", "0.01", "--speed", "0.1", "--summary", str(summary), "--log", str(log)])
    out = capsys.readouterr()
    assert got == 0, out.out + out.err
    s = json.loads(summary.read_text())
    assert s["outcome"] == "done" and not s["fell"] and "true_tilt_rms_deg" not in s
    assert s["distance_m"] == pytest.approx(s["stride_mm"] / 1e3)  # a tripod's slot: one stride
    rows = list(csv.DictReader(log.open()))
    walking = [r for r in rows if r["gait_phase"] == "walk" and r["event"] == "sample"]
    assert walking and {r["swing_leg"] for r in walking} == {"", "LF+LR+RM"}
    assert all(r["femur_LM_deg"] not in ("", "nan") for r in walking)
    limits = {cal.channel: (cal.min_us, cal.max_us) for _, _, cal, _ in ServoMap.from_model(model).joints}
    targets = sent_targets(emu.commands)
    assert targets and all(limits[ch][0] <= us <= limits[ch][1] for ch, us in targets)
    assert len(targets) >= 18 * s["ticks"]
