"""models/freenove_big_hexapod_pca9685.toml against models/freenove_big_hexapod.toml: the same
robot on its own PCA9685 boards, so the two files may differ in the name, the controller and
the servo channels only; and the channels are those Freenove's own code drives each servo from."""

from __future__ import annotations

import dataclasses
import re
import tomllib

import pytest

from conftest import ROOT
from hexopt.robot.model import load_model

MAESTRO = ROOT / "models" / "freenove_big_hexapod.toml"
PCA9685 = ROOT / "models" / "freenove_big_hexapod_pca9685.toml"

#: Freenove's Control.py setLegAngle (commit 036a854), transcribed here independently of both
#: model files: Freenove's servo channel of each (coxa, femur, tibia), by hexopt's leg name
#: (leg 1 = RF ... leg 6 = LF, models/freenove_big_hexapod.toml's frames).
SET_LEG_ANGLE = {"RF": (15, 14, 13), "RM": (12, 11, 10), "RR": (9, 8, 31),
                 "LR": (22, 23, 27), "LM": (19, 20, 21), "LF": (16, 17, 18)}


def _freenove_output(channel: int) -> tuple[int, int]:
    """(I2C address, output) of Freenove's channel: Servo.py's setServoAngle sends 0-15 to the
    board at 0x41 and 16-31, less 16, to the one at 0x40."""
    return (0x41, channel) if channel < 16 else (0x40, channel - 16)


def _without_controller_and_channels(path):
    doc = tomllib.loads(path.read_text())
    doc.pop("name")
    doc.pop("controller")
    for leg in doc["legs"].values():
        if isinstance(leg, dict):
            for key in [k for k in leg if k.endswith("_servo")]:
                leg[key].pop("channel")
    return doc


def test_the_two_files_agree_on_everything_but_the_controller_and_channels():
    maestro, pca = _without_controller_and_channels(MAESTRO), _without_controller_and_channels(PCA9685)
    assert maestro == pca
    # and the removal left something to compare: every leg's three servo tables
    assert sum(key.endswith("_servo") for leg in pca["legs"].values() if isinstance(leg, dict) for key in leg) == 18


def test_the_loaded_robots_agree_but_for_the_controller_and_channels():
    a, b = load_model(MAESTRO), load_model(PCA9685)
    assert a.leg_names == b.leg_names and a.leg_kind == b.leg_kind
    assert [dataclasses.replace(s, channel=0) for s in a.servos] == [dataclasses.replace(s, channel=0) for s in b.servos]
    assert [s.channel for s in a.servos] != [s.channel for s in b.servos]
    assert (a.controller.kind, b.controller.kind) == ("maestro", "pca9685")


def test_the_boards_are_freenoves():
    c = load_model(PCA9685).controller
    assert (c.addresses, c.frequency_hz, c.oscillator_hz, c.i2c_bus) == ((0x40, 0x41), 50.0, 25e6, 1)


def test_each_servo_is_on_the_board_and_output_freenoves_code_drives_it_from():
    model = load_model(PCA9685)
    c = model.controller
    for leg in model.legs:
        for joint, freenove in zip(leg.joint_names, SET_LEG_ANGLE[leg.name]):
            board, output = divmod(dict(zip(leg.joint_names, leg.servos))[joint].channel, 16)
            assert (c.addresses[board], output) == _freenove_output(freenove), (leg.name, joint)
    # RR spans the two boards, as Freenove wires it
    rr = [s.channel // 16 for s in model.leg("RR").servos]
    assert sorted(set(rr)) == [0, 1]


@pytest.mark.parametrize("path", [MAESTRO, PCA9685])
def test_each_files_comment_names_the_same_freenove_channel(path):
    """Both files say beside each servo which Freenove channel it is: the same one, Control.py's."""
    found = re.findall(r"\[legs\.(\w\w)\]|^(\w+)_servo = .*# Freenove channel (\d+)", path.read_text(), re.M)
    named, leg = {}, None
    for leg_name, joint, channel in found:
        leg = leg_name or leg
        if joint:
            named.setdefault(leg, []).append(int(channel))
    assert {k: tuple(v) for k, v in named.items()} == SET_LEG_ANGLE
