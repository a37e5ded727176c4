"""The robot path of a model whose servos are on PCA9685 boards: no --port (refused in one line),
the bus from the model, the boards on the IMU's bus object (one smbus2.SMBus, an emulated MPU-6050
and PCA9685 behind it), the rest pose, one i2c_rdwr per board per command, hexopt servo --status
from the register file."""

from __future__ import annotations

import io
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import ROOT, one_error_line
from hexopt.emulators.i2c_bus import I2cBus
from hexopt.emulators.pca9685_emulator import Pca9685Emulator

MODEL = str(ROOT / "models" / "paper_hexapod_pca9685.toml")


def _hexopt(*argv):
    return subprocess.run([sys.executable, "-m", "hexopt", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture
def model():
    from hexopt.robot.model import load_model

    return load_model(MODEL)


@pytest.fixture
def lock_dir(tmp_path, monkeypatch):
    d = tmp_path / "locks"
    d.mkdir()
    monkeypatch.setenv("HEXOPT_LOCK_DIR", str(d))
    return d


@pytest.fixture
def pi_bus(monkeypatch):
    """``smbus2.SMBus(n)`` opens a handle on one emulated bus: an MPU-6050 lying level (real
    time) and a PCA9685 at 0x40 at power-on; returns (the bus, the board, the numbers opened)."""
    import smbus2

    from hexopt.clock import RealClock
    from hexopt.emulators import Mpu6050Emulator

    imu = Mpu6050Emulator(lambda t: (np.array([0, 0, 9.81]), np.zeros(3)), clock=RealClock(), seed=1,
                          accel_noise_std_m_s2=0.03, gyro_noise_std_rad_s=0.001)
    board = Pca9685Emulator(0x40)
    bus, opened = I2cBus(imu, board), []

    def open_bus(n):
        opened.append(n)
        return bus.open()

    monkeypatch.setattr(smbus2, "SMBus", open_bus)
    return bus, board, opened


@pytest.mark.parametrize("command", [["level"], ["calibrate", "-o", "x.toml"], ["walk"]])
def test_port_with_a_pca9685_model_is_one_error_line(command):
    r = _hexopt(*command, "--model", MODEL, "--port", "/dev/ttyACM0")
    one_error_line(r, "--port /dev/ttyACM0", "PCA9685", "paper_hexapod_pca9685.toml")


def test_servo_and_imu_refuse_port_with_a_pca9685_model():
    one_error_line(_hexopt("servo", "--model", MODEL, "--status", "--port", "/dev/ttyACM0"), "--port", "PCA9685")
    one_error_line(_hexopt("imu", "--model", MODEL, "--ground", "--port", "/dev/ttyACM0"), "--port", "PCA9685")


def test_a_maestro_model_still_needs_port_or_sim():
    one_error_line(_hexopt("level"), "one of the arguments --sim --port is required")


def test_the_bus_defaults_to_the_models_then_2(model):
    from hexopt.cli.robot import check_robot_arguments
    from hexopt.robot.model import load_model

    args = SimpleNamespace(sim=False, port=None, device_number=None, i2c_bus=None)
    check_robot_arguments(args, model, "hexopt level")
    assert args.i2c_bus == 1  # the model's [controller] i2c_bus
    args = SimpleNamespace(sim=False, port=None, device_number=None, i2c_bus=3)
    check_robot_arguments(args, model, "hexopt level")
    assert args.i2c_bus == 3
    args = SimpleNamespace(sim=False, port="/dev/ttyACM0", device_number=None, i2c_bus=None)
    check_robot_arguments(args, load_model(ROOT / "models" / "paper_hexapod.toml"), "hexopt level")
    assert args.i2c_bus == 2


def _count_commands(monkeypatch, board):
    """Count Pca9685.set_targets calls and the board's LEDn write transfers."""
    from hexopt.servo import pca9685
    from hexopt.servo import pca9685_registers as reg

    counts = {"commands": 0, "led_writes": 0, "rdwr": 0}
    set_targets = pca9685.Pca9685.set_targets

    def counted(self, targets):
        counts["commands"] += 1
        return set_targets(self, targets)

    monkeypatch.setattr(pca9685.Pca9685, "set_targets", counted)
    rdwr = board.i2c_rdwr

    def watched(*msgs):
        counts["rdwr"] += 1
        writes = [m for m in msgs if not m.flags & 1 and len(m) > 1]
        if writes and reg.LED0_ON_L <= list(writes[0])[0] <= reg.LED_LAST:
            counts["led_writes"] += 1
        return rdwr(*msgs)

    board.i2c_rdwr = watched
    return counts


def test_level_on_an_emulated_pi_bus(pi_bus, lock_dir, tmp_path, capsys, monkeypatch):
    """The robot path end to end: one bus for the IMU and the board, the board started cold,
    the stance commanded first (one line), each command one transfer to the board."""
    from hexopt.cli import main
    from hexopt.robot.model import load_model
    from hexopt.servo import ServoMap

    bus, board, opened = pi_bus
    counts = _count_commands(monkeypatch, board)
    summary = tmp_path / "s.json"
    code = main(["level", "--model", MODEL, "--i2c-bus", "1", "--method", "closed_form",
                 "--summary", str(summary)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert opened == [1]  # one SMBus for both drivers
    assert "robot: paper_hexapod_pca9685, PCA9685 0x40, MPU-6050 on I2C bus 1" in out
    assert "rest pose: PCA9685 board(s) 0 started with every output off" in out
    assert counts["commands"] >= 1 and counts["led_writes"] == counts["commands"]
    # the stance is what the board emits now (the level IMU needs no move)
    model = load_model(MODEL)
    want = ServoMap.from_model(model).pulses_us(*model.stance())
    for ch, us in want.items():
        assert abs(board.pulse_us(ch) - us) <= board.frame_us / 4096 / 2 + 1e-9
    assert {p.name for p in lock_dir.iterdir()} >= {"hexopt-i2c-1-0x40.lock", "hexopt-i2c-1-0x68.lock"}


def test_a_board_left_running_is_adopted_without_a_rest_pose(pi_bus, lock_dir, capsys):
    from hexopt.cli import main

    assert main(["level", "--model", MODEL, "--method", "closed_form"]) == 0
    capsys.readouterr()
    assert main(["level", "--model", MODEL, "--method", "closed_form"]) == 0
    out = capsys.readouterr().out
    assert "rest pose" not in out


def test_servo_status_reads_the_register_file_and_changes_nothing(pi_bus, lock_dir):
    from hexopt.cli import build_parser

    bus, board, _ = pi_bus
    before = bytes(board.regs)
    args = build_parser().parse_args(["servo", "--model", MODEL, "--status"])
    out, err = io.StringIO(), io.StringIO()
    assert args.func(args, out=out, err=err) == 0, err.getvalue()
    text = out.getvalue()
    assert "board 0x40: MODE1 0x11 (asleep (oscillator off, no output), auto-increment" not in text
    assert "MODE1 0x11 (asleep (oscillator off, no output), no auto-increment, internal clock, All Call on)" in text
    assert "PRE_SCALE 30: 196.89 Hz" in text and "      0       0       off" in text
    assert bytes(board.regs) == before


def test_servo_us_then_status(pi_bus, lock_dir):
    from hexopt.cli import build_parser

    bus, board, _ = pi_bus
    out, err = io.StringIO(), io.StringIO()
    args = build_parser().parse_args(["servo", "--model", MODEL, "--channel", "1", "--us", "1500"])
    assert args.func(args, out=out, err=err) == 0, err.getvalue()
    assert "LF.knee target 1500.00 us: 307 counts, 1498.16 us" in out.getvalue()
    args = build_parser().parse_args(["servo", "--model", MODEL, "--status"])
    out = io.StringIO()
    assert args.func(args, out=out, err=err) == 0
    assert "PRE_SCALE 121: 50.03 Hz, one count 4.880 us" in out.getvalue()
    assert "      1     307   1498.16" in out.getvalue()
    assert abs(board.pulse_us(1) - 307 * 4.88) < 1e-6


def test_servo_us_outside_the_models_limits_sends_nothing(pi_bus, lock_dir):
    from hexopt.cli import build_parser

    bus, board, _ = pi_bus
    args = build_parser().parse_args(["servo", "--model", MODEL, "--channel", "1", "--us", "1900"])
    err = io.StringIO()
    assert args.func(args, out=io.StringIO(), err=err) == 2
    assert err.getvalue().count("\n") == 1 and "LF.knee" in err.getvalue()
    assert bus.log == []


def test_rest_pose_ramps_from_what_reads_back(model):
    """A board adopted with a pose is not re-sent (nothing to do); a cold one gets the stance."""
    from hexopt.loop.rest_pose import needs_rest_pose, start_at_rest
    from hexopt.servo import ServoMap
    from hexopt.servo.pca9685 import Pca9685

    bus = I2cBus(Pca9685Emulator(0x40))
    sleeps = []
    servo_map = ServoMap.from_model(model)
    servo = Pca9685(bus, [0x40], channels=servo_map.channels, sleep=sleeps.append)
    assert needs_rest_pose(servo)
    line = start_at_rest(servo, servo_map, model, sleeps.append)
    assert "commanded the model's stance first" in line
    again = Pca9685(bus, [0x40], channels=servo_map.channels, sleep=sleeps.append)
    assert again.warm == [True] and start_at_rest(again, servo_map, model, sleeps.append) is None


def test_servo_us_stays_inside_the_limits_the_uncalibrated_clock_allows(pi_bus, lock_dir):
    """1750 us is inside LF.knee's [1220, 1780] but not inside them shrunk by the clock's ±5 %
    (to [1283.44, 1688.48] us, whole counts): refused, nothing sent."""
    from hexopt.cli import build_parser

    bus, board, _ = pi_bus
    args = build_parser().parse_args(["servo", "--model", MODEL, "--channel", "1", "--us", "1750"])
    err = io.StringIO()
    assert args.func(args, out=io.StringIO(), err=err) == 2
    assert err.getvalue().count("\n") == 1 and "LF.knee" in err.getvalue() and "1688.48" in err.getvalue()
    assert bus.log == []
