r"""MJCF of the twin of a robot with 3-DOF serial legs (``[legs] kind = "serial-3dof"``),
generated from its :class:`hexopt.Model` (never hand-written).

The world, the ground (plane, turning slab, terrain, stand), the body box with its IMU site,
the options and the sensors are :mod:`hexopt.sim.mjcf`'s, shared with the rod-linkage twin;
this module builds the legs. Per leg (names used by :class:`hexopt.sim.twin_serial.SerialTwin`),
in the frames of docs/design.md §2.6::

    body
      <L>_coxa    at the mount M (``mount_position``), turned by the mount's yaw ψ_m about
                  body z: its x axis is the leg's direction at coxa 0, z up.
                  hinge "<L>_coxa" about +z (γ: counter-clockwise seen from above)
        <L>_femur at the femur joint J = (L1, 0, 0)
                  hinge "<L>_femur" about −y (α: a positive angle lifts the femur's x axis)
          <L>_tibia at the knee K = (L2, 0, 0) of the femur
                  hinge "<L>_tibia" about +y (β: a positive angle folds the foot down)
                  the foot tip F = L3 (cos b, 0, −sin b) (b = ``tibia_bend``): site "<L>_tip"
                  and the contact sphere "<L>_tip" centred on it

so that F = M + (r cos(ψ_m + γ), r sin(ψ_m + γ), h) with r = L1 + L2 cos α + L3 cos(α − β − b)
and h = L2 sin α + L3 sin(α − β − b), the design's forward kinematics; a test checks it
against an independent chain written from the model file's numbers.

Masses [assumed] (the model's ``[body] mass_kg`` is the whole robot's, so the body box gets
what the legs do not carry and the twin weighs what the model says): every servo an MG996R of
55 g [MG996R datasheet]; the coxa servo sits in the body (its mass is the body's); the femur
servo rides on the coxa bracket, centred on the femur joint J; the tibia servo rides on the
femur, centred on the knee K (the usual layout of such a leg, not measured); the links' own
plastic and screws are capsules of :data:`COXA_LINK_KG`, :data:`FEMUR_LINK_KG` and
:data:`TIBIA_LINK_KG` (unweighed): 0.93 kg of the robot's 1.8 kg in its six legs. Inertias follow from
the geoms' shapes (MuJoCo's default: uniform density).

Contacts: the foot sphere and the links' capsules (radius :data:`LINK_RADIUS_M`) touch the
ground, so a pose that drives a knee or a femur into it stands on it as a robot would; the
tibia's capsule stops :data:`TIBIA_CAPSULE_GAP_M` short of the tip (a real tibia narrows to
its foot), so with the tibia more than ~6° from horizontal only the foot sphere touches.
Links never touch each other or the body (their collision bits are the foot's).

Actuators: "<L>_coxa", "<L>_femur", "<L>_tibia", each servo acting directly on its joint (no
linkage between shaft and joint): stiff position servos (target = the servo's shaft angle) for
the robot as drawn and for rigid as-built servos, torque motors (ctrl = N·m, from
:class:`hexopt.sim.loaded_servo.LoadedServoBank`) for the robot as built.

qpos: root (3 position + 4 quaternion), then per leg in ``model.leg_names`` order coxa,
femur, tibia (rad): the twin's (6, 3) joint layout.
"""

from __future__ import annotations

import math

import numpy as np

from hexopt.robot import serial_leg as sl
from hexopt.sim import mjcf
from hexopt.sim.config import TwinConfig

#: One MG996R servo, kg [MG996R datasheet: 55 g].
SERVO_KG = 0.055
#: Half sizes of the MG996R's case (40.7 x 19.7 x 42.9 mm [datasheet]), m: the servo geoms'
#: boxes (their inertia; they do not collide).
SERVO_HALF_SIZE_M = (0.0204, 0.0099, 0.0215)
#: The links' own mass (plastic or aluminium brackets, horns, screws), kg [assumed, unweighed].
COXA_LINK_KG = 0.010
FEMUR_LINK_KG = 0.015
TIBIA_LINK_KG = 0.020
#: Mass of the foot's contact sphere, kg (its share of the tibia).
FOOT_KG = 1e-4
#: Radius of the links' capsules, m [assumed: the Freenove legs' plates are ~20 mm wide, the
#: capsule a little inside them].
LINK_RADIUS_M = 0.005
#: The tibia's capsule ends this far short of the foot tip, m (see the module doc).
TIBIA_CAPSULE_GAP_M = 0.020
#: The joints of a serial leg, in qpos, actuator and servo order.
JOINTS = sl.SerialLeg.joint_names


def leg_mass_kg() -> float:
    """What one leg carries outside the body, kg: two servos, three links and the foot."""
    return 2 * SERVO_KG + COXA_LINK_KG + FEMUR_LINK_KG + TIBIA_LINK_KG + FOOT_KG


def body_box_mass_kg(model) -> float:
    """The body box's mass, kg: the model's whole-robot ``[body] mass_kg`` less the legs'.

    Raises
    ------
    ValueError
        The model's mass does not cover six legs' (the twin would have a body of no mass).
    """
    rest = model.body_mass - len(model.legs) * leg_mass_kg()
    if not rest > 0.1 * model.body_mass:
        raise ValueError(f"{model.path}: [body] mass_kg {model.body_mass:g} kg is the whole robot's; "
                         f"six serial legs already weigh {len(model.legs) * leg_mass_kg():.3f} kg "
                         f"in the twin (two {SERVO_KG * 1e3:g} g servos each)")
    return rest


def legs_as(model, build=None) -> tuple:
    """Each leg's :class:`~hexopt.robot.serial_leg.SerialLeg` as built (its links and mount
    from ``build``, :class:`hexopt.sim.as_built.AsBuilt`) or as drawn (``build`` None)."""
    if build is None:
        return tuple(model.legs)
    return tuple(build.serial_leg(model, i) for i in range(len(model.legs)))


def feet(legs, joints) -> np.ndarray:
    """The six foot tips (6, 3), body frame, m, of ``legs`` at ``joints`` ((6, 3) rad)."""
    q = np.asarray(joints, float).reshape(len(legs), 3)
    return np.array([sl.foot_position(leg, qi) for leg, qi in zip(legs, q)])


def initial_qpos(model, inclination: float, yaw: float, joints, config: TwinConfig,
                 build=None, stand=None) -> np.ndarray:
    """qpos at t = 0: the body placed by :func:`hexopt.sim.mjcf.body_placement` (its feet,
    from the serial kinematics of the legs as built, on a plane parallel to the slope), then
    each leg's (coxa, femur, tibia) of ``joints`` ((6, 3), rad: the true joint angles)."""
    q = np.asarray(joints, float).reshape(len(model.legs), 3)
    tips = None if stand is not None else feet(legs_as(model, build), q)
    return np.array(mjcf.body_placement(model, inclination, yaw, tips, config, build, stand)
                    + [float(a) for a in q.ravel()])


def serial_twin_mjcf(model, inclination: float, yaw: float, joints,
                     config: TwinConfig = TwinConfig(), build=None, ground_turns: bool = False,
                     terrain=None, stand=None) -> str:
    """MJCF text of the 3-DOF twin on a slope, starting (keyframe "init") at ``joints``.

    Parameters
    ----------
    model : hexopt.Model
        A ``serial-3dof`` model.
    inclination, yaw : float
        The slope and the robot's heading from uphill, rad (:func:`hexopt.sim.mjcf.twin_mjcf`).
    joints : array_like, (6, 3)
        (coxa, femur, tibia) per leg at t = 0, rad, ``model.leg_names`` order.
    config : TwinConfig
    build : hexopt.sim.as_built.AsBuilt, optional
        The robot as built (links, mounts, centre of mass, IMU mounting, torque servos); None:
        the model as drawn.
    ground_turns, terrain, stand
        As :func:`hexopt.sim.mjcf.twin_mjcf`.
    """
    loaded = build is not None and not build.spec.rigid_servos
    qpos0 = initial_qpos(model, inclination, yaw, joints, config, build, stand)
    legs = "".join(_leg_bodies(leg, config) for leg in legs_as(model, build))
    actuators = "\n".join(_actuator(f"{leg.name}_{j}", config, loaded)
                          for leg in model.legs for j in JOINTS)
    ctrl0 = [0.0 if loaded else float(a) for a in qpos0[7:]]
    return mjcf._document(model, config, mjcf.world_from_ground(inclination, yaw), qpos0, legs,
                          "", actuators, ctrl0, build, ground_turns, terrain, stand,
                          body_mass=body_box_mass_kg(model))


def _servo_geom(name: str, pos) -> str:
    return (f'<geom name="{name}" type="box" pos="{mjcf._f(pos)}" size="{mjcf._f(SERVO_HALF_SIZE_M)}" '
            f'mass="{SERVO_KG:.12g}" class="visual"/>')


def _link_geom(name: str, end, mass: float) -> str:
    return (f'<geom name="{name}" type="capsule" fromto="0 0 0 {mjcf._f(end)}" '
            f'size="{LINK_RADIUS_M:.12g}" mass="{mass:.12g}" class="foot" rgba="0.6 0.6 0.7 1"/>')


def _leg_bodies(leg, c: TwinConfig) -> str:
    """One leg's chain: coxa (yaw about z at the mount), femur (about −y), tibia (about +y),
    the tip; ``leg`` a :class:`~hexopt.robot.serial_leg.SerialLeg` (as built or drawn)."""
    n, links = leg.name, leg.links
    tip = (links.tibia * math.cos(links.tibia_bend), 0.0, -links.tibia * math.sin(links.tibia_bend))
    short = max(links.tibia - TIBIA_CAPSULE_GAP_M, 0.0) / links.tibia
    quat = mjcf.quat_from_matrix(mjcf._rz(leg.mount_yaw))
    return f"""
    <body name="{n}_coxa" pos="{mjcf._f(leg.mount_position)}" quat="{mjcf._f(quat)}">
      <joint name="{n}_coxa" type="hinge" axis="0 0 1" class="leg"/>
      {_link_geom(f"{n}_coxa_geom", (links.coxa, 0.0, 0.0), COXA_LINK_KG)}
      {_servo_geom(f"{n}_femur_servo", (links.coxa, 0.0, 0.0))}
      <body name="{n}_femur" pos="{links.coxa:.12g} 0 0">
        <joint name="{n}_femur" type="hinge" axis="0 -1 0" class="leg"/>
        {_link_geom(f"{n}_femur_geom", (links.femur, 0.0, 0.0), FEMUR_LINK_KG)}
        {_servo_geom(f"{n}_tibia_servo", (links.femur, 0.0, 0.0))}
        <body name="{n}_tibia" pos="{links.femur:.12g} 0 0">
          <joint name="{n}_tibia" type="hinge" axis="0 1 0" class="leg"/>
          {_link_geom(f"{n}_tibia_geom", tuple(short * x for x in tip), TIBIA_LINK_KG)}
          <geom name="{n}_tip" type="sphere" pos="{mjcf._f(tip)}" size="{c.foot_radius_m:.12g}" mass="{FOOT_KG:.12g}" class="foot"/>
          <site name="{n}_tip" pos="{mjcf._f(tip)}" size="0.001"/>
        </body>
      </body>
    </body>"""


def _actuator(name: str, c: TwinConfig, loaded: bool) -> str:
    """A stiff position servo on joint ``name`` (target: the shaft angle), or with ``loaded``
    a torque motor (ctrl N·m on the joint, the servo model limits it)."""
    if loaded:
        return f'    <motor name="{name}" joint="{name}" gear="1"/>'
    return f'    <position name="{name}" joint="{name}" kp="{c.actuator_kp:.12g}"/>'


def link_geom_names(model) -> tuple:
    """The names of every leg link's capsule (what :meth:`SerialTwin.links_touching_ground`
    watches)."""
    return tuple(f"{leg.name}_{j}_geom" for leg in model.legs for j in JOINTS)
