r"""A 3-DOF serial leg (``[legs] kind = "serial-3dof"``): coxa yaw, femur and tibia pitch.

Frames, angles and signs (docs/design.md §2.6)::

    seen from above (body frame, z up)          the leg's vertical plane, seen from behind
                                                the leg (e_r outward, z up)
          e_r (the leg's outward direction)
          ^  at yaw ψ_m + γ from body +x           z ^            K  knee (tibia joint)
          |                                          |    femur  / \
          |  γ > 0: counter-clockwise                |  L2  α  /   \  tibia L3
          | /                                        O-------J     \   (β: flexion from the
          |/ ψ_m: the mount's yaw                    |  L1   femur  \    femur's line)
    ------M----------> body +x                       |       joint   F  foot
          coxa axis (vertical, through M)            M = O: coxa axis, the mount

    yaw   = ψ_m + γ                                  (coxa γ: CCW seen from above, every leg)
    a_f   = α                                        (femur elevation above the horizontal)
    a_t   = α − β − b                                (tibia elevation; b = tibia_bend)
    r     = L1 + L2 cos a_f + L3 cos a_t             (horizontal reach from the coxa axis)
    h     = L2 sin a_f + L3 sin a_t                  (height of the foot above the mount)
    foot  = M + (r cos yaw, r sin yaw, h)            (body frame, m)

- **coxa γ**: yaw about the body z axis through the mount, positive counter-clockwise seen
  from above for every leg (as the 2-DOF hip φ); γ = 0 points the leg along the mount's yaw
  ``mount_yaw`` (ψ_m, from body +x, CCW).
- **femur α**: elevation of the femur (coxa end J to knee K) above the horizontal, positive
  up; α = 0 holds it level.
- **tibia β**: flexion of the tibia from the femur's line, positive folding the foot down;
  β = 0 is the leg straight. ``tibia_bend`` b is a fixed bend of the tibia link itself (the
  foot sits b further down than the tibia servo's horn line), 0 for a straight tibia.
- **Branch**: β + b in (0, π) is *knee up* (the knee above the line J–F, the usual hexapod
  stance), in (−π, 0) *knee down*. The loader requires a leg's tibia limits to lie on one
  side, which fixes the leg's branch (:attr:`SerialLeg.knee_branch`, +1 up, −1 down).
- **Mirrored legs**: a right leg whose mount is a left leg's mirrored (y → −y, ψ_m → −ψ_m)
  is, at (−γ, α, β), the mirror image of the left one at (γ, α, β).

Units: metres and radians. The ``*_expr`` functions are pure and evaluate through one code
path on floats and on CasADi symbols (:mod:`hexopt.robot.symbolic`); :func:`leg_angles` is
the checked closed-form inverse for floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hexopt.errors import UnreachableError
from hexopt.robot import symbolic as ca
from hexopt.robot.servo import NamedJoints, ServoCalibration

#: ``[linkage] tibia_bend_deg`` when neither the linkage nor the leg gives it: a straight tibia.
DEFAULT_TIBIA_BEND_RAD = 0.0
#: Branch signs of :attr:`SerialLeg.knee_branch` and :func:`leg_angles_expr`.
KNEE_UP, KNEE_DOWN = 1, -1


@dataclass(frozen=True)
class SerialLinks:
    """The three links of one leg, m, and the tibia's fixed bend, rad.

    Attributes
    ----------
    coxa : float
        Coxa axis to femur joint, horizontal, m (L1).
    femur : float
        Femur joint to tibia joint (the knee), m (L2).
    tibia : float
        Tibia joint to the foot tip, m (L3).
    tibia_bend : float
        Fixed bend of the tibia link, rad (b; 0: straight).
    """

    coxa: float
    femur: float
    tibia: float
    tibia_bend: float = DEFAULT_TIBIA_BEND_RAD

    def __post_init__(self):
        for k in ("coxa", "femur", "tibia"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be a positive length in m, got {v!r}")
        if not abs(self.tibia_bend) < math.pi / 2:
            raise ValueError(f"tibia_bend must lie within ±90°, got {math.degrees(self.tibia_bend)}°")


@dataclass(frozen=True)
class SharedSerialLinks:
    """The model file's ``[linkage]`` of a 3-DOF robot: the values every leg shares unless its
    own table overrides them; None where the file leaves a key to the legs."""

    coxa: float | None = None
    femur: float | None = None
    tibia: float | None = None
    tibia_bend: float | None = None


@dataclass(frozen=True)
class SerialLeg(NamedJoints):
    """One 3-DOF leg: its coxa mount, links, joint limits, servos and nominal stance.

    Angles in rad, positions in m, body frame (REP-103). Joints are named by
    :attr:`joint_names`; the fields follow ``<joint>_servo``, ``<joint>_limits``,
    ``stance_<joint>`` as :class:`hexopt.robot.model.Leg`'s do.
    """

    name: str
    side: int  # +1 left, -1 right
    mount_position: tuple[float, float, float]
    mount_yaw: float
    links: SerialLinks
    coxa_limits: tuple[float, float]
    femur_limits: tuple[float, float]
    tibia_limits: tuple[float, float]
    coxa_servo: ServoCalibration
    femur_servo: ServoCalibration
    tibia_servo: ServoCalibration
    stance_coxa: float
    stance_femur: float
    stance_tibia: float

    #: The leg's joints, in the order the servo map, :attr:`servos` and every ``q`` list them.
    joint_names: ClassVar[tuple[str, ...]] = ("coxa", "femur", "tibia")

    @property
    def stance(self) -> tuple[float, float, float]:
        """(coxa, femur, tibia) of the nominal stance, rad."""
        return tuple(self.stance_angle(j) for j in self.joint_names)

    @property
    def knee_branch(self) -> int:
        """:data:`KNEE_UP` when the tibia limits (plus the bend) flex the knee up, else
        :data:`KNEE_DOWN` (the loader keeps them on one side of the straight leg)."""
        return KNEE_UP if self.tibia_limits[0] + self.links.tibia_bend > 0 else KNEE_DOWN


# -- kinematics, one code path for floats and CasADi symbols ----------------------------


def _planar(links: SerialLinks, femur, tibia):
    """(r, h, a_t): horizontal reach from the coxa axis and height above the mount, m, and the
    tibia's elevation, rad, for femur α and tibia β (rad)."""
    a_t = femur - tibia - links.tibia_bend
    r = links.coxa + links.femur * ca.cos(femur) + links.tibia * ca.cos(a_t)
    h = links.femur * ca.sin(femur) + links.tibia * ca.sin(a_t)
    return r, h, a_t


def foot_position_expr(links: SerialLinks, mount, mount_yaw: float, coxa, femur, tibia):
    """The foot tip in the body frame, (3,) m; floats or CasADi symbols.

    Parameters
    ----------
    links : SerialLinks
        The leg's links.
    mount : sequence of 3 float
        The coxa mount M (on the coxa axis, at the femur joint's height), body frame, m.
    mount_yaw : float
        ψ_m, the leg's direction at γ = 0 from body +x, CCW, rad.
    coxa, femur, tibia : float or casadi.SX or casadi.MX
        γ, α, β, rad (module docstring).
    """
    r, h, _ = _planar(links, femur, tibia)
    yaw = mount_yaw + coxa
    return ca.vec3(mount[0] + r * ca.cos(yaw), mount[1] + r * ca.sin(yaw), mount[2] + h)


def jacobian_expr(links: SerialLinks, mount_yaw: float, coxa, femur, tibia):
    """∂foot/∂(γ, α, β), (3, 3) in m/rad, columns in joint order, body frame; floats give a
    NumPy array, symbols a CasADi matrix. Differentiated by hand from
    :func:`foot_position_expr` (∂r/∂α = −h, ∂h/∂α = r − L1, ∂r/∂β = L3 sin a_t,
    ∂h/∂β = −L3 cos a_t)."""
    r, h, a_t = _planar(links, femur, tibia)
    yaw = mount_yaw + coxa
    c, s = ca.cos(yaw), ca.sin(yaw)
    dr_t, dh_t = links.tibia * ca.sin(a_t), -links.tibia * ca.cos(a_t)
    columns = (ca.vec3(-r * s, r * c, 0.0), ca.vec3(-h * c, -h * s, r - links.coxa),
               ca.vec3(dr_t * c, dr_t * s, dh_t))
    return columns_matrix(columns)


def columns_matrix(columns):
    """A matrix of the given (3,) columns: NumPy for arrays, CasADi (``horzcat``) for symbols."""
    if all(isinstance(col, np.ndarray) for col in columns):
        return np.column_stack(columns)
    import casadi  # noqa: PLC0415 - only for symbolic arguments, as hexopt.robot.symbolic

    return casadi.horzcat(*[casadi.DM(col) if isinstance(col, np.ndarray) else col for col in columns])


def leg_angles_expr(links: SerialLinks, mount, mount_yaw: float, foot, branch: int = KNEE_UP):
    """(γ, α, β), rad, that put the foot at ``foot`` (body frame, m): the closed-form inverse
    of :func:`foot_position_expr`, unchecked; floats or CasADi symbols.

    The coxa is the solution within ±90° of the mount's direction (the loader keeps coxa limits
    there): γ = atan(across / along) of the foot in the mount's frame, so a foot folded in
    behind the coxa axis (a negative reach) keeps its coxa; undefined for along = 0.
    ``branch`` is :data:`KNEE_UP` (+1: β + b in (0, π)) or :data:`KNEE_DOWN` (−1). With
    (r', h) the foot relative to the femur joint in the leg's plane and D² = r'² + h²:
    β + b = branch · acos((D² − L2² − L3²) / (2 L2 L3)) (the law of cosines at the knee),
    α = atan2(h, r') + atan2(L3 sin(β + b), L2 + L3 cos(β + b)).
    """
    along, across, h = _in_mount_frame(mount, mount_yaw, foot)
    coxa = ca.atan2(across / along, 1.0)
    r = along * ca.cos(coxa) + across * ca.sin(coxa) - links.coxa
    l2, l3 = links.femur, links.tibia
    # The law of cosines' argument, clamped onto [−1, 1]: a foot beyond reach gets the nearest
    # angles instead of NaN (leg_angles refuses such a foot first; the generated closed form
    # tells it by the foot its angles miss).
    knee = ca.fmin(ca.fmax((r * r + h * h - l2 * l2 - l3 * l3) / (2 * l2 * l3), -1.0), 1.0)
    bent = branch * ca.acos(knee)
    femur = ca.atan2(h, r) + ca.atan2(l3 * ca.sin(bent), l2 + l3 * ca.cos(bent))
    femur = ca.atan2(ca.sin(femur), ca.cos(femur))  # the sum of two atan2 can pass ±π: wrap it
    return coxa, femur, bent - links.tibia_bend


def _in_mount_frame(mount, mount_yaw: float, foot):
    """The foot relative to the mount: along ψ_m, 90° CCW of it, and up (m)."""
    dx, dy, h = foot[0] - mount[0], foot[1] - mount[1], foot[2] - mount[2]
    cm, sm = math.cos(mount_yaw), math.sin(mount_yaw)
    return dx * cm + dy * sm, -dx * sm + dy * cm, h


def foot_position(leg: SerialLeg, q) -> np.ndarray:
    """The foot of ``leg`` in the body frame for ``q = (coxa, femur, tibia)``, rad; (3,) m
    for floats, a CasADi column for symbols."""
    return foot_position_expr(leg.links, leg.mount_position, leg.mount_yaw, *q)


def stance_joints(model) -> np.ndarray:
    """A 3-DOF model's ``[stance]``: (coxa, femur, tibia) per leg, (6, 3) rad, ``model.legs``
    order."""
    return np.array([leg.stance for leg in model.legs], float)


def jacobian(leg: SerialLeg, q):
    """:func:`jacobian_expr` of ``leg`` at ``q``, (3, 3) m/rad."""
    return jacobian_expr(leg.links, leg.mount_yaw, *q)


def reach_interval(links: SerialLinks) -> tuple[float, float]:
    """Distances from the femur joint to the foot the femur and tibia can span, m
    (|L2 − L3|, L2 + L3): the straight and the fully folded leg."""
    return abs(links.femur - links.tibia), links.femur + links.tibia


def leg_angles(leg: SerialLeg, foot, branch: int | None = None) -> tuple[float, float, float]:
    """(coxa, femur, tibia), rad, that put ``leg``'s foot at ``foot`` (body frame, m).

    Parameters
    ----------
    leg : SerialLeg
    foot : array_like, (3,)
        Foot tip, body frame, m.
    branch : int, optional
        :data:`KNEE_UP` or :data:`KNEE_DOWN`; default the leg's own (:attr:`SerialLeg.knee_branch`).

    Raises
    ------
    ValueError
        ``foot`` not a finite (3,) vector, or ``branch`` not ±1.
    UnreachableError
        The foot is out of the femur and tibia's reach, not in front of the coxa axis, or the angles leave
        the leg's joint limits (the message names the leg and the joint).
    """
    foot = np.asarray(foot, dtype=float)
    if foot.shape != (3,) or not np.all(np.isfinite(foot)):
        raise ValueError(f"{leg.name}: foot must be a finite (3,) vector in metres, got {foot!r}")
    branch = leg.knee_branch if branch is None else branch
    if branch not in (KNEE_UP, KNEE_DOWN):
        raise ValueError(f"{leg.name}: branch must be {KNEE_UP} (knee up) or {KNEE_DOWN} (knee down), got {branch!r}")
    along, across, h = _in_mount_frame(leg.mount_position, leg.mount_yaw, foot)
    if abs(along) <= 1e-9:
        raise UnreachableError(f"{leg.name}: the foot is square to the mount's direction through the coxa "
                               f"axis, where the coxa would be 90 deg (its limits are within 90)")
    # Signed along the leg: negative for a foot folded in behind the coxa axis.
    reach = math.copysign(math.hypot(along, across), along)
    span = math.hypot(reach - leg.links.coxa, h)
    lo, hi = reach_interval(leg.links)
    if not lo - 1e-12 <= span <= hi + 1e-12:
        raise UnreachableError(f"{leg.name}: the foot is {span * 1e3:.2f} mm from the femur joint, outside "
                               f"the femur and tibia's reach [{lo * 1e3:.2f}, {hi * 1e3:.2f}] mm")
    # Clamp onto the reach so a foot on its boundary (to rounding) has a real acos.
    foot_in = foot if lo <= span <= hi else _onto_reach(leg, foot, reach, min(max(span, lo), hi))
    q = tuple(float(x) for x in leg_angles_expr(leg.links, leg.mount_position, leg.mount_yaw, foot_in, branch))
    for joint, angle in zip(leg.joint_names, q):
        jlo, jhi = leg.limits(joint)
        if not jlo - 1e-9 <= angle <= jhi + 1e-9:
            raise UnreachableError(f"{leg.name}: {joint} angle {math.degrees(angle):.2f} deg for that foot is "
                                   f"outside the {joint} limits [{math.degrees(jlo):.2f}, {math.degrees(jhi):.2f}] deg")
    return q


def _onto_reach(leg: SerialLeg, foot: np.ndarray, reach: float, span: float) -> np.ndarray:
    """``foot`` moved along the line from the femur joint to the nearest point at ``span``;
    ``reach`` is the foot's signed horizontal distance from the coxa axis along the leg."""
    m = np.asarray(leg.mount_position)
    e = (foot[:2] - m[:2]) / reach  # the leg's horizontal direction
    joint = np.array([*(m[:2] + leg.links.coxa * e), m[2]])
    rel = foot - joint
    return joint + rel * (span / np.linalg.norm(rel))
