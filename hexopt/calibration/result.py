"""From the fitted parameters to the calibration file and the ``--json`` report."""

from __future__ import annotations

import datetime as _dt
import math

import numpy as np

from hexopt.calibration import observation as ob
from hexopt.calibration import serial_observation as so
from hexopt.calibration.estimate import Estimate, fitted_joints, layout
from hexopt.calibration.clock import fitted_clock
from hexopt.calibration.file import Calibration, JointCorrection, level_up_imu


def accel_scale_from(magnitudes, imu_level) -> tuple[float, float, float] | None:
    """The accelerometer's scale from the still windows of a calibration
    (:attr:`hexopt.calibration.procedure.Recording.magnitudes`: ``(|a| / 1 g, standard error,
    raw direction)``, the stand's reversal and the floor's poses): ``(scale, σ, tilt)``, the
    mean |a| / 1 g, its 1σ (the windows' scatter about the mean and their noise, over √n) and
    the largest angle (rad) of a window's direction from the level reference ``imu_level``
    (paper roll, pitch, rad). None with fewer than two windows."""
    if magnitudes is None or len(magnitudes) < 2:
        return None
    ratio = np.array([m[0] for m in magnitudes], float)
    se = np.array([m[1] for m in magnitudes], float)
    n = len(ratio)
    sigma = math.sqrt((float(np.var(ratio, ddof=1)) + float(np.mean(se ** 2))) / n)
    u0 = level_up_imu(imu_level)
    tilt = max(math.acos(min(1.0, float(np.dot(np.asarray(m[2], float), u0)) /
                             float(np.linalg.norm(m[2])))) for m in magnitudes)
    return float(ratio.mean()), sigma, tilt


def measured_deadbands(bands) -> dict | None:
    """``{"<leg>.<joint>": (band, σ)}``, µs, of the servos whose band was measured
    (:attr:`hexopt.calibration.procedure.Recording.deadbands`: the ones without an estimate
    are left out); None for none."""
    out = {b.name: (b.estimate.band_us, b.estimate.sigma_us) for b in bands or () if b.estimate is not None}
    return out or None


def calibration_from(model, est: Estimate, *, temperature_c: float, method: str,
                     magnitudes=None, imu_self_test=None, maestro_serial_number=None,
                     deadbands=None, clock=None) -> Calibration:
    """The :class:`Calibration` of a fit; with the recording's ``magnitudes``, the
    accelerometer's scale too (:func:`accel_scale_from`); with ``imu_self_test`` (the IMU's 4
    self-test bytes, :meth:`hexopt.imu.MPU6050.read_self_test`) and ``maestro_serial_number``
    (the Maestro's USB serial number, :meth:`hexopt.servo.Maestro.usb_serial_number`), the
    robot's identity; with the recording's ``deadbands`` (:func:`measured_deadbands`), each
    measured servo's dead band; with the recording's ``clock`` (the boards' clocks timed before
    the first pose, the fit relative to them), the clock factors through them. One
    ``[joints.<leg>.<joint>]`` entry per fitted joint
    (:func:`~hexopt.calibration.estimate.fitted_joints`: the knees, or a 3-DOF robot's femurs
    and tibias — its coxas are not observable and have none). A fit with the level
    reference's temperature coefficient (:attr:`~hexopt.calibration.estimate.Estimate.tempco`)
    gives the level reference at ``temperature_c`` (:meth:`~hexopt.calibration.estimate.Estimate.level_at`)
    and the coefficient with its 1σ."""
    th, sg = est.theta, est.sigma
    lay = layout(model)
    at, at_sigma = est.level_at(lay.LEVEL, float(temperature_c))
    level = (float(at[0]), float(at[1]))
    tempco = {} if est.tempco is None else {
        "imu_level_tempco": tuple(float(v) for v in est.tempco[0]),
        "imu_level_tempco_sigma": tuple(float(v) for v in est.tempco[1])}
    joints = {}
    for i, leg in enumerate(model.leg_names):
        for joint in fitted_joints(model):
            g, o = lay.gain_index(joint, i), lay.offset_index(joint, i)
            joints[f"{leg}.{joint}"] = JointCorrection(gain=float(th[g]), gain_sigma=float(sg[g]),
                                                       offset=float(th[o]), offset_sigma=float(sg[o]))
    # the knees' sag for the rod-linkage loop's aim ([load]); a 3-DOF robot's joints' compliance
    # is fitted, but its loop does not aim for sag
    load = {} if lay is so else {"knee_compliance": float(th[ob.COMPLIANCE]),
                                 "com_xy": (float(th[ob.COM][0]), float(th[ob.COM][1]))}
    return Calibration(
        model_sha256=model.sha256, model_name=model.name,
        date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), method=method,
        temperature_c=float(temperature_c), imu_level=level,
        accel_scale=accel_scale_from(magnitudes, level), imu_self_test=imu_self_test,
        maestro_serial_number=maestro_serial_number,
        imu_level_sigma=(float(at_sigma[0]), float(at_sigma[1])), joints=joints, **tempco,
        unobserved=est.unobserved, imu_tilt_sensitivity=tuple(float(v) for v in th[lay.IMU_SCALE]),
        deadbands=measured_deadbands(deadbands), **load, **fitted_clock(model, th, sg, clock),
        fit_rms_residual=float(est.rms_residual))


def report(cal: Calibration, *, truth: dict | None = None, extra: dict | None = None) -> dict:
    """The ``--json`` report: ``model_sha256``, ``estimate``, ``uncertainty``,
    ``fit_rms_residual_sigma`` and ``fit_describes_robot`` (its rms residual within
    :data:`~hexopt.calibration.file.FIT_WARNING_SIGMA`) and (on the twin)
    ``truth``, each with ``imu_level_offset_deg`` [roll, pitch] and, per calibrated joint kind,
    ``<joint>_gain`` and ``<joint>_offset_deg`` by leg (``knee_gain``, ``knee_offset_deg`` on a
    rod-linkage robot; ``femur_…`` and ``tibia_…`` on a 3-DOF one)."""
    deg = math.degrees
    kinds = dict.fromkeys(key.partition(".")[2] for key in cal.joints)

    def block(level, gain: str, offset: str):
        out = {"imu_level_offset_deg": [deg(level[0]), deg(level[1])]}
        for joint in kinds:
            out[f"{joint}_gain"] = cal.per_leg(joint, gain)
            out[f"{joint}_offset_deg"] = {k: deg(v) for k, v in cal.per_leg(joint, offset).items()}
        return out

    out = {"model_sha256": cal.model_sha256,
           "estimate": block(cal.imu_level, "gain", "offset"),
           "uncertainty": block(cal.imu_level_sigma, "gain_sigma", "offset_sigma"),
           "unobserved": list(cal.unobserved), "temperature_C": cal.temperature_c}
    if cal.clock_factor is not None:  # PCA9685 boards: each one's oscillator / the model's
        out["estimate"]["clock_factor"] = list(cal.clock_factor)
        out["uncertainty"]["clock_factor"] = list(cal.clock_factor_sigma)
    if cal.imu_level_tempco is not None:  # the level reference's temperature coefficient
        out["estimate"]["imu_level_tempco_deg_per_C"] = [deg(v) for v in cal.imu_level_tempco]
        out["uncertainty"]["imu_level_tempco_deg_per_C"] = [deg(v) for v in cal.imu_level_tempco_sigma]
    if cal.deadbands:  # each measured servo's full dead band, µs
        out["estimate"]["deadband_us"] = {k: v[0] for k, v in cal.deadbands.items()}
        out["uncertainty"]["deadband_us"] = {k: v[1] for k, v in cal.deadbands.items()}
    if cal.fit_rms_residual is not None:  # about 1 when the model describes the robot
        out["fit_rms_residual_sigma"] = cal.fit_rms_residual
        out["fit_describes_robot"] = cal.fit_note() is None
    if truth is not None:
        out["truth"] = truth
    out.update(extra or {})
    return out
