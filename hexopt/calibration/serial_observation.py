r"""What the IMU reads on a robot with 3-DOF serial legs (``[legs] kind = "serial-3dof"``) whose
joints, links and IMU are off their drawing: the calibration's measurement model for that leg
kind (docs/calibration.md, "3-DOF legs"), written once for floats and CasADi symbols.

The rod-linkage robot's model (:mod:`hexopt.calibration.observation`) with the leg swapped::

    actual femur, tibia  θ_a = n + o + g (θ − n)                n: the servo's neutral angle
    actual coxa          γ_a = γ                                not fitted (below)
    feet                 p_i = foot_position(γ, α_a, β_a)       body frame, unloaded, with
                         L2 + δL2_i, L3 + δL3_i                 the femur, tibia as cut
                         p_i,z += c_i                           c_i: the mount drilled high or low
    floor plane          as the rod-linkage model's, each foot's vertical stiffness
                         w_i = 1 / Σ_j (∂z_i/∂θ_j)²: femur and tibia servos torsion springs
                         in series, the foot sinks by load · Σ_j (∂z/∂θ_j)² / k
    floor, body, reading, stand       the rod-linkage model's (its functions, this layout)

What the IMU cannot see, by construction: a coxa's offset or gain turns its foot about the
vertical coxa axis, which moves the foot along the floor and not up or down, so it changes the
body's tilt over its feet only through the second-order change of the other joints' levers —
the coxas are not in the fit and the calibration file has no coxa entries. A tibia bent as cut
(``tibia_bend`` off its drawing) is a tibia offset (a_t = α − β − b): the fitted tibia offset
is the two together, which is what the servo map must correct. The coxa link's length moves
the foot outwards, not up: not in the fit either. As on the rod-linkage robot, the six feet's
height errors' planar combinations look exactly like the level reference (the stand step
separates them) and a common gain of every joint looks like the accelerometer's tilt
sensitivity.

Parameter layout (:data:`PARAMETERS`): level reference (2), femur gains (6), tibia gains (6),
femur offsets (6), tibia offsets (6), floor slope (2), compliance (1), centre of mass (2), IMU
tilt sensitivity (4), foot height errors (6, m), femur and tibia lengths as cut (6 × 2, m), the
stand's slope (2), the plate's tilt (2); then each PCA9685 board's clock error.
"""

from __future__ import annotations

from hexopt.calibration import observation as ob
from hexopt.robot import serial_leg as sl
from hexopt.robot import symbolic as sym
from hexopt.robot.loaded_feet import plane_normal

N_LEGS = 6
#: The fitted joints of every leg, in the order of their gains and offsets.
JOINTS = ("femur", "tibia")
#: The link lengths as cut that move a foot up or down (the coxa's moves it outwards).
LINKS = ("femur", "tibia")
PARAMETERS = (("imu_level_roll", "imu_level_pitch")
              + tuple(f"{j}_gain_{i}" for j in JOINTS for i in range(N_LEGS))
              + tuple(f"{j}_offset_{i}" for j in JOINTS for i in range(N_LEGS))
              + ("floor_slope_x", "floor_slope_y", "compliance", "com_x", "com_y")
              + ("imu_scale_rr", "imu_scale_rp", "imu_scale_pr", "imu_scale_pp")
              + tuple(f"foot_height_{i}" for i in range(N_LEGS))
              + tuple(f"link_{name}_{i}" for i in range(N_LEGS) for name in LINKS)
              + ("stand_slope_x", "stand_slope_y", "plate_tilt_x", "plate_tilt_y"))
N_PARAMS = len(PARAMETERS)
LEVEL = slice(0, 2)
#: Joint ``j`` (:data:`JOINTS` index) of leg ``i``: gain at ``GAIN.start + 6 j + i``, offset at
#: ``OFFSET.start + 6 j + i``.
GAIN = slice(2, 14)
OFFSET = slice(14, 26)
SLOPE = slice(26, 28)
COMPLIANCE = 28
COM = slice(29, 31)
IMU_SCALE = slice(31, 35)
FOOT_HEIGHT = slice(35, 41)
LINK = slice(41, 41 + N_LEGS * len(LINKS))  # leg i's link k at LINK.start + 2 i + k, m
STAND_SLOPE = slice(LINK.stop, LINK.stop + 2)
PLATE = slice(LINK.stop + 2, LINK.stop + 4)
#: Board ``b``'s clock error at ``CLOCK + b`` (a PCA9685 model; a Maestro has none).
CLOCK = N_PARAMS
assert PLATE.stop == N_PARAMS


def parameter_names(model) -> tuple[str, ...]:
    """:data:`PARAMETERS`, then ``clock_error_<b>`` per PCA9685 board of ``model``."""
    return PARAMETERS + tuple(f"clock_error_{b}" for b in range(ob.clock_boards(model)))


def nominal_parameters(model=None) -> list[float]:
    """The robot as drawn on a level floor (unit gains, everything else zero), with ``model``
    each PCA9685 board's clock at nominal."""
    out = [0.0] * N_PARAMS
    out[GAIN] = [1.0] * (GAIN.stop - GAIN.start)
    return out + [0.0] * (0 if model is None else ob.clock_boards(model))


def gain_index(joint: str, i: int) -> int:
    """Index of the gain of ``joint`` (``"femur"`` or ``"tibia"``) of leg ``i``."""
    return GAIN.start + N_LEGS * JOINTS.index(joint) + i


def offset_index(joint: str, i: int) -> int:
    """Index of the offset of ``joint`` of leg ``i``."""
    return OFFSET.start + N_LEGS * JOINTS.index(joint) + i


def actual_joints(model, joints, theta):
    """Per leg the (coxa, femur, tibia) the joints really take when commanded to ``joints``
    ((6, 3) rad, the nominal servo tables' angles): each through its board's clock, femur and
    tibia with their fitted gain and offset, the coxa as commanded."""
    out = []
    for i, leg in enumerate(model.legs):
        q = []
        for k, name in enumerate(leg.joint_names):
            servo = leg.servo(name)
            c = ob.commanded_through_clock(model, servo, joints[i][k], theta, CLOCK)
            if name in JOINTS:
                n = servo.neutral_angle
                c = n + theta[offset_index(name, i)] + theta[gain_index(name, i)] * (c - n)
            q.append(c)
        out.append(q)
    return out


def _foot(leg, i: int, q, theta):
    """Leg ``i``'s tip for actual joints ``q``, with its height error and its femur and tibia
    as cut: the foot is linear in each length (r = L1 + L2 cos a_f + L3 cos a_t,
    h = L2 sin a_f + L3 sin a_t), so δL times the link's unit vector is exact."""
    tip = sl.foot_position(leg, q)
    yaw = leg.mount_yaw + q[0]
    c, s = sym.cos(yaw), sym.sin(yaw)
    dx, dy, dz = 0.0, 0.0, theta[FOOT_HEIGHT.start + i]
    for k, a in enumerate((q[1], q[1] - q[2] - leg.links.tibia_bend)):
        d = theta[LINK.start + 2 * i + k]
        dx, dy, dz = dx + d * sym.cos(a) * c, dy + d * sym.cos(a) * s, dz + d * sym.sin(a)
    return (tip[0] + dx, tip[1] + dy, tip[2] + dz)


def foot_weight(leg, q):
    """A foot's vertical stiffness relative to its servos', 1 / Σ_j (∂z/∂θ_j)², m⁻² (the
    femur's and the tibia's; the coxa's lever on z is zero); floats or symbols."""
    J = sl.jacobian(leg, q)
    dz_femur, dz_tibia = J[2, 1], J[2, 2]
    return 1.0 / (dz_femur * dz_femur + dz_tibia * dz_tibia)


def predicted_reading(model, joints, heading: float, theta, support=None):
    """(roll, pitch), rad: what the IMU reads with the joints commanded to ``joints`` ((6, 3),
    rad, the nominal servo tables' angles), the robot at ``heading`` on the spot; ``theta`` the
    parameter vector (:func:`parameter_names`), floats or CasADi symbols; ``support`` (6 bools,
    default all) the feet on the floor."""
    qa = actual_joints(model, joints, theta)
    support = [True] * N_LEGS if support is None else support
    tips, weights = [], []
    for i, leg in enumerate(model.legs):
        if support[i]:
            tips.append(_foot(leg, i, qa[i], theta))
            weights.append(foot_weight(leg, qa[i]))
    kappa = theta[COMPLIANCE]
    load = (kappa, kappa * theta[COM.start], kappa * theta[COM.start + 1])
    up_b = ob.rotate_z_to(plane_normal(tips, weights, load), ob.floor_up(theta, heading, SLOPE))
    return ob.imu_reading(model, up_b, theta, LEVEL, IMU_SCALE)


def stand_reading(model, heading: float, theta):
    """The rod-linkage model's stand reading (:func:`hexopt.calibration.observation.stand_reading`)
    in this layout."""
    return ob.stand_reading(model, heading, theta, level=LEVEL, scale=IMU_SCALE,
                            stand=STAND_SLOPE, plate=PLATE)
