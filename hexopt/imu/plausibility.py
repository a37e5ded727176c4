"""Is the MPU-6050 plausible? Dead, constant and saturated sensors, and the gyro offset.

A working MPU-6050 always shows noise (datasheet PS-MPU-6000A-00 rev 3.4 §6.1–6.2: 400 µg/√Hz
and 0.005 °/s/√Hz, tens of LSB at the default ranges), so a window in which every axis of a
sensor reads exactly the same value comes from a dead or frozen chip, never from a still
robot. Its gyro zero-rate output is within ±20 °/s at 25 °C, and varies by a further ±20 °/s
over −40…+85 °C. Each rule here raises :class:`hexopt.imu.errors.ImuError` naming the sensor,
the axis and the value; the stillness and gravity measurements call them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.imu.errors import ImuError

#: Datasheet §6.1: gyro zero-rate output, initial tolerance at 25 °C, °/s (each axis).
ZRO_TOLERANCE_DPS = 20.0
#: Datasheet §6.1: further ZRO variation over −40…+85 °C, °/s, taken pro rata of the die
#: temperature's distance from 25 °C over the 60 K to the hot end.
ZRO_TEMPERATURE_DPS = 20.0
ZRO_REFERENCE_C = 25.0
ZRO_SPAN_C = 60.0


def gyro_offset_limit_dps(temp_c: float) -> float:
    """Largest plausible gyro zero-rate offset at die temperature ``temp_c`` (°C), °/s:
    20 °/s at 25 °C, growing to 40 °/s at 85 °C (and at −35 °C); NaN temperature: 20."""
    if not math.isfinite(temp_c):
        return ZRO_TOLERANCE_DPS
    extra = min(abs(temp_c - ZRO_REFERENCE_C) / ZRO_SPAN_C, 1.0) * ZRO_TEMPERATURE_DPS
    return ZRO_TOLERANCE_DPS + extra


def check_gyro_offset(bias_rad_s, temp_c: float) -> None:
    """Refuse a gyro offset outside the datasheet's tolerance (:func:`gyro_offset_limit_dps`).

    Parameters
    ----------
    bias_rad_s : array_like, shape (3,)
        Mean rate of a still window, IMU frame, rad/s.
    temp_c : float
        Die temperature during the window, °C.

    Raises
    ------
    ImuError
        Naming the axis, the offset and the limit.
    """
    limit = gyro_offset_limit_dps(temp_c)
    bias_dps = np.degrees(np.asarray(bias_rad_s, dtype=float))
    worst = int(np.argmax(np.abs(bias_dps)))
    if not abs(bias_dps[worst]) <= limit:
        raise ImuError(f"gyro offset on IMU axis {'xyz'[worst]} is {bias_dps[worst]:+.1f} deg/s while "
                       f"still, beyond the MPU-6050's zero-rate tolerance of +-{limit:.0f} deg/s at "
                       f"{temp_c:.0f} C: a faulty gyro (or the robot is turning steadily)")


def check_alive(accel, gyro) -> None:
    """Refuse a window in which a sensor does not vary at all.

    Parameters
    ----------
    accel, gyro : array_like, shape (N, 3)
        m/s² and rad/s, IMU frame, N ≥ 2.

    Raises
    ------
    ImuError
        "dead sensor" when every axis of a sensor reads zero throughout; "constant
        readings" when every axis repeats one value (zero spread on every axis: the data
        registers are not updating).
    """
    for name, data in (("accelerometer", np.asarray(accel, float)), ("gyroscope", np.asarray(gyro, float))):
        if data.shape[0] < 2:
            continue
        if not np.any(data):
            raise ImuError(f"MPU-6050 {name} reads exactly 0 on every axis over {data.shape[0]} "
                           f"samples: a dead sensor (a working one always shows noise)")
        if np.all(np.ptp(data, axis=0) == 0):
            raise ImuError(f"MPU-6050 {name} repeats the same reading {np.round(data[0], 5).tolist()} "
                           f"on every axis over {data.shape[0]} samples: constant readings, the data "
                           f"is not updating (a working MPU-6050 always shows noise)")


def describe_saturation(samples) -> str:
    """One phrase naming the saturated sensor axes of ``samples`` (ImuSample), with the rail
    values: ``"accelerometer z at +32767 in 12 of 20 samples"``; empty when none is."""
    samples = list(samples)
    parts = []
    for name, flags, offset in (("accelerometer", "accel_saturated", 0), ("gyroscope", "gyro_saturated", 4)):
        for axis in range(3):
            hits = [s for s in samples if getattr(s, flags)[axis]]
            if hits:
                parts.append(f"{name} {'xyz'[axis]} at {hits[0].raw[offset + axis]:+d} in "
                             f"{len(hits)} of {len(samples)} samples")
    return "; ".join(parts)


# -- the still accelerometer's magnitude ----------------------------------------------------
#
# Datasheet PS-MPU-6000A-00 rev 3.4 §6.2, each figure taken as a bound (the twin's
# hexopt.sim.as_built draws within the same numbers).

#: Zero-g output, initial calibration tolerance at 25 °C, g (X, Y, Z).
ZERO_G_TOLERANCE_G = (0.050, 0.050, 0.080)
#: Zero-g level change vs. temperature, ±35 mg (X, Y) and ±60 mg (Z) over 0…70 °C, taken as
#: linear: g per °C away from 25 °C.
ZERO_G_TEMPCO_G_PER_C = (0.035 / 70.0, 0.035 / 70.0, 0.060 / 70.0)
#: Sensitivity scale factor, initial calibration tolerance (each axis), and its change with
#: temperature (±0.02 %/°C).
SENSITIVITY_TOLERANCE = 0.03
SENSITIVITY_TEMPCO_PER_C = 0.0002
#: Cross-axis sensitivity, each pair.
CROSS_AXIS_TOLERANCE = 0.02
#: Nonlinearity, best fit straight line, of the reading.
NONLINEARITY = 0.005
#: Die temperature assumed when none is known: the datasheet's whole 0…70 °C span is then
#: allowed (the furthest point from 25 °C is 70 °C).
UNKNOWN_TEMPERATURE_SPAN_C = 45.0
#: How many σ of the calibration's scale a calibrated run allows.
SCALE_SIGMAS = 4.0


def _span_c(temp_c: float, reference_c: float = ZRO_REFERENCE_C) -> float:
    return abs(temp_c - reference_c) if math.isfinite(temp_c) else UNKNOWN_TEMPERATURE_SPAN_C


def _datasheet_terms(temp_c: float) -> tuple[float, float]:
    """(d, o): the bound on ‖S − I‖₂ (sensitivity, its drift, cross-axis, nonlinearity) and on
    |o| (the zero-g offsets with their drift), g, at die temperature ``temp_c``."""
    span = _span_c(temp_c)
    d = SENSITIVITY_TOLERANCE + SENSITIVITY_TEMPCO_PER_C * span + 2.0 * CROSS_AXIS_TOLERANCE + NONLINEARITY
    o = math.sqrt(sum((z + k * span) ** 2 for z, k in zip(ZERO_G_TOLERANCE_G, ZERO_G_TEMPCO_G_PER_C)))
    return d, o


def datasheet_magnitude_bounds(temp_c: float = float("nan")) -> tuple[float, float]:
    """The |a| / 1 g a still MPU-6050 within its datasheet can read at die temperature
    ``temp_c`` (°C; NaN: unknown, the whole 0…70 °C), whatever its orientation: (low, high).

    Derivation. The reading of a specific force f (|f| = 1 g) is a = S f + o, with
    S = I + diag(s) + C (sensitivity errors |sᵢ| ≤ 3 % + 0.02 %/°C × |T − 25 °C|, the
    nonlinearity's 0.5 % taken as one more scale error; cross-axis terms |Cᵢⱼ| ≤ 2 %, i ≠ j)
    and the zero-g offsets |oᵢ| ≤ (50, 50, 80) mg + (0.5, 0.5, 0.86) mg/°C × |T − 25 °C|. For a
    zero-diagonal 3×3 C, ‖C‖₂ ≤ √(‖C‖₁‖C‖∞) ≤ 2 × 2 % (reached when every entry is +2 %), so
    ‖S − I‖₂ ≤ d = 3 % + 4 % + 0.5 % (+ drift). By the triangle inequality
    1 − d − |o| ≤ |a| ≤ 1 + d + |o|, with |o| ≤ √(50² + 50² + 80²) mg = 107 mg at 25 °C:
    0.818–1.182 g (a brute-force search over the datasheet's corners and 426 directions reaches
    0.820–1.180 g: the bound is within 1 % of it, tests/unit/imu/test_accel_magnitude.py).
    """
    d, o = _datasheet_terms(temp_c)
    return 1.0 - d - o, 1.0 + d + o


def magnitude_tilt_rate(temp_c: float = float("nan")) -> float:
    """Bound on how fast a still MPU-6050's |a| / 1 g changes with the *measured* direction
    of gravity within its datasheet, per rad, at die temperature ``temp_c``.

    Derivation. Along a great circle of f with tangent t (f ⊥ t), a = S f + o = h u and
    dh/dφ = uᵀ S t = uᵀ t + uᵀ (S − I) t, with uᵀ t = tᵀ((S − I) f + o) / h, so
    |dh/dφ| ≤ d (1 + 1/h) + |o| / h (d, |o| as in :func:`datasheet_magnitude_bounds`,
    h ≥ 1 − d − |o|). The measured direction u turns by at least (1 − (d + |o|)/h) per rad
    of f, which divides the rate: 0.38 per rad (0.0067 per degree) at 25 °C.
    """
    d, o = _datasheet_terms(temp_c)
    h = 1.0 - d - o
    return (d * (1.0 + 1.0 / h) + o / h) / (1.0 - (d + o) / h)


@dataclass(frozen=True)
class AccelScale:
    """What a calibration measured of the still accelerometer's magnitude (``[imu]
    accel_scale``, ``accel_scale_sigma``, ``accel_scale_tilt_deg`` of the calibration file).

    Attributes
    ----------
    scale : float
        Mean |a| / 1 g over the calibration's still poses (raw readings).
    sigma : float
        Its 1σ (the poses' scatter and noise).
    tilt_rad : float
        The largest angle between a pose's raw reading and the level reference's, rad.
    temperature_c : float
        The die temperature of the calibration, °C.
    raw_from_corrected : numpy.ndarray, shape (3, 3), optional
        Inverse of the correction a run applies to each accelerometer vector (so that the
        check sees the raw reading); None: the readings are raw.
    level_up_imu : numpy.ndarray, shape (3,), optional
        The raw reading's direction on a level body (the level reference); None: the model's
        nominal body up.
    """

    scale: float
    sigma: float
    tilt_rad: float
    temperature_c: float
    raw_from_corrected: np.ndarray | None = None
    level_up_imu: np.ndarray | None = None

    def bounds(self, tilt_rad: float, temp_c: float, window_se: float = 0.0) -> tuple[float, float]:
        """(low, high) of |a| / 1 g at a still pose whose raw reading is ``tilt_rad`` from the
        level reference, die at ``temp_c``: scale ± (4σ + the datasheet's drift over the
        temperature difference + :func:`magnitude_tilt_rate` × (this tilt + the
        calibration's)). With ``window_se``, the standard error of the reading's own mean
        |a| / 1 g, the 4σ is of the difference: 4 √(σ² + window_se²)."""
        dt = abs(temp_c - self.temperature_c) if math.isfinite(temp_c) else UNKNOWN_TEMPERATURE_SPAN_C
        drift = (SENSITIVITY_TEMPCO_PER_C * 1.2 + math.hypot(*ZERO_G_TEMPCO_G_PER_C)) * dt
        half = (SCALE_SIGMAS * math.hypot(self.sigma, window_se) + drift
                + magnitude_tilt_rate(temp_c) * (abs(tilt_rad) + self.tilt_rad))
        return self.scale - half, self.scale + half

    def judge(self, mean_accel, g: float, up_reference, temp_c: float,
              window_se: float = 0.0) -> tuple[float, float, float, float]:
        """``(ratio, low, high, tilt)`` of a still mean ``mean_accel`` (m/s², IMU axes, as the
        estimator sees it: corrected when :attr:`raw_from_corrected` is given): its raw |a| / ``g``,
        the :meth:`bounds` at its raw direction's angle ``tilt`` (rad) from the level reference
        (:attr:`level_up_imu`, else ``up_reference``), die temperature ``temp_c`` and the mean's
        standard error ``window_se`` (|a| / 1 g). The
        calibrated :func:`check_magnitude` and a run's still measurements
        (:meth:`hexopt.loop.meter.Meter.judge_scale`) judge by it."""
        mean = np.asarray(mean_accel, dtype=float)
        raw = mean if self.raw_from_corrected is None else self.raw_from_corrected @ mean
        ratio = float(np.linalg.norm(raw)) / g
        ref = np.asarray(up_reference if self.level_up_imu is None else self.level_up_imu, float)
        cos = float(np.dot(raw, ref)) / max(float(np.linalg.norm(raw) * np.linalg.norm(ref)), 1e-12)
        tilt = math.acos(min(1.0, max(-1.0, cos)))
        lo, hi = self.bounds(tilt, temp_c, window_se)
        return ratio, lo, hi, tilt


def check_magnitude(mean_accel, g: float, up_reference, *, temp_c: float = float("nan"),
                    scale: AccelScale | None = None, tolerance: float | None = None) -> float:
    """Refuse a still accelerometer mean whose magnitude no working MPU-6050 reads.

    Parameters
    ----------
    mean_accel : array_like, shape (3,)
        Mean specific force of a still window, m/s², IMU axes (as the estimator sees it).
    g : float
        1 g, m/s².
    up_reference : array_like, shape (3,)
        The model's nominal body up in IMU axes (the tilt reference without a calibration).
    temp_c : float
        Die temperature, °C (NaN: unknown).
    scale : AccelScale, optional
        The calibration's measurement: the tighter bound :meth:`AccelScale.bounds`.
    tolerance : float, optional
        A fixed relative tolerance instead (tests, callers that know better).

    Returns
    -------
    float
        |mean_accel|, m/s².

    Raises
    ------
    ImuError
        "accelerometer magnitude … from 1 g while still (plausible …: <why>)".
    """
    mean = np.asarray(mean_accel, dtype=float)
    mag = float(np.linalg.norm(mean))
    if tolerance is not None:
        lo, hi, why = 1.0 - tolerance, 1.0 + tolerance, "the tolerance given"
        ratio = mag / g
    elif scale is None:
        (lo, hi), why = datasheet_magnitude_bounds(temp_c), "the MPU-6050 datasheet's worst case"
        ratio = mag / g
    else:
        ratio, lo, hi, _ = scale.judge(mean, g, up_reference, temp_c)
        why = f"the calibration's measured scale {scale.scale:.4f} +- {scale.sigma:.4f}, drift and tilt"
    if not lo <= ratio <= hi:
        at = f" at {temp_c:.0f} C" if math.isfinite(temp_c) else ""
        raise ImuError(
            f"accelerometer magnitude {ratio * g:.3f} m/s^2 is {100 * (ratio - 1):+.1f} % from 1 g "
            f"({g:.3f} m/s^2) while still (plausible {100 * (lo - 1):+.1f} % to {100 * (hi - 1):+.1f} %: "
            f"{why}{at}): wrong full-scale range, a faulty or miscalibrated accelerometer, or the "
            f"body is accelerating")
    return mag
