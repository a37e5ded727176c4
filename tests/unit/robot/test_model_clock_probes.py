"""``[controller] clock_probes``: the reference PCA9685 robot's two wires, and every bad entry
refused in one line naming the file and the key."""

from __future__ import annotations

import pytest

from conftest import ROOT
from hexopt.robot.model import ModelError, load_model
from hexopt.robot.servo import ClockProbe

PCA9685 = ROOT / "models" / "freenove_big_hexapod_pca9685.toml"
PROBES = '''clock_probes = [
  { board = 0, output = 12, gpio_chip = "/dev/gpiochip0", gpio_line = 5 },
  { board = 1, output = 0, gpio_chip = "/dev/gpiochip0", gpio_line = 6 },
]'''


def test_the_reference_robot_times_both_boards_on_spare_outputs():
    model = load_model(PCA9685)
    probes = model.controller.clock_probes
    assert probes == (ClockProbe(0, 12, "/dev/gpiochip0", 5), ClockProbe(1, 0, "/dev/gpiochip0", 6))
    assert not {p.channel for p in probes} & {s.channel for s in model.servos}


def test_no_probes_is_the_default():
    assert load_model(ROOT / "models" / "paper_hexapod_pca9685.toml").controller.clock_probes == ()


@pytest.mark.parametrize("replacement, fragments", [
    ("{ board = 2, output = 12, gpio_line = 5 }", ["clock_probes[0].board", "0-1, got 2"]),
    ("{ board = 0, output = 16, gpio_line = 5 }", ["clock_probes[0].output", "0-15"]),
    ("{ board = 0, output = 11, gpio_line = 5 }", ["clock_probes[0]", "output 11 (channel 11) drives a servo",
                                                    "legs.LR.tibia_servo.channel"]),
    ("{ board = 0, output = 12, gpio_line = -1 }", ["clock_probes[0].gpio_line", ">= 0"]),
    ("{ board = 0, output = 12, gpio_chip = 3, gpio_line = 5 }", ["clock_probes[0].gpio_chip", "/dev/gpiochipN"]),
    ("{ board = 0, output = 12, gpio_line = 5, pin = 29 }", ["unknown key controller.clock_probes[0].pin"]),
    ("{ board = 0, output = 12 }", ["missing key controller.clock_probes[0].gpio_line"]),
])
def test_a_bad_probe_is_one_line_naming_file_and_key(tmp_path, replacement, fragments):
    text = PCA9685.read_text().replace("{ board = 0, output = 12, gpio_chip = \"/dev/gpiochip0\", gpio_line = 5 }",
                                       replacement)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ModelError) as info:
        load_model(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    for f in fragments:
        assert f in msg, msg


@pytest.mark.parametrize("second, fragment", [
    ('{ board = 0, output = 13, gpio_line = 6 }', "board 0 has a clock probe already"),
    ('{ board = 1, output = 0, gpio_line = 5 }', "/dev/gpiochip0 line 5 is clock_probes[0]'s already"),
])
def test_two_probes_on_one_board_or_line_are_refused(tmp_path, second, fragment):
    text = PCA9685.read_text().replace('{ board = 1, output = 0, gpio_chip = "/dev/gpiochip0", gpio_line = 6 }', second)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ModelError, match="clock_probes\\[1\\]") as info:
        load_model(path)
    assert fragment in str(info.value)


def test_probes_are_a_list_of_tables(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(PCA9685.read_text().replace(PROBES, "clock_probes = 5"))
    with pytest.raises(ModelError, match="controller.clock_probes: expected a list of tables"):
        load_model(path)
