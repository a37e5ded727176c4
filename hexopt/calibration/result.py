"""From the fitted parameters to the calibration file and the ``--json`` report."""

from __future__ import annotations

import datetime as _dt
import math

from hexopt.calibration import observation as ob
from hexopt.calibration.estimate import Estimate
from hexopt.calibration.file import Calibration


def calibration_from(model, est: Estimate, *, temperature_c: float, method: str) -> Calibration:
    """The :class:`Calibration` of a fit."""
    legs = model.leg_names
    th, sg = est.theta, est.sigma
    return Calibration(
        model_sha256=model.sha256, model_name=model.name,
        date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), method=method,
        temperature_c=float(temperature_c),
        imu_level=(float(th[ob.LEVEL][0]), float(th[ob.LEVEL][1])),
        imu_level_sigma=(float(sg[ob.LEVEL][0]), float(sg[ob.LEVEL][1])),
        knee_gain={n: float(v) for n, v in zip(legs, th[ob.GAIN])},
        knee_gain_sigma={n: float(v) for n, v in zip(legs, sg[ob.GAIN])},
        knee_offset={n: float(v) for n, v in zip(legs, th[ob.OFFSET])},
        knee_offset_sigma={n: float(v) for n, v in zip(legs, sg[ob.OFFSET])},
        unobserved=est.unobserved,
        knee_compliance=float(th[ob.COMPLIANCE]), com_xy=(float(th[ob.COM][0]), float(th[ob.COM][1])),
        imu_tilt_sensitivity=tuple(float(v) for v in th[ob.IMU_SCALE]))


def report(cal: Calibration, *, truth: dict | None = None, extra: dict | None = None) -> dict:
    """The ``--json`` report: ``model_sha256``, ``estimate``, ``uncertainty`` and (on the twin)
    ``truth``, each with ``imu_level_offset_deg`` [roll, pitch], ``knee_gain`` and
    ``knee_offset_deg`` by leg."""
    deg = math.degrees

    def block(level, gain, offset):
        return {"imu_level_offset_deg": [deg(level[0]), deg(level[1])], "knee_gain": dict(gain),
                "knee_offset_deg": {k: deg(v) for k, v in offset.items()}}

    out = {"model_sha256": cal.model_sha256,
           "estimate": block(cal.imu_level, cal.knee_gain, cal.knee_offset),
           "uncertainty": block(cal.imu_level_sigma, cal.knee_gain_sigma, cal.knee_offset_sigma),
           "unobserved": list(cal.unobserved), "temperature_C": cal.temperature_c}
    if truth is not None:
        out["truth"] = truth
    out.update(extra or {})
    return out
