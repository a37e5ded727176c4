"""The model file's ``[controller]`` table and its servo tables for any joint: today's files load
unchanged, the new keys load, and every bad input is one error naming file, key, leg and joint."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

import hexopt
from conftest import ROOT, one_error_line
from format_fingerprints import MODEL_FILES, expected, model_fingerprint
from hexopt.robot.servo import DEFAULT_CONTROLLER, Controller
from hexopt.servo import ServoMap

# The paper's robot numbers its twelve servos 0-11, hip before knee, legs LF LM LR RF RM RR.
NAME_LINE = 'name = "paper_hexapod"'


def _write(tmp_path, text, name="m.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _with_controller(model_text, table: str) -> str:
    """The reference model with a ``[controller]`` table (placed before the first table)."""
    assert NAME_LINE in model_text
    return model_text.replace(NAME_LINE, f"{NAME_LINE}\n\n[controller]\n{table}\n", 1)


@pytest.mark.parametrize("path", MODEL_FILES)
def test_todays_model_files_load_unchanged(path):
    model = hexopt.load_model(ROOT / path)
    assert model_fingerprint(model) == expected(path)
    assert model.controller == DEFAULT_CONTROLLER


def test_the_default_controller_is_the_largest_maestro():
    c = DEFAULT_CONTROLLER
    assert (c.kind, c.boards, c.channels) == ("maestro", 1, 24)
    assert c.board_output(11) == (0, 11) and c.channel(0, 23) == 23
    assert c.has_channel(23) and not c.has_channel(24) and not c.has_channel(-1)


def test_channels_are_numbered_across_boards():
    c = Controller(kind="maestro", boards=2, outputs_per_board=16)
    assert c.channels == 32
    assert c.board_output(19) == (1, 3) and c.channel(1, 3) == 19
    with pytest.raises(ValueError, match="channel 32 is beyond a 32-channel maestro"):
        c.board_output(32)
    with pytest.raises(ValueError, match="board 2 output 0"):
        c.channel(2, 0)


@pytest.mark.parametrize("kw,fragment", [
    (dict(kind="ssc32"), "unknown controller kind 'ssc32'"),
    (dict(boards=0), "boards must be"),
    (dict(outputs_per_board=True), "outputs_per_board must be"),
    (dict(min_us=3000.0, max_us=1000.0), "min_us must be less"),
], ids=["kind", "no-boards", "bool-outputs", "pulse-range"])
def test_a_bad_controller_is_refused(kw, fragment):
    with pytest.raises(ValueError, match=fragment):
        Controller(**kw)


@pytest.mark.parametrize("table,channels", [('kind = "maestro"', 24), ("channels = 12", 12),
                                            ('kind = "maestro"\nchannels = 18', 18)],
                         ids=["kind-only", "mini-maestro-12", "both"])
def test_a_controller_table_loads_and_changes_no_other_value(model_text, tmp_path, table, channels):
    model = hexopt.load_model(_write(tmp_path, _with_controller(model_text, table)))
    assert model.controller == Controller(kind="maestro", boards=1, outputs_per_board=channels)
    got, want = model_fingerprint(model), expected(MODEL_FILES[0])
    assert got.pop("sha256") != want.pop("sha256")  # a new key is a new file
    assert got == want


# Each case: (id, the [controller] table or None, text substitutions (old, new), fragments the
# one error must contain besides the file's path).
BAD = [
    ("unknown-kind", 'kind = "ssc32"', [], ["controller.kind", "unknown servo controller 'ssc32'",
                                           "known: 'maestro', 'pca9685'"]),
    ("kind-not-a-string", "kind = 3", [], ["controller.kind", "unknown servo controller 3"]),
    ("channels-not-a-maestro", "channels = 16", [], ["controller.channels", "6, 12, 18, 24", "got 16"]),
    ("channels-float", "channels = 12.0", [], ["controller.channels", "got 12.0"]),
    ("channels-bool", "channels = true", [], ["controller.channels", "got True"]),
    ("another-kinds-key", "channels = 12\naddresses = [64, 65]", [], ["unknown key controller.addresses"]),
    ("channel-beyond-a-mini-maestro-12", "channels = 12",
     [("knee_servo = { channel = 11,", "knee_servo = { channel = 12,")],
     ["legs.RR.knee_servo.channel", "channel 12 of leg RR's knee", "beyond the controller",
      "12-channel maestro (channels 0-11)"]),
    ("channel-beyond-a-micro-maestro", "channels = 6", [],
     ["legs.RF.hip_servo.channel", "channel 6 of leg RF's hip", "6-channel maestro"]),
    ("channel-beyond-the-default", None, [("knee_servo = { channel = 1,", "knee_servo = { channel = 24,")],
     ["legs.LF.knee_servo.channel", "channel 24 of leg LF's knee", "24-channel maestro (channels 0-23)"]),
    ("negative-channel", None, [("hip_servo = { channel = 4,", "hip_servo = { channel = -1,")],
     ["legs.LR.hip_servo.channel", "expected a channel number >= 0, got -1"]),
    ("channel-not-a-number", None, [("hip_servo = { channel = 8,", 'hip_servo = { channel = "8",')],
     ["legs.RM.hip_servo.channel", "got '8'"]),
    ("two-joints-one-channel", "channels = 12", [("knee_servo = { channel = 9,", "knee_servo = { channel = 8,")],
     ["legs.RM.knee_servo.channel", "channel 8 is already used by legs.RM.hip_servo.channel"]),
    ("controller-not-a-table", None, [(NAME_LINE, f"{NAME_LINE}\ncontroller = \"maestro\"")],
     ["controller", "expected a table"]),
]


def _bad_text(model_text, table, subs):
    text = model_text if table is None else _with_controller(model_text, table)
    for old, new in subs:
        assert old in text, f"test data out of date: {old!r} not in the model file"
        text = text.replace(old, new, 1)
    return text


@pytest.mark.parametrize("table,subs,fragments", [pytest.param(*b[1:], id=b[0]) for b in BAD])
def test_bad_controller_input_names_file_key_leg_and_joint(model_text, tmp_path, table, subs, fragments):
    path = _write(tmp_path, _bad_text(model_text, table, subs), "bad.toml")
    with pytest.raises(hexopt.ModelError) as info:
        hexopt.load_model(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ")
    for part in fragments:
        assert part in msg, (part, msg)


@pytest.mark.parametrize("case", ["unknown-kind", "channel-beyond-a-mini-maestro-12"])
def test_bad_controller_input_is_one_error_line(model_text, tmp_path, case):
    _, table, subs, fragments = next(b for b in BAD if b[0] == case)
    path = _write(tmp_path, _bad_text(model_text, table, subs), "bad.toml")
    r = subprocess.run([sys.executable, "-m", "hexopt", "plot-leg", str(path), "-o", str(tmp_path / "leg.png")],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    one_error_line(r, str(path), *fragments)
    assert not (tmp_path / "leg.png").exists()


# -- joints by name ---------------------------------------------------------------------------

def test_joints_by_name_are_the_named_fields(model):
    leg = model.leg("LM")
    assert leg.joint_names == model.joint_names == ("hip", "knee")
    assert leg.servo("knee") is leg.knee_servo and leg.servo("hip") is leg.hip_servo
    assert leg.limits("knee") == leg.knee_limits and leg.stance_angle("hip") == leg.stance_hip
    assert model.servo("LM", "knee") is leg.knee_servo
    assert leg.servos == (leg.hip_servo, leg.knee_servo)
    assert model.servos == tuple(s for lg in model.legs for s in (lg.hip_servo, lg.knee_servo))
    assert [(s.leg_name, s.joint_name) for s in leg.servos] == [("LM", "hip"), ("LM", "knee")]


def test_an_unknown_joint_is_a_key_error_naming_the_joints(model):
    with pytest.raises(KeyError, match="leg LF has no joint 'coxa' .joints: hip, knee"):
        model.leg("LF").servo("coxa")
    with pytest.raises(KeyError, match="no leg 'XX'"):
        model.servo("XX", "knee")


def test_with_joint_replaces_one_joint(model):
    leg = model.leg("RF")
    servo = dataclasses.replace(leg.knee_servo, neutral_us=1510.0)
    new = leg.with_joint("knee", servo=servo, limits=(0.7, 1.4))
    assert new.knee_servo == servo and new.knee_limits == (0.7, 1.4)
    assert new.hip_servo is leg.hip_servo and new.hip_limits == leg.hip_limits
    assert dataclasses.replace(leg, knee_servo=servo, knee_limits=(0.7, 1.4)) == new


def test_the_servo_map_takes_any_joint_by_name(model):
    m = ServoMap.from_model(model)
    knees, hips = model.stance()
    knees = knees + np.linspace(-0.1, 0.1, 6)
    assert m.controller == model.controller and m.joint_names == ("hip", "knee")
    by_name = m.targets(joints={"knee": knees, "hip": hips})
    assert by_name == m.targets(knees, hips)
    assert m.targets(joints={"knee": knees}) == m.targets(knees)
    angles = m.angles_from_pulses(m.pulses_us(knees, hips))
    np.testing.assert_allclose(angles["knee"], knees, atol=1e-12)
    np.testing.assert_allclose(angles["hip"], hips, atol=1e-12)
    k2, h2 = m.pose_from_pulses(m.pulses_us(knees, hips))
    assert np.array_equal(k2, angles["knee"]) and np.array_equal(h2, angles["hip"])


def test_the_servo_map_refuses_a_joint_the_legs_lack_or_one_given_twice(model):
    m = ServoMap.from_model(model)
    knees, hips = model.stance()
    with pytest.raises(KeyError, match="no joint 'femur'.*joints: hip, knee"):
        m.targets(joints={"femur": knees})
    with pytest.raises(ValueError, match="knee angles given both"):
        m.targets(knees, joints={"knee": knees})


@pytest.mark.parametrize("kind_table", ['kind = "maestro"\nchannels = 24',
                                        'kind = "pca9685"\naddresses = [0x40]'], ids=["maestro", "pca9685"])
def test_on_fault_limp_loads_and_hold_is_the_default(model_text, tmp_path, kind_table):
    held = hexopt.load_model(_write(tmp_path, _with_controller(model_text, kind_table)))
    limp = hexopt.load_model(_write(tmp_path, _with_controller(model_text, f'{kind_table}\non_fault = "limp"'), "l.toml"))
    assert held.controller.on_fault == "hold" and limp.controller.on_fault == "limp"
    assert dataclasses.replace(limp.controller, on_fault="hold") == held.controller


@pytest.mark.parametrize("value", ['"off"', "1", "true"])
def test_a_bad_on_fault_is_one_error_naming_the_key(model_text, tmp_path, value):
    path = _write(tmp_path, _with_controller(model_text, f'kind = "maestro"\non_fault = {value}'))
    with pytest.raises(hexopt.ModelError) as info:
        hexopt.load_model(path)
    assert str(path) in str(info.value) and "controller.on_fault" in str(info.value) and "'hold', 'limp'" in str(info.value)
