r"""What the IMU reads on a robot with knee errors, an IMU level reference and a sloping floor.

The calibration's measurement model (docs/design.md §15), written once for floats and CasADi
symbols (through :mod:`hexopt.robot.symbolic` and the kinematics' ``*_expr`` functions)::

    actual knee      θ_a,i = n_i + o_i + g_i (θ_i − n_i)            n_i: the servo's neutral angle
    feet             p_i   = foot_position(θ_a,i, φ_i)              body frame, unloaded
    floor plane      z = a x + b y + c,  n_f ∝ (−a, −b, 1), with
                     Σ w_i (a x_i + b y_i + c − z_i) (1, x_i, y_i) = κ (1, x_c, y_c)
                     w_i = 1 / (dh/dθ)²_i: each knee servo a torsion spring, so a foot
                     sinks by κ-scaled load · (dh/dθ)²; κ = weight / servo stiffness
                     p_i,z += c_i + Σ_k ∂z_i/∂l_k · l_ik: each foot's constant height error
                     (hip drilled high or low) and its linkage's errors as cut l_ik (first
                     order, :data:`LINK_ERRORS`; their effect changes over the stroke)
    floor            up_h  = R_z(ψ)ᵀ (s_x, s_y, √(1 − s_x² − s_y²))  heading ψ on the same spot
    body             up_b  = R(z → n_f) up_h                        the foot plane lies on the floor
    reading          (roll, pitch) = (I + E) · paper eqs. 1–2 of R_mountᵀ up_b  + (r_0, p_0)
                     E: the accelerometer's tilt sensitivity (scale and cross-axis errors of
                     X and Y against Z), 2×2
    on a stand       up_b  = R(z → n_p) R_z(ψ)ᵀ (t_x, t_y, √(1 − t_x² − t_y²))
                     the plate's underside (normal n_p ∝ (p_x, p_y, 1) in body axes) rests on
                     a stand whose top has slope (t_x, t_y); the legs play no part

With κ = 0 (rigid servos) the floor is the least-squares plane through the six tips. The
reference robot's servos sag 4–5° under the body's weight: the compliance κ and the centre of
mass (x_c, y_c) are parameters of the fit, because how much each knee sags changes from pose
to pose with the load it carries.

``(r_0, p_0)`` is the IMU's level reference: what it reads (paper roll and pitch, IMU axes) when
the body's z axis is vertical — the accelerometer's zero-g offsets and the mounting error
together. A knee gain ``g_i`` is actual / nominal angle change; a knee offset ``o_i`` is the angle
error at the servo's neutral. ``(s_x, s_y)`` is the floor's slope in the frame of heading 0.

What tilt measurements on the feet alone cannot tell apart, by construction of this model:
the two "planar" combinations of the foot height errors ``c_i`` tilt the body over its feet by
the same amount in every pose and at every heading — exactly what the level reference does.
The stand step separates them: on the stand the feet play no part, and the reversal there
gives the level reference up to the plate's own tilt ``(p_x, p_y)`` (a prior from a stated
flatness: the fit's σ says what is left). The tilt sensitivity ``E`` scales every commanded
tilt as a common change of the knee gains does.

Parameter layout (:data:`PARAMETERS`): level reference (2), knee gains (6), knee offsets (6),
floor slope (2), compliance (1), centre of mass (2), IMU tilt sensitivity (4: E row-major,
roll from roll, roll from pitch, pitch from roll, pitch from pitch), foot height errors (6, m),
linkage errors (6 × :data:`N_LINK`, m), the stand's slope (2), the plate's tilt (2); then, for a
model whose servos are on PCA9685 boards, each board's clock error (:func:`parameter_names`).

The boards' clocks (a ``kind = "pca9685"`` controller). A board whose oscillator runs at
``(1 + e_b)`` times the model's ``oscillator_hz`` emits every pulse the host asks for as
``p / (1 + e_b)`` (the host counts in its idea of the period): the whole pulse shrinks, not its
deviation from neutral, so each servo on the board gets an angle offset of
``−N e_b / ((1 + e_b) d u)`` (N its neutral pulse, d u its signed µs per rad: 1500 µs at
573 µs/rad is −1.43° per % of clock) and a gain of ``1 / (1 + e_b)``
(:func:`commanded_through_clock`); the knees' own gains and offsets act on that. What the tilt
measurements can tell of ``e_b``: its gain is common to the board's servos, which tilt cannot
tell from a common knee gain nor from the accelerometer's tilt sensitivity E; its offset adds to
each knee's own, so only their prior (each knee's own offset independent, ±2°, where the clock
moves every knee by the same pulse) separates the two; the hips' offset swings every foot by
about the same amount along the body, which moves the foot plane hardly at all. So ``e_b`` is
found from the pattern of the knee offsets, to about 0.6 % (docs/calibration.md): enough for
the pulse limits, while the knees' corrections keep what it leaves (they are fitted with it).
"""

from __future__ import annotations

import dataclasses
import math

from hexopt.robot import kinematics as kin
from hexopt.robot import symbolic as sym
# The loaded feet's plane is the robot's, shared with the levelling's ground estimate.
from hexopt.robot.loaded_feet import foot_weight, plane_normal  # noqa: F401 - part of the model

N_LEGS = 6
#: Names of the entries of the parameter vector, in order.
PARAMETERS = (("imu_level_roll", "imu_level_pitch")
              + tuple(f"knee_gain_{i}" for i in range(N_LEGS))
              + tuple(f"knee_offset_{i}" for i in range(N_LEGS))
              + ("floor_slope_x", "floor_slope_y", "compliance", "com_x", "com_y")
              + ("imu_scale_rr", "imu_scale_rp", "imu_scale_pr", "imu_scale_pp")
              + tuple(f"foot_height_{i}" for i in range(N_LEGS)))
#: Each leg's linkage errors as cut (m): the lengths AB, BC, the rocker's IC and ID (DC
#: follows), the parallelogram's EG (= FD), the foot link GH, the pivots D and E (v, w), the
#: foot hole's offset from the bar, and the hip frame's origin (v, w) — the mechanism's own
#: couplings kept: the rocker is one part, DFGE a parallelogram, the foot bar F-G-H parallel
#: to D-E.
LINK_ERRORS = ("AB", "BC", "IC", "ID", "EG", "GH", "D_v", "D_w", "E_v", "E_w", "foot_hole",
               "hip_v", "hip_w")
N_LINK = len(LINK_ERRORS)
PARAMETERS = PARAMETERS + tuple(f"link_{name}_{i}" for i in range(N_LEGS) for name in LINK_ERRORS)
LEVEL = slice(0, 2)
GAIN = slice(2, 8)
OFFSET = slice(8, 14)
SLOPE = slice(14, 16)
COMPLIANCE = 16        # κ = weight / knee servo stiffness, rad/m
COM = slice(17, 19)    # centre of mass off the body origin, body x and y, m
IMU_SCALE = slice(19, 23)   # E, the accelerometer's 2x2 tilt sensitivity error, row-major
FOOT_HEIGHT = slice(23, 29)  # c_i, each foot's constant height error along body z, m
LINK = slice(29, 29 + N_LEGS * N_LINK)  # leg i's errors at LINK.start + N_LINK i + k, m
#: The stand step (:func:`stand_reading`): the stand's top slope in the frame of heading 0 and
#: the plate underside's tilt against the body frame (its normal's x, y in body axes).
PARAMETERS = PARAMETERS + ("stand_slope_x", "stand_slope_y", "plate_tilt_x", "plate_tilt_y")
N_PARAMS = len(PARAMETERS)
STAND_SLOPE = slice(LINK.stop, LINK.stop + 2)
PLATE = slice(LINK.stop + 2, LINK.stop + 4)
#: A PCA9685 model's board ``b`` has its clock error ``e_b`` at ``CLOCK + b`` (after the
#: :data:`N_PARAMS` parameters every model has); a Maestro model has none.
CLOCK = N_PARAMS


def gain_index(joint: str, i: int) -> int:
    """Index of leg ``i``'s knee gain (``joint`` is ``"knee"``, the one fitted joint; the 3-DOF
    layout's function of the same name takes its femurs and tibias)."""
    return GAIN.start + i


def offset_index(joint: str, i: int) -> int:
    """Index of leg ``i``'s knee offset (as :func:`gain_index`)."""
    return OFFSET.start + i


def clock_boards(model) -> int:
    """How many boards' clocks the fit has for ``model``: its PCA9685 boards, 0 for any other
    controller (a Maestro runs on a crystal)."""
    c = getattr(model, "controller", None)
    return c.boards if getattr(c, "kind", None) == "pca9685" else 0


def parameter_names(model) -> tuple[str, ...]:
    """The names of ``model``'s parameter vector: :data:`PARAMETERS`, then ``clock_error_<b>``
    per PCA9685 board."""
    return PARAMETERS + tuple(f"clock_error_{b}" for b in range(clock_boards(model)))


def board_of(model, servo) -> int | None:
    """The PCA9685 board ``servo`` (a :class:`hexopt.robot.servo.ServoCalibration`) is on, None
    on a controller without a clock term."""
    if not clock_boards(model):
        return None
    return model.controller.board_output(servo.channel)[0]


def commanded_through_clock(model, servo, angle, theta, clock: int = CLOCK):
    """The angle, by ``servo``'s nominal calibration, of the pulse it really gets when commanded
    to ``angle`` (rad) through its board's clock ``theta[CLOCK + b]``: the pulse
    ``p = N + d u (angle − n)`` is emitted as ``p / (1 + e)``. ``angle`` itself on a Maestro, or
    when ``theta`` has no entry for the board (a perfect clock). ``clock``: where the layout
    keeps board 0's error (:data:`CLOCK` here; the 3-DOF layout's own,
    :mod:`hexopt.calibration.serial_observation`)."""
    b = board_of(model, servo)
    if b is None or len(theta) <= clock + b:
        return angle
    e = theta[clock + b]
    n = servo.neutral_angle
    return n + ((angle - n) - servo.neutral_us * e / (servo.direction * servo.us_per_rad)) / (1.0 + e)


def nominal_parameters(model=None) -> list[float]:
    """The robot as drawn on a level floor: no reference offset, unit gains, zero offsets, rigid
    servos, the centre of mass at the body origin (with ``model``: and each PCA9685 board's clock
    at its nominal frequency)."""
    return ([0.0, 0.0] + [1.0] * N_LEGS + [0.0] * N_LEGS + [0.0, 0.0, 0.0, 0.0, 0.0]
            + [0.0] * 4 + [0.0] * N_LEGS + [0.0] * (N_LEGS * N_LINK) + [0.0] * 4
            + [0.0] * (0 if model is None else clock_boards(model)))


def linkage_as_cut(link, d):
    """The linkage ``link`` with the errors ``d`` (:data:`LINK_ERRORS` order, m, floats)."""
    IC, ID, EG, GH = link.IC + d[2], link.ID + d[3], link.EG + d[4], link.GH + d[5]
    D = (link.D[0] + d[6], link.D[1] + d[7])
    E = (link.E[0] + d[8], link.E[1] + d[9])
    drawn = math.atan2(link.D[0] - link.E[0], link.D[1] - link.E[1])
    built = math.atan2(D[0] - E[0], D[1] - E[1])
    return dataclasses.replace(
        link, AB=link.AB + d[0], BC=link.BC + d[1], IC=IC, ID=ID, DC=math.hypot(IC, ID), FD=EG,
        EG=EG, GH=GH, D=D, E=E, foot_angle=link.foot_angle + (built - drawn) + math.atan2(d[10], GH),
        hip_offset=(link.hip_offset[0] + d[11], link.hip_offset[1] + d[12]))


_SENSITIVITY: dict = {}
_LINK_STEP = 1e-6  # m


def tip_height_sensitivity(link, side: int, hip_position, knee: float, hip: float) -> tuple:
    """∂(tip z)/∂(each of :data:`LINK_ERRORS`) at a knee angle (rad), dimensionless: the
    first-order effect of the linkage's manufacturing errors on the foot's height (central
    differences on the float kinematics, cached)."""
    key = (link, side, tuple(float(x) for x in hip_position), float(knee), float(hip))
    if key not in _SENSITIVITY:
        out = []
        for k in range(N_LINK):
            d = [0.0] * N_LINK
            d[k] = _LINK_STEP
            zp = kin.foot_position_expr(linkage_as_cut(link, d), side, hip_position, knee, hip)[2]
            d[k] = -_LINK_STEP
            zm = kin.foot_position_expr(linkage_as_cut(link, d), side, hip_position, knee, hip)[2]
            out.append(float((zp - zm) / (2 * _LINK_STEP)))
        _SENSITIVITY[key] = tuple(out)
    return _SENSITIVITY[key]


def actual_knees(model, knees, theta):
    """θ_a,i = n_i + o_i + g_i (θ_i − n_i), n_i the knee servo's neutral angle (rad), θ_i the
    commanded knee through its board's clock (:func:`commanded_through_clock`; as commanded on
    a Maestro)."""
    out = []
    for i, leg in enumerate(model.legs):
        n = leg.knee_servo.neutral_angle
        k = commanded_through_clock(model, leg.knee_servo, knees[i], theta)
        out.append(n + theta[OFFSET.start + i] + theta[GAIN.start + i] * (k - n))
    return out


def actual_hips(model, hips, theta):
    """The hips as they stand: as commanded, through their boards' clocks
    (:func:`commanded_through_clock`; the hips' own errors are not in the fit)."""
    return [commanded_through_clock(model, leg.hip_servo, hips[i], theta) for i, leg in enumerate(model.legs)]


def rotate_z_to(nrm, u):
    """The smallest rotation taking body z onto the unit vector ``nrm``, applied to ``u``
    (Rodrigues: v = z × n, R u = u + v × u + v × (v × u) / (1 + n_z))."""
    vx, vy, c = -nrm[1], nrm[0], nrm[2]

    def cross(a, b):
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    v = (vx, vy, 0.0)
    vu = cross(v, u)
    vvu = cross(v, vu)
    return tuple(u[k] + vu[k] + vvu[k] / (1.0 + c) for k in range(3))


def floor_up(theta, heading: float, slope: slice = SLOPE):
    """Gravity-up in the robot's heading frame on a floor of slope ``theta[slope]`` (given in the
    frame of heading 0), the robot turned by ``heading`` rad about the vertical on the spot."""
    sx, sy = theta[slope.start], theta[slope.start + 1]
    c, s = math.cos(heading), math.sin(heading)
    return (c * sx + s * sy, -s * sx + c * sy, sym.sqrt(1.0 - sx * sx - sy * sy))


def paper_roll_pitch(v):
    """The paper's eqs. 1–2 on a vector in IMU axes (floats or symbols): (roll, pitch) rad."""
    return (sym.atan2(v[0], sym.sqrt(v[1] * v[1] + v[2] * v[2])),
            sym.atan2(v[1], sym.sqrt(v[0] * v[0] + v[2] * v[2])))


def imu_reading(model, up_b, theta, level: slice = LEVEL, scale: slice = IMU_SCALE):
    """(roll, pitch), rad: what the IMU reads when gravity-up in the body frame is ``up_b``
    (the mounting, the tilt sensitivity ``E`` at ``theta[scale]`` and the level reference at
    ``theta[level]``; every leg kind's layout keeps them somewhere)."""
    R = model.imu_rotation  # IMU axes -> body axes; its transpose maps body -> IMU
    up_imu = tuple(R[0][k] * up_b[0] + R[1][k] * up_b[1] + R[2][k] * up_b[2] for k in range(3))
    roll, pitch = paper_roll_pitch(up_imu)
    e = [theta[scale.start + k] for k in range(4)]
    return (roll + e[0] * roll + e[1] * pitch + theta[level.start],
            pitch + e[2] * roll + e[3] * pitch + theta[level.start + 1])


def stand_reading(model, heading: float, theta, *, level: slice = LEVEL, scale: slice = IMU_SCALE,
                  stand: slice = STAND_SLOPE, plate: slice = PLATE):
    """(roll, pitch), rad: what the IMU reads with the body plate resting on a stand, the robot
    at ``heading`` on it: the plate's underside (normal ``theta[plate]`` in body axes) lies on
    the stand's top (slope ``theta[stand]``), whatever the legs do (the slices: where the
    layout keeps them, this module's by default)."""
    px, py = theta[plate.start], theta[plate.start + 1]
    normal = (px, py, sym.sqrt(1.0 - px * px - py * py))
    return imu_reading(model, rotate_z_to(normal, floor_up(theta, heading, stand)), theta, level, scale)


def predicted_reading(model, knees, hips, heading: float, theta, support=None):
    """(roll, pitch), rad: what the IMU reads with the knees commanded to ``knees`` (the
    nominal calibration's angles, rad), hips ``hips``, the robot at ``heading`` on the spot.

    ``theta`` is the parameter vector (:func:`parameter_names`), floats or a CasADi symbol;
    ``support`` (6 bools, default all) says which feet stand on the floor (the plane is fitted
    through those).
    """
    ka, ha = actual_knees(model, knees, theta), actual_hips(model, hips, theta)
    support = [True] * N_LEGS if support is None else support
    link = model.linkage
    tips, weights = [], []
    for i, leg in enumerate(model.legs):
        if support[i]:
            tip = kin.foot_position_expr(link, leg.side, leg.hip_position, ka[i], ha[i])
            sens = tip_height_sensitivity(link, leg.side, leg.hip_position, float(knees[i]), float(hips[i]))
            dz = theta[FOOT_HEIGHT.start + i]
            for k, s_k in enumerate(sens):
                dz = dz + s_k * theta[LINK.start + N_LINK * i + k]
            tips.append((tip[0], tip[1], tip[2] + dz))
            weights.append(foot_weight(link, leg, ka[i], ha[i]))
    kappa = theta[COMPLIANCE]
    load = (kappa, kappa * theta[COM.start], kappa * theta[COM.start + 1])
    up_b = rotate_z_to(plane_normal(tips, weights, load), floor_up(theta, heading))
    return imu_reading(model, up_b, theta)
