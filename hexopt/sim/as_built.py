"""The robot as built: every imperfection of the twin, each figure once, with its source.

A real hexapod is not the robot of its model file. Its servos are trimmed by eye, each turns a
little more or less per microsecond than the calibration says, stops anywhere inside its dead
band, sags under load, runs slower when loaded and has play in its gears; its MPU-6050 has
zero-g offsets, scale and cross-axis errors, sits a little crooked and warms up after power-on;
its links and hip holes are cut to a tolerance and its centre of mass is not at the body
centre. :class:`AsBuiltSpec` holds *how big* each of these may be (the table below, one
field per figure, each with its source); :func:`draw` draws *one* physical robot from a
build seed; :class:`AsBuilt` is that robot. The twin's physics uses it; the solver keeps
using the model file, which is the whole point.

Two random streams, never mixed:

* ``build_seed`` → :func:`draw`: what a robot *is* (the same in every command for the same
  seed): servo offsets and gains, the IMU's offsets, scale, cross-axis, temperature
  coefficients and mounting, the link lengths, hip positions and centre of mass.
  ``numpy.random.SeedSequence([build_seed, BUILD_STREAM])``, one child per part.
* ``seed`` (the twin's): what changes from run to run: sensor noise, the gyro's turn-on bias,
  where each servo stops inside its dead band on each move, the ambient temperature and how
  long the robot has been powered (:func:`draw_run_conditions`).
  ``numpy.random.SeedSequence(seed)``, children 0–1 as before (gyro bias, noise), 2 the servo
  stop points. The ambient temperature and time since power-on come from their own streams
  (:func:`conditions_rng`): ``[seed, build_seed, RUN_STREAM]`` for a levelling run,
  ``[seed, build_seed, CALIBRATION_STREAM]`` for ``hexopt calibrate --sim``, so that a
  calibration and a run given the same ``--seed`` are not at the same temperature (a real robot
  is calibrated on another day than it levels), and two robots given the same ``--seed`` are
  not either: a benchmark's robots each meet their own conditions (the same holds for the
  validation family's floors and hand placements, :mod:`hexopt.sim.terrain`,
  :mod:`hexopt.sim.calibrate`).

``AsBuilt.ideal(model)`` (``--ideal``) is the robot as drawn: no error anywhere, rigid
kinematic servos that stop at the edge of their dead band — today's twin exactly.

Frames and units: SI (m, rad, s, N·m, m/s²) in :class:`AsBuilt`; the spec states its unit in
each name (``_deg``, ``_mm``, ``_mg``, ...). Servo order is ``model.servos`` (hip, knee per
leg); IMU vectors are in the IMU's axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from hexopt.imu.registers import DEG, STANDARD_GRAVITY
from hexopt.robot import fourbar
from hexopt.robot import linkage as lk
from hexopt.robot import tilt
from hexopt.robot.kinematics import foot_position_expr, planar_tip_in_body_expr
from hexopt.robot.leg_kinds import SERIAL_3DOF
from hexopt.robot.servo import PCA9685_OSCILLATOR_TOLERANCE, STANDARD_SERVO_STALL_TORQUE_NM
from hexopt.sim.servo_model import S3111, actual_angle  # noqa: F401 (re-exported)

#: Tag mixed into the build seed's SeedSequence so that build seed N and run seed N never
#: give the same stream (ASCII "build").
BUILD_STREAM = 0x6275696C64

#: Tags of the run conditions' streams (ASCII "run" and "calib"): the ambient temperature and
#: time since power-on of a levelling run and of a calibration never come from the same draw.
RUN_STREAM = 0x72756E
CALIBRATION_STREAM = 0x63616C6962
_CONDITION_STREAMS = {"run": RUN_STREAM, "calibration": CALIBRATION_STREAM}

#: The datasheet's reference temperature for the zero-g offsets (PS-MPU-6000A-00 rev 3.4 §6.2,
#: "T_A = 25 °C"), °C.
REFERENCE_TEMPERATURE_C = 25.0

#: Futaba standard servo output spline (25 teeth): one tooth turns the horn 360/25 = 14.4°.
SPLINE_TOOTH_DEG = 360.0 / 25.0


@dataclass(frozen=True)
class AsBuiltSpec:
    """How big each imperfection of a built robot may be: the twin's one table of figures.

    Every "±x" is the half-width of a uniform draw (per servo, per axis, per part), the draw's
    bound, not a standard deviation. Sources: [datasheet] PS-MPU-6000A-00 rev 3.4 (MPU-6000/
    MPU-6050 product specification) or the servo maker's figures; [assumed] a stated,
    deliberately not optimistic, assumption.

    Attributes
    ----------
    servo_offset_deg : float
        ±, each servo's angle error at its neutral pulse as assembled, °. [assumed] The horn
        goes on a 25-tooth spline (14.4° a tooth, so up to ±7.2° from the drawing); the builder
        then trims each ``neutral_us`` in the model file by eye against a printed template to
        about ±1° (1° is 0.43 mm at the 24.5 mm horn's tip). What is left is this.
    servo_gain_error : float
        ±, each servo's relative error of angle per µs (actual/nominal − 1). [assumed] 5 %:
        an analog servo's µs-per-degree is set by an RC timing network (±5 % parts) and the
        potentiometer's electrical angle; makers do not specify it.
    deadband_us : float
        Full dead band width, µs. [datasheet] Hitec HS-311: 5 µs (the model's ``deadband_us``
        and :data:`hexopt.sim.servo_model.S3111`).
    random_stop_point : bool
        True: on each move a servo stops at a point drawn uniformly inside its dead band (an
        analog servo cuts its motor somewhere in the band and coasts; no two moves alike,
        drawn from the *run* seed). False: exactly at the band's edge on the side it came from
        (the compensator's assumption; today's twin).
    backlash_deg : float
        Full width of the play between the servo's potentiometer-controlled shaft and the
        joint, °: gear backlash plus the horn's spline and the four-bar's pin clearances,
        felt at the servo shaft. [assumed] 0.5° (nylon-geared standard servo; the play is
        outside the position loop, which is the unkind choice: the loop cannot see it).
    rigid_servos : bool
        True: servos are kinematic (infinitely stiff, unlimited torque, no play), as today's
        twin. False: the torque model below.
    stall_torque_nm : float
        Stall torque at the servo shaft, N·m. [datasheet] Hitec HS-311, 3.0 kg·cm at 4.8 V
        (0.294 N·m): the standard analog servo whose speed and dead band the twin already
        uses (no S3111 datasheet was found). The figure lives in
        :data:`hexopt.robot.servo.STANDARD_SERVO_STALL_TORQUE_NM` (the model's default too).
    speed_s_per_60deg : float
        No-load transit time, s per 60°. [datasheet] HS-311 0.19 s/60° at 4.8 V
        (:data:`~hexopt.sim.servo_model.S3111`). With the stall torque it fixes the
        torque–speed line τ = τ_stall (u − ω/ω₀) of the servo's DC motor.
    proportional_band_deg : float
        Position error at which the servo's amplifier reaches full drive, °. [assumed] 6.3° =
        no-load speed × the 20 ms proportional-zone lag of S3111 (the twin's step response).
        It sets the closed-loop stiffness: stall torque / band = 2.67 N·m/rad (0.047 N·m/°)
        at the shaft.
    pin_damping_nms_per_rad : float
        Viscous damping of each leg joint besides the motor's own (which is the torque–speed
        line), N·m·s/rad. [assumed] 0.002, numerical only (greased pins; today's 1.0 stood for
        nothing physical and would slow every move).
    accel_offset_mg : tuple of 3 float
        ±, zero-g offset at 25 °C per IMU axis (X, Y, Z), mg. [datasheet] §6.2 "Zero-G
        Output, Initial Calibration Tolerance": ±50 mg X and Y, ±80 mg Z — uncalibrated (the
        as-built default; ``hexopt calibrate`` removes what it can).
    accel_sensitivity_error : float
        ±, per-axis scale error. [datasheet] §6.2 "Sensitivity Scale Factor, Initial
        Calibration Tolerance" ±3 %.
    accel_cross_axis : float
        ±, each off-diagonal of the accelerometer's scale matrix. [datasheet] §6.2 "Cross-Axis
        Sensitivity" ±2 %.
    accel_offset_tempco_mg_per_c : tuple of 3 float
        ±, zero-g drift per °C per axis, mg/°C. [datasheet] §6.2 "Zero-G Level Change vs.
        Temperature, 0 °C to +70 °C": ±35 mg X/Y, ±60 mg Z over 70 °C → 0.5 and 0.86 mg/°C,
        taken as linear.
    gyro_bias_tempco_dps_per_c : float
        ±, gyro zero-rate drift per °C per axis, °/s/°C. [datasheet] §6.1 "ZRO Variation Over
        Temperature, −40 °C to +85 °C" ±20 °/s over 125 °C → 0.16 °/s/°C, taken as linear.
    gyro_sensitivity_error : float
        ±, the gyro's per-axis scale error. [datasheet] §6.1 "Sensitivity Scale Factor
        Tolerance, 25 °C" ±3 %: a turn of 7.6° reads up to 0.23° long or short.
    gyro_cross_axis : float
        ±, each off-diagonal of the gyro's scale matrix. [datasheet] §6.1 "Cross-Axis
        Sensitivity" ±2 %.
    imu_misalignment_deg : float
        Largest mounting misalignment of the IMU board against the model's ``body_from_imu``,
        °: a rotation by an angle drawn uniformly in [0, this] about an axis drawn uniformly on
        the sphere. [assumed] 1° (a breakout board on standoffs, screwed by hand).
    warmup_rise_c : float
        Die temperature rise from power-on to steady state, °C. [assumed] 3 °C: the chip's
        own 12.5 mW (3.8 mA at 3.3 V, §6.3) on a small breakout plus the BeagleBone and
        Maestro warming the body.
    warmup_time_constant_s : float
        Time constant of that rise, s. [assumed] 300 s (5 min: a board in a closed body).
    ambient_c : tuple of 2 float
        Range of the ambient temperature at power-on, °C, drawn per *run*. [assumed] an indoor
        lab, 18–30 °C.
    powered_for_s : tuple of 2 float
        Range of the time since power-on when a run starts, s, drawn per *run*. [assumed]
        0–20 min: a run may start straight after power-on, in the middle of the warm-up.
    link_tolerance_mm : float
        ±, each link length and pivot coordinate of each leg's linkage (AB, BC, the rocker's
        IC and ID — DC follows —, EG = FD, GH, the foot hole's offset from the bar, D, E and
        the hip axis position; a 3-DOF leg's coxa, femur and tibia lengths and its foot's
        offset from the tibia's line), mm. [assumed] 0.2 mm: laser-cut parts (hole position and
        kerf), drilled-out pivots.
    hip_position_tolerance_mm : float
        ±, each coordinate of each hip position (a 3-DOF leg's coxa mount) in the body frame, mm. [assumed] 0.5 mm:
        hand-drilled body plate.
    com_offset_mm : tuple of 3 float
        ±, the body's centre of mass from the body centre (x, y, z), mm. [assumed] 5, 3, 3 mm:
        battery, BeagleBone and Maestro placed by hand on a 1.6 kg body.
    plate_tilt_deg : float
        Largest tilt of the body plate's underside, as a flat stand under its middle sees it,
        against the body frame (the plane the model's hips are drawn in), °: a tilt by an
        angle drawn uniformly in [0, this] about a horizontal axis drawn uniformly. [assumed]
        0.05°: 0.1 mm of warp, burr or paint over the ~120 mm of plate a stand's top covers
        (a laser-cut 3 mm plate). Only ``hexopt calibrate``'s stand step feels it.
    pca9685_clock_error : float
        ±, each PCA9685 board's internal oscillator off its nominal 25 MHz, a fraction (a model
        whose ``[controller]`` is a PCA9685; drawn per board, its own build stream). 0.05: the
        data sheet gives no tolerance; boards are reported up to ±5 % off (PX4's driver: 1570 µs
        emitted for 1500 µs; Adafruit: 24.06-25.0 MHz measured), docs/pca9685.md "The clock and
        the pulse limits", :data:`hexopt.robot.servo.PCA9685_OSCILLATOR_TOLERANCE`.
    host_clock_error : float
        ±, the host computer's own clock off true time, a fraction, drawn per robot (its own
        stream, after the boards' clocks): what a board's clock timed against it
        (``[controller] clock_probes``) is off by. [assumed] 50e-6, a common crystal's tolerance
        with its ageing (a Raspberry Pi's is not published).

    The validation family's figures (:data:`VALIDATION`; zero in the standard family, whose
    robots the calibration's observation model describes term for term). Each is something the
    fit does not model, so that the calibration is judged on robots outside its own family:

    deadband_spread_us : float
        ±, each servo's own dead band about ``deadband_us``, µs, drawn per servo. [assumed]
        3 µs: dead bands uniform in 2–8 µs (analog servos of one type differ by their
        amplifier's comparator threshold; the model file gives one figure).
    fourbar_mismatch_mm : float
        ±, each rod-linkage leg's FD − EG, mm: the four-bar D-E-G-F is no longer a
        parallelogram and the foot bar turns as the thigh does; the twin builds the linkage as
        a closed loop. [assumed] 1.5 mm (hand-drilled links). The model file keeps FD = EG.
    floor_unevenness_mm : float
        ±, the floor's height under each foot about its plane, mm, drawn per run (the slope's
        floor and the calibration's). [assumed] 2 mm (a workshop floor, a board on trestles).
    hand_turn_deg : float
        ±, each of the calibration's hand turns about its 180°, °, drawn per placement.
        [assumed] 10° (by eye).
    hand_spot_mm : float
        The largest distance the robot is set down from the spot it stood on, mm, drawn per
        placement (uniform in direction and in the disc). [assumed] 30 mm.
    plate_reseat_deg : float
        Largest extra tilt of the plate on the stand at each placing, °, about a horizontal
        axis drawn uniformly: the plate does not seat the same way twice. [assumed] 0.03°.
    accel_offset_tempco2_mg_per_c2 : float
        ±, each axis's quadratic zero-g drift, mg/°C², beside the linear one (the datasheet's
        figure is a band over 0–70 °C, not a line). [assumed] 0.01 mg/°C².
    """

    servo_offset_deg: float = 1.0
    servo_gain_error: float = 0.05
    deadband_us: float = S3111.deadband_us
    random_stop_point: bool = True
    backlash_deg: float = 0.5
    rigid_servos: bool = False
    stall_torque_nm: float = STANDARD_SERVO_STALL_TORQUE_NM
    speed_s_per_60deg: float = S3111.speed_s_per_60deg
    proportional_band_deg: float = math.degrees(S3111.max_speed_rad_s * S3111.time_constant_s)
    pin_damping_nms_per_rad: float = 0.002
    accel_offset_mg: tuple[float, float, float] = (50.0, 50.0, 80.0)
    accel_sensitivity_error: float = 0.03
    accel_cross_axis: float = 0.02
    accel_offset_tempco_mg_per_c: tuple[float, float, float] = (35.0 / 70.0, 35.0 / 70.0, 60.0 / 70.0)
    gyro_bias_tempco_dps_per_c: float = 20.0 / 125.0
    gyro_sensitivity_error: float = 0.03
    gyro_cross_axis: float = 0.02
    imu_misalignment_deg: float = 1.0
    warmup_rise_c: float = 3.0
    warmup_time_constant_s: float = 300.0
    ambient_c: tuple[float, float] = (18.0, 30.0)
    powered_for_s: tuple[float, float] = (0.0, 1200.0)
    link_tolerance_mm: float = 0.2
    hip_position_tolerance_mm: float = 0.5
    com_offset_mm: tuple[float, float, float] = (5.0, 3.0, 3.0)
    plate_tilt_deg: float = 0.05
    pca9685_clock_error: float = PCA9685_OSCILLATOR_TOLERANCE
    host_clock_error: float = 50e-6
    deadband_spread_us: float = 0.0
    fourbar_mismatch_mm: float = 0.0
    floor_unevenness_mm: float = 0.0
    hand_turn_deg: float = 0.0
    hand_spot_mm: float = 0.0
    plate_reseat_deg: float = 0.0
    accel_offset_tempco2_mg_per_c2: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            for x in (v if isinstance(v, tuple) else (v,)):
                if not isinstance(x, bool) and not (math.isfinite(x) and x >= 0):
                    raise ValueError(f"AsBuiltSpec.{f.name} must be finite and >= 0, got {v!r}")
        if not self.stall_torque_nm > 0 or not self.speed_s_per_60deg > 0 \
                or not self.proportional_band_deg > 0:
            raise ValueError("AsBuiltSpec: stall_torque_nm, speed_s_per_60deg and "
                             "proportional_band_deg must be > 0")

    @classmethod
    def perfect(cls) -> "AsBuiltSpec":
        """No imperfection at all: the robot as drawn (rigid servos, band-edge stops, no
        IMU, geometry or temperature error). Replace one field to study it alone."""
        return cls(servo_offset_deg=0.0, servo_gain_error=0.0, random_stop_point=False,
                   backlash_deg=0.0, rigid_servos=True, accel_offset_mg=(0.0, 0.0, 0.0),
                   accel_sensitivity_error=0.0, accel_cross_axis=0.0,
                   accel_offset_tempco_mg_per_c=(0.0, 0.0, 0.0), gyro_bias_tempco_dps_per_c=0.0,
                   gyro_sensitivity_error=0.0, gyro_cross_axis=0.0,
                   imu_misalignment_deg=0.0, warmup_rise_c=0.0, ambient_c=(25.0, 25.0),
                   powered_for_s=(0.0, 0.0), link_tolerance_mm=0.0, hip_position_tolerance_mm=0.0,
                   com_offset_mm=(0.0, 0.0, 0.0), plate_tilt_deg=0.0, pca9685_clock_error=0.0,
                   host_clock_error=0.0)

    # derived servo figures (SI) ------------------------------------------------------------

    @property
    def no_load_speed_rad_s(self) -> float:
        """ω₀, rad/s."""
        return (math.pi / 3.0) / self.speed_s_per_60deg

    @property
    def stiffness_nm_per_rad(self) -> float:
        """Closed-loop stiffness at the servo shaft, N·m/rad (stall torque / proportional band)."""
        return self.stall_torque_nm / math.radians(self.proportional_band_deg)


#: The as-built default: the standard family.
AS_BUILT = AsBuiltSpec()

#: The validation family: the standard family's figures plus what the calibration does not
#: model (:class:`AsBuiltSpec`, its last seven fields).
VALIDATION = replace(AS_BUILT, deadband_spread_us=3.0, fourbar_mismatch_mm=1.5,
                     floor_unevenness_mm=2.0, hand_turn_deg=10.0, hand_spot_mm=30.0,
                     plate_reseat_deg=0.03, accel_offset_tempco2_mg_per_c2=0.01)

#: ``--build-family`` names → spec.
FAMILIES = {"standard": AS_BUILT, "validation": VALIDATION}


def family_spec(name: str) -> AsBuiltSpec:
    """The spec of the build family ``name`` (:data:`FAMILIES`).

    Raises
    ------
    ValueError
        An unknown name.
    """
    try:
        return FAMILIES[name]
    except KeyError:
        raise ValueError(f"unknown build family {name!r} (one of {', '.join(FAMILIES)})") from None


def family_of(spec: AsBuiltSpec) -> str:
    """The family name of ``spec`` (the spec with the model's servos replaced counts as its
    family: :func:`draw` does that); ``"custom"`` for any other spec."""
    for name, fam in FAMILIES.items():
        if replace(spec, stall_torque_nm=fam.stall_torque_nm, speed_s_per_60deg=fam.speed_s_per_60deg) == fam:
            return name
    return "custom"


@dataclass(frozen=True)
class RunConditions:
    """What one run's seed draws besides noise and gyro bias (see :func:`draw_run_conditions`).

    Attributes
    ----------
    ambient_c : float
        Ambient temperature, °C.
    powered_for_s : float
        Time since power-on at the twin's t = 0, s.
    """

    ambient_c: float
    powered_for_s: float


def draw_run_conditions(spec: AsBuiltSpec, rng: np.random.Generator) -> RunConditions:
    """The run's ambient temperature and time since power-on, from ``rng``
    (:func:`conditions_rng`)."""
    return RunConditions(ambient_c=float(rng.uniform(*spec.ambient_c)),
                         powered_for_s=float(rng.uniform(*spec.powered_for_s)))


def conditions_rng(seed, purpose: str = "run", build_seed=None) -> np.random.Generator:
    """The generator of the ambient temperature and time since power-on for run seed ``seed``
    (an int; None: fresh entropy) of the robot built from ``build_seed`` (None: no build seed
    in the key): ``purpose`` ``"run"`` (a levelling or walking run on the twin) or
    ``"calibration"`` (``hexopt calibrate --sim``), ``default_rng([seed, build_seed, tag])``."""
    tag = _CONDITION_STREAMS[purpose]
    if seed is None:
        return np.random.default_rng(np.random.SeedSequence().spawn(1)[0])
    return np.random.default_rng([*seed_key(seed, build_seed), tag])


def seed_key(seed: int, build_seed=None) -> list:
    """The entropy a run's conditions are drawn from: ``[seed]``, or ``[seed, build_seed]``
    for a robot as built (each robot its own conditions under the same run seed)."""
    return [int(seed)] + ([] if build_seed is None else [int(build_seed)])


@dataclass(frozen=True)
class AsBuilt:
    """One physical robot: the model's robot with one draw of every imperfection.

    Build it with :func:`draw` (or :meth:`ideal`); the twin (:class:`hexopt.sim.Twin`) runs
    its physics on it, the solver never sees it. Arrays are read-only NumPy arrays.

    Attributes
    ----------
    build_seed : int or None
        The seed it was drawn from (None: the robot as drawn, :meth:`ideal`).
    spec : AsBuiltSpec
    servo_offset : numpy.ndarray, shape (12,) (18 for 3-DOF legs)
        Angle error at each servo's neutral pulse, rad (``model.servos`` order: hip, knee per
        leg; coxa, femur, tibia per 3-DOF leg).
    servo_gain : numpy.ndarray, shape (12,) (18)
        Actual / nominal angle per µs of each servo. Actual angle for pulse p:
        ``neutral + offset + gain · (nominal(p) − neutral)``, nominal = the model's calibration.
    accel_offset : numpy.ndarray, shape (3,)
        Zero-g offset at 25 °C, IMU axes, m/s².
    accel_scale : numpy.ndarray, shape (3, 3)
        Reading = ``accel_scale @ specific force + offset``: 1 + sensitivity error on the
        diagonal, cross-axis sensitivities off it.
    accel_tempco : numpy.ndarray, shape (3,)
        Zero-g drift, m/s² per °C.
    gyro_tempco : numpy.ndarray, shape (3,)
        Zero-rate drift, rad/s per °C.
    gyro_scale : numpy.ndarray, shape (3, 3)
        Rate reading = ``gyro_scale @ angular velocity + bias``: 1 + sensitivity error on the
        diagonal, cross-axis sensitivities off it.
    plate_tilt : numpy.ndarray, shape (3, 3)
        Rotation from the plate underside's frame to the body frame: the underside's normal
        is ``plate_tilt[:, 2]`` in body axes (what a stand under the body aligns with up).
    imu_misalignment : numpy.ndarray, shape (3, 3)
        Rotation from the IMU's actual axes to its axes as the model says: the IMU as mounted
        is ``model.imu_rotation @ imu_misalignment`` (IMU axes → body axes).
    linkages : tuple of Linkage (SerialLinks for 3-DOF legs)
        Each leg's linkage as cut (``model.leg_names`` order); a 3-DOF leg's links.
    hip_positions : numpy.ndarray, shape (6, 3)
        Each hip frame origin as drilled (a 3-DOF leg's coxa mount), body frame, m.
    com_offset : numpy.ndarray, shape (3,)
        The body's centre of mass from its centre, body frame, m.
    """

    build_seed: int | None
    spec: AsBuiltSpec
    servo_offset: np.ndarray
    servo_gain: np.ndarray
    accel_offset: np.ndarray
    accel_scale: np.ndarray
    accel_tempco: np.ndarray
    gyro_tempco: np.ndarray
    imu_misalignment: np.ndarray
    linkages: tuple
    hip_positions: np.ndarray
    com_offset: np.ndarray
    gyro_scale: np.ndarray = field(default_factory=lambda: np.eye(3))
    plate_tilt: np.ndarray = field(default_factory=lambda: np.eye(3))
    leg_names: tuple = field(default=("LF", "LM", "LR", "RF", "RM", "RR"))
    #: Each PCA9685 board's clock error, a fraction (board order; empty for a Maestro): the
    #: board runs at ``oscillator_hz · (1 + error)``.
    board_clock_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: The host computer's clock error, a fraction: its timestamps run ``1 + error`` times
    #: true time (what a probe times the boards' frames by).
    host_clock_error: float = 0.0
    #: The MPU-6050's factory self-test trim, the bytes its SELF_TEST_X, _Y, _Z, _A registers
    #: (0x0D-0x10) read: this chip's fingerprint (:func:`draw_self_test`).
    imu_self_test: tuple = (0, 0, 0, 0)
    #: Each servo's full dead band, µs (``model.servos`` order): the spec's ``deadband_us``
    #: for every servo in the standard family, its own in the validation family
    #: (:func:`_with_validation_figures`); empty: every servo the spec's figure.
    servo_deadband_us: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: Each IMU axis's quadratic zero-g drift, m/s² per °C² (zero in the standard family).
    accel_tempco2: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v.setflags(write=False)

    @classmethod
    def ideal(cls, model) -> "AsBuilt":
        """The robot as drawn (``--ideal``): every error zero, rigid band-edge servos."""
        return draw(model, None, AsBuiltSpec.perfect())

    # -- servos ---------------------------------------------------------------------------

    @property
    def knee_gain(self) -> dict:
        """Knee gains by leg (actual / nominal angle change)."""
        return {n: float(self.servo_gain[2 * i + 1]) for i, n in enumerate(self.leg_names)}

    @property
    def knee_offset_deg(self) -> dict:
        """Knee offsets by leg, ° (angle error at the servo's neutral pulse)."""
        return {n: math.degrees(self.servo_offset[2 * i + 1]) for i, n in enumerate(self.leg_names)}

    # -- IMU ------------------------------------------------------------------------------

    def imu_rotation(self, model) -> np.ndarray:
        """The IMU as mounted: IMU axes → body axes (3, 3)."""
        return model.imu_rotation @ self.imu_misalignment

    def accel_reading(self, model, up_body, temperature_c: float) -> np.ndarray:
        """What the (noise-free, unquantised) accelerometer reads at rest, m/s², IMU axes,
        when gravity-up in the body frame is ``up_body`` and the die is at ``temperature_c``."""
        f = STANDARD_GRAVITY * self.imu_rotation(model).T @ tilt.unit(up_body)
        return self.accel_scale @ f + self.accel_offset_at(temperature_c)

    def accel_offset_at(self, temperature_c: float) -> np.ndarray:
        """Zero-g offset at die temperature ``temperature_c`` (°C), IMU axes, m/s²: linear in
        the temperature's distance from 25 °C, plus the validation family's quadratic term."""
        dt = temperature_c - REFERENCE_TEMPERATURE_C
        return self.accel_offset + self.accel_tempco * dt + self.accel_tempco2 * dt * dt

    def deadband_us(self, k: int) -> float:
        """Servo ``k``'s full dead band (``model.servos`` order), µs."""
        return float(self.servo_deadband_us[k]) if len(self.servo_deadband_us) else self.spec.deadband_us

    @property
    def family(self) -> str:
        """The build family this robot was drawn from (:func:`family_of`)."""
        return family_of(self.spec)

    def level_reading(self, model, temperature_c: float = REFERENCE_TEMPERATURE_C) -> tuple[float, float]:
        """The paper's (roll, pitch), rad, that this IMU reads when the body's z axis is
        vertical: the level reference ``hexopt calibrate`` must find."""
        return tilt.paper_roll_pitch(self.accel_reading(model, tilt.Z, temperature_c))

    def truth(self, model, temperature_c: float = REFERENCE_TEMPERATURE_C) -> dict:
        """The calibration report's ``truth``: ``imu_level_offset_deg`` [roll, pitch],
        ``knee_gain`` and ``knee_offset_deg`` by leg."""
        roll, pitch = self.level_reading(model, temperature_c)
        out = {"imu_level_offset_deg": [math.degrees(roll), math.degrees(pitch)]}
        if getattr(model, "leg_kind", None) == SERIAL_3DOF:
            return {**out, **self._serial_joint_truth(model)}
        return {**out, "knee_gain": self.knee_gain, "knee_offset_deg": self.knee_offset_deg}

    def _serial_joint_truth(self, model) -> dict:
        """``femur_gain``, ``femur_offset_deg``, ``tibia_gain``, ``tibia_offset_deg`` by leg of a
        3-DOF robot: its servos' own, the tibia's offset with its link's bend as cut (the foot
        off the tibia's line turns the foot as a tibia offset does: a_t = α − β − b)."""
        out = {}
        for k, joint in ((1, "femur"), (2, "tibia")):
            out[f"{joint}_gain"] = {n: float(self.servo_gain[3 * i + k]) for i, n in enumerate(self.leg_names)}
            out[f"{joint}_offset_deg"] = {
                n: math.degrees(self.servo_offset[3 * i + k]
                                + (self.linkages[i].tibia_bend - model.legs[i].links.tibia_bend if k == 2 else 0.0))
                for i, n in enumerate(self.leg_names)}
        return out

    # -- geometry -------------------------------------------------------------------------

    def foot_position(self, model, i: int, knee: float, hip: float) -> np.ndarray:
        """Tip of leg ``i`` (index in ``model.leg_names``) as built, body frame, m, for true
        joint angles (rad). A four-bar with FD ≠ EG (the validation family) is closed as
        built (:func:`hexopt.robot.fourbar.pose`: its foot bar turns with the thigh); with
        FD = EG the model's eqs. 3–9 bit for bit."""
        link, side, hip_position = self.linkages[i], model.legs[i].side, self.hip_positions[i]
        if getattr(model, "leg_kind", None) == SERIAL_3DOF or fourbar.is_parallelogram(link):
            return np.asarray(foot_position_expr(link, side, hip_position, knee, hip), float)
        v, w = fourbar.tip(link, knee)
        return np.asarray(planar_tip_in_body_expr(link, side, hip_position, v, w, hip), float)

    def feet(self, model, knees, hips) -> np.ndarray:
        """All six tips as built (6, 3), body frame, m."""
        return np.array([self.foot_position(model, i, float(k), float(h))
                         for i, (k, h) in enumerate(zip(knees, hips))])

    def serial_leg(self, model, i: int):
        """Leg ``i`` of a ``serial-3dof`` model as built: the model's
        :class:`~hexopt.robot.serial_leg.SerialLeg` with this robot's links (``linkages[i]``)
        and coxa mount (``hip_positions[i]``); its servo tables and limits are the model's."""
        return replace(model.legs[i], links=self.linkages[i],
                       mount_position=tuple(float(x) for x in self.hip_positions[i]))

    def arm_angle(self, i: int, knee: float) -> float:
        """Arm hinge angle β (rad, near π) of leg ``i`` as built for true knee θ (rad): the
        direction of the rocker's arm D->F, which the knee servo drives through A-B-C (eqs.
        3–5), whatever FD − EG; the bar E->G turns with it only in a parallelogram
        (:meth:`fourbar_pose`)."""
        return lk.wrap_near(float(lk.arm_angle(self.linkages[i], knee)), math.pi)

    def knee_from_arm(self, model, i: int, beta: float) -> float:
        """True knee angle θ (rad) of leg ``i`` as built whose rocker arm D->F is at β (rad)
        (eqs. 12–15 involve only the rocker: exact for FD ≠ EG too)."""
        lo, hi = model.legs[i].knee_limits
        return lk.wrap_near(float(lk.knee_from_arm(self.linkages[i], beta)), (lo + hi) / 2)

    def fourbar_pose(self, i: int, knee: float) -> fourbar.FourBarPose:
        """Leg ``i``'s four-bar as built at true knee θ (rad): the rocker at
        :meth:`arm_angle`, the bar E->G, the foot bar's turn and the tip, (v, w) frame."""
        return fourbar.pose(self.linkages[i], self.arm_angle(i, knee))


def _uniform(rng, half, shape=None):
    return rng.uniform(-1.0, 1.0, shape) * np.asarray(half, float)


def _random_rotation(rng, max_angle_rad: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(0.0, max_angle_rad)
    return tilt.axis_angle(axis, angle)


def _linkage_as_cut(link: lk.Linkage, rng, tol_m: float) -> lk.Linkage:
    """One leg's linkage with every length and pivot coordinate off by up to ``tol_m``.

    The rocker D-I-C is one part (DC = √(IC² + ID²) follows from its two hole offsets); here
    the parallelogram keeps FD = EG, so the foot bar F-G-H stays parallel to DE and its lean
    follows the direction of D − E, plus the foot hole's offset from the bar. (A mismatch δ
    turns the foot bar by ≈ δ/|DE| as the knee moves: the validation family draws one,
    :func:`_with_validation_figures`, and the twin closes that loop, :mod:`hexopt.robot.fourbar`;
    the standard family, whose robots the calibration describes, does not.)
    """
    d = lambda: float(_uniform(rng, tol_m))  # noqa: E731
    IC, ID = link.IC + d(), link.ID + d()
    EG = link.EG + d()
    GH = link.GH + d()
    D = (link.D[0] + d(), link.D[1] + d())
    E = (link.E[0] + d(), link.E[1] + d())
    drawn = math.atan2(link.D[0] - link.E[0], link.D[1] - link.E[1])
    built = math.atan2(D[0] - E[0], D[1] - E[1])
    foot = link.foot_angle + (built - drawn) + math.atan2(d(), GH)
    hip_offset = (link.hip_offset[0] + d(), link.hip_offset[1] + d())
    return replace(link, AB=link.AB + d(), BC=link.BC + d(), IC=IC, ID=ID, DC=math.hypot(IC, ID),
                   FD=EG, EG=EG, GH=GH, D=D, E=E, foot_angle=foot, hip_offset=hip_offset)


def _check_assembles(model, i: int, link: lk.Linkage) -> None:
    """The linkage as cut still works over the leg's knee range on the model's branch (the
    model loader's own geometry check)."""
    from hexopt.robot.model import _check_leg_geometry

    _check_leg_geometry(f"{model.path} (as built)", link, model.legs[i])


def draw(model, build_seed: int | None, spec: AsBuiltSpec = AS_BUILT) -> AsBuilt:
    """Draw one physical robot of ``model`` within ``spec``.

    Parameters
    ----------
    model : hexopt.Model
    build_seed : int or None
        Which robot; the same seed gives the same robot every time. None (only with a spec
        that draws nothing, :meth:`AsBuiltSpec.perfect`) labels the robot as drawn.
    spec : AsBuiltSpec

    Returns
    -------
    AsBuilt

    Raises
    ------
    hexopt.ModelError
        The tolerances are so large that a drawn linkage no longer assembles over its knee
        range (never with the default spec).

    Notes
    -----
    The servos get the model's stall torque (``[servos] stall_torque_Nm``: a model that
    declares stronger servos is built with them) and, when it gives one, its no-load speed
    (``[servos] speed_s_per_60deg``); the rest of the servo (dead band, proportional band,
    play) is the spec's.
    """
    if spec.stall_torque_nm != model.stall_torque:
        spec = replace(spec, stall_torque_nm=float(model.stall_torque))
    speed = getattr(model, "servo_speed_s_per_60deg", None)
    if speed is not None and spec.speed_s_per_60deg != speed:
        spec = replace(spec, speed_s_per_60deg=float(speed))
    key = (model.path, model.sha256, build_seed, spec)
    if key not in _DRAWN:
        robot = _with_board_clocks(_draw(model, build_seed, spec), model, build_seed, spec)
        robot = _with_validation_figures(robot, model, build_seed, spec)
        _DRAWN[key] = replace(robot, imu_self_test=draw_self_test(build_seed))
    return _DRAWN[key]


#: Robots drawn so far in this process: a draw is a pure function of its key (and checking
#: six linkages costs most of a second), the result is immutable.
_DRAWN: dict = {}


def _draw(model, build_seed, spec: AsBuiltSpec) -> AsBuilt:
    ss = np.random.SeedSequence([0 if build_seed is None else int(build_seed), BUILD_STREAM])
    # a fourth child for the gyro's scale and a fifth for the plate (added later: the first
    # three streams, and so every robot drawn before, stay as they were)
    r_servo, r_imu, r_geom, r_gyro, r_plate = (np.random.default_rng(s) for s in ss.spawn(5))
    n = len(model.servos)

    offset = _uniform(r_servo, math.radians(spec.servo_offset_deg), n)
    gain = 1.0 + _uniform(r_servo, spec.servo_gain_error, n)

    g = STANDARD_GRAVITY
    accel_offset = _uniform(r_imu, np.asarray(spec.accel_offset_mg) * 1e-3 * g, 3)
    scale = np.eye(3) + np.diag(_uniform(r_imu, spec.accel_sensitivity_error, 3))
    cross = _uniform(r_imu, spec.accel_cross_axis, (3, 3))
    scale += cross - np.diag(np.diag(cross))
    accel_tempco = _uniform(r_imu, np.asarray(spec.accel_offset_tempco_mg_per_c) * 1e-3 * g, 3)
    gyro_tempco = _uniform(r_imu, spec.gyro_bias_tempco_dps_per_c * DEG, 3)
    misalignment = _random_rotation(r_imu, math.radians(spec.imu_misalignment_deg))

    linkages, hips = _geometry(model, r_geom, spec)
    com = _uniform(r_geom, np.asarray(spec.com_offset_mm) * 1e-3, 3)
    gyro_scale = np.eye(3) + np.diag(_uniform(r_gyro, spec.gyro_sensitivity_error, 3))
    gyro_cross = _uniform(r_gyro, spec.gyro_cross_axis, (3, 3))
    gyro_scale += gyro_cross - np.diag(np.diag(gyro_cross))
    plate_axis = r_plate.uniform(-math.pi, math.pi)
    plate_tilt = tilt.axis_angle([math.cos(plate_axis), math.sin(plate_axis), 0.0],
                                 r_plate.uniform(0.0, math.radians(spec.plate_tilt_deg)))
    return AsBuilt(build_seed=build_seed, spec=spec, servo_offset=offset, servo_gain=gain,
                   accel_offset=accel_offset, accel_scale=scale, accel_tempco=accel_tempco,
                   gyro_tempco=gyro_tempco, imu_misalignment=misalignment,
                   linkages=tuple(linkages), hip_positions=hips, com_offset=com,
                   gyro_scale=gyro_scale, plate_tilt=plate_tilt, leg_names=tuple(model.leg_names))


def _geometry(model, r_geom, spec: AsBuiltSpec) -> tuple:
    """(each leg's links as cut, each hip or coxa mount (6, 3) as drilled, body frame, m):
    the rod linkage's (:func:`_linkage_as_cut`, checked to assemble) or a serial leg's
    (:func:`_serial_links_as_cut`), then the positions, from the geometry stream ``r_geom``."""
    tol = spec.link_tolerance_mm * 1e-3
    serial = getattr(model, "leg_kind", None) == SERIAL_3DOF
    linkages = []
    for i, leg in enumerate(model.legs):
        if serial:
            linkages.append(_serial_links_as_cut(leg.links, r_geom, tol) if tol > 0 else leg.links)
            continue
        link = _linkage_as_cut(model.linkage, r_geom, tol) if tol > 0 else model.linkage
        if tol > 0:
            _check_assembles(model, i, link)
        linkages.append(link)
    hips = np.array([leg.mount_position if serial else leg.hip_position for leg in model.legs], float)
    hips = hips + _uniform(r_geom, spec.hip_position_tolerance_mm * 1e-3, hips.shape)
    return linkages, hips


def _serial_links_as_cut(links, rng, tol_m: float):
    """A serial leg's links with each length (coxa, femur, tibia: axis to axis, the tibia to
    its tip) off by up to ``tol_m``, and the foot tip off the tibia's line by up to ``tol_m``
    (a bend of atan(d / L3) added to ``tibia_bend``). Out-of-plane offsets (a femur joint not
    in the coxa's radial plane) are not drawn: the coxa servo's neutral offset turns the
    whole leg by up to a degree already."""
    d = lambda: float(_uniform(rng, tol_m))  # noqa: E731
    coxa, femur, tibia = links.coxa + d(), links.femur + d(), links.tibia + d()
    return replace(links, coxa=coxa, femur=femur, tibia=tibia,
                   tibia_bend=links.tibia_bend + math.atan2(d(), tibia))


#: Tag of the PCA9685 boards' clock stream (its own, so every other figure of a robot stays as
#: it was drawn before the boards had clocks; ASCII "clock").
CLOCK_STREAM = 0x636C6F636B


def _with_board_clocks(robot: AsBuilt, model, build_seed, spec: AsBuiltSpec) -> AsBuilt:
    """``robot`` with each PCA9685 board's clock error, uniform in ±``spec.pca9685_clock_error``
    from ``SeedSequence([build_seed, BUILD_STREAM, CLOCK_STREAM])`` (none for a Maestro)."""
    boards = model.controller.boards if model.controller.kind == "pca9685" else 0
    rng = np.random.default_rng(np.random.SeedSequence(
        [0 if build_seed is None else int(build_seed), BUILD_STREAM, CLOCK_STREAM]))
    clocks = _uniform(rng, spec.pca9685_clock_error, boards)
    return replace(robot, board_clock_error=clocks,
                   host_clock_error=float(_uniform(rng, spec.host_clock_error, 1)[0]) if boards else 0.0)


#: Tag of the validation family's stream (its own, so that a validation robot's standard
#: figures are those of the standard robot of the same build seed; ASCII "valid").
VALIDATION_STREAM = 0x76616C6964


def _with_validation_figures(robot: AsBuilt, model, build_seed, spec: AsBuiltSpec) -> AsBuilt:
    """``robot`` with the validation family's per-build figures from
    ``SeedSequence([build_seed, BUILD_STREAM, VALIDATION_STREAM])``: each servo's dead band,
    each rod-linkage leg's FD − EG (FD = EG + m; a 3-DOF leg has no four-bar) and each axis's
    quadratic zero-g drift. With the standard family's zeros the robot is unchanged."""
    rng = np.random.default_rng(np.random.SeedSequence(
        [0 if build_seed is None else int(build_seed), BUILD_STREAM, VALIDATION_STREAM]))
    n = len(model.servos)
    deadbands = spec.deadband_us + _uniform(rng, spec.deadband_spread_us, n)
    mismatch = _uniform(rng, spec.fourbar_mismatch_mm * 1e-3, len(robot.linkages))
    tempco2 = _uniform(rng, spec.accel_offset_tempco2_mg_per_c2 * 1e-3 * STANDARD_GRAVITY, 3)
    linkages = robot.linkages
    if spec.fourbar_mismatch_mm > 0 and getattr(model, "leg_kind", None) != SERIAL_3DOF:
        linkages = tuple(replace(link, FD=link.EG + float(m)) for link, m in zip(linkages, mismatch))
    if spec.deadband_spread_us == 0:
        deadbands = np.zeros(0)
    return replace(robot, servo_deadband_us=deadbands, linkages=linkages, accel_tempco2=tempco2)


#: Tag of the MPU-6050's self-test trim stream (its own, so every other figure of a robot
#: stays as it was drawn before; ASCII "ident").
IDENTITY_STREAM = 0x6964656E74


def draw_self_test(build_seed) -> tuple:
    """The four SELF_TEST_X … SELF_TEST_A bytes (RM-MPU-6000A-00 §4.1) of this build's
    MPU-6050, from ``SeedSequence([build_seed, BUILD_STREAM, IDENTITY_STREAM])``: each axis's
    5-bit accelerometer (XA_TEST) and gyro (XG_TEST) trim uniform in 1…31 (0 is the register
    map's "no trim" case), packed as the chip packs them: register 0x0D-0x0F = ``A[4:2] << 5 |
    G[4:0]``, 0x10 = ``XA[1:0] << 4 | YA[1:0] << 2 | ZA[1:0]`` (bits 7:6 reserved, 0).
    [assumed] uniform: the datasheet gives the formula, not the trims' spread. The robot as
    drawn (``build_seed`` None) reads RM §3's reset value, all 0, like no drawn build."""
    if build_seed is None:
        return (0, 0, 0, 0)
    rng = np.random.default_rng(np.random.SeedSequence([int(build_seed), BUILD_STREAM, IDENTITY_STREAM]))
    accel, gyro = rng.integers(1, 32, 3), rng.integers(1, 32, 3)
    axes = tuple(int(a >> 2) << 5 | int(g) for a, g in zip(accel, gyro))
    low = int(accel[0] & 3) << 4 | int(accel[1] & 3) << 2 | int(accel[2] & 3)
    return (*axes, low)


def die_temperature(t_s, conditions: RunConditions, spec: AsBuiltSpec):
    """Die temperature (°C) at twin time ``t_s`` (s): ambient plus the power-on warm-up,
    ``ambient + rise · (1 − exp(−(powered_for + t) / τ))``; floats or arrays."""
    age = conditions.powered_for_s + np.asarray(t_s, float)
    if spec.warmup_time_constant_s == 0:
        return conditions.ambient_c + spec.warmup_rise_c + 0.0 * age
    return conditions.ambient_c + spec.warmup_rise_c * (1.0 - np.exp(-age / spec.warmup_time_constant_s))


class ArmToKnee:
    """Knee angle θ and the four-bar's ratio dθ/dβ of each leg as built, from its arm hinge
    angle β, fast enough for every physics step (a table of the exact linkage functions).

    The knee servo's torque reaches MuJoCo's arm hinge by virtual work, τ_β = τ_θ · dθ/dβ,
    and the hinge speed reaches the servo as ω_θ = dθ/dβ · β̇. The arm hinge's angle is the
    rocker's, β of D->F (:meth:`AsBuilt.arm_angle`): the hinge at E of the bar E->G, which turns
    with the rocker in a parallelogram, or the rocker's own hinge at D where the twin closes a
    four-bar with FD ≠ EG (:mod:`hexopt.sim.mjcf`); θ(β) is the A-B-C-D four-bar's alone in
    both, so the table is exact for either. The table samples
    :meth:`AsBuilt.knee_from_arm` on ``n`` points over the arm angles of the knee limits
    ± ``margin``; dθ/dβ is the table's central difference; both are interpolated linearly
    (error < 1e-5 rad in θ and < 3e-4 relative in dθ/dβ for the reference linkage at
    n = 401, a test checks). Tables are cached per (model file, build seed, spec).

    Parameters
    ----------
    model : hexopt.Model
    build : AsBuilt
    n : int, optional
    margin : float, optional
        Knee angles beyond the limits covered, rad.
    """

    _cache: dict = {}

    def __init__(self, model, build: AsBuilt, n: int = 401, margin: float = math.radians(8.0)):
        key = (model.path, model.sha256, build.build_seed, build.spec, n, margin)
        if build.build_seed is None or key not in self._cache:
            rows_q, rows_j, starts, steps = [], [], [], []
            for i, leg in enumerate(model.legs):
                lo, hi = leg.knee_limits
                b = sorted(build.arm_angle(i, k) for k in (lo - margin, hi + margin))
                grid = np.linspace(b[0], b[1], n)
                theta = np.array([build.knee_from_arm(model, i, x) for x in grid])
                rows_q.append(theta)
                rows_j.append(np.gradient(theta, grid))
                starts.append(grid[0])
                steps.append(grid[1] - grid[0])
            table = (np.array(rows_q), np.array(rows_j), np.array(starts), np.array(steps))
            if build.build_seed is not None:
                self._cache[key] = table
        else:
            table = self._cache[key]
        self.theta, self.ratio, self.beta0, self.dbeta = table
        # plain lists for the per-step look-up (NumPy's call overhead dominates on 6 numbers)
        self._rows = [(float(b0), 1.0 / float(db), t.tolist(), r.tolist())
                      for b0, db, t, r in zip(self.beta0, self.dbeta, self.theta, self.ratio)]
        self._last = n - 2

    def __call__(self, beta):
        """(θ, dθ/dβ), lists of 6 floats, for arm angles β (6,) rad (clamped to the table)."""
        theta, ratio = [], []
        last = self._last
        for b, (b0, inv, t, r) in zip(beta, self._rows):
            x = (b - b0) * inv
            i = int(x)
            i = 0 if i < 0 else (last if i > last else i)
            f = x - i
            theta.append(t[i] + (t[i + 1] - t[i]) * f)
            ratio.append(r[i] + (r[i + 1] - r[i]) * f)
        return theta, ratio
