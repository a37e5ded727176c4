"""The calibration file ``hexopt calibrate`` writes and ``hexopt level --calibration`` reads.

TOML, units in the keys (the model file's conventions). The layout ``hexopt calibrate`` writes,
``format_version = 2``::

    format_version = 2                 # the layout; a newer one than this hexopt knows is refused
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
    level_roll_tempco_deg_per_C = 0.0217          # optional, all four: the level reference at die
    level_pitch_tempco_deg_per_C = 0.0281         # temperature T is level + tempco (T - temperature_C)
    level_roll_tempco_sigma_deg_per_C = 0.0051    # (Calibration.level_at); their 1 sigma
    level_pitch_tempco_sigma_deg_per_C = 0.0051
    tilt_sensitivity = [0.0008, 0.0033, 0.0028, 0.0085]   # optional

    [identity]                         # optional: the robot it was made on
    imu_self_test = [0xF7, 0x95, 0x64, 0x21]   # MPU-6050 SELF_TEST_X/Y/Z/A (0x0D-0x10)
    maestro_serial_number = "00123456"         # the Maestro's USB serial number (a USB port only)

    [controller]                       # optional: the PCA9685 boards' clocks, board 0 first
    clock_factor = [1.045130]          # its oscillator / the model's oscillator_hz
    clock_factor_sigma = [0.005930]

    [joints.LF.knee]                   # one table per calibrated joint: [joints.<leg>.<joint>]
    gain = 1.012                       # actual / nominal angle change
    gain_sigma = 0.028                 # 1 sigma
    offset_deg = -0.74                 # angle error at the servo's neutral
    offset_sigma_deg = 1.39
    # … one per leg; a joint calibrated on one leg is calibrated on every leg

    [deadband.LF.knee]                 # optional: a servo's full dead band as measured
    band_us = 4.52                     # (hexopt calibrate's pulse steps, docs/calibration.md)
    band_sigma_us = 0.21               # 1 sigma
    # … one per measured servo (the knees, or a 3-DOF robot's femurs); the others: the model's

    [load]                             # optional: how the feet sink under the body's weight
    knee_compliance_rad_per_m = 5.2    # κ = weight / knee servo stiffness (docs/design.md §15)
    com_mm = [-1.6, 2.2]               # the centre of mass, x and y, body frame

    [unobserved]
    combinations = ["…"]               # what the measurements could not tell apart

A file without ``format_version`` is version 1 and loads as it always has: instead of the
``[joints.*]`` tables it has four per-leg knee tables, ``[knee_gain]``, ``[knee_gain_sigma]``,
``[knee_offset_deg]`` and ``[knee_offset_sigma_deg]`` (``LF = 1.012`` …).

What it corrects (:meth:`Calibration.apply`): each calibrated joint's servo calibration (the
pulse of the angle the joint really takes: ``neutral_deg + offset``, ``us_per_rad / gain``),
shrinking a joint limit the corrected servo can no longer reach inside its pulse limits; and the
IMU's level reference, as the rotation :meth:`Calibration.imu_correction` that takes the reading
of a level body onto what a perfectly mounted IMU reads; and each measured servo's dead band,
the one the runner's dead-band approach plans with (:data:`DEADBAND_MARGIN_SIGMAS` above the
measured band; every other servo keeps the model's ``deadband_us``). The generated solver is
unchanged (the geometry is the model's).
"""

from __future__ import annotations

import dataclasses
import math
import re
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
#: The zero-g offset's curvature with temperature a linear coefficient leaves, mg/°C², per
#: axis: what a file with the temperature coefficient adds to its drift bound, times the
#: distance squared (0.36 mg ≈ 0.021° at 6 °C). [assumed] The datasheet gives only the drift
#: over 0–70 °C, no curvature; the twin's validation family draws its quadratic term within it
#: (:class:`hexopt.sim.as_built.AsBuiltSpec`).
ZERO_G_CURVATURE_MG_PER_C2 = 0.01
#: ``[imu]``'s optional temperature coefficient keys, °/°C (all four or none): the level
#: reference at die temperature T is ``level + tempco (T − temperature_C)``.
_TEMPCO_KEYS = ("level_roll_tempco_deg_per_C", "level_pitch_tempco_deg_per_C",
                "level_roll_tempco_sigma_deg_per_C", "level_pitch_tempco_sigma_deg_per_C")
#: The largest coefficient a file may hold, °/°C (ten times the datasheet's drift).
_TEMPCO_MAX_DEG_PER_C = 0.3
#: The layout :meth:`Calibration.to_toml` writes and the newest :func:`read` reads: 1, the per-leg
#: knee tables (a file without ``format_version``); 2, the ``[joints.<leg>.<joint>]`` tables.
FORMAT_VERSION = 2
#: The dead band a measured servo gets in :meth:`Calibration.apply`: the measured band plus this
#: many of its σ. The runner's approach (:class:`hexopt.servo.deadband.DeadbandApproach`)
#: guarantees a move only for a band at least the servo's own: too wide costs a slightly longer
#: back-off, too narrow a correction the servo ignores.
DEADBAND_MARGIN_SIGMAS = 2.0
#: ``[deadband.<leg>.<joint>]``'s keys and their range, µs (the model file's ``deadband_us``'s).
_DEADBAND_KEYS = (("band_us", (0.0, 50.0)), ("band_sigma_us", (0.0, 50.0)))

_DEG = math.pi / 180  # the file's degrees to rad: the one conversion every version reads with
#: A joint entry's keys: (file key, :class:`JointCorrection` field, range in the file's units,
#: file units per rad or 1, format written).
_ENTRY_KEYS = (("gain", "gain", (0.8, 1.25), 1.0, "{:.6f}"),
               ("gain_sigma", "gain_sigma", (0.0, 1.0), 1.0, "{:.6f}"),
               ("offset_deg", "offset", (-15.0, 15.0), _DEG, "{:.5f}"),
               ("offset_sigma_deg", "offset_sigma", (0.0, 15.0), _DEG, "{:.5f}"))
#: Version 1's knee tables, in the order of :data:`_ENTRY_KEYS`.
_V1_KNEE_TABLES = ("knee_gain", "knee_gain_sigma", "knee_offset_deg", "knee_offset_sigma_deg")
#: :class:`Calibration`'s per-leg knee arguments, in the order of :data:`_ENTRY_KEYS`.
_KNEE_ARGUMENTS = ("knee_gain", "knee_gain_sigma", "knee_offset", "knee_offset_sigma")
_TOP_KEYS = ("format_version", "model_sha256", "model_name", "date", "method", "temperature_C", "controller",
             "imu", "identity", "joints", "deadband", "load", "fit", "unobserved")
#: A fit whose rms whitened residual exceeds this (σ) describes the robot only approximately:
#: written (the refusal is :data:`hexopt.calibration.estimate.RESIDUAL_GATE`, 2σ), but said so
#: by ``hexopt calibrate`` and by every run that uses it (:meth:`Calibration.fit_note`). A fit
#: that describes the robot lands near 1 (the standard family as built: 0.8–1.3σ); the
#: validation family, whose floor, hand turns and four-bars the model does not describe,
#: reaches 1.7σ (docs/calibration.md).
FIT_WARNING_SIGMA = 1.5
_IMU_KEYS = ("level_roll_deg", "level_pitch_deg", "level_roll_sigma_deg", "level_pitch_sigma_deg",
             "tilt_sensitivity", "accel_scale", "accel_scale_sigma", "accel_scale_tilt_deg") + _TEMPCO_KEYS
#: ``[imu]``'s optional accelerometer scale keys: (key, range in the file's units).
_SCALE_KEYS = (("accel_scale", (0.5, 1.5)), ("accel_scale_sigma", (0.0, 0.1)),
               ("accel_scale_tilt_deg", (0.0, 30.0)))


class CalibrationFileError(HexoptError):
    """A calibration file is unreadable, malformed, or made for another model."""


class CalibrationVersionError(CalibrationFileError):
    """A calibration file's ``format_version`` is newer than this hexopt reads."""


@dataclass(frozen=True)
class JointCorrection:
    """What the calibration identified of one joint (rad here; degrees in the file).

    Attributes
    ----------
    gain : float
        Actual / nominal angle change.
    gain_sigma : float
        1σ of ``gain``.
    offset : float
        The angle error at the servo's neutral, rad.
    offset_sigma : float
        1σ of ``offset``, rad.
    """

    gain: float
    gain_sigma: float
    offset: float
    offset_sigma: float

    def corrected(self, servo):
        """``servo`` (:class:`hexopt.robot.servo.ServoCalibration`) mapping each angle to the
        pulse at which the joint really takes it."""
        return dataclasses.replace(servo, neutral_angle=servo.neutral_angle + self.offset,
                                   us_per_rad=servo.us_per_rad / self.gain)


def _split(key: str) -> tuple[str, str]:
    leg, dot, joint = key.partition(".")
    if not (leg and dot and joint) or "." in joint:
        raise ValueError(f"joint key {key!r}: expected '<leg>.<joint>' (e.g. 'LF.knee')")
    return leg, joint


def _by_leg(entries: dict) -> dict:
    """``entries`` grouped by leg, legs in order of first appearance."""
    legs = dict.fromkeys(_split(k)[0] for k in entries)
    return {k: v for leg in legs for k, v in entries.items() if _split(k)[0] == leg}


def _joint_entries(joints, knee_tables) -> dict:
    """One ``{"<leg>.<joint>": JointCorrection}``: ``joints``, with the fields the four per-leg
    knee dicts give (each may be None) set on the knee entries. A knee entry not in ``joints``
    needs all four."""
    out = {}
    for k, v in dict(joints or {}).items():
        _split(k)
        if not isinstance(v, JointCorrection):
            raise TypeError(f"joints[{k!r}]: expected a JointCorrection, got {type(v).__name__}")
        out[k] = v
    fields = [f.name for f in dataclasses.fields(JointCorrection)]
    legs = dict.fromkeys(leg for t in knee_tables if t is not None for leg in t)
    for leg in legs:
        given = {f: float(t[leg]) for f, t in zip(fields, knee_tables) if t is not None and leg in t}
        key = f"{leg}.knee"
        if key in out:
            out[key] = dataclasses.replace(out[key], **given)
        elif len(given) == len(fields):
            out[key] = JointCorrection(**given)
        else:
            missing = [n for n, f in zip(_KNEE_ARGUMENTS, fields) if f not in given]
            raise ValueError(f"{key}: no {', '.join(missing)} for it (a new knee entry needs all "
                             f"of {', '.join(_KNEE_ARGUMENTS)})")
    return _by_leg(out)


@dataclass(frozen=True, init=False)
class Calibration:
    """What ``hexopt calibrate`` identified (angles in rad here; degrees in the file).

    Parameters
    ----------
    model_sha256, model_name, date, method : str
        The model file it was made for, when and how.
    temperature_c : float
        The IMU die temperature during the measurements, °C.
    imu_level, imu_level_sigma : (float, float)
        Paper (roll, pitch) the IMU reads on a level body, and their 1σ, rad.
    knee_gain, knee_gain_sigma, knee_offset, knee_offset_sigma : dict, optional
        ``{leg: value}`` of the knees (offsets in rad): each sets that field of the knee entries
        of :attr:`joints` (so ``dataclasses.replace(cal, knee_gain=…)`` changes the gains); a
        knee not in ``joints`` needs all four.
    unobserved : tuple of str
        The parameter combinations the measurements could not tell apart.
    knee_compliance, com_xy, imu_tilt_sensitivity
        See the attributes.
    joints : dict, optional
        ``{"<leg>.<joint>": JointCorrection}``, any joint (keyword only).

    Raises
    ------
    ValueError
        A new knee entry without all four knee dicts, or a malformed joint key.
    """

    model_sha256: str
    model_name: str
    date: str
    method: str
    temperature_c: float
    imu_level: tuple[float, float]               # paper (roll, pitch) of a level body, rad
    imu_level_sigma: tuple[float, float]
    #: Every calibrated joint, ``{"<leg>.<joint>": JointCorrection}`` (``"LF.knee"``), by leg.
    joints: dict
    unobserved: tuple[str, ...] = ()
    #: κ, rad/m (``[load] knee_compliance_rad_per_m``), None in files without it.
    knee_compliance: float | None = None
    #: Centre of mass (x, y) in the body frame, m (``[load] com_mm``), None without it.
    com_xy: tuple[float, float] | None = None
    #: The accelerometer's tilt sensitivity E (the fit's 2×2, row-major: roll from roll, roll
    #: from pitch, pitch from roll, pitch from pitch; the reading is (I + E) × the true paper
    #: roll and pitch + the level reference), ``[imu] tilt_sensitivity``; None without it.
    imu_tilt_sensitivity: tuple[float, float, float, float] | None = None
    #: The still accelerometer's measured |a| / 1 g, its 1σ and the largest angle (rad) of a
    #: measured pose from the level reference (``[imu] accel_scale``, ``accel_scale_sigma``,
    #: ``accel_scale_tilt_deg``); None in files without them.
    accel_scale: tuple[float, float, float] | None = None
    #: The MPU-6050's factory self-test trim read at calibration time, the 4 bytes of its
    #: SELF_TEST_X … SELF_TEST_A registers (``[identity] imu_self_test``); None without it.
    imu_self_test: tuple[int, int, int, int] | None = None
    #: The Maestro's USB serial number at calibration time (``[identity] maestro_serial_number``,
    #: :func:`hexopt.servo.maestro.usb_serial_number`); None without it: a pty (the twin), a
    #: port that is no USB device, or PCA9685 boards.
    maestro_serial_number: str | None = None
    #: Each PCA9685 board's clock as calibrated: its oscillator / the model's ``oscillator_hz``,
    #: board 0 first (``[controller] clock_factor``); None without it (a Maestro, an older file).
    clock_factor: tuple[float, ...] | None = None
    #: Their 1σ (``[controller] clock_factor_sigma``).
    clock_factor_sigma: tuple[float, ...] | None = None
    #: Each measured servo's full dead band and its 1σ, µs, ``{"<leg>.<joint>": (band, σ)}``
    #: (``[deadband.<leg>.<joint>]``); None in files without them.
    deadbands: dict | None = None
    #: The level reference's temperature coefficient, (roll, pitch) rad/°C: the level reference
    #: at die temperature T is ``imu_level + c (T − temperature_c)`` (:meth:`level_at`;
    #: ``[imu] level_roll_tempco_deg_per_C`` …); None in files without it (then 0, and the
    #: datasheet's drift bound, :meth:`reference_drift_bound`).
    imu_level_tempco: tuple[float, float] | None = None
    #: Its 1σ, rad/°C (``[imu] level_roll_tempco_sigma_deg_per_C`` …).
    imu_level_tempco_sigma: tuple[float, float] | None = None
    #: The fit's rms whitened residual, σ (``[fit] rms_residual_sigma``): about 1 when its model
    #: describes the robot (:data:`FIT_WARNING_SIGMA`); None in files without it.
    fit_rms_residual: float | None = None

    def __init__(self, model_sha256, model_name, date, method, temperature_c, imu_level,
                 imu_level_sigma, knee_gain=None, knee_gain_sigma=None, knee_offset=None,
                 knee_offset_sigma=None, unobserved=(), knee_compliance=None, com_xy=None,
                 imu_tilt_sensitivity=None, *, joints=None, accel_scale=None, imu_self_test=None,
                 maestro_serial_number=None, clock_factor=None, clock_factor_sigma=None, deadbands=None,
                 imu_level_tempco=None, imu_level_tempco_sigma=None, fit_rms_residual=None):
        entries = _joint_entries(joints, (knee_gain, knee_gain_sigma, knee_offset, knee_offset_sigma))
        values = dict(model_sha256=model_sha256, model_name=model_name, date=date, method=method,
                      temperature_c=temperature_c, imu_level=imu_level, imu_level_sigma=imu_level_sigma,
                      joints=entries, unobserved=tuple(unobserved), knee_compliance=knee_compliance,
                      com_xy=com_xy, imu_tilt_sensitivity=imu_tilt_sensitivity,
                      accel_scale=None if accel_scale is None else tuple(float(v) for v in accel_scale),
                      imu_self_test=None if imu_self_test is None else tuple(int(v) for v in imu_self_test),
                      maestro_serial_number=None if maestro_serial_number is None else str(maestro_serial_number),
                      **_clock_values(clock_factor, clock_factor_sigma), deadbands=_deadband_values(deadbands),
                      **_tempco_values(imu_level_tempco, imu_level_tempco_sigma),
                      fit_rms_residual=None if fit_rms_residual is None else float(fit_rms_residual))
        for k, v in values.items():
            object.__setattr__(self, k, v)

    # -- per joint ------------------------------------------------------------------------

    def joint(self, leg: str, joint: str) -> JointCorrection | None:
        """The correction of ``joint`` on ``leg``, None when the file does not calibrate it."""
        return self.joints.get(f"{leg}.{joint}")

    def per_leg(self, joint: str, quantity: str) -> dict[str, float]:
        """``{leg: value}`` of one :class:`JointCorrection` field over the legs that calibrate
        ``joint`` (``per_leg("knee", "gain")``)."""
        return {leg: getattr(c, quantity) for k, c in self.joints.items()
                for leg, j in [_split(k)] if j == joint}

    def deadband(self, leg: str, joint: str) -> tuple[float, float] | None:
        """``(band, σ)``, µs: the measured dead band of ``joint``'s servo on ``leg``, None when
        the file does not have it (the model's ``deadband_us`` then stands)."""
        return (self.deadbands or {}).get(f"{leg}.{joint}")

    @property
    def knee_gain(self) -> dict[str, float]:
        """``{leg: gain}`` of the knees."""
        return self.per_leg("knee", "gain")

    @property
    def knee_gain_sigma(self) -> dict[str, float]:
        """``{leg: 1σ of the gain}`` of the knees."""
        return self.per_leg("knee", "gain_sigma")

    @property
    def knee_offset(self) -> dict[str, float]:
        """``{leg: offset, rad}`` of the knees."""
        return self.per_leg("knee", "offset")

    @property
    def knee_offset_sigma(self) -> dict[str, float]:
        """``{leg: 1σ of the offset, rad}`` of the knees."""
        return self.per_leg("knee", "offset_sigma")

    def sag(self):
        """The feet's sag under load (:class:`hexopt.levelling.ground.Sag`) for the ground
        estimate, or None when the file does not carry it."""
        if self.knee_compliance is None or self.com_xy is None:
            return None
        from hexopt.levelling.ground import Sag

        return Sag(compliance=self.knee_compliance, com_xy=self.com_xy)

    # -- use --------------------------------------------------------------------------------

    def check_model(self, model, path="calibration") -> None:
        """Refuse a calibration made for another model file, or one with an entry for a leg or
        joint the model does not have."""
        if self.model_sha256 != model.sha256:
            raise CalibrationFileError(
                f"{path}: made for model {self.model_name!r} (sha256 {self.model_sha256[:12]}…), "
                f"not for {model.path} (sha256 {model.sha256[:12]}…): run hexopt calibrate again")
        for key in [*self.joints, *(self.deadbands or {})]:
            leg, joint = _split(key)
            table = "joints" if key in self.joints else "deadband"
            if leg not in model.leg_names:
                raise CalibrationFileError(f"{path}: {table}.{key}: model {model.name!r} has no leg "
                                           f"{leg!r} (legs: {', '.join(model.leg_names)})")
            if joint not in model.leg(leg).joint_names:
                raise CalibrationFileError(
                    f"{path}: {table}.{key}: leg {leg} of model {model.name!r} has no joint "
                    f"{joint!r} (joints: {', '.join(model.leg(leg).joint_names)})")

    def apply(self, model):
        """``(model', notes)``: the model with each calibrated joint's servo calibration
        corrected (same geometry and SHA-256, so the compiled solver still matches), each
        measured servo's dead band set (:data:`DEADBAND_MARGIN_SIGMAS` above the measured band),
        and one note per joint limit that shrank because the corrected servo cannot reach it
        inside its pulse limits."""
        self.check_model(model)
        legs, notes = [], []
        for leg in model.legs:
            for joint in leg.joint_names:
                c = self.joint(leg.name, joint)
                if c is not None:
                    leg, note = _corrected_joint(leg, joint, c)
                    notes += [note] if note else []
                band = self.deadband(leg.name, joint)
                if band is not None:
                    wide = band[0] + DEADBAND_MARGIN_SIGMAS * band[1]
                    leg = leg.with_joint(joint, servo=dataclasses.replace(leg.servo(joint), deadband_us=wide))
            legs.append(leg)
        return dataclasses.replace(model, legs=tuple(legs)), notes

    def level_at(self, temperature_c: float | None = None) -> tuple[float, float]:
        """The level reference (paper roll, pitch, rad) at die temperature ``temperature_c``
        (°C): ``imu_level + c (T − temperature_c)`` with the file's coefficient
        (:attr:`imu_level_tempco`); ``imu_level`` itself without one or without a temperature."""
        if self.imu_level_tempco is None or temperature_c is None or not math.isfinite(temperature_c):
            return self.imu_level
        d = temperature_c - self.temperature_c
        return (self.imu_level[0] + self.imu_level_tempco[0] * d, self.imu_level[1] + self.imu_level_tempco[1] * d)

    def imu_correction(self, model, temperature_c: float | None = None) -> np.ndarray:
        """(3, 3) linear map in IMU axes for every raw accelerometer vector: the rotation taking
        what the IMU reads on a level body (at die temperature ``temperature_c``, °C:
        :meth:`level_at`; the calibration's without it) onto what a perfectly mounted IMU reads
        there (``model.imu_rotation.T @ z``), then, with ``imu_tilt_sensitivity``, (I + E)⁻¹ on
        the two tilt components (x and y against z: for the paper's small angles, roll ≈ x/z
        and pitch ≈ y/z), so that a tilt reads as large as the gains calibrated with it say."""
        R = self._level_rotation(model, temperature_c)
        if self.imu_tilt_sensitivity is None:
            return R
        S = np.eye(3)  # E is in the IMU's axes, whose z is the body's on every model here
        S[:2, :2] = np.linalg.inv(np.eye(2) + np.reshape(self.imu_tilt_sensitivity, (2, 2)))
        return S @ R

    def _level_rotation(self, model, temperature_c: float | None = None) -> np.ndarray:
        """(3, 3) rotation in IMU axes taking what the IMU reads on a level body (at
        ``temperature_c``: :meth:`level_at`) onto what a perfectly mounted IMU reads there
        (``model.imu_rotation.T @ z``)."""
        return tilt.rotation_between(level_up_imu(self.level_at(temperature_c)), model.imu_rotation.T @ tilt.Z)

    def reference_drift_bound(self, temperature_c: float) -> float:
        """How far the IMU's level reference may be off at die temperature ``temperature_c``
        (°C), per axis, rad. Without the file's coefficient: the datasheet's drift from the
        calibration's temperature (:data:`ZERO_G_TEMPCO_MG_PER_C`). With it (the reference
        then corrected by :meth:`level_at`): what the coefficient's 1σ leaves, ``|ΔT| σ_c``
        (the larger axis), plus the curvature's worst case
        (:data:`ZERO_G_CURVATURE_MG_PER_C2` · ΔT²)."""
        d = abs(temperature_c - self.temperature_c)
        if self.imu_level_tempco_sigma is None:
            return math.atan(ZERO_G_TEMPCO_MG_PER_C * 1e-3 * d)
        return d * max(self.imu_level_tempco_sigma) + math.atan(ZERO_G_CURVATURE_MG_PER_C2 * 1e-3 * d * d)

    def temperature_note(self, temperature_c: float, tolerance: float | None = None) -> str | None:
        """A warning when the IMU is far enough from the calibration temperature to matter,
        else None: when the drift bound (:meth:`reference_drift_bound`) exceeds half the band
        ``tolerance`` (rad), or without one, beyond :data:`TEMPERATURE_WARNING_C`."""
        d = temperature_c - self.temperature_c
        bound = self.reference_drift_bound(temperature_c)
        if (bound <= 0.5 * tolerance) if tolerance is not None else abs(d) <= TEMPERATURE_WARNING_C:
            return None
        versus = "" if tolerance is None else f", more than half the +-{math.degrees(tolerance):g} deg band"
        if self.imu_level_tempco is not None:
            return (f"IMU at {temperature_c:.1f} C, {d:+.1f} C from the calibration's "
                    f"{self.temperature_c:.1f} C: its level reference, corrected by the calibration's "
                    f"temperature coefficient, may still be off by up to {math.degrees(bound):.3f} deg "
                    f"(the coefficient's 1 sigma, {math.degrees(max(self.imu_level_tempco_sigma)):.4f} "
                    f"deg/C, and {ZERO_G_CURVATURE_MG_PER_C2:g} mg/C^2 of curvature){versus}: calibrate at "
                    f"the temperature the robot works at, or with a warm step (hexopt calibrate --warm-step)")
        return (f"IMU at {temperature_c:.1f} C, {d:+.1f} C from the calibration's "
                f"{self.temperature_c:.1f} C: its level reference may have drifted by up to "
                f"{math.degrees(bound):.3f} deg (datasheet: {ZERO_G_TEMPCO_MG_PER_C:g} mg/C){versus}: "
                f"calibrate at the temperature the robot works at")

    def identity_note(self, imu_self_test) -> str | None:
        """The warning when the IMU read now (its self-test trim, 4 bytes) is not the one the
        calibration was made with; None when they match or either is unknown."""
        if self.imu_self_test is None or imu_self_test is None or tuple(imu_self_test) == self.imu_self_test:
            return None
        hexes = (lambda bs: " ".join(f"0x{b:02X}" for b in bs))  # noqa: E731
        return (f"the calibration was made on another robot: IMU self-test trim (0x0D-0x10) "
                f"{hexes(imu_self_test)} differs from the calibration's {hexes(self.imu_self_test)}: "
                f"its corrections describe that robot, not this one (calibrate this robot: hexopt calibrate)")

    def fit_note(self) -> str | None:
        """The warning for a fit its model describes only approximately (its rms residual above
        :data:`FIT_WARNING_SIGMA`): its stated 1σ understate its errors. None otherwise, or when
        the file does not say."""
        r = self.fit_rms_residual
        if r is None or r <= FIT_WARNING_SIGMA:
            return None
        return (f"the calibration's fit left {r:.2f} sigma rms of residual (above {FIT_WARNING_SIGMA:g}): "
                f"its model describes this robot only approximately, so its corrections may be off by "
                f"more than their stated 1 sigma (check the model file against the robot and calibrate "
                f"again: docs/calibration.md, \"When the fit does not describe the robot\")")

    def maestro_note(self, serial_number) -> str | None:
        """The warning when the Maestro on the run's port (its USB serial number) is not the
        one the calibration was made with; None when they match or either is unknown."""
        if self.maestro_serial_number is None or serial_number is None or serial_number == self.maestro_serial_number:
            return None
        return (f"the calibration was made with another Maestro: USB serial number {serial_number} "
                f"differs from the calibration's {self.maestro_serial_number}: another robot, or its "
                f"controller was swapped (the corrections are for the servos and IMU calibrated; if "
                f"this is another robot, calibrate it: hexopt calibrate)")

    # -- file -------------------------------------------------------------------------------

    def to_toml(self) -> str:
        """The file's text, in the layout of :data:`FORMAT_VERSION`."""
        deg = math.degrees
        out = ["# hexopt calibration of the robot as built (hexopt calibrate; docs/design.md §15)\n",
               f"format_version = {FORMAT_VERSION}\n",
               f"model_sha256 = {_string(self.model_sha256)}\n", f"model_name = {_string(self.model_name)}\n",
               f"date = {_string(self.date)}\n", f"method = {_string(self.method)}\n",
               f"temperature_C = {self.temperature_c:.2f}\n",
               "\n[imu]\n", f"level_roll_deg = {deg(self.imu_level[0]):.5f}\n",
               f"level_pitch_deg = {deg(self.imu_level[1]):.5f}\n",
               f"level_roll_sigma_deg = {deg(self.imu_level_sigma[0]):.5f}\n",
               f"level_pitch_sigma_deg = {deg(self.imu_level_sigma[1]):.5f}\n",
               *_tempco_lines(self.imu_level_tempco, self.imu_level_tempco_sigma),
               *([] if self.imu_tilt_sensitivity is None else [
                   "tilt_sensitivity = [" + ", ".join(f"{v:.6f}" for v in self.imu_tilt_sensitivity) + "]\n"]),
               *([] if self.accel_scale is None else [
                   f"accel_scale = {self.accel_scale[0]:.6f}\n", f"accel_scale_sigma = {self.accel_scale[1]:.6f}\n",
                   f"accel_scale_tilt_deg = {deg(self.accel_scale[2]):.4f}\n"]),
               *_identity_table(self.imu_self_test, self.maestro_serial_number),
               *_controller_table(self.clock_factor, self.clock_factor_sigma),
               *_joint_tables(self.joints),
               *_deadband_tables(self.deadbands),
               *([] if self.knee_compliance is None or self.com_xy is None else [
                   "\n[load]\n", f"knee_compliance_rad_per_m = {self.knee_compliance:.6f}\n",
                   f"com_mm = [{1e3 * self.com_xy[0]:.4f}, {1e3 * self.com_xy[1]:.4f}]\n"]),
               *_fit_table(self.fit_rms_residual),
               "\n[unobserved]\n",
               "combinations = [" + ", ".join(_string(c) for c in self.unobserved) + "]\n"]
        return "".join(out)

    def write(self, path) -> None:
        """Write :meth:`to_toml` to ``path`` (UTF-8)."""
        try:
            Path(path).write_text(self.to_toml(), encoding="utf-8")
        except OSError as exc:
            raise CalibrationFileError(f"cannot write the calibration {path}: {exc.strerror}") from None


def _tempco_values(tempco, sigma) -> dict:
    """``imu_level_tempco`` and its 1σ as pairs of floats, both or neither."""
    if (tempco is None) != (sigma is None):
        raise ValueError(f"imu_level_tempco {tempco!r} and imu_level_tempco_sigma {sigma!r}: both or neither")
    pair = (lambda v: None if v is None else (float(v[0]), float(v[1])))  # noqa: E731
    return {"imu_level_tempco": pair(tempco), "imu_level_tempco_sigma": pair(sigma)}


def _tempco_lines(tempco, sigma) -> list[str]:
    """``[imu]``'s temperature coefficient lines, °/°C (none without it)."""
    if tempco is None:
        return []
    return [f"{key} = {math.degrees(v):.6f}\n" for key, v in zip(_TEMPCO_KEYS, (*tempco, *sigma))]


def _tempco(path, imu: dict) -> dict:
    """``[imu]``'s temperature coefficient and its 1σ (optional, all four keys or none), rad/°C;
    a coefficient beyond :data:`_TEMPCO_MAX_DEG_PER_C` or a σ not above 0 is refused."""
    present = [k for k in _TEMPCO_KEYS if k in imu]
    if not present:
        return {}
    if len(present) != len(_TEMPCO_KEYS):
        missing = next(k for k in _TEMPCO_KEYS if k not in imu)
        raise CalibrationFileError(f"{path}: imu.{missing} is missing (the temperature coefficient needs "
                                   f"{', '.join(_TEMPCO_KEYS)})")
    v = [_number(path, imu, k, "imu.") for k in _TEMPCO_KEYS]
    for key, x in zip(_TEMPCO_KEYS, v):
        if abs(x) > _TEMPCO_MAX_DEG_PER_C or ("sigma" in key and x <= 0):
            raise CalibrationFileError(f"{path}: imu.{key} = {x}: expected "
                                       + ("above 0 and " if "sigma" in key else "")
                                       + f"within +-{_TEMPCO_MAX_DEG_PER_C:g} deg/C")
    return {"imu_level_tempco": (math.radians(v[0]), math.radians(v[1])),
            "imu_level_tempco_sigma": (math.radians(v[2]), math.radians(v[3]))}


def _clock_values(factor, sigma) -> dict:
    """``clock_factor`` and ``clock_factor_sigma`` as tuples of floats, both or neither."""
    if (factor is None) != (sigma is None) or (factor is not None and len(factor) != len(sigma)):
        raise ValueError(f"clock_factor {factor!r} and clock_factor_sigma {sigma!r}: one value of each per board")
    as_tuple = (lambda v: None if v is None else tuple(float(x) for x in v))  # noqa: E731
    return {"clock_factor": as_tuple(factor), "clock_factor_sigma": as_tuple(sigma)}


def _controller_table(factor, sigma) -> list[str]:
    """``[controller]``'s lines: the PCA9685 boards' clocks (none without them)."""
    if factor is None:
        return []
    row = (lambda v: "[" + ", ".join(f"{x:.6f}" for x in v) + "]")  # noqa: E731
    return ["\n[controller]\n", "# clock_factor: each PCA9685 board's oscillator / the model's oscillator_hz\n",
            f"clock_factor = {row(factor)}\n", f"clock_factor_sigma = {row(sigma)}\n"]


def _deadband_values(bands) -> dict | None:
    """``{"<leg>.<joint>": (band, σ)}`` of floats, legs in order of first appearance; None for
    None or no entry."""
    if not bands:
        return None
    out = {}
    for key, v in dict(bands).items():
        _split(key)
        band, sigma = (float(x) for x in v)
        if not (band >= 0.0 and sigma >= 0.0):
            raise ValueError(f"deadbands[{key!r}] = {v!r}: expected (band, sigma), both >= 0 us")
        out[key] = (band, sigma)
    return _by_leg(out)


def _deadband_tables(bands) -> list[str]:
    """The ``[deadband.<leg>.<joint>]`` tables (none without measured bands)."""
    if not bands:
        return []
    out = ["\n# [deadband.<leg>.<joint>]: the servo's full dead band as measured, band_sigma_us its 1 sigma\n"]
    for i, (key, (band, sigma)) in enumerate(bands.items()):
        leg, joint = _split(key)
        out += [("\n" if i else "") + f"[deadband.{_key(leg)}.{_key(joint)}]\n",
                f"band_us = {band:.3f}\n", f"band_sigma_us = {sigma:.3f}\n"]
    return out


def _deadbands(path, doc, model) -> dict | None:
    """``[deadband.<leg>.<joint>]`` (optional): legs and joints the model has, each with
    ``band_us`` and ``band_sigma_us`` in 0-50 µs."""
    t = doc.get("deadband")
    if t is None:
        return None
    if not isinstance(t, dict):
        raise CalibrationFileError(f"{path}: [deadband] must be a table of [deadband.<leg>.<joint>] tables")
    keys = [k for k, _ in _DEADBAND_KEYS]
    out = {}
    for leg, per_joint in t.items():
        if leg not in model.leg_names or not isinstance(per_joint, dict):
            raise CalibrationFileError(f"{path}: deadband.{leg}: expected a leg of model {model.name!r} "
                                       f"({', '.join(model.leg_names)}) with one table per joint")
        for joint, entry in per_joint.items():
            where = f"deadband.{leg}.{joint}"
            if joint not in model.leg(leg).joint_names or not isinstance(entry, dict):
                raise CalibrationFileError(f"{path}: {where}: expected a table for a joint of leg {leg} "
                                           f"({', '.join(model.leg(leg).joint_names)})")
            unknown = sorted(set(entry) - set(keys))
            if unknown:
                raise CalibrationFileError(f"{path}: {where}.{unknown[0]}: unknown key (known: {', '.join(keys)})")
            values = []
            for key, (lo, hi) in _DEADBAND_KEYS:
                if key not in entry:
                    raise CalibrationFileError(f"{path}: {where}.{key} is missing")
                v = _number(path, entry, key, f"{where}.")
                if not lo <= v <= hi:
                    raise CalibrationFileError(f"{path}: {where}.{key} = {v} is outside [{lo:g}, {hi:g}]")
                values.append(v)
            out[f"{leg}.{joint}"] = tuple(values)
    return out or None


#: ``[controller]``'s keys: (key, range of each value).
_CLOCK_KEYS = (("clock_factor", (0.8, 1.2)), ("clock_factor_sigma", (0.0, 0.1)))


def _controller(path, doc, model) -> dict:
    """``[controller]`` (optional): ``clock_factor`` and ``clock_factor_sigma``, one number per
    PCA9685 board of ``model``, both or neither."""
    t = doc.get("controller")
    if t is None:
        return {}
    if not isinstance(t, dict):
        raise CalibrationFileError(f"{path}: [controller] must be a table")
    keys = [k for k, _ in _CLOCK_KEYS]
    unknown = sorted(set(t) - set(keys))
    if unknown:
        raise CalibrationFileError(f"{path}: controller.{unknown[0]}: unknown key (known: {', '.join(keys)})")
    c = getattr(model, "controller", None)
    boards = c.boards if getattr(c, "kind", None) == "pca9685" else 0
    out = {}
    for key, (lo, hi) in _CLOCK_KEYS:
        v = t.get(key)
        if not boards:
            raise CalibrationFileError(f"{path}: controller.{key}: model {model.name!r} has no PCA9685 "
                                       f"boards (its controller is a {getattr(c, 'kind', 'maestro')})")
        if not (isinstance(v, list) and len(v) == boards):
            raise CalibrationFileError(f"{path}: controller.{key}: expected {boards} number(s), one per "
                                       f"PCA9685 board of model {model.name!r}, got {v!r}")
        values = tuple(_number(path, {key: x}, key, "controller.") for x in v)
        bad = next((x for x in values if not lo <= x <= hi), None)
        if bad is not None:
            raise CalibrationFileError(f"{path}: controller.{key} = {bad} is outside [{lo:g}, {hi:g}]")
        out[key] = values
    return out


def _identity_table(imu_self_test, maestro_serial_number) -> list[str]:
    """``[identity]``'s lines (none when nothing identifies the robot)."""
    out = [] if imu_self_test is None else [
        "imu_self_test = [" + ", ".join(f"0x{b:02X}" for b in imu_self_test) + "]\n"]
    if maestro_serial_number is not None:
        out.append(f"maestro_serial_number = {_string(maestro_serial_number)}\n")
    return ["\n[identity]\n", *out] if out else []


def _corrected_joint(leg, joint: str, c: JointCorrection):
    """``(leg', note or None)``: ``leg`` with ``joint``'s servo corrected by ``c`` and its limits
    shrunk to what the corrected servo reaches inside its pulse limits."""
    cal = leg.servo(joint)
    new = c.corrected(cal)
    reach = sorted(float(new.angle_rad(us)) for us in (cal.min_us, cal.max_us))
    lo, hi = leg.limits(joint)
    lo2, hi2 = max(lo, reach[0]), min(hi, reach[1])
    note = None
    if (lo2, hi2) != (lo, hi):
        note = (f"{leg.name}.{joint}: limits shrink from [{math.degrees(lo):.2f}, "
                f"{math.degrees(hi):.2f}] to [{math.degrees(lo2):.2f}, {math.degrees(hi2):.2f}] deg "
                f"(the calibrated servo reaches no further inside its pulse limits)")
    return leg.with_joint(joint, servo=new, limits=(lo2, hi2)), note


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+\Z")


def _key(name: str) -> str:
    """``name`` as a TOML key: bare when it can be, else quoted."""
    return name if _BARE_KEY.match(name) else _string(name)


def _string(text: str) -> str:
    """``text`` as a TOML basic string (quotes, backslashes and control characters escaped)."""
    def escape(ch):
        if ch in '"\\':
            return "\\" + ch
        return f"\\u{ord(ch):04x}" if ord(ch) < 0x20 or ord(ch) == 0x7F else ch

    return '"' + "".join(escape(ch) for ch in str(text)) + '"'


def _joint_tables(joints: dict) -> list[str]:
    """The ``[joints.<leg>.<joint>]`` tables, one per entry, with a line saying what they hold."""
    out = ["\n# [joints.<leg>.<joint>]: gain = actual / nominal angle change, offset_deg = the angle\n"
           "# error at the servo's neutral, *_sigma = their 1 sigma\n"]
    for i, (key, c) in enumerate(joints.items()):
        leg, joint = _split(key)
        out.append(("\n" if i else "") + f"[joints.{_key(leg)}.{_key(joint)}]\n")
        for name, field, _, unit, fmt in _ENTRY_KEYS:
            v = getattr(c, field)
            out.append(f"{name} = {fmt.format(v if unit == 1.0 else math.degrees(v))}\n")
    return out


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


def _v1_joints(path, doc, model) -> dict:
    """Version 1's four per-leg knee tables as ``{"<leg>.knee": JointCorrection}``."""
    tables = [_per_leg(path, doc, table, model.leg_names, lo=lo, hi=hi, unit=unit)
              for table, (_, _, (lo, hi), unit, _) in zip(_V1_KNEE_TABLES, _ENTRY_KEYS)]
    return {f"{leg}.knee": JointCorrection(*(t[leg] for t in tables)) for leg in model.leg_names}


def _joint_entry(path, entry, key) -> JointCorrection:
    """One ``[joints.<leg>.<joint>]`` table."""
    if not isinstance(entry, dict):
        raise CalibrationFileError(f"{path}: {key}: expected a table of "
                                   f"{', '.join(k for k, *_ in _ENTRY_KEYS)}, got {entry!r}")
    unknown = sorted(set(entry) - {k for k, *_ in _ENTRY_KEYS})
    if unknown:
        raise CalibrationFileError(f"{path}: {key}.{unknown[0]}: unknown key (known: "
                                   f"{', '.join(k for k, *_ in _ENTRY_KEYS)})")
    values = []
    for name, _, (lo, hi), unit, _ in _ENTRY_KEYS:
        if name not in entry:
            raise CalibrationFileError(f"{path}: {key}.{name} is missing")
        v = _number(path, entry, name, f"{key}.")
        if not lo <= v <= hi:
            raise CalibrationFileError(f"{path}: {key}.{name} = {v} is outside [{lo}, {hi}]")
        values.append(v * unit)
    return JointCorrection(*values)


def _v2_joints(path, doc, model) -> dict:
    """The ``[joints.<leg>.<joint>]`` tables: legs and joints the model has, each joint on
    every leg or on none."""
    t = doc.get("joints")
    if not isinstance(t, dict):
        raise CalibrationFileError(f"{path}: [joints] is missing (one [joints.<leg>.<joint>] table "
                                   f"per calibrated joint)")
    out = {}
    for leg, per_joint in t.items():
        if leg not in model.leg_names:
            raise CalibrationFileError(f"{path}: joints.{leg}: model {model.name!r} has no leg "
                                       f"{leg!r} (legs: {', '.join(model.leg_names)})")
        if not isinstance(per_joint, dict):
            raise CalibrationFileError(f"{path}: joints.{leg}: expected one table per joint, got {per_joint!r}")
        for joint, entry in per_joint.items():
            names = model.leg(leg).joint_names
            if joint not in names:
                raise CalibrationFileError(f"{path}: joints.{leg}.{joint}: leg {leg} of model "
                                           f"{model.name!r} has no joint {joint!r} (joints: {', '.join(names)})")
            out[f"{leg}.{joint}"] = _joint_entry(path, entry, f"joints.{leg}.{joint}")
    for joint in dict.fromkeys(_split(k)[1] for k in out):
        for leg in model.leg_names:
            if f"{leg}.{joint}" not in out:
                raise CalibrationFileError(f"{path}: joints.{leg}.{joint} is missing (the file "
                                           f"calibrates the {joint} of other legs: each joint on every leg)")
    return out


def _format_version(path, doc) -> int:
    """``format_version``: 1 when absent; newer than :data:`FORMAT_VERSION` is refused."""
    v = doc.get("format_version", 1)
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise CalibrationFileError(f"{path}: format_version: expected a whole number >= 1, got {v!r}")
    if v > FORMAT_VERSION:
        raise CalibrationVersionError(
            f"{path}: format_version: {v} is newer than this hexopt reads (1 to {FORMAT_VERSION}): "
            f"update hexopt, or calibrate again with this one (hexopt calibrate)")
    return v


def _check_v2_keys(path, doc, imu) -> None:
    """Version 2 refuses keys it does not know (a typo would otherwise be ignored silently)."""
    for key in doc:
        if key in _V1_KNEE_TABLES:
            raise CalibrationFileError(f"{path}: {key}: a format_version 1 table in a format_version "
                                       f"{FORMAT_VERSION} file (the knees are [joints.<leg>.knee] tables)")
        if key not in _TOP_KEYS:
            raise CalibrationFileError(f"{path}: {key}: unknown key (known: {', '.join(_TOP_KEYS)})")
    unknown = sorted(set(imu) - set(_IMU_KEYS))
    if unknown:
        raise CalibrationFileError(f"{path}: imu.{unknown[0]}: unknown key (known: {', '.join(_IMU_KEYS)})")


def _fit_table(rms) -> list[str]:
    """``[fit]``: the fit's rms residual, with a comment when its model describes the robot only
    approximately (:data:`FIT_WARNING_SIGMA`)."""
    if rms is None:
        return []
    verdict = ("" if rms <= FIT_WARNING_SIGMA else
               f"# above {FIT_WARNING_SIGMA:g} sigma: the model describes this robot only approximately; "
               f"the 1 sigma figures above understate its errors\n")
    return ["\n[fit]\n", verdict, f"rms_residual_sigma = {rms:.4f}\n"]


def _fit(path, doc) -> dict:
    """``[fit]`` (optional): the fit's rms residual, σ."""
    t = doc.get("fit")
    if t is None:
        return {}
    if not isinstance(t, dict) or set(t) != {"rms_residual_sigma"}:
        raise CalibrationFileError(f"{path}: [fit] must be a table with rms_residual_sigma alone")
    rms = _number(path, t, "rms_residual_sigma", "fit.")
    if not 0.0 <= rms <= 100.0:
        raise CalibrationFileError(f"{path}: fit.rms_residual_sigma = {rms} is outside [0, 100]")
    return {"fit_rms_residual": rms}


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


def level_up_imu(imu_level) -> np.ndarray:
    """The unit reading (IMU axes) whose paper (roll, pitch) is ``imu_level`` (rad), z up."""
    r, p = imu_level
    return np.array([math.sin(r), math.sin(p), math.sqrt(max(0.0, 1 - math.sin(r) ** 2 - math.sin(p) ** 2))])


def _accel_scale(path, imu: dict):
    """``[imu] accel_scale``, ``accel_scale_sigma``, ``accel_scale_tilt_deg`` (optional, all
    three or none): (scale, σ, tilt rad)."""
    present = [k for k, _ in _SCALE_KEYS if k in imu]
    if not present:
        return None
    if len(present) != len(_SCALE_KEYS):
        missing = next(k for k, _ in _SCALE_KEYS if k not in imu)
        raise CalibrationFileError(f"{path}: imu.{missing} is missing (accel_scale needs "
                                   f"{', '.join(k for k, _ in _SCALE_KEYS)})")
    out = []
    for key, (lo, hi) in _SCALE_KEYS:
        v = _number(path, imu, key, "imu.")
        if not lo <= v <= hi:
            raise CalibrationFileError(f"{path}: imu.{key} = {v} is outside [{lo:g}, {hi:g}]")
        out.append(v)
    return out[0], out[1], math.radians(out[2])


#: ``[identity]``'s keys (each optional).
_IDENTITY_KEYS = ("imu_self_test", "maestro_serial_number")
#: A USB string descriptor holds at most 126 characters (USB 2.0 §9.6.7: bLength ≤ 255).
_SERIAL_NUMBER_MAX = 126


def _identity(path, doc) -> dict:
    """``[identity]`` (optional): ``imu_self_test``, the 4 self-test bytes, each 0…255;
    ``maestro_serial_number``, the Maestro's USB serial number (1–126 printable characters)."""
    t = doc.get("identity")
    if t is None:
        return {}
    if not isinstance(t, dict):
        raise CalibrationFileError(f"{path}: [identity] must be a table")
    unknown = sorted(set(t) - set(_IDENTITY_KEYS))
    if unknown:
        raise CalibrationFileError(f"{path}: identity.{unknown[0]}: unknown key (known: {', '.join(_IDENTITY_KEYS)})")
    out = {}
    v = t.get("imu_self_test")
    if v is not None:
        if not (isinstance(v, list) and len(v) == 4
                and all(isinstance(b, int) and not isinstance(b, bool) and 0 <= b <= 255 for b in v)):
            raise CalibrationFileError(f"{path}: identity.imu_self_test: expected 4 bytes (whole numbers "
                                       f"0-255, SELF_TEST_X/Y/Z/A), got {v!r}")
        out["imu_self_test"] = tuple(v)
    v = t.get("maestro_serial_number")
    if v is not None:
        if not (isinstance(v, str) and 0 < len(v) <= _SERIAL_NUMBER_MAX and v.isprintable()):
            raise CalibrationFileError(f"{path}: identity.maestro_serial_number: expected the Maestro's USB "
                                       f"serial number (1-{_SERIAL_NUMBER_MAX} printable characters), got {v!r}")
        out["maestro_serial_number"] = v
    return out


def _imu_level(path, imu: dict) -> dict:
    """``[imu]``'s level reference and its 1σ, rad; a reference beyond 10° is refused."""
    n = {k: math.radians(_number(path, imu, k, "imu.")) for k in _IMU_KEYS[:4]}
    for axis in ("roll", "pitch"):
        if abs(n[f"level_{axis}_deg"]) > math.radians(10.0):
            raise CalibrationFileError(f"{path}: imu.level_{axis}_deg is more than 10 deg")
    return {"imu_level": (n["level_roll_deg"], n["level_pitch_deg"]),
            "imu_level_sigma": (n["level_roll_sigma_deg"], n["level_pitch_sigma_deg"])}


def _unobserved(path, doc) -> tuple[str, ...]:
    t = doc.get("unobserved", {})
    v = t.get("combinations", ()) if isinstance(t, dict) else None
    if not isinstance(v, (list, tuple)) or not all(isinstance(c, str) for c in v):
        raise CalibrationFileError(f"{path}: unobserved.combinations: expected a list of strings, got {v!r}")
    return tuple(v)


def read(path, model, text: str | None = None) -> Calibration:
    """Load a calibration file of any known ``format_version`` and check it against ``model``.

    ``text``: the file's content, when it came from elsewhere (a sweep's task carries it to a
    worker that has no copy of the file); ``path`` then only names it in messages.

    Raises
    ------
    CalibrationVersionError
        ``format_version`` is newer than :data:`FORMAT_VERSION`.
    CalibrationFileError
        Unreadable, not TOML, a key missing, unknown or out of range, an entry for a leg or
        joint the model does not have, or made for another model.
    """
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8") if text is None else text)
    except OSError as exc:
        raise CalibrationFileError(f"{path}: cannot read calibration file: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationFileError(f"{path}: not a valid TOML file: {exc}") from None
    version = _format_version(path, doc)
    for key in ("model_sha256", "model_name", "date", "method"):
        if not isinstance(doc.get(key), str):
            raise CalibrationFileError(f"{path}: {key}: expected a string")
    imu = doc.get("imu")
    if not isinstance(imu, dict):
        raise CalibrationFileError(f"{path}: [imu] is missing")
    if version >= 2:
        _check_v2_keys(path, doc, imu)
    cal = Calibration(
        model_sha256=doc["model_sha256"], model_name=doc["model_name"], date=doc["date"],
        method=doc["method"], temperature_c=_number(path, doc, "temperature_C", ""),
        **_imu_level(path, imu), **_tempco(path, imu),
        joints=(_v1_joints if version == 1 else _v2_joints)(path, doc, model),
        unobserved=_unobserved(path, doc), imu_tilt_sensitivity=_tilt_sensitivity(path, imu),
        accel_scale=_accel_scale(path, imu), **_load(path, doc), **_identity(path, doc),
        **_controller(path, doc, model), deadbands=_deadbands(path, doc, model), **_fit(path, doc))
    cal.check_model(model, path)
    return cal
