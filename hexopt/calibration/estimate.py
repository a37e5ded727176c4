"""Nonlinear least squares for the calibration parameters, with 1σ and what is unobservable.

Each measurement is a pose's paper (roll, pitch), averaged while still, with its standard
error; the knees' random stop points inside their dead bands add to it (:func:`_whitening`).
The residuals are (measured − predicted) whitened by that 2×2 covariance for every measurement plus a weak prior
on each parameter (:data:`PRIOR_SIGMA`: what a builder's rough trim leaves), so that directions
the measurements cannot see stay at their prior instead of wandering. Solved by damped
Gauss-Newton (Levenberg-Marquardt) on the Jacobian of the CasADi kinematics
(:mod:`hexopt.calibration.observation` through CasADi's automatic differentiation), or — on
the robot, where CasADi is not installed — central differences on the same float path.

The floor is read under the feet (:func:`pose_floors`): a pose whose feet slid to another
patch of it gets a floor tilt of its own, which the reversal's two headings measure, so a bump
under feet that moved does not pass for the robot's errors.

The covariance is the inverse of JᵀJ (priors included); a combination of the reported
parameters (:func:`reported`) whose posterior σ is still more than :data:`UNOBSERVED_RATIO` of
its prior σ is reported as not observed by the measurements, its terms in units of their
prior σ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hexopt.calibration import handling
from hexopt.calibration import observation as ob
from hexopt.calibration import serial_observation as so
from hexopt.errors import HexoptError
from hexopt.robot.servo import PCA9685_OSCILLATOR_TOLERANCE

#: What the calibration does, written into every calibration file (``method``): the plan and
#: the fit. Change it with the method; the twin benchmark remakes a cached calibration whose
#: ``method`` is another.
METHOD = ("reversal at two headings with the body on a stand, then on the feet over a planned set "
          "of poses (feet on level planes at three stance heights and on tilted planes); nonlinear "
          "least squares on the model's kinematics with compliant knees, the feet's height and "
          "linkage errors, the plate's tilt and the accelerometer's tilt sensitivity; the "
          "compliance's prior from the model's servos; the level reference's temperature coefficient "
          "from each measurement's die temperature; the floor's tilt of its own under each pose whose "
          "feet slid, from the reversal")
#: The 3-DOF robot's :data:`METHOD` (:func:`method_of`).
SERIAL_METHOD = ("reversal at two headings with the body on a stand, then on the feet with the body raised, "
                 "lowered, tilted and shifted over them and each leg lifted in turn, each foot lifted and "
                 "set down again after every move; nonlinear least squares on the model's serial "
                 "kinematics with compliant joints, the feet's height and the femurs' and tibias' lengths, "
                 "the plate's tilt and the accelerometer's tilt sensitivity; the level reference's "
                 "temperature coefficient from each measurement's die temperature")
#: The 3-DOF robot's :data:`METHOD` on PCA9685 boards, whose clocks the fit finds: no leg lifted
#: to be measured on five feet; every foot set down anew after each move, as on the Maestro
#: (:class:`hexopt.calibration.procedure._SerialPoses`).
SERIAL_CLOCK_METHOD = ("reversal at two headings with the body on a stand, then on the feet with the body raised, "
                       "lowered, tilted and shifted over them, each foot lifted and set down again after every "
                       "move; nonlinear least squares on the model's serial kinematics with compliant joints, "
                       "the feet's height and the femurs' and tibias' lengths, the plate's tilt, the "
                       "accelerometer's tilt sensitivity and each PCA9685 board's clock; the level "
                       "reference's temperature coefficient from each measurement's die temperature")
#: Position error at which an analog servo's amplifier reaches full drive, rad: its closed-loop
#: stiffness at the shaft is the stall torque over it (the model's ``[servos] stall_torque_Nm``:
#: 0.294 N·m for the HS-311 class, 2.7 N·m/rad; 0.755 N·m for the HS-645MG, 6.9 N·m/rad). The
#: prior of the compliance κ = weight / stiffness is centred on it (±50 %). [assumed] 6.3°, the
#: figure the twin's servos are built with (:class:`hexopt.sim.as_built.AsBuiltSpec`).
PROPORTIONAL_BAND_RAD = math.radians(6.3)
#: Relative 1σ of that prior.
COMPLIANCE_PRIOR_RELATIVE = 0.5
#: Prior 1σ per parameter: level reference 3° (zero-g offsets ±50 mg are up to 2.9°, plus
#: mounting), knee gains 5 %, knee offsets 2° (a rough trim on the Maestro), floor slope 2°,
#: compliance (set by :func:`prior`), centre of mass 5 mm (a builder who balanced the body by
#: eye), the accelerometer's tilt sensitivity (MPU-6050 datasheet §6.2: ±3 % per axis, so
#: X/Z and Y/Z ratios of 2.4 % 1σ; cross-axis ±2 %, 1.2 % 1σ), each foot's height by its hip
#: hole (:data:`HIP_HEIGHT_TOLERANCE_M`) and each linkage error (:data:`LINK_TOLERANCE_M`),
#: both as uniform tolerances (1σ = tolerance / √3).
HIP_HEIGHT_TOLERANCE_M = 0.5e-3   # hand-drilled body plate
LINK_TOLERANCE_M = 0.2e-3         # laser-cut parts: hole position and kerf
#: The stand step: the stand's top slope 2° (a box on a workshop floor); the plate underside's
#: tilt against the body frame, as a stand under its middle sees it, at most
#: :data:`PLATE_TILT_TOLERANCE_RAD` (0.1 mm of warp, burr or paint over the ~120 mm a stand's top
#: covers), 1σ = tolerance / √3 per axis.
PLATE_TILT_TOLERANCE_RAD = math.radians(0.05)
PRIOR_SIGMA = np.array([math.radians(3.0)] * 2 + [0.05] * 6 + [math.radians(2.0)] * 6
                       + [math.radians(2.0)] * 2 + [math.nan, 0.005, 0.005]
                       + [0.024, 0.012, 0.012, 0.024]
                       + [HIP_HEIGHT_TOLERANCE_M / math.sqrt(3)] * ob.N_LEGS
                       + [LINK_TOLERANCE_M / math.sqrt(3)] * (ob.N_LEGS * ob.N_LINK)
                       + [math.radians(2.0)] * 2 + [PLATE_TILT_TOLERANCE_RAD / math.sqrt(3)] * 2)
#: The 3-DOF layout's prior 1σ (:mod:`hexopt.calibration.serial_observation`): the same
#: figures where the parameter is the same; each femur's and tibia's gain 5 % and offset 2° (a
#: builder's trim of the horns, as the knees'); each foot's height by its coxa mount's hole and
#: each femur's and tibia's length as cut (both :data:`HIP_HEIGHT_TOLERANCE_M`: 3D-printed or
#: acrylic parts drilled by hand, the tolerance the twin builds them with).
SERIAL_PRIOR_SIGMA = np.array([math.radians(3.0)] * 2 + [0.05] * 12 + [math.radians(2.0)] * 12
                              + [math.radians(2.0)] * 2 + [math.nan, 0.005, 0.005]
                              + [0.024, 0.012, 0.012, 0.024]
                              + [HIP_HEIGHT_TOLERANCE_M / math.sqrt(3)] * so.N_LEGS
                              + [HIP_HEIGHT_TOLERANCE_M / math.sqrt(3)] * (so.N_LEGS * len(so.LINKS))
                              + [math.radians(2.0)] * 2 + [PLATE_TILT_TOLERANCE_RAD / math.sqrt(3)] * 2)
#: Prior 1σ of the tilt sensitivity's diagonal once the accelerometer's magnitude at rest is
#: known (:func:`tilt_gain_prior`): the horizontal axis's own sensitivity, MPU-6050 §6.2 ±3 %
#: as a uniform tolerance.
TILT_GAIN_PRIOR_SIGMA = 0.03 / math.sqrt(3)


def tilt_gain_prior(magnitudes) -> float | None:
    """The tilt sensitivity's diagonal as the accelerometer's magnitude at rest gives it: a
    tilt reads as a horizontal axis over the vertical one
    (:func:`~hexopt.calibration.observation.paper_roll_pitch`), so the vertical axis's scale and
    zero-g offset together (the |a| / 1 g at rest, ``m``) scale every tilt by 1 / m: the
    diagonal's ``1 − m``, with the horizontal axis's own sensitivity left
    (:data:`TILT_GAIN_PRIOR_SIGMA`). The vertical axis's zero-g offset is the larger part
    (MPU-6050 §6.2: ±80 mg on Z, up to ±8 % of every tilt, where its sensitivity is ±3 %):
    without it the diagonal's prior is the sensitivities' 2.4 %, half the spread a drawn IMU
    has. ``magnitudes``: the recording's still windows (``(|a| / 1 g, standard error,
    direction)``, :attr:`hexopt.calibration.procedure.Recording.magnitudes`; every calibration
    pose is within a few degrees of level); None with fewer than two."""
    if magnitudes is None or len(magnitudes) < 2:
        return None
    return 1.0 - float(np.mean([w[0] for w in magnitudes]))


#: Prior 1σ of each PCA9685 board's clock error (:data:`hexopt.calibration.observation.CLOCK`):
#: its internal oscillator's ±5 % (:data:`hexopt.robot.servo.PCA9685_OSCILLATOR_TOLERANCE`) as a
#: uniform tolerance.
CLOCK_PRIOR_SIGMA = PCA9685_OSCILLATOR_TOLERANCE / math.sqrt(3)
#: Prior 1σ of the level reference's temperature coefficient, per axis (paper roll, pitch),
#: rad/°C: the datasheet's zero-g drift (MPU-6050 §6.2: ±35 mg over 0–70 °C on X and Y,
#: :data:`hexopt.calibration.file.ZERO_G_TEMPCO_MG_PER_C`, 0.5 mg/°C ≈ 0.029°/°C) taken as
#: the 1σ, not as a uniform's bound: the datasheet's figures are typical, not limits, and a
#: calibration whose measurements cannot see the coefficient then states the datasheet's drift
#: as its own (the runner's drift bound stays what it was without the coefficient).
TEMPCO_PRIOR_SIGMA = 0.5e-3
#: Prior 1σ of the floor's tilt under a pose whose feet slid, relative to the first pose's (the
#: floor slope), per axis, rad (:func:`pose_floors`): as free as the floor's slope itself; the
#: reversal measures it (it turns with the heading, the robot's errors do not).
POSE_FLOOR_PRIOR_SIGMA = math.radians(2.0)
#: Feet that would have to slide more than this on the floor from the first floor pose's
#: (after the body's best horizontal turn and shift, :func:`_slide`), m, stand on another
#: patch of it (:func:`pose_floors`): a hobby robot's rubber foot touches a patch some
#: millimetres across. The rod-linkage plan's poses move the feet 0–0.7 mm, but its stroke's
#: ends 7.5–8 mm.
FOOTPRINT_SLIDE_M = 0.002
#: The fit's rms whitened residual above which its model does not describe the robot
#: (:func:`check_fit`), σ. A fit that describes it lands near 1 (the reference robots as built
#: 0.8–1.2); with 60–140 residuals an rms of 2 has a chance far below 1e-6 from noise alone.
RESIDUAL_GATE = 2.0
#: A direction whose posterior σ exceeds this fraction of its prior σ is "not observed".
UNOBSERVED_RATIO = 0.5
MAX_ITERATIONS = 200
#: A fit step that lowers χ² by less than this has converged, whatever χ² is: the likelihood
#: changes by a twentieth of a percent, no estimate by a measurable part of its σ.
CHI2_STEP = 1e-3


def layout(model):
    """The measurement model of ``model``'s leg kind, a module with one interface (the
    parameter layout's slices, ``nominal_parameters``, ``parameter_names``, ``stand_reading``):
    :mod:`hexopt.calibration.observation` for rod-linkage legs,
    :mod:`hexopt.calibration.serial_observation` for 3-DOF ones."""
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    return so if getattr(model, "leg_kind", None) == SERIAL_3DOF else ob


#: What :func:`method_of` adds for a model whose boards' clocks are timed on GPIO lines first
#: (``[controller] clock_probes``): the fit's clocks then are relative to the timed ones.
PROBED_CLOCK_METHOD = ("; each PCA9685 board's clock timed on a GPIO line before the first pose, the boards "
                       "run at it and the fit's clock held to it within the timing's 1 sigma")


#: What every :func:`method_of` ends with: the tilt sensitivity's prior (:func:`tilt_gain_prior`).
TILT_GAIN_METHOD = "; the tilt sensitivity's diagonal prior from the accelerometer's magnitude at rest"
#: What every leg kind's :func:`method_of` ends with: the stated 1σ carries what the fit takes as
#: exact (:mod:`hexopt.calibration.handling`).
HANDLING_METHOD = "; the stated 1 sigma with a person's turns between placements and the plate's seat on the stand"


def method_of(model) -> str:
    """What the calibration of ``model``'s leg kind does (the file's ``method``)."""
    probed = PROBED_CLOCK_METHOD if getattr(getattr(model, "controller", None), "clock_probes", ()) else ""
    if layout(model) is not so:
        return METHOD + probed + TILT_GAIN_METHOD + HANDLING_METHOD
    return ((SERIAL_CLOCK_METHOD if ob.clock_boards(model) else SERIAL_METHOD) + probed + TILT_GAIN_METHOD
            + HANDLING_METHOD)


def default_prior_sigma(model) -> np.ndarray:
    """:data:`PRIOR_SIGMA`, or :data:`SERIAL_PRIOR_SIGMA` for a 3-DOF ``model``."""
    return SERIAL_PRIOR_SIGMA if layout(model) is so else PRIOR_SIGMA


def check_fit(model, est: "Estimate") -> None:
    """Refuse a fit whose rms residual exceeds :data:`RESIDUAL_GATE`: the measurements are not
    what the model of ``model``'s robot predicts (a geometry the model file does not describe,
    or — on PCA9685 boards — a clock so far off that the legs it turns drag their feet when the
    body moves), so its corrections would mislead.

    Raises
    ------
    CalibrationError
        One line: the residual, the gate, and what to check.
    """
    if est.rms_residual <= RESIDUAL_GATE:
        return
    hint = ("check the model file against the robot (docs/calibration.md, \"When the fit does not "
            "describe the robot\")")
    if ob.clock_boards(model):
        hint += ("; on PCA9685 boards a clock several % off turns every joint on its board "
                 "(docs/calibration.md, \"3-DOF legs on PCA9685 boards\")")
    raise CalibrationError(f"the calibration's model does not describe this robot: its fit leaves "
                           f"{est.rms_residual:.1f} sigma rms of residual (at most {RESIDUAL_GATE:g}); "
                           f"nothing written: {hint}")


def reported(model) -> np.ndarray:
    """The parameters the calibration reports, among which the unobserved combinations are
    named: the level reference, the fitted joints' gains and offsets, and each PCA9685 board's
    clock error of ``model``."""
    lay = layout(model)
    base = np.r_[np.arange(lay.LEVEL.start, lay.LEVEL.stop), np.arange(lay.GAIN.start, lay.GAIN.stop),
                 np.arange(lay.OFFSET.start, lay.OFFSET.stop)]
    return np.r_[base, lay.CLOCK + np.arange(ob.clock_boards(model))].astype(int)


class CalibrationError(HexoptError):
    """The calibration cannot be computed (too few measurements, diverging fit, bad file)."""


@dataclass(frozen=True)
class Measurement:
    """One pose's reading: commanded knees/hips (rad), heading (rad), the paper (roll, pitch)
    read (rad), the standard error of each (rad), and the feet on the floor; ``on_stand``: the
    body rested on a stand, legs in the air (the knees and support then play no part)."""

    knees: np.ndarray | None
    hips: np.ndarray | None
    heading: float
    roll: float
    pitch: float
    stderr: float
    support: tuple[bool, ...] = (True,) * 6
    on_stand: bool = False
    #: A 3-DOF robot's commanded (coxa, femur, tibia) per leg, (6, 3) rad (``knees`` and
    #: ``hips`` then None).
    joints: np.ndarray | None = None
    #: The IMU's die temperature while the reading was averaged (TEMP_OUT), °C; NaN: unknown
    #: (the fit then has no temperature coefficient, :func:`estimate`).
    temperature_c: float = math.nan

    def predicted(self, model, theta):
        """What the measurement model of ``model``'s leg kind (:func:`layout`) predicts for it:
        (roll, pitch), rad, floats or symbols."""
        if self.on_stand:
            return layout(model).stand_reading(model, self.heading, theta)
        if self.joints is not None:
            return so.predicted_reading(model, self.joints, self.heading, theta, self.support)
        return ob.predicted_reading(model, self.knees, self.hips, self.heading, theta, self.support)


@dataclass(frozen=True)
class Estimate:
    """The fitted parameters (:data:`hexopt.calibration.observation.PARAMETERS` layout), their
    1σ, the unobserved combinations (one string each) and the fit's rms residual (σ units)."""

    theta: np.ndarray
    sigma: np.ndarray
    covariance: np.ndarray
    unobserved: tuple[str, ...]
    rms_residual: float
    iterations: int
    #: Where ``theta`` keeps the level reference's temperature coefficient (roll, pitch, rad/°C:
    #: the reading's level reference is ``level + c (T − temperature_c)``), None when the fit
    #: has none (a measurement without its temperature).
    tempco_index: int | None = None
    #: The temperature the level reference is fitted at (the measurements' median), °C.
    temperature_c: float = math.nan
    #: How many poses stood on a floor tilt of their own, their feet slid from the first's
    #: (:func:`pose_floors`; their tilts follow the temperature coefficient in ``theta``).
    own_floors: int = 0
    #: The part of ``covariance`` the builder's handling adds (the turns between placements
    #: and the plate's seat on the stand, :mod:`hexopt.calibration.handling`); ``sigma`` and
    #: ``covariance`` carry it, the unobserved combinations are the data's alone.
    handling: np.ndarray | None = None

    @property
    def fit_sigma(self) -> np.ndarray:
        """Each parameter's 1σ from the data and the priors alone: :attr:`sigma` without the
        handling's part (what the noise model claims, for data without the hands' errors)."""
        cov = self.covariance if self.handling is None else self.covariance - self.handling
        return np.sqrt(np.maximum(np.diag(cov), 0.0))

    @property
    def tempco(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(c, 1σ)``, each (2,) rad/°C (paper roll, pitch), or None without the coefficient."""
        if self.tempco_index is None:
            return None
        k = slice(self.tempco_index, self.tempco_index + 2)
        return self.theta[k], self.sigma[k]

    def level_at(self, layout_level: slice, temperature_c: float) -> tuple[np.ndarray, np.ndarray]:
        """The level reference at ``temperature_c`` (°C) and its 1σ, each (2,) rad:
        ``level + c (T − temperature_c)`` with the covariance of the two; the fitted level
        itself without the coefficient. ``layout_level``: the layout's ``LEVEL`` slice."""
        level = np.array(self.theta[layout_level], float)
        if self.tempco_index is None:
            return level, np.array(self.sigma[layout_level], float)
        d = temperature_c - self.temperature_c
        out, sig = level.copy(), np.zeros(2)
        for a in range(2):
            i, k = layout_level.start + a, self.tempco_index + a
            out[a] += self.theta[k] * d
            c = self.covariance
            sig[a] = math.sqrt(max(c[i, i] + 2 * d * c[i, k] + d * d * c[k, k], 0.0))
        return out, sig


def fitted_joints(model) -> tuple[str, ...]:
    """The joints the calibration fits on each leg of ``model``: the knee, or a 3-DOF leg's
    femur and tibia (:data:`hexopt.calibration.serial_observation.JOINTS`)."""
    return so.JOINTS if layout(model) is so else ("knee",)


def stop_point_sigma(servo) -> float:
    """1σ of ``servo``'s stop point inside its dead band, rad: an analog servo stops anywhere
    within ± half its dead band of the command on each move (uniform: half-width / √3)."""
    return servo.deadband_us / 2 / math.sqrt(3) / servo.us_per_rad


def _stop_points(model) -> list[tuple[int, int, float]]:
    """(offset parameter, leg, stop-point 1σ rad) of every fitted joint of ``model``
    (:func:`fitted_joints`, :func:`stop_point_sigma`)."""
    lay = layout(model)
    return [(lay.offset_index(joint, i), i, stop_point_sigma(leg.servo(joint)))
            for joint in fitted_joints(model) for i, leg in enumerate(model.legs)]


def _reading(model, m: Measurement, theta, tail: "_Tail", floor: int | None = None):
    """What ``m`` reads by the fit's parameters ``theta`` (a list, floats or symbols): the
    leg kind's model on the layout's parameters (``theta[:tail.start]``), its floor slope plus
    the tilt of its pose's own floor at ``theta[floor:floor + 2]`` (None: the first pose's),
    plus the level reference's change with the die temperature,
    ``c (T − t_ref)`` per axis (``c`` at ``theta[tail.tempco:tail.tempco + 2]``; nothing
    without it)."""
    base = list(theta[:tail.start])
    if floor is not None:
        k = layout(model).SLOPE.start
        base[k], base[k + 1] = base[k] + theta[floor], base[k + 1] + theta[floor + 1]
    roll, pitch = m.predicted(model, base)
    if tail.tempco is None:
        return roll, pitch
    d = m.temperature_c - tail.t_ref
    return roll + theta[tail.tempco] * d, pitch + theta[tail.tempco + 1] * d


@dataclass(frozen=True)
class _Tail:
    """Where the fit keeps what follows the layout's parameters: ``start`` the first index
    after them, ``tempco`` the temperature coefficient's (None: none; fitted at ``t_ref`` °C),
    ``floors`` each measurement's own-floor index (:func:`_reading`), or None."""

    start: int
    tempco: int | None = None
    t_ref: float = math.nan
    floors: tuple = ()


def _feet_xy(model, m: Measurement) -> np.ndarray:
    """(6, 2): the commanded feet of floor measurement ``m``, body frame, m, as drawn
    (:func:`hexopt.levelling.serial_path.feet_of`, :func:`hexopt.robot.kinematics.feet`)."""
    from hexopt.levelling.serial_path import feet_of
    from hexopt.robot import kinematics as kin

    feet = feet_of(model, m.joints) if m.joints is not None else kin.feet(model, m.knees, m.hips)
    return feet[:, :2]


def _slide(a, b) -> float:
    """How far (m) feet at ``a`` (n, 2) must slide on the floor to stand at ``b`` (n, 2, body
    frame): the largest distance left after the body's horizontal turn and shift that best
    carries ``a`` onto ``b`` (Kabsch) — feet the body merely moves over do not slide."""
    A, B = a - a.mean(axis=0), b - b.mean(axis=0)
    u, _, vt = np.linalg.svd(A.T @ B)
    R = u @ np.diag([1.0, float(np.sign(np.linalg.det(u @ vt)))]) @ vt
    return float(np.max(np.linalg.norm(A @ R - B, axis=1)))


def pose_floors(model, measurements) -> list:
    """Per measurement, the patch of floor its feet stand on: 0 the first floor pose's, shared
    by every pose whose supporting feet stand within :data:`FOOTPRINT_SLIDE_M` of it
    (:func:`_slide`); each pose farther, one of its own (1, 2, … in order; both headings of a
    pose share one, the reversal turning the robot on the same spot); None on the stand.

    The rod-linkage knees slide every foot 7.5–8 mm outwards or in between the plan's
    mid-stroke and its stroke's ends (the tip's arc), and a millimetre of bump under one foot
    tilts the body by about a tenth of a degree: those poses' floor gets a tilt of its own,
    which the two headings measure and the robot's parameters (read from their mean) do not
    share. The poses near the first keep one floor, whose heading differences also show the
    loaded feet's response to the slope.
    """
    first, keys, out = None, {}, []
    for m in measurements:
        if m.on_stand:
            out.append(None)
            continue
        xy, support = _feet_xy(model, m), np.asarray(m.support, bool)
        if first is None:
            first = (xy, support)
        both = support & first[1]
        if both.sum() >= 3 and _slide(first[0][both], xy[both]) <= FOOTPRINT_SLIDE_M:
            out.append(0)
            continue
        pose = m.joints if m.joints is not None else np.r_[m.knees, m.hips]
        key = (np.round(np.asarray(pose, float), 9).tobytes(), tuple(m.support))
        out.append(keys.setdefault(key, len(keys) + 1))
    return out


def _whitening(model, measurements, theta0, stop_points: bool = True):
    """Per measurement the (2, 2) matrix W with Wᵀ W = Σ⁻¹, Σ = the IMU's standard error² · I
    plus the tilt that the knees' random stop points give that pose (each knee's stop-point
    σ through ∂(roll, pitch)/∂θ_knee at ``theta0``): every move lands each knee somewhere new
    inside its dead band, so repeated poses scatter by more than the IMU's noise."""
    joints = _stop_points(model) if stop_points else []
    out = []
    for m in measurements:
        cov = np.eye(2) * m.stderr ** 2
        for k, i, sig in joints:
            if m.on_stand or not m.support[i] or sig == 0:
                continue
            h = 1e-5
            tp, tm = np.array(theta0, float), np.array(theta0, float)
            tp[k] += h
            tm[k] -= h
            j = (np.array(m.predicted(model, list(tp))) - np.array(m.predicted(model, list(tm)))) / (2 * h)
            cov += sig ** 2 * np.outer(j, j)
        out.append(np.linalg.inv(np.linalg.cholesky(cov)))
    return out


def _residual_functions(model, measurements, W, n: int, tail: _Tail):
    """r(θ) -> (r, J) for the measurement residuals whitened by ``W`` (:func:`_whitening`) over
    ``n`` parameters (what follows the layout's: ``tail``, :func:`_reading`), through CasADi
    when it is installed."""
    floors = tail.floors or (None,) * len(measurements)
    try:
        import casadi as ca
    except ImportError:
        ca = None
    if ca is not None:
        th = ca.SX.sym("theta", n)
        res = []
        for m, w, fl in zip(measurements, W, floors):
            roll, pitch = _reading(model, m, [th[i] for i in range(n)], tail, fl)
            e = (m.roll - roll, m.pitch - pitch)
            res += [w[0, 0] * e[0] + w[0, 1] * e[1], w[1, 0] * e[0] + w[1, 1] * e[1]]
        r = ca.vertcat(*res)
        f = ca.Function("calibration_residuals", [th], [r, ca.jacobian(r, th)])

        def rj(theta):
            r_, j_ = f(theta)
            return np.array(r_).ravel(), np.array(j_)
        return rj

    def r_of(theta):
        out = []
        for m, w, fl in zip(measurements, W, floors):
            roll, pitch = _reading(model, m, list(theta), tail, fl)
            out += list(w @ np.array([m.roll - roll, m.pitch - pitch]))
        return np.array(out)

    def rj(theta):
        r0 = r_of(theta)
        J = np.empty((r0.size, n))
        for k in range(n):
            h = 1e-6 * max(1.0, abs(theta[k]))
            tp, tm = theta.copy(), theta.copy()
            tp[k] += h
            tm[k] -= h
            J[:, k] = (r_of(tp) - r_of(tm)) / (2 * h)
        return r0, J
    return rj


def _describe(v: np.ndarray, names=ob.PARAMETERS) -> str:
    """A parameter combination (in units of each parameter's prior σ) as text: the terms
    with a weight of at least 0.2 of the largest."""
    v = v / np.abs(v).max()
    terms = [f"{w:+.2f}·{names[k]}" for k, w in enumerate(v) if abs(w) >= 0.2]
    return " ".join(terms)


def prior(model, prior_sigma=None) -> tuple[np.ndarray, np.ndarray]:
    """(mean, 1σ) of the priors: the robot as drawn, with the compliance of the model's servos
    carrying its mass (κ₀ = m g / (stall torque / :data:`PROPORTIONAL_BAND_RAD`), rad/m, 1σ
    :data:`COMPLIANCE_PRIOR_RELATIVE` of it; a 1σ given in ``prior_sigma`` wins), and each
    PCA9685 board's clock at nominal (1σ :data:`CLOCK_PRIOR_SIGMA`, unless ``prior_sigma``
    gives the clocks' too); ``prior_sigma`` by default the leg kind's
    (:func:`default_prior_sigma`)."""
    lay = layout(model)
    mean = np.array(lay.nominal_parameters(model))
    kappa0 = model.body_mass * 9.80665 / (model.stall_torque / PROPORTIONAL_BAND_RAD)
    mean[lay.COMPLIANCE] = kappa0
    sigma = np.array(default_prior_sigma(model) if prior_sigma is None else prior_sigma, float)
    if sigma.size == lay.N_PARAMS:
        sigma = np.r_[sigma, [CLOCK_PRIOR_SIGMA] * ob.clock_boards(model)]
    if not math.isfinite(sigma[lay.COMPLIANCE]):
        sigma[lay.COMPLIANCE] = COMPLIANCE_PRIOR_RELATIVE * kappa0
    return mean, sigma


def nominal_sag(model):
    """The knees' sag a model's robot has before any calibration: the compliance of standard
    servos carrying its mass (the prior of :func:`prior`), the centre of mass at the body's
    (:class:`hexopt.levelling.ground.Sag`)."""
    from hexopt.levelling.ground import Sag

    return Sag(compliance=float(prior(model)[0][layout(model).COMPLIANCE]), com_xy=(0.0, 0.0))


def _measured_priors(model, mean, sigma, magnitudes, clock):
    """:func:`prior`'s ``(mean, sigma)`` with what the recording measured before the fit: the
    tilt sensitivity's diagonal from the accelerometer's ``magnitudes`` at rest
    (:func:`tilt_gain_prior`), each PCA9685 board's clock error relative to its timed ``clock``
    (prior 0 ± the timing's relative 1σ)."""
    gain = tilt_gain_prior(magnitudes)
    if gain is not None:
        diag = [layout(model).IMU_SCALE.start + k for k in (0, 3)]  # E row-major: e00, e11
        mean[diag], sigma[diag] = gain, TILT_GAIN_PRIOR_SIGMA
    if clock is not None and ob.clock_boards(model):
        at = layout(model).CLOCK
        sigma[at:at + ob.clock_boards(model)] = clock.relative_sigmas()
    return mean, sigma


def estimate(model, measurements: list[Measurement], *, prior_sigma=None,
             stop_point_noise: bool = True, clock=None, magnitudes=None) -> Estimate:
    """Fit the calibration parameters to ``measurements``.

    ``magnitudes``: the recording's still windows' accelerometer magnitudes; given (two or
    more), the tilt sensitivity's diagonal prior is centred on what the magnitude at rest says
    (:func:`tilt_gain_prior`, 1σ :data:`TILT_GAIN_PRIOR_SIGMA`; unless ``prior_sigma`` is
    given), else on 0 with the datasheet's sensitivities alone.

    ``clock``: the boards' clocks as timed before the first pose, which the boards ran at
    (:class:`hexopt.calibration.clock_probe.ClockMeasurement`, the recording's ``clock``): each
    board's clock error is then relative to it, prior 0 ± the timing's relative 1σ (None: the
    nominal clock, ± :data:`CLOCK_PRIOR_SIGMA`).

    ``stop_point_noise``: count the knees' random stop points inside their dead bands as
    measurement noise (:func:`_whitening`; False: the IMU's standard error alone, for data
    without it).

    When every measurement carries its die temperature, the level reference is fitted as
    ``level + c (T − T_ref)`` per axis, ``T_ref`` the measurements' median temperature and
    ``c`` two more parameters after the layout's (and the boards' clocks), prior 0 ±
    :data:`TEMPCO_PRIOR_SIGMA` (:attr:`Estimate.tempco`). What tells ``c``: the level
    reference read at two temperatures, which the stand's reversal gives (twice, with a warm
    step between, :meth:`hexopt.calibration.procedure.Calibrator.run`); without a spread of
    temperature it stays at its prior.

    The compliance is kept ≥ 0 (a servo that pushes its foot down under load does not exist).

    Raises
    ------
    CalibrationError
        No measurements, a non-finite one, or the fit does not converge.
    """
    if not measurements:
        raise CalibrationError("no calibration measurements")
    for i, m in enumerate(measurements):
        if not all(math.isfinite(v) for v in (m.roll, m.pitch, m.stderr)) or m.stderr <= 0:
            raise CalibrationError(f"measurement {i}: not finite or no standard error")
    mean, sigma0 = _measured_priors(model, *prior(model, prior_sigma),
                                    magnitudes if prior_sigma is None else None, clock)
    kappa = layout(model).COMPLIANCE
    mean, sigma0, tail = _with_tail(model, measurements, mean, sigma0)
    W = _whitening(model, measurements, mean[:tail.start], stop_point_noise)
    rj = _residual_functions(model, measurements, W, len(mean), tail)
    w = 1.0 / sigma0

    def full(theta):
        r, J = rj(theta)
        return np.concatenate([r, w * (mean - theta)]), np.vstack([J, -np.diag(w)])

    theta = mean.copy()
    r, J = full(theta)
    cost, lam = float(r @ r), 1e-3
    for it in range(1, MAX_ITERATIONS + 1):
        H, gvec = J.T @ J, J.T @ r
        step = np.linalg.solve(H + lam * np.diag(np.diag(H)), -gvec)
        step[kappa] = max(step[kappa], -theta[kappa])  # κ ≥ 0
        r_new, J_new = full(theta + step)
        new_cost = float(r_new @ r_new)
        if new_cost < cost:
            theta, r, J, lam = theta + step, r_new, J_new, lam / 3
            # converged: the cost (χ²) falls by less than a millionth of itself or by less
            # than CHI2_STEP, or the step is a ten-thousandth of every parameter's prior σ.
            # (At 1e-9 the HS-645MG model's fit crept for 1374 Gauss-Newton steps along its
            # unobserved common knee offset, each 0.05σ and 1e-5 of χ², statistically nothing;
            # a validation robot's, 180 steps of 0.05–0.2σ zig-zagging down a curved valley at
            # 3e-4 of χ² each.)
            converged = (cost - new_cost < max(1e-6 * max(cost, 1.0), CHI2_STEP)
                         or float(np.abs(step / sigma0).max()) < 1e-4)
            cost = new_cost
            if converged or np.abs(step).max() < 1e-12:
                break
        else:
            lam *= 10
            if lam > 1e10:
                break
    else:
        raise CalibrationError(f"calibration fit did not converge in {MAX_ITERATIONS} iterations")
    cov = np.linalg.inv(J.T @ J)
    n_meas = 2 * len(measurements)
    own = sum(1 for g in set(tail.floors) if g is not None)
    # each own floor tilt takes up its pose's two heading differences, whatever the robot: the
    # rms is over the residuals that are left to tell whether the model describes it
    rms = math.sqrt(float(r[:n_meas] @ r[:n_meas]) / max(n_meas - 2 * own, 1))
    D = handling.nuisance_columns(measurements, J[:n_meas], layout(model).PLATE,
                                  _heading_columns(model, measurements, theta, tail, W))
    hand = handling.propagated(cov, J[:n_meas], D)
    return Estimate(theta=theta, sigma=np.sqrt(np.diag(cov + hand)), covariance=cov + hand,
                    unobserved=_unobserved(model, cov, w) + _unobserved_compliance(model, cov, w),
                    rms_residual=rms, iterations=it, tempco_index=tail.tempco, temperature_c=tail.t_ref,
                    own_floors=own, handling=hand)


def _heading_columns(model, measurements, theta, tail: "_Tail", W, step: float = 1e-4) -> np.ndarray:
    """(2 n,): each whitened residual's change per rad of its own measurement's heading at
    ``theta`` (central differences of :func:`_reading`; ``W`` the fit's whitening), for
    :func:`hexopt.calibration.handling.nuisance_columns`."""
    floors = tail.floors or (None,) * len(measurements)
    out = np.zeros(2 * len(measurements))
    th = [float(v) for v in theta]
    for i, (m, w, fl) in enumerate(zip(measurements, W, floors)):
        hi = np.array(_reading(model, replace(m, heading=m.heading + step), th, tail, fl), float)
        lo = np.array(_reading(model, replace(m, heading=m.heading - step), th, tail, fl), float)
        out[2 * i:2 * i + 2] = -(w @ (hi - lo)) / (2 * step)
    return out


def _with_tail(model, measurements, mean, sigma0):
    """``(mean, sigma0, tail)``: the prior with what follows the layout's parameters — the
    level reference's temperature coefficient when every measurement has its die temperature
    (``T_ref`` their median), then two floor tilts for each pose whose feet slid
    (:func:`pose_floors`, prior 0 ± :data:`POSE_FLOOR_PRIOR_SIGMA`) — and where they are
    (:class:`_Tail`)."""
    start, tempco, t_ref = mean.size, None, math.nan
    temps = [m.temperature_c for m in measurements]
    if all(math.isfinite(t) for t in temps):
        tempco, t_ref = mean.size, float(np.median(temps))
        mean, sigma0 = np.r_[mean, 0.0, 0.0], np.r_[sigma0, [TEMPCO_PRIOR_SIGMA] * 2]
    poses = pose_floors(model, measurements)
    own = max([g for g in poses if g is not None], default=0)
    floor0 = mean.size
    floors = tuple(None if not g else floor0 + 2 * (g - 1) for g in poses)
    mean, sigma0 = np.r_[mean, [0.0] * (2 * own)], np.r_[sigma0, [POSE_FLOOR_PRIOR_SIGMA] * (2 * own)]
    return mean, sigma0, _Tail(start, tempco, t_ref, floors)


def _unobserved_compliance(model, cov, w) -> tuple[str, ...]:
    """The knees' (joints') compliance when the data leave it near its prior (posterior σ above
    :data:`UNOBSERVED_RATIO` of the prior's), as one entry; else none. Apart from the reported
    parameters' combinations: the levelling's sag aim uses it ([load]), and the plan's poses
    barely load the feet unequally (docs/calibration.md, "What is left, and why")."""
    k = layout(model).COMPLIANCE
    ratio = math.sqrt(max(float(cov[k, k]), 0.0)) * float(w[k])
    if ratio <= UNOBSERVED_RATIO:
        return ()
    return (f"compliance (its posterior sigma {ratio:.2f} of its prior's: near the model's servos')",)


def _unobserved(model, cov, w) -> tuple[str, ...]:
    """Combinations of the reported parameters the data leave at their prior: eigenvectors of
    their prior-whitened (``w`` = 1 / prior σ) posterior covariance ``cov`` whose σ is still
    more than :data:`UNOBSERVED_RATIO` of the prior's, each as text."""
    rep = reported(model)
    white = cov[np.ix_(rep, rep)] * np.outer(w[rep], w[rep])
    vals, vecs = np.linalg.eigh(white)
    out = []
    for k in range(len(rep)):
        if math.sqrt(max(vals[k], 0.0)) > UNOBSERVED_RATIO:
            v = np.zeros(len(w))
            v[rep] = vecs[:, k]
            out.append(_describe(v, layout(model).parameter_names(model)))
    return tuple(out)
