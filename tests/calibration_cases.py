"""Bad calibration files, shared by the calibration file's unit tests and their twin half: each
case an edit of a written file's text and the fragments its one error must name."""

import re

import pytest

from conftest import ROOT
from format_fingerprints import GOLDEN_CALIBRATION
from hexopt.calibration.file import CalibrationFileError, read


def assert_table_refused(model, tmp_path, table: str, match: str) -> None:
    """The golden calibration written anew with ``table`` (TOML text, its header included) put
    before ``[unobserved]``: reading it is refused in one line matching ``match``."""
    path = tmp_path / "cal.toml"
    read(ROOT / GOLDEN_CALIBRATION, model).write(path)
    text = path.read_text(encoding="utf-8").replace("\n[unobserved]\n", "\n" + table + "\n[unobserved]\n", 1)
    path.write_text(text, encoding="utf-8")
    with pytest.raises(CalibrationFileError, match=match) as err:
        read(path, model)
    assert "\n" not in str(err.value)


def _entry(leg="LF", joint="knee", **values):
    keys = {"gain": 1.0, "gain_sigma": 0.01, "offset_deg": 0.0, "offset_sigma_deg": 0.1, **values}
    return f"\n[joints.{leg}.{joint}]\n" + "".join(f"{k} = {v}\n" for k, v in keys.items() if v is not None)


# Each case: (id, edit of the version 2 text, fragments the error must contain besides the path).
BAD_V2 = [
    ("gain-out-of-range", lambda t: t.replace("gain = 1.025568", "gain = 3.0"),
     ["joints.LF.knee.gain = 3.0 is outside [0.8, 1.25]"]),
    ("sigma-negative", lambda t: t.replace("gain_sigma = 0.042554", "gain_sigma = -0.1"),
     ["joints.LM.knee.gain_sigma = -0.1 is outside [0.0, 1.0]"]),
    ("offset-out-of-range", lambda t: t.replace("offset_deg = -0.25052", "offset_deg = 20.0"),
     ["joints.LR.knee.offset_deg = 20.0 is outside [-15.0, 15.0]"]),
    ("offset-not-a-number", lambda t: t.replace("offset_deg = -1.25478", 'offset_deg = "a"'),
     ["joints.RF.knee.offset_deg: expected a finite number, got 'a'"]),
    ("missing-entry-key", lambda t: t.replace("offset_sigma_deg = 1.73763\n", ""),
     ["joints.RM.knee.offset_sigma_deg is missing"]),
    ("unknown-entry-key", lambda t: t.replace("gain = 0.963702", "gain = 0.963702\ngian = 1.0"),
     ["joints.RR.knee.gian: unknown key", "known: gain, gain_sigma, offset_deg, offset_sigma_deg"]),
    ("unknown-leg", lambda t: t.replace("[load]", _entry("XX") + "\n[load]"),
     ["joints.XX: model 'paper_hexapod' has no leg 'XX'", "legs: LF, LM, LR, RF, RM, RR"]),
    ("unknown-joint", lambda t: t.replace("[load]", _entry("LF", "elbow") + "\n[load]"),
     ["joints.LF.elbow: leg LF of model 'paper_hexapod' has no joint 'elbow'", "joints: hip, knee"]),
    ("joint-on-one-leg-only", lambda t: t.replace("[load]", _entry("LF", "hip") + "\n[load]"),
     ["joints.LM.hip is missing", "the hip of other legs"]),
    ("a-leg-missing", lambda t: re.sub(r"\[joints\.RR\.knee\]\n(.*\n){4}", "", t),
     ["joints.RR.knee is missing", "the knee of other legs"]),
    ("entry-not-a-table", lambda t: t.replace("[joints.LF.knee]\n", "[joints.LF]\nknee = 1.0\n[joints.LFX]\n"),
     ["joints.LF.knee: expected a table"]),
    ("no-joints", lambda t: t.replace("[joints.", "[other."), ["other: unknown key"]),
    ("a-version-1-table", lambda t: t.replace("[load]", "[knee_gain]\nLF = 1.0\n\n[load]"),
     ["knee_gain: a format_version 1 table in a format_version 2 file"]),
    ("unknown-top-key", lambda t: t.replace("temperature_C", "temperature_F = 1.0\ntemperature_C"),
     ["temperature_F: unknown key"]),
    ("unknown-imu-key", lambda t: t.replace("level_roll_deg", "level_yaw_deg = 0.0\nlevel_roll_deg"),
     ["imu.level_yaw_deg: unknown key"]),
    ("version-0", lambda t: t.replace("format_version = 2", "format_version = 0"),
     ["format_version: expected a whole number >= 1, got 0"]),
    ("version-a-string", lambda t: t.replace("format_version = 2", 'format_version = "2"'),
     ["format_version: expected a whole number >= 1, got '2'"]),
    ("version-a-bool", lambda t: t.replace("format_version = 2", "format_version = true"),
     ["format_version: expected a whole number >= 1, got True"]),
    ("unobserved-not-strings", lambda t: t.replace('combinations = ["', 'combinations = [1, "'),
     ["unobserved.combinations: expected a list of strings"]),
]

BAD_V1 = [
    ("v1-gain-out-of-range", lambda t: t.replace("LF = 1.025568", "LF = 3.0"), ["knee_gain.LF = 3.0 is outside"]),
    ("v1-missing-table", lambda t: t.replace("[knee_offset_deg]", "[knee_offsets]"),
     ["[knee_offset_deg] is missing"]),
    ("v1-unknown-leg", lambda t: t.replace("[knee_gain]\n", "[knee_gain]\nXX = 1.0\n"),
     ["[knee_gain] has unknown legs ['XX']"]),
]
