"""``hexopt bench --bus`` (:mod:`hexopt.bench.bus_time`): its figures against the bytes counted
by hand from the transfers the drivers send, and its wiring into ``hexopt bench``."""

from __future__ import annotations

import json

import pytest

from hexopt.bench import bus_time
from hexopt.cli import main
from hexopt.robot.model import load_model

from conftest import ROOT


@pytest.fixture(scope="module")
def res():
    return bus_time.run_bus_benchmark(load_model(ROOT / "models/paper_hexapod_pca9685.toml"))


def test_freenove_layout_is_eighteen_servos_on_both_boards():
    """The Freenove rows are the model file's boards and channels (which tests/unit/robot/
    test_model_freenove_pca9685.py checks against Freenove's own code)."""
    model = load_model(ROOT / "models" / bus_time.FREENOVE_MODEL)
    addresses, ch = bus_time.freenove_layout(load_model(ROOT / "models/paper_hexapod_pca9685.toml"))
    assert (addresses, ch) == bus_time.layout(model) == bus_time.freenove_layout(model)
    assert addresses == (0x40, 0x41) and len(set(ch)) == 18
    # 0x40 (board 0): outputs 0-7, 11, 15 (Freenove 16-23, 27, 31); 0x41 (board 1): outputs 8-15
    assert sorted(c for c in ch if c < 16) == [0, 1, 2, 3, 4, 5, 6, 7, 11, 15]
    assert sorted(c - 16 for c in ch if c >= 16) == list(range(8, 16))


def test_the_freenove_model_benchmarks_as_the_freenove_rows():
    res = bus_time.run_bus_benchmark(load_model(ROOT / "models" / bus_time.FREENOVE_MODEL))
    assert res["model"] == "freenove_big_hexapod_pca9685"
    assert set(res["commands"]) == {"freenove_18_servos_two_boards", "freenove_18_servos_per_register_writes",
                                    "imu_sample"}
    assert res["commands"]["freenove_18_servos_two_boards"]["bits"] == 904


def test_commands_counted_by_hand(res):
    c = res["commands"]
    # 0x40 writes outputs 0-15 (64 bytes: 8-10 and 12-14 re-sent), 0x41 outputs 8-15 (32 bytes);
    # each transfer adds its address byte and the register pointer, a START and a STOP
    two = c["freenove_18_servos_two_boards"]
    assert (two["transactions"], two["bytes"], two["bits"]) == (2, 66 + 34, 9 * 100 + 2 * 2)
    # Adafruit's set_pwm: 4 write_byte_data (3 bytes, 29 bit times) per servo
    per_reg = c["freenove_18_servos_per_register_writes"]
    assert (per_reg["transactions"], per_reg["bytes"], per_reg["bits"]) == (72, 216, 72 * 29)
    paper = c["paper_hexapod_pca9685_12_servos"]
    assert (paper["transactions"], paper["bytes"], paper["bits"]) == (1, 50, 452)
    # one INT_STATUS poll (4 bytes, 39 bits) and the 14-byte burst (17 bytes, 156 bits)
    assert (c["imu_sample"]["bytes"], c["imu_sample"]["bits"]) == (21, 195)
    assert two["us"]["100kHz"] == pytest.approx(9040) and two["us"]["400kHz"] == pytest.approx(2260)


def test_walking_tick_budget(res):
    t = res["ticks"]["paper_hexapod_pca9685_12_servos"]
    # two samples and the pose, plus a 115-bit mode read (6 messages, 12 bytes) every 50 ticks
    assert t["tick"]["bits"] == 2 * 195 + 452 and t["check"]["bits"] == 9 * 12 + 2 + 5
    assert t["ticks_per_check"] == pytest.approx(50)
    assert t["bits_per_tick"] == pytest.approx(842 + 115 / 50)
    assert t["utilisation"]["100kHz"] == pytest.approx(844.3 / 100e3 / 0.02)
    assert all(t["holds_50hz_on_the_bus"].values()) and len(t["holds_50hz_on_the_bus"]) == 5
    f = res["ticks"]["freenove_18_servos_two_boards"]
    assert f["bits_per_tick"] == pytest.approx(2 * 195 + 904 + 2 * 115 / 50)
    assert f["holds_50hz_on_the_bus"]["100kHz"] and not f["holds_50hz_on_the_bus"]["pi3b_default_62k5"]


def test_bench_bus_flag(tmp_path, capsys):
    out = tmp_path / "bus.json"
    assert main(["bench", "--bus", "--json", str(out)]) == 0
    assert "freenove_18_servos_two_boards" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["commands"]["imu_sample"]["bits"] == 195
    assert main(["bench", str(ROOT / "models/paper_hexapod.toml"), "--bus"]) != 0  # a Maestro model: refused
    assert "not on PCA9685 boards" in capsys.readouterr().err
