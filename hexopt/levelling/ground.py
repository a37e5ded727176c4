r"""What the robot knows about the ground under its feet: the slope and its heading on it.

From two body-frame directions the robot always has — the normal of the plane through its feet
(the kinematics of the joint angles it holds: :func:`hexopt.robot.kinematics.feet`, fitted by
:func:`hexopt.robot.tilt.fit_plane`) and gravity-up (what the accelerometer reads at rest) —
follow the inclination of the ground and the robot's heading on it, in the convention of
:func:`hexopt.robot.tilt.up_on_slope` and of the twin's placement (:mod:`hexopt.sim.mjcf`)::

    world_from_body = Rz(-yaw) · Ry(-inclination) · Rz(yaw) · rotation_between(n_feet, z)

    inclination = angle(n_feet, up)
    u_h         = rotation_between(n_feet, z) · up       gravity-up in the heading frame:
                = (sin i cos yaw, −sin i sin yaw, cos i)  z along the ground normal, x the heading
    yaw         = atan2(−u_h,y, u_h,x)

so the yaw is the robot's heading measured from the uphill direction, counter-clockwise seen
from above (0: facing uphill, +90°: uphill on the robot's right), the one ``hexopt level
--slope S --yaw Y`` places the twin at. Every body attitude with the feet on the ground is that
placement for exactly one (inclination, yaw), whatever the foot-plane normal: the estimate
inverts it. Turning the body about the ground normal turns the yaw by as much; tilting it on
its legs leaves the inclination unchanged and moves the yaw by at most the area of the
spherical triangle (n_feet, body z, up) — zero in the two poses a run reports, the stance
(n_feet ≈ z) and the levelled body (up ≈ z), and < 1° for 10° tilts in between.

The foot plane is the least-squares plane through the feet in stance (all six by default; at
least three not on one line): the feet are the tip centres H of the kinematics (a foot's
contact point lies one foot radius further along the ground normal, which does not change the
plane's direction). The estimate is only as good as the kinematics' picture of the legs:
knee sag under load, link tolerances and servo offsets tilt the fitted plane (calibrate with
``hexopt calibrate``), and ``up`` carries the IMU's level error.

**Flat ground.** On level ground the heading from uphill does not exist, and near it the yaw
is the direction of a tiny tilt: an error δ in the tilt direction (foot plane and IMU together,
a few tenths of a degree) turns the yaw by about δ / inclination. Below
:data:`YAW_MIN_INCLINATION_DEG` the yaw is reported as NaN (``null`` in JSON).

NumPy floats only (an SVD fit and a few vector operations; no CasADi path: nothing differentiates
through the estimate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.robot import kinematics as kin
from hexopt.robot import loaded_feet
from hexopt.robot import tilt

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: Below this inclination (deg) the yaw is NaN: an error of 0.3° in the tilt's direction (the
#: foot plane's and the IMU's together) would already turn it by ~17° at 1°.
YAW_MIN_INCLINATION_DEG = 1.0


@dataclass(frozen=True)
class GroundEstimate:
    """The slope under the feet.

    Attributes
    ----------
    inclination : float
        Angle between the foot-plane normal and gravity-up, rad (≥ 0).
    yaw : float
        The robot's heading from the uphill direction, rad in (−π, π], counter-clockwise seen
        from above (0: facing uphill, π/2: uphill on the robot's right); NaN when the
        inclination is below :data:`YAW_MIN_INCLINATION_DEG`.
    feet_normal : numpy.ndarray, shape (3,)
        Unit normal of the foot plane, body frame (z ≥ 0).
    up : numpy.ndarray, shape (3,)
        Gravity-up used, unit, body frame.
    """

    inclination: float
    yaw: float
    feet_normal: np.ndarray
    up: np.ndarray

    @property
    def inclination_deg(self) -> float:
        """:attr:`inclination` in degrees."""
        return math.degrees(self.inclination)

    @property
    def yaw_deg(self) -> float | None:
        """:attr:`yaw` in degrees, None when undefined (flat ground): what summaries print."""
        return None if math.isnan(self.yaw) else math.degrees(self.yaw)


def ground_from_normal(feet_normal, up, *,
                       min_inclination_deg: float = YAW_MIN_INCLINATION_DEG) -> GroundEstimate:
    """The slope and heading from the foot-plane normal and gravity-up.

    Parameters
    ----------
    feet_normal : array_like, shape (3,)
        Normal of the plane through the feet in stance, body frame (any length, pointing up
        out of the ground: z > 0).
    up : array_like, shape (3,)
        Gravity-up, body frame (any length).
    min_inclination_deg : float, optional
        Below this inclination, deg, the yaw is NaN.

    Returns
    -------
    GroundEstimate

    Raises
    ------
    ValueError
        Either vector is not finite or has zero length, or they point more than 90° apart (the
        robot is upside down).
    """
    n = _unit(feet_normal, "feet_normal")
    u = _unit(up, "up")
    if float(n @ u) <= 0.0:
        raise ValueError(f"ground estimate: the foot-plane normal {n} and up {u} are more than "
                         f"90 deg apart: the robot is not standing on its feet")
    inclination = tilt.angle_between(n, u)
    yaw = float("nan")
    if math.degrees(inclination) >= min_inclination_deg:
        u_h = tilt.rotation_between(n, tilt.Z) @ u
        yaw = math.atan2(-float(u_h[1]), float(u_h[0]))
    return GroundEstimate(inclination=inclination, yaw=yaw, feet_normal=n, up=u)


@dataclass(frozen=True)
class Sag:
    """How the feet sink under the body's weight (from ``hexopt calibrate``: the calibration
    file's ``[load]``): each knee servo a torsion spring, a foot sinking by its load ×
    (dh/dθ)² / stiffness (docs/design.md §15's floor plane).

    Attributes
    ----------
    compliance : float
        κ = weight / knee servo stiffness, rad/m.
    com_xy : (float, float)
        The centre of mass, x and y in the body frame, m.
    """

    compliance: float
    com_xy: tuple[float, float]


def feet_normal(model: "Model", knees, hips, stance=None, sag: Sag | None = None, up=None) -> np.ndarray:
    """Unit normal (z ≥ 0) of the plane through the feet in ``stance``, body frame.

    Parameters
    ----------
    model : Model
    knees, hips : array_like, shape (6,)
        Joint angles, rad, ``model.leg_names`` order.
    stance : array_like of bool, shape (6,), optional
        Which feet stand on the ground (default all six; at least three).
    sag : Sag, optional
        The feet's sag under load: the plane is then the one the loaded feet stand on, the
        calibration's measurement model (:func:`hexopt.robot.loaded_feet.plane_normal`,
        the same rule); None: the least-squares plane through the unloaded feet.
    up : array_like, shape (3,), optional
        Gravity-up, body frame: with ``sag``, the weight acts along it, through the centre of
        mass (:func:`gravity_footprint`); None: along body z (the calibration's poses, tilted
        by at most 2°, and the sag aim's).
    """
    mask = _stance_mask(stance, len(model.legs))
    tips = kin.feet(model, knees, hips)[mask]
    if sag is None:
        return tilt.fit_plane(tips)[0]
    legs = [leg for leg, on in zip(model.legs, mask) if on]
    k, h = np.asarray(knees, float)[mask], np.asarray(hips, float)[mask]
    weights = [loaded_feet.foot_weight(model.linkage, leg, float(a), float(b)) for leg, a, b in zip(legs, k, h)]
    kappa = float(sag.compliance)
    com = np.asarray(sag.com_xy, float) if up is None else gravity_footprint(sag.com_xy, tips, up, model.com[2])
    load = (kappa, kappa * float(com[0]), kappa * float(com[1]))
    return np.array(loaded_feet.plane_normal([tuple(map(float, t)) for t in tips], weights, load), dtype=float)


def gravity_footprint(com_xy, tips, up, com_z: float = 0.0) -> np.ndarray:
    """Where the weight's line of action meets the feet's height, x and y in the body frame, m.

    The centre of mass stands at ``com_xy`` (m, body frame; a calibration's fitted one) and
    ``com_z`` (m, body z: the model's ``[body] com_mm``, by default the body origin), the feet
    ``tips`` (n, 3) below it; the weight acts along −``up``. With the body tilted by α against
    gravity the footprint moves downhill by the height over the feet × tan α: 12 mm at 7.6° for
    the reference robot standing 93 mm over its feet, which loads the downhill knees more (on
    the as-built twin the stance on a 7.6° slope tilts 0.267° further downhill than on the flat;
    this footprint predicts 0.262°).
    """
    u = tilt.unit(up)
    height = float(com_z) - float(np.mean(np.asarray(tips, float)[:, 2]))
    return np.asarray(com_xy, float) - height * u[:2] / u[2]


def estimate_ground(model: "Model", knees, hips, up, stance=None, *, sag: Sag | None = None,
                    min_inclination_deg: float = YAW_MIN_INCLINATION_DEG) -> GroundEstimate:
    """The slope under the feet of ``model`` standing at (knees, hips) with gravity-up ``up``.

    Parameters
    ----------
    model : Model
    knees, hips : array_like, shape (6,)
        The joint angles the legs hold, rad (read back from the Maestro, or the stance).
    up : array_like, shape (3,)
        Measured gravity-up, body frame.
    stance : array_like of bool, shape (6,), optional
        Which feet stand on the ground (default all six; at least three).
    sag : Sag, optional
        The feet's sag under load (a calibration's :meth:`~hexopt.calibration.file.Calibration.sag`),
        the weight along ``up`` (:func:`gravity_footprint`); None: rigid legs.
    min_inclination_deg : float, optional
        See :func:`ground_from_normal`.

    Returns
    -------
    GroundEstimate
    """
    return ground_from_normal(feet_normal(model, knees, hips, stance, sag, up), up,
                              min_inclination_deg=min_inclination_deg)


def _stance_mask(stance, n: int) -> np.ndarray:
    mask = np.ones(n, dtype=bool) if stance is None else np.asarray(stance, dtype=bool)
    if mask.shape != (n,):
        raise ValueError(f"stance: expected {n} booleans, got shape {mask.shape}")
    if int(mask.sum()) < 3:
        raise ValueError(f"stance: a plane needs at least 3 feet on the ground, got {int(mask.sum())}")
    return mask


def _unit(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {v!r}")
    norm = float(np.linalg.norm(a))
    if norm == 0.0:
        raise ValueError(f"{name}: zero vector")
    return a / norm
