r"""MJCF of the twin, generated from a :class:`hexopt.Model` (never hand-written).

World: z up (against gravity), a ground plane through the origin tilted by the slope. For a
moving ground (``ground_turns``, :mod:`hexopt.sim.ground_motion`) the plane is carried by the
body "ground_turn" on a hinge "ground_turn" through the origin about the horizontal in-plane axis
that steepens the slope (a positive angle steepens it); :class:`hexopt.sim.Twin` prescribes its
angle and rate every physics step (a kinematic joint: MuJoCo's contacts see the plane's velocity,
which a mocap body would hide — with one, each step's jump of the plane shook the feet). Its
degree of freedom comes after the robot's in qpos.
Ground frame G: z along the plane's normal, x uphill along the plane. The robot stands with
its heading at ``yaw`` from uphill (counter-clockwise seen from above), as in
:func:`hexopt.robot.tilt.up_on_slope`::

    world_from_ground = Rz(-yaw) · Ry(-inclination)
    world_from_body   = world_from_ground · Rz(yaw) · rotation_between(feet_normal, z)

so the robot's heading projects onto world +x and the true gravity-up in the body frame is
``up_on_slope(inclination, yaw, feet_normal)``.

Bodies (names used by :class:`hexopt.sim.Twin`)::

    body              free joint "root"; box of model.body_size, mass model.body_mass; site "imu"
      <L>_hip         at the leg's hip position; hinge "<L>_hip" about body z (angle φ)
        <L>_arm       at E; hinge "<L>_arm" about the normal of the leg's (v, w) plane, angle β
          <L>_foot    at G; hinge "<L>_foot" held at −β by a joint equality: the foot link
                      keeps its orientation (the parallelogram DFGE); sphere geom "<L>_tip"
                      centred on the tip H

A leg whose four-bar as built has FD ≠ EG (the validation family: :func:`closes_loop`) is a
closed loop instead (:func:`_loop_leg_bodies`, :mod:`hexopt.robot.fourbar`)::

      <L>_hip
        <L>_arm       the rocker, at D; hinge "<L>_arm" (angle β of D->F); site "<L>_F"
        <L>_bar       at E; hinge "<L>_bar" (angle β_G of E->G)
          <L>_foot    at G; hinge "<L>_foot" (ζ − β_G: the foot bar's turn ζ from D-E's
                      direction); "<L>_tip" as above; site "<L>_foot_F" at its F
      connect equality "<L>_fourbar": site "<L>_F" on "<L>_foot_F"

so the actuated hinge "<L>_arm" is always the rocker's angle β (eqs. 3–5), which
:class:`hexopt.sim.as_built.ArmToKnee` and :meth:`hexopt.sim.Twin.joint_angles` read.

The hip body's axes are (v, w-plane normal, w) = (x', y', z') with x' = the leg's v axis at
φ = 0 (body −y for a left leg, +y for a right leg: the mirror image), z' = up. Inside it the
linkage's planar coordinates (v, w) relative to the hip frame origin (hip_offset) are (x', z'),
identically for both sides. The arm hinge turns about −y' so that a positive angle turns v
toward w: the hinge angle *is* β of eq. 7, and the tip H = E + |EG| (cos β, sin β) +
|GH| (−sin 5°, −cos 5°) moves on the circle of :func:`hexopt.robot.kinematics.tip_circle`.

Actuators: position servos "<L>_hip" (target φ) and "<L>_arm" (target β(θ) through the
four-bar, :func:`hexopt.robot.linkage.arm_angle`). Sensors: "imu_accel" (specific force, site
frame = IMU axes) and "imu_gyro" at site "imu", whose frame is ``model.imu_rotation``.

The robot as built (``build``, :class:`hexopt.sim.as_built.AsBuilt`): each leg's own linkage
and hip position, the body's centre of mass off its centre (an explicit ``<inertial>``), the
IMU site turned by the mounting misalignment, and — unless its servos are rigid — torque
motors (ctrl = N·m on the hinge, from :class:`hexopt.sim.loaded_servo.LoadedServoBank`) in
place of the position servos, with the legs' joint damping the spec's pin damping. With
``build=None`` (or the robot as drawn) the text is exactly the one above.
"""

from __future__ import annotations

import math

import numpy as np

from hexopt.imu.registers import STANDARD_GRAVITY
from hexopt.robot import fourbar
from hexopt.robot import linkage as lk
from hexopt.robot import tilt
from hexopt.robot.kinematics import feet
from hexopt.sim.config import TwinConfig


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def world_from_ground(inclination: float, yaw: float) -> np.ndarray:
    """Rotation (3, 3) of the ground frame (z normal, x uphill) in the world (z up)."""
    return _rz(-yaw) @ _ry(-inclination)


def ground_normal(inclination: float, yaw: float) -> np.ndarray:
    """Unit normal of the slope, world frame."""
    return world_from_ground(inclination, yaw)[:, 2]


def world_from_body(inclination: float, yaw: float, feet_normal=tilt.Z) -> np.ndarray:
    """Rotation (3, 3) of a body standing on the slope with its feet plane on the ground."""
    return (world_from_ground(inclination, yaw) @ _rz(yaw)
            @ tilt.rotation_between(feet_normal, tilt.Z))


def arm_joint_angle(model, knee: float) -> float:
    """The arm hinge angle β (rad, near π) for knee angle θ (rad)."""
    return lk.wrap_near(float(lk.arm_angle(model.linkage, knee)), math.pi)


def quat_from_matrix(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w ≥ 0, of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def _f(x) -> str:
    return " ".join(f"{float(v):.12g}" for v in np.atleast_1d(x))


def body_placement(model, inclination: float, yaw: float, tips, config: TwinConfig,
                   build=None, stand=None) -> list:
    """The free body's qpos at t = 0, [x, y, z, qw, qx, qy, qz] (world, m): the feet ``tips``
    ((6, 3), body frame, m) on a plane parallel to the slope, the lowest ``drop_height_m``
    above it; with a ``stand`` (``tips`` unused) the plate's underside that far above the
    stand's top, parallel to it. Any leg kind: the caller's kinematics give the tips."""
    n = ground_normal(inclination, yaw)
    if stand is not None:
        plate = np.eye(3) if build is None else build.plate_tilt
        R = world_from_ground(inclination, yaw) @ _rz(yaw) @ plate.T
        pos = n * (stand.height_m + model.body_size[2] / 2 + config.drop_height_m)
    else:
        n_feet, _ = tilt.fit_plane(tips)
        R = world_from_body(inclination, yaw, n_feet)
        lowest = min(float(n @ (R @ p)) for p in tips)
        pos = n * (config.foot_radius_m + config.drop_height_m - lowest)
    return [*pos, *quat_from_matrix(R)]


def initial_qpos(model, inclination: float, yaw: float, knees, hips, config: TwinConfig,
                 build=None, stand=None) -> np.ndarray:
    """qpos at t = 0: the body above the slope, feet ``drop_height_m`` above it (with a
    ``stand``, :class:`hexopt.sim.stand.Stand`: the plate's underside that far above the
    stand's top, parallel to it).

    Layout: root (3 position + 4 quaternion), then per leg in ``model.leg_names`` order
    hip φ, arm β, foot −β; a leg whose four-bar is closed as built (:func:`closes_loop`) has
    hip φ, rocker β, bar β_G, foot ζ − β_G instead (:func:`hexopt.robot.fourbar.pose`: the
    loop closed at t = 0). ``knees``, ``hips``: the true joint angles (rad); ``build``: the
    robot as built (its geometry places the feet), None: the model.
    """
    knees = np.asarray(knees, dtype=float)
    hips = np.asarray(hips, dtype=float)
    tips = None
    if stand is None:
        tips = feet(model, knees, hips) if build is None else build.feet(model, knees, hips)
    q = body_placement(model, inclination, yaw, tips, config, build, stand)
    for i, (k, h) in enumerate(zip(knees, hips)):
        beta = arm_joint_angle(model, float(k)) if build is None else build.arm_angle(i, float(k))
        if build is not None and closes_loop(build.linkages[i]):
            p = build.fourbar_pose(i, float(k))
            q += [float(h), beta, p.bar, p.foot_turn - p.bar]
        else:
            q += [float(h), beta, -beta]
    return np.array(q)


def closes_loop(link) -> bool:
    """True when the twin builds this leg's four-bar D-F-G-E as a closed loop (FD ≠ EG as
    built); False: the parallelogram's joint equality (the model file, the standard family)."""
    return not fourbar.is_parallelogram(link)


def _servo_qpos(model, build, qpos0) -> list:
    """The initial (hip φ, arm β) of each leg, ``model.leg_names`` order, from ``qpos0``
    (:func:`initial_qpos`'s layout: 3 or 4 hinges a leg)."""
    out, a = [], 7
    for i in range(len(model.legs)):
        out += [qpos0[a], qpos0[a + 1]]
        a += 4 if build is not None and closes_loop(build.linkages[i]) else 3
    return out


def twin_mjcf(model, inclination: float, yaw: float, stance_knees, stance_hips,
              config: TwinConfig = TwinConfig(), build=None, ground_turns: bool = False,
              terrain=None, stand=None) -> str:
    """MJCF text of the twin on a slope, starting (keyframe "init") at the given pose.

    Parameters
    ----------
    model : hexopt.Model
    inclination : float
        Slope, rad.
    yaw : float
        Heading of the robot from the uphill direction, rad, counter-clockwise from above.
    stance_knees, stance_hips : array_like, shape (6,)
        Joint angles at t = 0, rad, ``model.leg_names`` order.
    config : TwinConfig
    build : hexopt.sim.as_built.AsBuilt, optional
        The robot as built (geometry, centre of mass, IMU mounting, torque servos); None:
        the model as drawn.
    ground_turns : bool, optional
        The ground on the hinge "ground_turn" (a moving ground); False: a static plane.
    terrain : hexopt.sim.terrain.Ramp, optional
        A ground that is not one plane, as the height field "terrain" (its data goes into
        ``hfield_data`` after compiling: :meth:`hexopt.sim.Twin.__init__`); the robot is then
        placed by ``inclination`` and ``yaw`` as on a plane (0: flat, the ramp's start).
    stand : hexopt.sim.stand.Stand, optional
        A box on the ground under the body, which rests on it with its legs in the air
        (``hexopt calibrate``'s stand step); None: the robot stands on its feet.
    """
    loaded = build is not None and not build.spec.rigid_servos
    qpos0 = initial_qpos(model, inclination, yaw, stance_knees, stance_hips, config, build,  # 1. start pose
                         stand)
    geometry = [_leg_geometry(model, i, build) for i in range(len(model.legs))]
    legs = "".join(_leg_bodies(model, leg, config, *g)                                       # 2. leg trees
                   for leg, g in zip(model.legs, geometry))
    equality = "\n".join(_fourbar_equality(leg.name, config, link)                           # 3. closed loops
                         for leg, (link, _) in zip(model.legs, geometry))
    actuators = "\n".join(_servo_actuators(leg.name, config, loaded) for leg in model.legs)  # 4. servos
    ctrl0 = [0.0 if loaded else a for a in _servo_qpos(model, build, qpos0)]               # 5. hold the pose
    return _document(model, config, world_from_ground(inclination, yaw), qpos0, legs,        # 6. the file
                     equality, actuators, ctrl0, build, ground_turns, terrain, stand)


def _leg_geometry(model, i: int, build):
    """(linkage, hip position) of leg ``i``: as built, or the model's."""
    if build is None:
        return model.linkage, model.legs[i].hip_position
    return build.linkages[i], build.hip_positions[i]


def _leg_bodies(model, leg, c: TwinConfig, link, hip_position) -> str:
    """One leg's kinematic tree: hip (yaw hinge), parallelogram arm (β), foot link (−β), tip;
    ``link`` its linkage and ``hip_position`` (m, body frame) its hip frame origin. A four-bar
    closed as built: :func:`_loop_leg_bodies`."""
    if closes_loop(link):
        return _loop_leg_bodies(leg, c, link, hip_position)
    av, aw = link.hip_offset
    ev, ew = link.E
    gh = (-link.GH * math.sin(link.foot_angle), 0.0, -link.GH * math.cos(link.foot_angle))
    n, s = leg.name, leg.side
    hip_quat = quat_from_matrix(_rz(-s * math.pi / 2))
    return f"""
    <body name="{n}_hip" pos="{_f(hip_position)}" quat="{_f(hip_quat)}">
      <joint name="{n}_hip" type="hinge" axis="0 0 1" class="leg"/>
      <geom name="{n}_hip_geom" type="box" size="0.01 0.01 0.01" mass="{c.hip_mass_kg:.12g}" class="visual"/>
      <body name="{n}_arm" pos="{_f((ev - av, 0.0, ew - aw))}">
        <joint name="{n}_arm" type="hinge" axis="0 -1 0" class="leg"/>
        <geom name="{n}_arm_geom" type="capsule" fromto="0 0 0 {link.EG:.12g} 0 0" size="0.003" mass="{c.arm_mass_kg:.12g}" class="visual"/>
        <body name="{n}_foot" pos="{link.EG:.12g} 0 0">
          <joint name="{n}_foot" type="hinge" axis="0 -1 0" class="leg"/>
          <geom name="{n}_foot_geom" type="capsule" fromto="0 0 0 {_f(gh)}" size="0.003" mass="{c.foot_mass_kg:.12g}" class="visual"/>
          <geom name="{n}_tip" type="sphere" pos="{_f(gh)}" size="{c.foot_radius_m:.12g}" mass="1e-4" class="foot"/>
          <site name="{n}_tip" pos="{_f(gh)}" size="0.001"/>
        </body>
      </body>
    </body>"""


def _loop_leg_bodies(leg, c: TwinConfig, link, hip_position) -> str:
    """One leg whose four-bar D-F-G-E is a closed loop (FD ≠ EG): under the hip, the rocker
    "<L>_arm" hinged at D (the actuated hinge, angle β of D->F; site "<L>_F" at F) and the bar
    "<L>_bar" hinged at E (angle β_G of E->G), carrying the foot bar "<L>_foot" hinged at G
    (angle ζ − β_G, so that at ζ = 0 the bar's F-G is parallel to D-E; site "<L>_foot_F" at
    its F, |FG| = |DE|) and the tip. The equality "<L>_fourbar" pins the two F sites together.
    The arm's mass is split between the rocker and the bar (the twin's total is unchanged)."""
    av, aw = link.hip_offset
    (dv, dw), (ev, ew) = link.D, link.E
    gh = (-link.GH * math.sin(link.foot_angle), 0.0, -link.GH * math.cos(link.foot_angle))
    gf = (dv - ev, 0.0, dw - ew)
    n, s = leg.name, leg.side
    hip_quat = quat_from_matrix(_rz(-s * math.pi / 2))
    half = c.arm_mass_kg / 2
    return f"""
    <body name="{n}_hip" pos="{_f(hip_position)}" quat="{_f(hip_quat)}">
      <joint name="{n}_hip" type="hinge" axis="0 0 1" class="leg"/>
      <geom name="{n}_hip_geom" type="box" size="0.01 0.01 0.01" mass="{c.hip_mass_kg:.12g}" class="visual"/>
      <body name="{n}_arm" pos="{_f((dv - av, 0.0, dw - aw))}">
        <joint name="{n}_arm" type="hinge" axis="0 -1 0" class="leg"/>
        <geom name="{n}_arm_geom" type="capsule" fromto="0 0 0 {link.FD:.12g} 0 0" size="0.003" mass="{half:.12g}" class="visual"/>
        <site name="{n}_F" pos="{link.FD:.12g} 0 0" size="0.001"/>
      </body>
      <body name="{n}_bar" pos="{_f((ev - av, 0.0, ew - aw))}">
        <joint name="{n}_bar" type="hinge" axis="0 -1 0" class="leg"/>
        <geom name="{n}_bar_geom" type="capsule" fromto="0 0 0 {link.EG:.12g} 0 0" size="0.003" mass="{half:.12g}" class="visual"/>
        <body name="{n}_foot" pos="{link.EG:.12g} 0 0">
          <joint name="{n}_foot" type="hinge" axis="0 -1 0" class="leg"/>
          <geom name="{n}_foot_geom" type="capsule" fromto="0 0 0 {_f(gh)}" size="0.003" mass="{c.foot_mass_kg:.12g}" class="visual"/>
          <geom name="{n}_tip" type="sphere" pos="{_f(gh)}" size="{c.foot_radius_m:.12g}" mass="1e-4" class="foot"/>
          <site name="{n}_tip" pos="{_f(gh)}" size="0.001"/>
          <site name="{n}_foot_F" pos="{_f(gf)}" size="0.001"/>
        </body>
      </body>
    </body>"""


def _fourbar_equality(n: str, c: TwinConfig, link) -> str:
    """Leg ``n``'s four-bar constraint: the parallelogram's joint equality, or, for a loop
    closed as built, the ``connect`` of the rocker's F to the foot bar's F."""
    if not closes_loop(link):
        return _parallelogram(n, c)
    return (f'    <connect name="{n}_fourbar" site1="{n}_F" site2="{n}_foot_F" '
            f'solref="{_f(c.equality_solref)}" solimp="{_f(c.equality_solimp)}"/>')


def _parallelogram(n: str, c: TwinConfig) -> str:
    """The second parallelogram keeps the foot link's orientation: foot = −arm."""
    return (f'    <joint name="{n}_parallelogram" joint1="{n}_foot" joint2="{n}_arm" '
            f'polycoef="0 -1 0 0 0" solref="{_f(c.equality_solref)}" solimp="{_f(c.equality_solimp)}"/>')


def _servo_actuators(n: str, c: TwinConfig, loaded: bool = False) -> str:
    """Position actuators on the hip and arm joints (the servos' shafts through the linkage);
    ``loaded``: torque motors instead (ctrl in N·m on the hinge, unlimited: the servo model
    limits it)."""
    if loaded:
        return (f'    <motor name="{n}_hip" joint="{n}_hip" gear="1"/>\n'
                f'    <motor name="{n}_arm" joint="{n}_arm" gear="1"/>')
    return (f'    <position name="{n}_hip" joint="{n}_hip" kp="{c.actuator_kp:.12g}"/>\n'
            f'    <position name="{n}_arm" joint="{n}_arm" kp="{c.actuator_kp:.12g}"/>')


def _body_inertial(model, build, mass: float | None = None) -> str:
    """An explicit ``<inertial>`` for a centre of mass off the body centre (as built): the
    box's mass (``mass`` kg, default ``model.body_mass``) and inertia about its own axes, moved
    by ``build.com_offset``; "" otherwise."""
    if build is None or not np.any(build.com_offset):
        return ""
    m = model.body_mass if mass is None else mass
    x, y, z = model.body_size
    inertia = (m / 12.0 * (y * y + z * z), m / 12.0 * (x * x + z * z), m / 12.0 * (x * x + y * y))
    return f'\n      <inertial pos="{_f(build.com_offset)}" mass="{m:.12g}" diaginertia="{_f(inertia)}"/>'


def _ground_contact(c: TwinConfig) -> str:
    """The ground's contact attributes (the plane's, the slab's and the terrain's)."""
    return (f'contype="1" conaffinity="1" condim="3" friction="{c.friction:.12g} 0.005 0.0001" '
            f'solref="{_f(c.contact_solref)}" solimp="{_f(c.contact_solimp)}" rgba="0.55 0.5 0.4 1"')


def _ground_geom(c: TwinConfig, R_g, indent: str, slab: bool = False) -> str:
    """The ground plane (frame ``R_g``: z its normal, x uphill); ``slab``: a 4 m square box
    0.1 m thick whose top face is that plane (MuJoCo allows planes only in static bodies)."""
    shape = (f'type="box" size="2 2 {GROUND_SLAB_HALF_M:.12g}" pos="{_f(-GROUND_SLAB_HALF_M * np.asarray(R_g)[:, 2])}"'
             if slab else 'type="plane" size="2 2 0.05"')
    return f'{indent}<geom name="ground" {shape} quat="{_f(quat_from_matrix(R_g))}"\n{indent}      {_ground_contact(c)}/>\n'



#: Mass (kg) and inertia (kg m²) of the turning ground's body: heavy, so that within one physics
#: step the feet's reaction barely moves it before the twin prescribes its angle again.
GROUND_MASS_KG = 1.0e4
#: Half the thickness of the turning ground's slab, m.
GROUND_SLAB_HALF_M = 0.05


def _turning_ground(c: TwinConfig, R_g) -> str:
    """The ground plane on a hinge through the origin about −(ground y): +angle steepens."""
    axis = -np.asarray(R_g)[:, 1]
    return (f'\n    <body name="ground_turn" pos="0 0 0">\n'
            f'      <joint name="ground_turn" type="hinge" pos="0 0 0" axis="{_f(axis)}" damping="0"/>\n'
            f'      <inertial pos="0 0 0" mass="{GROUND_MASS_KG:.12g}" diaginertia="{_f([GROUND_MASS_KG] * 3)}"/>\n'
            + _ground_geom(c, R_g, "      ", slab=True) + '    </body>')


def _ground_xml(c: TwinConfig, R_g, ground_turns: bool, terrain, stand) -> tuple:
    """(the ``<asset>`` element or "", the world's ground geoms or ""): a terrain's height field,
    the fixed plane (a turning ground is its own body, :func:`_turning_ground`), and the stand."""
    asset = ground = ""
    if terrain is not None:
        a, g, _ = terrain.mjcf(_ground_contact(c))
        asset, ground = f"  <asset>{a}</asset>\n", f"    {g}\n"
    elif not ground_turns:
        ground = _ground_geom(c, R_g, "    ")
    if stand is not None:
        ground += stand.mjcf(R_g, _ground_contact(c))
    return asset, ground


def _document(model, c: TwinConfig, R_g, qpos0, legs_xml: str, equality_xml: str,
              actuator_xml: str, ctrl0, build=None, ground_turns: bool = False, terrain=None,
              stand=None, body_mass: float | None = None) -> str:
    """The whole MJCF: options, defaults, ground, body with IMU site and legs, constraints
    (none: no ``<equality>``). ``body_mass``: the body box's mass, kg (default
    ``model.body_mass``; a leg kind whose legs carry part of the model's mass passes the rest)."""
    body_mass = model.body_mass if body_mass is None else body_mass
    equality = f"  <equality>\n{equality_xml}\n  </equality>\n" if equality_xml else ""
    asset, ground = _ground_xml(c, R_g, ground_turns, terrain, stand)
    bx, by, bz = model.body_size
    plate = "" if build is None or np.array_equal(build.plate_tilt, np.eye(3)) \
        else f' quat="{_f(quat_from_matrix(build.plate_tilt))}"'
    imu_quat = quat_from_matrix(model.imu_rotation if build is None else build.imu_rotation(model))
    damping = c.joint_damping if build is None or build.spec.rigid_servos \
        else build.spec.pin_damping_nms_per_rad
    solref = _f(c.contact_solref)
    solimp = _f(c.contact_solimp)
    return f"""<mujoco model="{model.name}_twin">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{c.timestep_s:.12g}" gravity="0 0 {-STANDARD_GRAVITY:.12g}" integrator="implicitfast"
          cone="elliptic" impratio="{c.impratio:.12g}" solver="Newton" iterations="50" tolerance="1e-10"/>
  <visual><global offwidth="1280" offheight="960"/></visual>
{asset}  <default>
    <default class="leg">
      <joint armature="{c.joint_armature:.12g}" damping="{damping:.12g}"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
    </default>
    <default class="foot">
      <geom contype="2" conaffinity="1" condim="3" friction="{c.friction:.12g} 0.005 0.0001"
            solref="{solref}" solimp="{solimp}" rgba="0.2 0.2 0.2 1"/>
    </default>
  </default>
  <worldbody>
    <light name="sun" pos="0 0 2" dir="0 0 -1" directional="true"/>
{ground}    <body name="body" pos="{_f(qpos0[:3])}" quat="{_f(qpos0[3:7])}">
      <freejoint name="root"/>{_body_inertial(model, build, body_mass)}
      <geom name="body_box" type="box" size="{bx / 2:.12g} {by / 2:.12g} {bz / 2:.12g}"{plate}
            mass="{body_mass:.12g}" contype="2" conaffinity="1" condim="3"
            solref="{solref}" solimp="{solimp}" rgba="0.3 0.45 0.7 1"/>
      <site name="imu" pos="{_f(model.imu_position)}" quat="{_f(imu_quat)}" size="0.005"/>{legs_xml}
    </body>{_turning_ground(c, R_g) if ground_turns else ""}
  </worldbody>
{equality}  <actuator>
{actuator_xml}
  </actuator>
  <sensor>
    <accelerometer name="imu_accel" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
  </sensor>
  <keyframe>
    <key name="init" qpos="{_f(list(qpos0) + ([0.0] if ground_turns else []))}" ctrl="{_f(ctrl0)}"/>
  </keyframe>
</mujoco>
"""
