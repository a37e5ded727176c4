"""The calibration's robot identity: the optional ``[identity] imu_self_test`` of format 2 (the
MPU-6050's four self-test trim bytes read at calibration time), its round trip, old files
without it, every bad value refused in one line naming the file and the key, and the warning
when another IMU reads back."""

from __future__ import annotations

import dataclasses

import pytest

from conftest import ROOT
from calibration_cases import assert_table_refused
from format_fingerprints import GOLDEN_CALIBRATION
from hexopt.calibration.file import CalibrationFileError, read

GOLDEN = ROOT / GOLDEN_CALIBRATION
TRIM = (0xF7, 0x95, 0x64, 0x21)


def test_a_file_without_identity_still_loads(model):
    cal = read(GOLDEN, model)
    assert cal.imu_self_test is None
    assert cal.identity_note(TRIM) is None  # nothing to compare with: no warning


def test_the_identity_round_trips(model, tmp_path):
    cal = dataclasses.replace(read(GOLDEN, model), imu_self_test=TRIM)
    path = tmp_path / "cal.toml"
    cal.write(path)
    text = path.read_text(encoding="utf-8")
    assert "format_version = 2" in text and "[identity]\nimu_self_test = [0xF7, 0x95, 0x64, 0x21]\n" in text
    again = read(path, model)
    assert again.imu_self_test == TRIM
    assert again.to_toml() == cal.to_toml()


def test_another_imu_is_named_in_one_warning(model):
    cal = dataclasses.replace(read(GOLDEN, model), imu_self_test=TRIM)
    assert cal.identity_note(TRIM) is None
    note = cal.identity_note((0xB5, 0x62, 0x8D, 0x11))
    assert note.startswith("the calibration was made on another robot: IMU self-test trim")
    assert "0xB5 0x62 0x8D 0x11 differs from the calibration's 0xF7 0x95 0x64 0x21" in note
    assert "\n" not in note


@pytest.mark.parametrize("table,match", [
    ("imu_self_test = [1, 2, 3]\n", r"cal\.toml: identity\.imu_self_test: expected 4 bytes"),
    ("imu_self_test = [1, 2, 3, 256]\n", r"cal\.toml: identity\.imu_self_test: expected 4 bytes"),
    ("imu_self_test = [1, 2, 3, -1]\n", r"cal\.toml: identity\.imu_self_test: expected 4 bytes"),
    ("imu_self_test = [1, 2, 3, 4.0]\n", r"cal\.toml: identity\.imu_self_test: expected 4 bytes"),
    ("imu_self_test = \"F7956421\"\n", r"cal\.toml: identity\.imu_self_test: expected 4 bytes"),
    ("imu_self_test = [1, 2, 3, 4]\nmaestro = 1\n", r"cal\.toml: identity\.maestro: unknown key"),
], ids=["three", "over-255", "negative", "float", "string", "unknown-key"])
def test_bad_identity_refused_in_one_line(model, tmp_path, table, match):
    assert_table_refused(model, tmp_path, "[identity]\n" + table, match)


# -- the Maestro's USB serial number -------------------------------------------------------------

MAESTRO = "00123456"


def test_the_maestros_serial_number_round_trips_alone_or_with_the_trim(model, tmp_path):
    base = read(GOLDEN, model)
    assert base.maestro_serial_number is None and base.maestro_note(MAESTRO) is None
    for trim, table in ((None, '[identity]\nmaestro_serial_number = "00123456"\n'),
                        (TRIM, '[identity]\nimu_self_test = [0xF7, 0x95, 0x64, 0x21]\n'
                               'maestro_serial_number = "00123456"\n')):
        cal = dataclasses.replace(base, imu_self_test=trim, maestro_serial_number=MAESTRO)
        path = tmp_path / "cal.toml"
        cal.write(path)
        assert table in path.read_text(encoding="utf-8")
        again = read(path, model)
        assert (again.maestro_serial_number, again.imu_self_test) == (MAESTRO, trim)
        assert again.to_toml() == cal.to_toml()
    assert "[identity]" not in base.to_toml()  # nothing identifies the robot: no table


def test_another_maestro_is_named_in_one_warning(model):
    cal = dataclasses.replace(read(GOLDEN, model), maestro_serial_number=MAESTRO)
    assert cal.maestro_note(MAESTRO) is None
    assert cal.maestro_note(None) is None  # this port tells nothing (a pty, a UART)
    note = cal.maestro_note("00654321")
    assert note.startswith("the calibration was made with another Maestro: USB serial number 00654321 "
                           "differs from the calibration's 00123456")
    assert "\n" not in note


@pytest.mark.parametrize("value", ['""', "123456", '"0012\\u00073456"', "[\"00123456\"]", '"' + "0" * 127 + '"'],
                         ids=["empty", "a-number", "control-character", "a-list", "too-long"])
def test_a_bad_serial_number_is_refused_in_one_line(model, tmp_path, value):
    path = tmp_path / "cal.toml"
    read(GOLDEN, model).write(path)
    text = path.read_text(encoding="utf-8").replace(
        "\n[unobserved]\n", f"\n[identity]\nmaestro_serial_number = {value}\n\n[unobserved]\n", 1)
    path.write_text(text, encoding="utf-8")
    with pytest.raises(CalibrationFileError, match=r"cal\.toml: identity\.maestro_serial_number: expected "
                                                   r"the Maestro's USB serial number") as err:
        read(path, model)
    assert "\n" not in str(err.value)
