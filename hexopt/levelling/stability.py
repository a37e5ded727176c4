r"""Static stability: the centre of mass against the support polygon of the feet on the ground.

A robot standing still does not tip while the vertical through its centre of mass (along
gravity-up) passes inside the support polygon — the convex hull of its feet on the ground.
Everything here is in the body frame (m): the feet from the kinematics, the centre of mass
``model.com`` (``[body] com_mm``), gravity-up ``up``. Both are projected along ``up`` onto the
plane through the origin normal to it, with orthonormal in-plane axes (e_1, e_2)::

    q = (p · e_1, p · e_2)                      p a foot or the centre of mass
    hull = convex hull of the feet's q, counter-clockwise, collinear points dropped
    d_k  = (b_k − a_k) × (q_com − a_k) / |b_k − a_k|     signed distance to edge k's line
    stability margin = min_k d_k  when ≥ 0 (inside); else −(distance to the polygon): tipping

Inside the polygon the margin is the distance from the projected centre of mass to the nearest
edge, i.e. how far it may move (or how far a push may move it) before the robot tips over that
edge; outside, it is minus the distance to the polygon (to its nearest edge): a signed distance
to a convex set, so lifting a foot never raises it. Feet on fewer than three non-collinear
points give no polygon: the margin is minus the distance to the segment (or point) they span,
≤ 0. The two legs of the weakest (nearest) edge are reported (:attr:`SupportMargin.edge`).

Idealisations (written down): the feet are the tip centres H of the kinematics (the contact
point lies a foot radius, 3 mm on the twin, further along the ground normal: it shifts the
polygon by under 1 mm for slopes below 15°); the legs' own mass moving with the pose is in the
centre of mass only as the model's fixed ``com_mm``; statics only (no accelerations).

:func:`check_pose` is the rule a levelling pose must pass before anything moves
(:class:`StabilityError` below ``model.min_stability_margin``, ``[body]
min_stability_margin_mm``); the runner applies it to every solve result before commanding.

NumPy floats only (the hull is combinatorial: no CasADi path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hexopt.errors import HexoptError
from hexopt.levelling.ground import estimate_ground, feet_normal
from hexopt.robot import kinematics as kin
from hexopt.robot import tilt

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: Projected feet closer together than this are one point of the support, m (a micron).
_SAME_POINT_M = 1e-6


class StabilityError(HexoptError):
    """A pose would leave the centre of mass's vertical closer to an edge of the support
    polygon than the model's minimum stability margin (or outside it). The message names the
    margin, the minimum and the weakest edge (its two legs)."""


@dataclass(frozen=True)
class SupportMargin:
    """The centre of mass against the support polygon.

    Attributes
    ----------
    margin : float
        Smallest signed distance from the projected centre of mass to an edge of the support
        polygon, m (negative: outside, tipping).
    edge : tuple of str
        The legs at the two ends of the weakest edge (the same leg twice for a single foot).
    hull : tuple of str
        The legs on the support polygon, counter-clockwise seen from above (along ``up``).
    """

    margin: float
    edge: tuple[str, str]
    hull: tuple[str, ...]

    @property
    def margin_mm(self) -> float:
        """:attr:`margin` in mm."""
        return self.margin * 1e3


def plane_axes(up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal (e_1, e_2, u) with u = ``up`` / |up| and e_1 × e_2 = u (right-handed: a
    polygon counter-clockwise in (e_1, e_2) is counter-clockwise seen from above)."""
    u = tilt.unit(up)
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = tilt.unit(helper - (helper @ u) * u)
    return e1, np.cross(u, e1), u


def support_margin(feet, com, up, names=None) -> SupportMargin:
    """Signed distance from the centre of mass's vertical to the support polygon of ``feet``.

    Parameters
    ----------
    feet : array_like, shape (N, 3)
        The feet on the ground, body frame, m (N ≥ 1).
    com : array_like, shape (3,)
        Centre of mass, body frame, m.
    up : array_like, shape (3,)
        Gravity-up, body frame (any length).
    names : sequence of str, optional
        A name per foot (default ``"0"``, ``"1"``, ...), used in :attr:`SupportMargin.edge`.

    Returns
    -------
    SupportMargin
    """
    P = np.asarray(feet, dtype=float)
    c = np.asarray(com, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0 or not np.all(np.isfinite(P)):
        raise ValueError(f"feet: expected (N, 3) finite positions with N >= 1, got shape {P.shape}")
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"com: expected 3 finite numbers, got {com!r}")
    upv = np.asarray(up, dtype=float)
    if upv.shape != (3,) or not np.all(np.isfinite(upv)) or not np.any(upv):
        raise ValueError(f"up: expected a finite non-zero 3-vector, got {up!r}")
    names = tuple(str(i) for i in range(len(P))) if names is None else tuple(names)
    if len(names) != len(P):
        raise ValueError(f"names: expected {len(P)} names, got {len(names)}")
    e1, e2, _ = plane_axes(upv)
    q = np.column_stack([P @ e1, P @ e2])
    qc = np.array([c @ e1, c @ e2])
    hull = _convex_hull(q)
    if len(hull) == 1:
        i = hull[0]
        return SupportMargin(-float(np.linalg.norm(qc - q[i])), (names[i], names[i]), (names[i],))
    if len(hull) == 2:
        i, j = hull
        return SupportMargin(-_segment_distance(qc, q[i], q[j]), (names[i], names[j]),
                             (names[i], names[j]))
    edges = [(hull[k], hull[(k + 1) % len(hull)]) for k in range(len(hull))]
    inside = []
    for i, j in edges:
        ab = q[j] - q[i]
        inside.append(float(ab[0] * (qc[1] - q[i][1]) - ab[1] * (qc[0] - q[i][0])) / float(np.linalg.norm(ab)))
    k = int(np.argmin(inside))
    margin = inside[k]
    if margin < 0:  # outside: minus the distance to the polygon, at its nearest edge
        outside = [_segment_distance(qc, q[i], q[j]) for i, j in edges]
        k = int(np.argmin(outside))
        margin = -outside[k]
    i, j = edges[k]
    return SupportMargin(margin, (names[i], names[j]), tuple(names[i] for i in hull))


def stability_margin(model: "Model", knees, hips, up, stance=None, com=None) -> SupportMargin:
    """:func:`support_margin` of ``model`` standing at (knees, hips) under gravity-up ``up``.

    Parameters
    ----------
    model : Model
    knees, hips : array_like, shape (6,)
        Joint angles, rad, ``model.leg_names`` order.
    up : array_like, shape (3,)
        Gravity-up, body frame.
    stance : array_like of bool, shape (6,), optional
        Which feet stand on the ground (default all six; any non-empty subset).
    com : array_like, shape (3,), optional
        Centre of mass, body frame, m; default ``model.com``.
    """
    mask = np.ones(len(model.legs), dtype=bool) if stance is None else np.asarray(stance, dtype=bool)
    if mask.shape != (len(model.legs),) or not mask.any():
        raise ValueError(f"stance: expected {len(model.legs)} booleans with at least one True, got {stance!r}")
    tips = kin.feet(model, knees, hips)[mask]
    names = [n for n, m in zip(model.leg_names, mask) if m]
    return support_margin(tips, model.com if com is None else com, up, names)


def up_after_move(model: "Model", knees, hips, up, knees_new, hips_new, stance=None) -> np.ndarray:
    """Gravity-up in the body frame once the legs move from (knees, hips) to (knees_new,
    hips_new) with the feet kept on the ground: the body turns by the smallest rotation taking
    the old foot-plane normal onto the new one (the levelling solvers' model of a move).

    Parameters
    ----------
    model : Model
    knees, hips, knees_new, hips_new : array_like, shape (6,)
        Joint angles before and after, rad.
    up : array_like, shape (3,)
        Gravity-up before the move, body frame.
    stance : array_like of bool, shape (6,), optional
        The feet on the ground (default all six; at least three).

    Returns
    -------
    numpy.ndarray, shape (3,)
        Unit gravity-up after the move, body frame.
    """
    n_old = feet_normal(model, knees, hips, stance)
    n_new = feet_normal(model, knees_new, hips_new, stance)
    return tilt.rotation_between(n_old, n_new) @ tilt.unit(up)


def check_pose(model: "Model", knees, hips, up, knees_new, hips_new, stance=None) -> SupportMargin:
    """Refuse a pose whose stability margin would be below ``model.min_stability_margin``.

    The margin is that of the new pose under the gravity-up it will have
    (:func:`up_after_move`), with the feet in ``stance`` and the centre of mass ``model.com``.

    Parameters
    ----------
    model : Model
    knees, hips : array_like, shape (6,)
        The pose now, rad.
    up : array_like, shape (3,)
        Gravity-up now, body frame.
    knees_new, hips_new : array_like, shape (6,)
        The pose to be commanded, rad.
    stance : array_like of bool, shape (6,), optional

    Returns
    -------
    SupportMargin
        Of the new pose, when it passes.

    Raises
    ------
    StabilityError
        The new pose's margin is below the minimum: names the margin, the minimum and the
        weakest edge's two legs.
    """
    up_new = up_after_move(model, knees, hips, up, knees_new, hips_new, stance)
    m = stability_margin(model, knees_new, hips_new, up_new, stance)
    if m.margin < model.min_stability_margin:
        where = "outside the support polygon (the robot would tip)" if m.margin < 0 else "inside"
        raise StabilityError(
            f"levelling pose refused before anything moves: stability margin {m.margin_mm:.1f} mm "
            f"({where}) is below the minimum {model.min_stability_margin * 1e3:g} mm "
            f"(model {model.path}: [body] min_stability_margin_mm); weakest edge {m.edge[0]}-{m.edge[1]}; "
            f"centre of mass [body] com_mm = [{', '.join(f'{x * 1e3:g}' for x in model.com)}]")
    return m


def standing_figures(model: "Model", knees, hips, up, stance=None, sag=None):
    """What a run's summary reports about the ground and balance of a standing robot:
    ``(ground_inclination_deg, ground_yaw_deg, stability_margin_mm)``.

    From :func:`hexopt.levelling.ground.estimate_ground` and :func:`stability_margin` at
    (knees, hips), rad, under the measured gravity-up ``up`` (body frame); ``sag``: the feet's
    sag under load from a calibration (:class:`hexopt.levelling.ground.Sag`). The yaw is None on
    flat ground; all three are None when ``up`` or the pose is unusable (never raises: the
    summary is finished after faults too).
    """
    try:
        g = estimate_ground(model, knees, hips, up, stance, sag=sag)
        m = stability_margin(model, knees, hips, up, stance)
    except ValueError:
        return None, None, None
    return g.inclination_deg, g.yaw_deg, m.margin_mm


def serial_standing_figures(model: "Model", joints, up):
    """:func:`standing_figures` for 3-DOF legs at ``joints`` (6, 3) rad: the ground from the
    plane of the feet (:func:`hexopt.levelling.ground.ground_from_normal`), the margin of their
    support polygon (:func:`support_margin`); all three None where ``up`` or the pose is
    unusable (never raises)."""
    from hexopt.levelling.ground import ground_from_normal
    from hexopt.levelling.serial_path import feet_of
    from hexopt.robot.tilt import fit_plane

    try:
        feet = feet_of(model, joints)
        g = ground_from_normal(fit_plane(feet)[0], up)
        m = support_margin(feet, model.com, up, model.leg_names)
    except ValueError:
        return None, None, None
    return g.inclination_deg, g.yaw_deg, m.margin_mm


def _convex_hull(q: np.ndarray) -> list[int]:
    """Indices of the convex hull of 2-D points ``q`` (N, 2), counter-clockwise (Andrew's
    monotone chain; exactly collinear points dropped, points within :data:`_SAME_POINT_M` of
    another merged); 1 or 2 indices for a point or a segment. Feet on one line up to rounding
    may give a sliver polygon: a centre of mass off that line is then outside it, and the
    margin minus its distance to the nearest edge, i.e. to the segment, as it should be."""
    kept = []
    for i in range(len(q)):  # near-duplicates anywhere in the list, not only neighbours in order
        if all(float(np.linalg.norm(q[i] - q[j])) > _SAME_POINT_M for j in kept):
            kept.append(i)
    uniq = sorted(kept, key=lambda i: (q[i][0], q[i][1]))
    if len(uniq) <= 2:
        return uniq

    def turn(o, a, b):
        # > 0: o -> a -> b turns counter-clockwise. The exact sign, no tolerance: a tolerance
        # breaks the chain where the lexicographic order differs from the order along a line
        # (x equal to 1e-300, y not monotone); a vertex kept on an edge changes no distance.
        oa, ob = q[a] - q[o], q[b] - q[o]
        return float(oa[0] * ob[1] - oa[1] * ob[0])

    lower, upper = [], []
    for i in uniq:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], i) <= 0.0:
            lower.pop()
        lower.append(i)
    for i in reversed(uniq):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], i) <= 0.0:
            upper.pop()
        upper.append(i)
    hull = lower[:-1] + upper[:-1]
    if len(hull) == 2 and hull[0] == hull[1]:
        return hull[:1]
    return hull


def _segment_distance(p, a, b) -> float:
    ab = b - a
    length2 = float(ab @ ab)
    t = 0.0 if length2 == 0.0 else float(np.clip((p - a) @ ab / length2, 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))
