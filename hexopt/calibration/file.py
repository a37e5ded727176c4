"""The calibration file ``hexopt calibrate`` writes and ``hexopt level --calibration`` reads.

TOML, units in the keys (the model file's conventions)::

    model_sha256 = "…"                 # the model file it was made for; another is refused
    model_name = "paper_hexapod"
    date = "2026-12-16T15:50:00+00:00"
    method = "…"
    temperature_C = 31.2               # the IMU die temperature during the measurements

    [imu]
    level_roll_deg = 0.512             # what the IMU reads (paper eqs. 1–2) with body z vertical
    level_pitch_deg = -1.203
    level_roll_sigma_deg = 0.018
    level_pitch_sigma_deg = 0.017

    [knee_gain]                        # actual / nominal angle change
    LF = 1.012 …
    [knee_gain_sigma]
    [knee_offset_deg]                  # angle error at the servo's neutral
    [knee_offset_sigma_deg]

    [load]                             # optional: how the feet sink under the body's weight
    knee_compliance_rad_per_m = 5.2    # κ = weight / knee servo stiffness (docs/design.md §15)
    com_mm = [-1.6, 2.2]               # the centre of mass, x and y, body frame

What it corrects (:meth:`Calibration.apply`): each knee servo's calibration (the pulse of the
angle the joint really takes: ``neutral_deg + offset``, ``us_per_rad / gain``), shrinking a
knee limit the corrected servo can no longer reach inside its pulse limits; and the IMU's
level reference, as the rotation :meth:`Calibration.imu_correction` that takes the reading of a
level body onto what a perfectly mounted IMU reads. The generated solver is unchanged (the
geometry is the model's).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexopt.errors import HexoptError
from hexopt.robot import tilt

#: The MPU-6050's zero-g offset drifts by up to ±35 mg (X, Y) over 0…70 °C (datasheet §6.2,
#: "Zero-G Level Change vs. Temperature"), taken as linear: 0.5 mg/°C, ≈ 0.029° of level
#: reference per °C away from the calibration's temperature (a bound; the twin draws within it).
ZERO_G_TEMPCO_MG_PER_C = 35.0 / 70.0
#: Without a band to compare with, a temperature this far from the calibration's (°C) gets a
#: warning (up to 0.14° of drift).
TEMPERATURE_WARNING_C = 5.0


class CalibrationFileError(HexoptError):
    """A calibration file is unreadable, malformed, or made for another model."""


@dataclass(frozen=True)
class Calibration:
    """What ``hexopt calibrate`` identified (angles in rad here; degrees in the file)."""

    model_sha256: str
    model_name: str
    date: str
    method: str
    temperature_c: float
    imu_level: tuple[float, float]               # paper (roll, pitch) of a level body, rad
    imu_level_sigma: tuple[float, float]
    knee_gain: dict[str, float]
    knee_gain_sigma: dict[str, float]
    knee_offset: dict[str, float]                # rad
    knee_offset_sigma: dict[str, float]
    unobserved: tuple[str, ...] = ()
    #: κ, rad/m (``[load] knee_compliance_rad_per_m``), None in files without it.
    knee_compliance: float | None = None
    #: Centre of mass (x, y) in the body frame, m (``[load] com_mm``), None without it.
    com_xy: tuple[float, float] | None = None
    #: The accelerometer's tilt sensitivity E (the fit's 2×2, row-major: roll from roll, roll
    #: from pitch, pitch from roll, pitch from pitch; the reading is (I + E) × the true paper
    #: roll and pitch + the level reference), ``[imu] tilt_sensitivity``; None without it.
    imu_tilt_sensitivity: tuple[float, float, float, float] | None = None

    def sag(self):
        """The feet's sag under load (:class:`hexopt.levelling.ground.Sag`) for the ground
        estimate, or None when the file does not carry it."""
        if self.knee_compliance is None or self.com_xy is None:
            return None
        from hexopt.levelling.ground import Sag

        return Sag(compliance=self.knee_compliance, com_xy=self.com_xy)

    # -- use --------------------------------------------------------------------------------

    def check_model(self, model, path="calibration") -> None:
        """Refuse a calibration made for another model file."""
        if self.model_sha256 != model.sha256:
            raise CalibrationFileError(
                f"{path}: made for model {self.model_name!r} (sha256 {self.model_sha256[:12]}…), "
                f"not for {model.path} (sha256 {model.sha256[:12]}…): run hexopt calibrate again")

    def apply(self, model):
        """``(model', notes)``: the model with corrected knee servo calibrations (same geometry
        and SHA-256, so the compiled solver still matches), and one note per knee limit that
        shrank because the corrected servo cannot reach it inside its pulse limits."""
        self.check_model(model)
        legs, notes = [], []
        for leg in model.legs:
            cal = leg.knee_servo
            g, o = self.knee_gain[leg.name], self.knee_offset[leg.name]
            new = dataclasses.replace(cal, neutral_angle=cal.neutral_angle + o, us_per_rad=cal.us_per_rad / g)
            reach = sorted(float(new.angle_rad(us)) for us in (cal.min_us, cal.max_us))
            lo, hi = leg.knee_limits
            lo2, hi2 = max(lo, reach[0]), min(hi, reach[1])
            if (lo2, hi2) != (lo, hi):
                notes.append(f"{leg.name}.knee: limits shrink from [{math.degrees(lo):.2f}, "
                             f"{math.degrees(hi):.2f}] to [{math.degrees(lo2):.2f}, {math.degrees(hi2):.2f}] deg "
                             f"(the calibrated servo reaches no further inside its pulse limits)")
            legs.append(dataclasses.replace(leg, knee_servo=new, knee_limits=(lo2, hi2)))
        return dataclasses.replace(model, legs=tuple(legs)), notes

    def imu_correction(self, model) -> np.ndarray:
        """(3, 3) linear map in IMU axes for every raw accelerometer vector: the rotation taking
        what the IMU reads on a level body onto what a perfectly mounted IMU reads there
        (``model.imu_rotation.T @ z``), then, with ``imu_tilt_sensitivity``, (I + E)⁻¹ on the
        two tilt components (x and y against z: for the paper's small angles, roll ≈ x/z and
        pitch ≈ y/z), so that a tilt reads as large as the gains calibrated with it say."""
        R = self._level_rotation(model)
        if self.imu_tilt_sensitivity is None:
            return R
        S = np.eye(3)  # E is in the IMU's axes, whose z is the body's on every model here
        S[:2, :2] = np.linalg.inv(np.eye(2) + np.reshape(self.imu_tilt_sensitivity, (2, 2)))
        return S @ R

    def _level_rotation(self, model) -> np.ndarray:
        """(3, 3) rotation in IMU axes taking what the IMU reads on a level body onto what a
        perfectly mounted IMU reads there (``model.imu_rotation.T @ z``)."""
        r, p = self.imu_level
        u0 = np.array([math.sin(r), math.sin(p), math.sqrt(max(0.0, 1 - math.sin(r) ** 2 - math.sin(p) ** 2))])
        return tilt.rotation_between(u0, model.imu_rotation.T @ tilt.Z)

    def reference_drift_bound(self, temperature_c: float) -> float:
        """How far the IMU's level reference may have drifted at die temperature
        ``temperature_c`` (°C) from the calibration's, per axis, rad
        (:data:`ZERO_G_TEMPCO_MG_PER_C`)."""
        return math.atan(ZERO_G_TEMPCO_MG_PER_C * 1e-3 * abs(temperature_c - self.temperature_c))

    def temperature_note(self, temperature_c: float, tolerance: float | None = None) -> str | None:
        """A warning when the IMU is far enough from the calibration temperature to matter,
        else None: when the drift bound (:meth:`reference_drift_bound`) exceeds half the band
        ``tolerance`` (rad), or without one, beyond :data:`TEMPERATURE_WARNING_C`."""
        d = temperature_c - self.temperature_c
        bound = self.reference_drift_bound(temperature_c)
        if (bound <= 0.5 * tolerance) if tolerance is not None else abs(d) <= TEMPERATURE_WARNING_C:
            return None
        versus = "" if tolerance is None else f", more than half the +-{math.degrees(tolerance):g} deg band"
        return (f"IMU at {temperature_c:.1f} C, {d:+.1f} C from the calibration's "
                f"{self.temperature_c:.1f} C: its level reference may have drifted by up to "
                f"{math.degrees(bound):.3f} deg (datasheet: {ZERO_G_TEMPCO_MG_PER_C:g} mg/C){versus}: "
                f"calibrate at the temperature the robot works at")

    # -- file -------------------------------------------------------------------------------

    def to_toml(self) -> str:
        def table(name, values, fmt):
            return f"\n[{name}]\n" + "".join(f"{k} = {fmt(v)}\n" for k, v in values.items())

        deg = math.degrees
        out = ["# hexopt calibration of the robot as built (hexopt calibrate; docs/design.md §15)\n",
               f'model_sha256 = "{self.model_sha256}"\n', f'model_name = "{self.model_name}"\n',
               f'date = "{self.date}"\n', f'method = "{self.method}"\n',
               f"temperature_C = {self.temperature_c:.2f}\n",
               "\n[imu]\n", f"level_roll_deg = {deg(self.imu_level[0]):.5f}\n",
               f"level_pitch_deg = {deg(self.imu_level[1]):.5f}\n",
               f"level_roll_sigma_deg = {deg(self.imu_level_sigma[0]):.5f}\n",
               f"level_pitch_sigma_deg = {deg(self.imu_level_sigma[1]):.5f}\n",
               *([] if self.imu_tilt_sensitivity is None else [
                   "tilt_sensitivity = [" + ", ".join(f"{v:.6f}" for v in self.imu_tilt_sensitivity) + "]\n"]),
               table("knee_gain", self.knee_gain, lambda v: f"{v:.6f}"),
               table("knee_gain_sigma", self.knee_gain_sigma, lambda v: f"{v:.6f}"),
               table("knee_offset_deg", self.knee_offset, lambda v: f"{deg(v):.5f}"),
               table("knee_offset_sigma_deg", self.knee_offset_sigma, lambda v: f"{deg(v):.5f}"),
               *([] if self.knee_compliance is None or self.com_xy is None else [
                   "\n[load]\n", f"knee_compliance_rad_per_m = {self.knee_compliance:.6f}\n",
                   f"com_mm = [{1e3 * self.com_xy[0]:.4f}, {1e3 * self.com_xy[1]:.4f}]\n"]),
               "\n[unobserved]\n",
               "combinations = [" + ", ".join(f'"{c}"' for c in self.unobserved) + "]\n"]
        return "".join(out)

    def write(self, path) -> None:
        try:
            Path(path).write_text(self.to_toml())
        except OSError as exc:
            raise CalibrationFileError(f"cannot write the calibration {path}: {exc.strerror}") from None


def _number(path, d, key, where):
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CalibrationFileError(f"{path}: {where}{key}: expected a finite number, got {v!r}")
    return float(v)


def _per_leg(path, doc, table, legs, *, lo, hi, unit=1.0):
    t = doc.get(table)
    if not isinstance(t, dict):
        raise CalibrationFileError(f"{path}: [{table}] is missing")
    extra = set(t) - set(legs)
    if extra:
        raise CalibrationFileError(f"{path}: [{table}] has unknown legs {sorted(extra)}")
    out = {}
    for leg in legs:
        v = _number(path, t, leg, f"{table}.")
        if not lo <= v <= hi:
            raise CalibrationFileError(f"{path}: {table}.{leg} = {v} is outside [{lo}, {hi}]")
        out[leg] = v * unit
    return out


def _load(path, doc) -> dict:
    """``[load]`` (optional): the knee compliance and the centre of mass."""
    t = doc.get("load")
    if t is None:
        return {}
    if not isinstance(t, dict):
        raise CalibrationFileError(f"{path}: [load] must be a table")
    kappa = _number(path, t, "knee_compliance_rad_per_m", "load.")
    if not 0.0 <= kappa <= 100.0:
        raise CalibrationFileError(f"{path}: load.knee_compliance_rad_per_m = {kappa} is outside [0, 100]")
    com = t.get("com_mm")
    if not (isinstance(com, list) and len(com) == 2):
        raise CalibrationFileError(f"{path}: load.com_mm: expected [x, y] in mm, got {com!r}")
    xy = tuple(_number(path, {"com_mm": v}, "com_mm", "load.") for v in com)
    if max(abs(v) for v in xy) > 500.0:
        raise CalibrationFileError(f"{path}: load.com_mm = {list(xy)} is more than 500 mm off the body centre")
    return {"knee_compliance": kappa, "com_xy": (xy[0] * 1e-3, xy[1] * 1e-3)}


def _tilt_sensitivity(path, imu: dict):
    """``[imu] tilt_sensitivity`` (optional): four finite numbers, each within ±0.2 (the
    datasheet allows ±3 % and ±2 %)."""
    v = imu.get("tilt_sensitivity")
    if v is None:
        return None
    if not isinstance(v, list) or len(v) != 4:
        raise CalibrationFileError(f"{path}: imu.tilt_sensitivity: expected 4 numbers "
                                   f"[roll-roll, roll-pitch, pitch-roll, pitch-pitch], got {v!r}")
    out = tuple(_number(path, {"tilt_sensitivity": x}, "tilt_sensitivity", "imu.") for x in v)
    if max(abs(x) for x in out) > 0.2:
        raise CalibrationFileError(f"{path}: imu.tilt_sensitivity = {list(out)}: an entry beyond +-0.2")
    return out


def read(path, model) -> Calibration:
    """Load a calibration file and check it against ``model``.

    Raises
    ------
    CalibrationFileError
        Unreadable, not TOML, a key missing or out of range, or made for another model.
    """
    try:
        doc = tomllib.loads(Path(path).read_text())
    except OSError as exc:
        raise CalibrationFileError(f"{path}: cannot read calibration file: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationFileError(f"{path}: not a valid TOML file: {exc}") from None
    for key in ("model_sha256", "model_name", "date", "method"):
        if not isinstance(doc.get(key), str):
            raise CalibrationFileError(f"{path}: {key}: expected a string")
    imu = doc.get("imu")
    if not isinstance(imu, dict):
        raise CalibrationFileError(f"{path}: [imu] is missing")
    legs = model.leg_names
    rad = math.radians
    cal = Calibration(
        model_sha256=doc["model_sha256"], model_name=doc["model_name"], date=doc["date"],
        method=doc["method"], temperature_c=_number(path, doc, "temperature_C", ""),
        imu_level=(rad(_number(path, imu, "level_roll_deg", "imu.")), rad(_number(path, imu, "level_pitch_deg", "imu."))),
        imu_level_sigma=(rad(_number(path, imu, "level_roll_sigma_deg", "imu.")),
                         rad(_number(path, imu, "level_pitch_sigma_deg", "imu."))),
        knee_gain=_per_leg(path, doc, "knee_gain", legs, lo=0.8, hi=1.25),
        knee_gain_sigma=_per_leg(path, doc, "knee_gain_sigma", legs, lo=0.0, hi=1.0),
        knee_offset=_per_leg(path, doc, "knee_offset_deg", legs, lo=-15.0, hi=15.0, unit=math.pi / 180),
        knee_offset_sigma=_per_leg(path, doc, "knee_offset_sigma_deg", legs, lo=0.0, hi=15.0, unit=math.pi / 180),
        unobserved=tuple(doc.get("unobserved", {}).get("combinations", ())),
        imu_tilt_sensitivity=_tilt_sensitivity(path, imu),
        **_load(path, doc))
    for i, v in enumerate(cal.imu_level):
        if abs(v) > rad(10.0):
            raise CalibrationFileError(f"{path}: imu.level_{('roll', 'pitch')[i]}_deg is more than 10 deg")
    cal.check_model(model, path)
    return cal
