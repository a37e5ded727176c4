"""The robot path of the 3-DOF robot on its two PCA9685 boards
(models/freenove_big_hexapod_pca9685.toml) on an emulated Raspberry Pi bus (tests/pi_robot.py:
both boards, each with its clock error, and an MPU-6050 whose gravity follows the pose the
boards emit): ``hexopt level`` with no --port and the bus from the model, ``hexopt servo`` on
outputs of both boards, ``hexopt imu``."""

from __future__ import annotations

import io
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import ROOT, one_error_line
from pi_robot import emulated_pi, open_on

MODEL = str(ROOT / "models" / "freenove_big_hexapod_pca9685.toml")
#: Each board's clock error on the emulated Pi, a fraction (0x40, 0x41).
CLOCK_ERRORS = (0.03, -0.02)


@pytest.fixture
def model(freenove_pca9685_build):
    return freenove_pca9685_build


@pytest.fixture
def pi(model, tmp_path, monkeypatch):
    """(boards, plant, numbers opened): the emulated Pi, ``smbus2.SMBus`` opening it, the
    locks in a directory of the test's own; the body tilted 4° at the start."""
    import smbus2

    locks = tmp_path / "locks"
    locks.mkdir()
    monkeypatch.setenv("HEXOPT_LOCK_DIR", str(locks))
    monkeypatch.setattr(smbus2, "SMBus", smbus2.SMBus)  # undone after the test
    bus, boards, plant = emulated_pi(model, 4.0, CLOCK_ERRORS)
    opened = []
    open_on(bus, opened)
    return boards, plant, opened


def _tilt_deg(up) -> float:
    return math.degrees(math.acos(min(1.0, float(up[2]) / float(np.linalg.norm(up)))))


def test_level_without_port_takes_the_bus_from_the_model_and_levels(pi, model, tmp_path, capsys):
    """No --port, no --i2c-bus: bus 1 from the model, both boards started cold and the stance
    commanded first, then the rigid body levelled by what the boards really emit (their clocks
    3 % fast and 2 % slow, the loop keeping ±5 % inside the pulse limits)."""
    import json

    from hexopt.cli import main

    boards, plant, opened = pi
    assert _tilt_deg(plant.up_body()) == pytest.approx(4.0)
    summary = tmp_path / "s.json"
    code = main(["level", "--model", MODEL, "--summary", str(summary)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert opened == [1]  # one SMBus, the model's i2c_bus, for the IMU and both boards
    assert "robot: freenove_big_hexapod_pca9685, PCA9685 0x40, 0x41, MPU-6050 on I2C bus 1" in out
    assert "rest pose: PCA9685 board(s) 0, 1 started with every output off" in out
    s = json.loads(summary.read_text())
    assert s["outcome"] == "done" and s["resyncs"] == 0 and s["reinits"] == 0
    assert _tilt_deg(plant.up_body()) < 0.35  # the plant's own tilt (a perfect IMU, its noise aside)
    for cal in model.servos:
        board, output = divmod(cal.channel, 16)
        assert cal.min_us < boards[board].pulse_us(output) < cal.max_us


def test_level_refuses_port_with_this_model():
    r = subprocess.run([sys.executable, "-m", "hexopt", "level", "--model", MODEL, "--port", "/dev/ttyACM0"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    one_error_line(r, "--port /dev/ttyACM0", "PCA9685", "freenove_big_hexapod_pca9685.toml")


def test_the_bus_is_the_models_unless_given(model):
    from hexopt.cli.robot import check_robot_arguments

    for given, want in ((None, 1), (3, 3)):
        args = SimpleNamespace(sim=False, port=None, device_number=None, i2c_bus=given)
        check_robot_arguments(args, model, "hexopt level")
        assert args.i2c_bus == want


def _servo(*argv):
    from hexopt.cli import build_parser

    args = build_parser().parse_args(["servo", "--model", MODEL, *argv])
    out, err = io.StringIO(), io.StringIO()
    code = args.func(args, out=out, err=err)
    return code, out.getvalue(), err.getvalue()


def test_servo_status_reads_both_boards_and_changes_nothing(pi):
    boards, _, opened = pi
    before = [bytes(b.regs) for b in boards]
    code, out, err = _servo("--status")
    assert code == 0, err
    assert "board 0x40: MODE1 0x11" in out and "board 0x41: MODE1 0x11" in out
    assert "     15       0       off" in out and "     31       0       off" in out  # 0x40 and 0x41's last
    assert [bytes(b.regs) for b in boards] == before and opened == [1]


@pytest.mark.parametrize("channel,name,board", [(15, "RR.tibia", 0), (31, "RF.coxa", 1)])
def test_servo_us_on_either_board(pi, channel, name, board):
    """1750 µs on output 15 of each board: 359 counts of 4.88 µs by the model's clock, which
    the board's own clock stretches or shrinks."""
    boards, _, _ = pi
    code, out, err = _servo("--channel", str(channel), "--us", "1750")
    assert code == 0, err
    assert f"{name} target 1750.00 us: 359 counts, 1751.92 us" in out
    assert boards[board].pulse_us(15) == pytest.approx(359 * 4.88 / (1 + CLOCK_ERRORS[board]), rel=1e-9)
    assert boards[1 - board].pulse_us(15) == 0.0


def test_imu_reads_on_the_models_bus(pi, capsys):
    from hexopt.cli import main

    _, _, opened = pi
    assert main(["imu", "--model", MODEL, "--count", "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# MPU-6050 bus 1 address 0x68") and out.count(" still ") == 2
    assert opened == [1]


def test_imu_ground_on_the_boards_takes_the_stance(pi, capsys):
    """No Maestro to read the pose from: the ground from the stance's feet, each line."""
    from hexopt.cli import main

    assert main(["imu", "--model", MODEL, "--count", "2", "--ground"]) == 0
    out = capsys.readouterr().out
    assert "pose: the [stance]" in out.splitlines()[0]
    assert all(" ground " in line and " margin " in line for line in out.splitlines()[1:])


def _gpio(model, boards, wiring=None):
    from hexopt.clock import ManualClock
    from hexopt.emulators.gpio_edges_emulator import EmulatedGpio, probe_wiring

    clock = ManualClock()  # the lines' time: the emulated edges need no waiting
    return EmulatedGpio(probe_wiring(model, boards) if wiring is None else wiring, now=clock.now, sleep=clock.sleep,
                        seed=5)


def _servo_clock(line_factory, *argv, model_path=MODEL):
    from hexopt.cli import build_parser

    args = build_parser().parse_args(["servo", "--model", model_path, "--clock", *argv])
    out, err = io.StringIO(), io.StringIO()
    code = args.func(args, out=out, err=err, line_factory=line_factory)
    return code, out.getvalue(), err.getvalue()


def test_servo_clock_times_both_boards_on_their_lines(pi, model):
    boards, _, opened = pi
    code, out, err = _servo_clock(_gpio(model, boards).open_line)
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 2 and opened == [1]
    for line, board, error in zip(lines, ("0 (0x40)", "1 (0x41)"), CLOCK_ERRORS):
        assert line.startswith(f"PCA9685 board {board}: frame ")
        factor = float(line.split("clock factor ")[1].split()[0])
        assert factor == pytest.approx(1 + error, abs=2e-5)  # printed to 1e-5; the host's clock exact here
    assert "/dev/gpiochip0 line 5" in lines[0] and "/dev/gpiochip0 line 6" in lines[1]
    assert all(b.pulses_us() == [0.0] * 16 for b in boards)  # nothing left emitting


def test_servo_clock_with_a_line_wired_to_nothing_is_one_error_line(pi, model):
    boards, _, _ = pi
    code, out, err = _servo_clock(_gpio(model, boards, wiring={}).open_line)
    assert code == 2 and out == ""
    assert err.startswith("error: clock probe of PCA9685 board 0 (0x40) output 12 on /dev/gpiochip0 line 5: no edge")
    assert err.count("\n") == 1


def test_servo_clock_without_probes_or_on_a_maestro_is_one_error_line(pi, tmp_path):
    text = open(MODEL).read()
    start = text.index("clock_probes = [")
    path = tmp_path / "no_probes.toml"
    path.write_text(text[:start] + text[text.index("]\n", start) + 2:])
    code, _, err = _servo_clock(None, model_path=str(path))
    assert code == 2 and "declares no clock probes" in err and err.count("\n") == 1
    code, _, err = _servo_clock(None, model_path=str(ROOT / "models" / "freenove_big_hexapod.toml"))
    assert code == 2 and "a Maestro runs on a crystal" in err and err.count("\n") == 1


def test_the_robot_opens_with_its_clocks_timed_before_the_rest_pose(pi, model):
    """``hexopt calibrate``'s way of opening the robot (:func:`hexopt.cli.robot.time_clocks`):
    the clocks timed, the boards run at them, then the rest pose: every pulse the host reads
    back is what the board really emits (3 % and 2 % off at the nominal clock)."""
    from hexopt.cli.robot import open_robot, time_clocks

    boards, _, _ = pi
    sink = []
    args = SimpleNamespace(port=None, device_number=None, i2c_bus=1, imu_address=0x68)
    with open_robot(args, model=model, before_rest=time_clocks(model, sink, _gpio(model, boards).open_line)) as robot:
        assert len(sink) == 1 and robot.rest_pose is not None
        assert sink[0].factors == pytest.approx([1 + e for e in CLOCK_ERRORS], abs=2e-5)
        for cal in model.servos:
            board, output = divmod(cal.channel, 16)
            assert robot.maestro.get_position_us(cal.channel) == pytest.approx(boards[board].pulse_us(output), rel=1e-4)
