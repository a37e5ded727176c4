"""The 3-DOF twin on its own hardware (models/freenove_big_hexapod_pca9685.toml): both PCA9685
boards and the MPU-6050 on one emulated bus, each board's clock error drawn as built, every
servo driven by the pulse its board really emits (counts × that board's period, RR's leg
across both boards), and ``hexopt level --sim`` (one-shot and hold) through the real drivers."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT

MODEL = "models/freenove_big_hexapod_pca9685.toml"


@pytest.fixture(scope="module")
def model(freenove_pca9685_build):
    return freenove_pca9685_build


def test_both_boards_and_the_imu_are_on_one_bus(model):
    from hexopt.sim import Twin
    from hexopt.sim.twin_servos import WatchedBus

    with Twin(model, inclination=0.0, yaw=0.0) as twin:
        assert twin.maestro_port is None and twin.server is None
        assert isinstance(twin.bus, WatchedBus) and twin.bus.scan() == [0x40, 0x41, 0x68]
        assert [b.clock_hz for b in twin.boards] == [25e6, 25e6]  # as drawn: perfect clocks


def test_each_board_is_built_with_its_own_clock(model):
    from hexopt.sim.as_built import AS_BUILT, draw

    errors = [draw(model, seed).board_clock_error for seed in range(4)]
    assert all(e.shape == (2,) and e[0] != e[1] for e in errors)
    assert np.all(np.abs(errors) <= AS_BUILT.pca9685_clock_error)
    assert len({tuple(e) for e in errors}) == 4  # each build its own


def test_the_host_clock_is_built_within_its_tolerance_and_leaves_the_boards_as_drawn(model):
    """Each robot's host clock error (what the probes time the boards by) within ±50 ppm, its
    own per build, drawn after the boards' clocks on their stream (so theirs are as before it
    existed: the same draw with the host's tolerance zero)."""
    from hexopt.sim.as_built import AS_BUILT, draw

    builds = [draw(model, seed) for seed in range(6)]
    hosts = [b.host_clock_error for b in builds]
    assert all(0 < abs(h) <= AS_BUILT.host_clock_error for h in hosts) and len(set(hosts)) == 6
    quiet = dataclasses.replace(AS_BUILT, host_clock_error=0.0)
    for seed, b in enumerate(builds):
        assert np.array_equal(draw(model, seed, quiet).board_clock_error, b.board_clock_error)


def test_the_twins_gpio_lines_see_each_probes_true_frame(model):
    """The probe wires as the model declares them: a line sees its output's edges at the
    board's true frame, stamped by the host's clock, and nothing while the output is off."""
    from hexopt.servo import ServoMap
    from hexopt.servo.pca9685 import Pca9685
    from hexopt.sim import Twin
    from hexopt.sim.as_built import draw

    build = draw(model, 2)
    with Twin(model, inclination=0.0, yaw=0.0, build=build) as twin:
        servo = Pca9685(twin.bus, [0x40, 0x41], channels=ServoMap.from_model(model).channels, sleep=twin.clock.sleep)
        for probe, board in zip(model.controller.clock_probes, twin.boards):
            line = twin.gpio.open_line(probe.gpio_chip, probe.gpio_line)
            assert line.read_edges(0.2) == []
            servo.set_targets({probe.channel: 4000})
            t = np.array(line.read_edges(1.0)) * 1e-9
            period = np.median(np.diff(t))
            assert period == pytest.approx(board.frame_us * 1e-6 * (1 + build.host_clock_error), rel=1e-3)
            servo.set_targets({probe.channel: 0})


def test_each_servo_takes_counts_times_its_own_boards_period(model):
    """A pose sent through the driver reaches the servos at the next physics step: each output
    emits counts × (PRE_SCALE + 1) / (25 MHz · (1 + its board's clock error)), the two boards
    different, and each servo's command is the angle of its own board's pulse."""
    from hexopt.robot.servo import pulse_to_angle
    from hexopt.servo import ServoMap
    from hexopt.servo.pca9685 import Pca9685
    from hexopt.sim import Twin
    from hexopt.sim.as_built import AsBuiltSpec, draw

    clock_only = dataclasses.replace(AsBuiltSpec.perfect(), pca9685_clock_error=0.05)
    build = draw(model, 0, clock_only)
    errors = build.board_clock_error
    with Twin(model, inclination=0.0, yaw=0.0, build=build) as twin:
        twin.settle(0.1)
        servo_map = ServoMap.from_model(model)
        servo = Pca9685(twin.bus, [0x40, 0x41], channels=servo_map.channels, sleep=twin.clock.sleep)
        q = np.array([leg.stance for leg in model.legs]) + np.array([0.02, 0.05, -0.04])
        targets = servo_map.targets(joints={j: q[:, k] for k, j in enumerate(model.joint_names)})
        servo.set_targets(targets)
        twin.clock.advance(0.001)
        emitted = twin.maestro.positions_us()
        for ch, quarter_us in targets.items():
            board = ch // 16
            period_us = (servo.prescales[board] + 1) / (25e6 * (1 + errors[board])) * 1e6
            assert emitted[ch] == pytest.approx(servo.counts(ch, quarter_us) * period_us, rel=1e-12)
        for i, c in enumerate(model.servos):
            want = pulse_to_angle(emitted[c.channel], c.neutral_us, c.neutral_angle, c.us_per_rad, c.direction)
            assert twin.servos.command[i] == pytest.approx(want, abs=1e-12)
        rr = [c for c in model.servos if c.name.startswith("RR.")]
        # RR's tibia (0x40) and coxa (0x41): one leg, two clocks
        assert {c.channel // 16 for c in rr} == {0, 1} and errors[0] != errors[1]


def _level(tmp_path, *args):
    out = tmp_path / "s.json"
    r = subprocess.run([sys.executable, "-m", "hexopt", "level", "--sim", "--model", MODEL, "--summary", str(out),
                        *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    return r, json.loads(out.read_text())


@pytest.mark.parametrize("args", [["--ideal"], ["--build-seed", "0"], ["--build-seed", "1", "--hold", "3"]],
                         ids=["as-drawn", "as-built", "as-built-hold"])
def test_hexopt_level_sim_levels_it_through_the_boards(model, tmp_path, args):
    """Fig. 7, uncalibrated (every command 5 % inside the pulse limits, which the run says): the
    boards start cold and get the stance first, then the loop reaches the ±0.3° band (as drawn
    the body truly level too; as built the IMU's own error stays, as on the Maestro robot)."""
    r, s = _level(tmp_path, *args)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "rest pose: PCA9685 board(s) 0, 1 started with every output off" in r.stdout
    assert "PCA9685 clock uncalibrated" in r.stdout
    assert s["outcome"] == "done" and s["iterations"] <= 2 and s["resyncs"] == 0 and s["reinits"] == 0
    if "--ideal" in args:
        assert s["iterations"] == 1 and s["true_tilt_deg"] < 0.3
    if "--hold" in args:
        assert s["hold_s"] == pytest.approx(3.0, abs=0.1) and s["hold_tilt_rms_deg"] < 0.3


@pytest.mark.parametrize("fault,code", [("pca9685-reset", 0), ("pca9685-unplug", 2), ("pca9685-i2c-flaky", 0),
                                        ("pca9685-stuck", 2)])
def test_the_pca9685_faults_on_the_3dof_twin(model, tmp_path, fault, code):
    """As drawn, each board fault ends as it does on the paper robot: a reset board restarted
    and the body levelled, one gone from the bus one error line naming it, a flaky shared bus
    retried, a stuck output (the joint whose turn raises its foot most) the body's response."""
    r, s = _level(tmp_path, "--ideal", "--fault", fault)
    assert r.returncode == code, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    if fault == "pca9685-reset":
        assert s["reinits"] == 1 and s["true_tilt_deg"] < 0.3
    elif fault == "pca9685-unplug":
        assert s["outcome"] == "fault" and "0x40" in s["message"] and "Remote I/O error" in s["message"]
    elif fault == "pca9685-i2c-flaky":
        assert s["outcome"] == "done" and set(s["i2c_retries"]) == {"MPU-6050 on I2C bus twin address 0x68",
                                                                    "PCA9685 0x40, 0x41 on I2C bus twin"}
    else:
        assert s["outcome"] == "fault" and "did not respond as commanded" in s["message"]
        assert "stuck at" in r.stdout and ".femur" in r.stdout


@pytest.mark.parametrize("choice", [False, True])
def test_the_counts_for_the_plane_only_when_asked(model, tmp_path, choice):
    """``RunnerConfig.count_choice`` (off by default: docs/pca9685.md, "Counts chosen for the
    plane"): with it each body path ends on the counts chosen for the plane, the command row
    saying so; without, on each joint's nearest count."""
    import math

    from hexopt.runner import RunnerConfig
    from hexopt.sim.level_run import run_on_twin

    assert RunnerConfig().count_choice is False
    log = tmp_path / "run.csv"
    run = run_on_twin(model, inclination=math.radians(7.6), yaw=0.7, ideal=True, log_path=str(log),
                      config=RunnerConfig(tolerance=math.radians(0.3), count_choice=choice))
    assert run.summary.outcome == "done"
    assert ("the end on the counts nearest the plane" in log.read_text()) is choice
