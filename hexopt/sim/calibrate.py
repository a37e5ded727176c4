r"""``hexopt calibrate --sim``: the calibration procedure on the twin, behind the real drivers.

The twin stands on a floor that is not quite level (:data:`FLOOR_INCLINATION`, in a direction
drawn from the run seed), as a workshop floor is. First its body rests on a stand on that
floor (:class:`hexopt.sim.stand.Stand`, its top parallel to the floor, tall enough that the
legs hang free at the stance), then it stands on its feet. For each heading of each reversal
it is placed anew on the same spot turned by that heading (the same physical robot: the same
build seed), which is what a builder does by turning the robot by hand. The run seed of each
placement differs, as the stop points of its servos and the gyro's bias would; its IMU does
not power up again: it keeps the first placement's ambient temperature and warm-up, the time
since power-on running on through each turn or move (:data:`TURN_S`), as on a robot that
stays powered while the builder handles it. That first ambient temperature and time since
power-on come from the calibration's own stream
(:func:`hexopt.sim.as_built.conditions_rng`\ ``(seed, "calibration")``), not the levelling
runs': the same ``--seed`` no longer means the same temperature. (Drawing the second placement's temperature anew, as a
fresh twin run does, put the two halves of the reversal up to 12 °C apart: up to 0.3° of
zero-g drift between them, which the reversal then reads as the robot's own tilt.)

The validation family's handling (:attr:`~hexopt.sim.as_built.AsBuiltSpec.floor_unevenness_mm`,
``hand_turn_deg``, ``hand_spot_mm``, ``plate_reseat_deg``; all zero in the standard family,
whose placements are exactly as above): the floor has bumps
(:class:`hexopt.sim.terrain.UnevenFloor`, drawn once per calibration from
``SeedSequence([seed, build_seed, 0xCA1, FLOOR_STREAM])``: the same floor at every placement,
each robot its own), and each placement (:func:`draw_placements`, from
``SeedSequence([seed, build_seed, 0xCA1, HANDLING_STREAM])``) is
turned off its nominal heading by a hand turn, set down off the spot (the floor's bumps
shifted under the robot, which the twin keeps at its origin) and, on the stand, seats the
plate with an extra tilt (:func:`hexopt.sim.stand.reseated`). The procedure still believes
the nominal heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.calibration import plan as pl
from hexopt.calibration.procedure import Calibrator, Recording

#: The workshop floor's slope during calibration, rad (its direction is drawn per seed).
FLOOR_INCLINATION = math.radians(0.5)
#: Time the builder takes to turn the robot by 180°, or to move it from the stand to the floor, s.
#: [assumed]
TURN_S = 30.0
#: The placements, in order: (where, heading) — the stand's reversal, then the floor's.
PLACEMENTS = tuple(("stand", h) for h in pl.HEADINGS) + tuple(("floor", h) for h in pl.HEADINGS)
#: With the warm step (:func:`calibrate_on_twin`'s ``warm_step_s``): the stand's reversal once
#: more after it. Drawn after :data:`PLACEMENTS`, so those placings stay as they were.
WARM_PLACEMENTS = PLACEMENTS + tuple(("stand", h) for h in pl.HEADINGS)
#: Tag of the calibration's stream of hand placements (ASCII "hand"): its own, so the floor's
#: slope direction and every other draw stay as they were.
HANDLING_STREAM = 0x68616E64
#: Half the side of the calibration floor's height field, m (the robot stays at its spot).
FLOOR_HALF_M = 0.5


@dataclass(frozen=True)
class Placement:
    """One placing of the robot by hand (:data:`PLACEMENTS`, :func:`draw_placements`).

    Attributes
    ----------
    where : str
        ``"stand"`` or ``"floor"``.
    heading : float
        The nominal heading, rad: what the procedure believes.
    turn : float
        The hand turn: the heading's error, rad (the twin's yaw is the floor's plus
        ``heading + turn``).
    spot : tuple of 2 float
        Where the robot is set down from the spot, floor frame (x uphill), m.
    reseat : numpy.ndarray, shape (3, 3)
        The plate's extra tilt on the stand at this placing (:func:`hexopt.sim.stand.reseat_tilt`).
    """

    where: str
    heading: float
    turn: float
    spot: tuple
    reseat: np.ndarray


def draw_placements(seed: int, spec, placements=PLACEMENTS, build_seed=None) -> tuple:
    """The calibration's :class:`Placement` s, in ``placements`` order (:data:`PLACEMENTS`,
    or :data:`WARM_PLACEMENTS` with the warm step), for run seed
    ``seed`` of the robot built from ``build_seed`` (:func:`hexopt.sim.as_built.seed_key`) and
    the build family ``spec`` (:class:`~hexopt.sim.as_built.AsBuiltSpec`; None:
    the robot as drawn, no handling errors): per placement, in this order, the hand turn
    uniform in ±``hand_turn_deg``, the spot uniform in the disc of ``hand_spot_mm`` (radius
    √u, direction uniform) and the plate's re-seat (:func:`hexopt.sim.stand.reseat_tilt`),
    five draws each whatever the figures (zero: no error)."""
    from hexopt.sim.stand import reseat_tilt

    turn_max = 0.0 if spec is None else math.radians(spec.hand_turn_deg)
    spot_max = 0.0 if spec is None else 1e-3 * spec.hand_spot_mm
    reseat_max = 0.0 if spec is None else spec.plate_reseat_deg
    from hexopt.sim.as_built import seed_key

    rng = np.random.default_rng(np.random.SeedSequence([*seed_key(seed, build_seed), 0xCA1, HANDLING_STREAM]))
    out = []
    for where, heading in placements:
        turn = float(rng.uniform(-turn_max, turn_max))
        r, phi = spot_max * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        out.append(Placement(where, heading, turn, (r * math.cos(phi), r * math.sin(phi)),
                             reseat_tilt(rng, reseat_max)))
    return tuple(out)


def calibration_floor(seed: int, spec, build_seed=None):
    """The calibration's uneven floor's :class:`~hexopt.sim.terrain.Bumps` (the same at every
    placement), from ``SeedSequence([seed, build_seed, 0xCA1, FLOOR_STREAM])``; None for a
    flat floor (``spec`` None or its ``floor_unevenness_mm`` 0)."""
    from hexopt.sim.as_built import seed_key
    from hexopt.sim.terrain import FLOOR_STREAM, Bumps

    if spec is None or spec.floor_unevenness_mm <= 0:
        return None
    rng = np.random.default_rng(np.random.SeedSequence([*seed_key(seed, build_seed), 0xCA1, FLOOR_STREAM]))
    return Bumps.draw(rng, 1e-3 * spec.floor_unevenness_mm, FLOOR_HALF_M * math.sqrt(2.0) + 0.05)


def placement_twin(model, build, placement: Placement, floor_yaw: float, seed: int, stand, bumps=None):
    """The twin of one placement (:class:`Placement`): on the floor's slope
    (:data:`FLOOR_INCLINATION`, uphill ``floor_yaw`` + heading + hand turn from the robot's
    heading), on the stand or on its feet, on ``bumps`` (shifted by the spot) or the plane,
    the plate re-seated on the stand. ``seed``: the placement's run seed."""
    from hexopt.sim import Twin
    from hexopt.sim.stand import reseated
    from hexopt.sim.terrain import Plane, UnevenFloor

    yaw = floor_yaw + placement.heading + placement.turn
    on_stand = placement.where == "stand"
    if on_stand and build is not None and build.spec.plate_reseat_deg > 0:
        build = reseated(build, placement.reseat)
    floor = None if bumps is None else UnevenFloor(Plane(FLOOR_INCLINATION, yaw, FLOOR_HALF_M), bumps,
                                                   yaw, placement.spot)
    return Twin(model, inclination=FLOOR_INCLINATION, yaw=yaw, seed=seed, build=build,
                stand=stand if on_stand else None, terrain=floor)


def stance_feet(model) -> np.ndarray:
    """The feet (6, 3), body frame, m, at ``model``'s stance, either leg kind."""
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    if getattr(model, "leg_kind", None) == SERIAL_3DOF:
        from hexopt.robot.serial_leg import stance_joints
        from hexopt.levelling.serial_path import feet_of

        return feet_of(model, stance_joints(model))
    from hexopt.robot.kinematics import feet

    return feet(model, *model.stance())


def level_tempco_deg_per_c(model, build, temperature_c: float, step_c: float = 0.5) -> list:
    """The true level reference's temperature coefficient of ``build`` at ``temperature_c``
    (°C), [roll, pitch] °/°C: the central difference over ±``step_c`` of what its IMU reads on
    a level body (:meth:`hexopt.sim.as_built.AsBuilt.level_reading`; with the validation
    family's quadratic term, the slope there)."""
    hi = build.level_reading(model, temperature_c + step_c)
    lo = build.level_reading(model, temperature_c - step_c)
    return [math.degrees(h - low) / (2 * step_c) for h, low in zip(hi, lo)]


def _truth(model, build, recording) -> dict:
    """The twin's ground truth for the report: the robot as built's (its level reference at the
    recording's temperature, the fitted joints' gains and offsets, each board's clock), or
    the robot as drawn's (no errors at all) for ``build`` None."""
    if build is not None:
        truth = build.truth(model, temperature_c=recording.temperature_c)
        truth["imu_level_tempco_deg_per_C"] = level_tempco_deg_per_c(model, build, recording.temperature_c)
        if build.board_clock_error.size:  # each PCA9685 board's oscillator / the model's
            truth["clock_factor"] = [1.0 + float(e) for e in build.board_clock_error]
        return truth
    truth = {"imu_level_offset_deg": [0.0, 0.0], "imu_level_tempco_deg_per_C": [0.0, 0.0]}
    from hexopt.calibration.estimate import fitted_joints

    for joint in fitted_joints(model):
        truth[f"{joint}_gain"] = {n: 1.0 for n in model.leg_names}
        truth[f"{joint}_offset_deg"] = {n: 0.0 for n in model.leg_names}
    return truth


class _ClockProbe:
    """The boards' clocks timed once, at the first placement, on the GPIO lines the model's
    ``[controller] clock_probes`` wire, and the boards run at them
    (:func:`hexopt.servo.clock_measure.run_at_timed_clocks`, into ``recording.clock``); every
    later placement's boards opened at them: what ``hexopt calibrate`` does on the robot.
    Nothing for a model without probes."""

    def __init__(self, model, recording):
        self.model, self.recording = model, recording

    def driver_args(self, twin) -> dict:
        """:func:`hexopt.sim.session.servo_driver`'s ``clock`` or ``before_rest`` for ``twin``."""
        if not getattr(self.model.controller, "clock_probes", ()):
            return {}
        if self.recording.clock is not None:
            return {"clock": self.recording.clock.driver_clock(self.model)}

        def measure(boards):
            from hexopt.servo.clock_measure import run_at_timed_clocks

            self.recording.clock = run_at_timed_clocks(self.model, boards, twin.gpio.open_line)
        return {"before_rest": measure}


@dataclass(frozen=True)
class TwinCalibrationRun:
    """What :func:`calibrate_on_twin` measured: the recording, the simulated time it took (s),
    and the twin's ground truth (``None`` where the twin has no such notion)."""

    recording: Recording
    sim_time_s: float
    truth: dict | None
    #: The twin IMU's self-test bytes (SELF_TEST_X … _A), read as a real robot's are.
    imu_self_test: tuple | None = None
    #: The Maestro's USB serial number as the driver reads it (:meth:`hexopt.servo.Maestro.usb_serial_number`):
    #: None, the twin's Maestro being a pty (and PCA9685 boards having none).
    maestro_serial_number: str | None = None


def calibrate_on_twin(model, *, seed: int = 0, build_seed: int = 0, ideal: bool = False,
                      device_number: int | None = None, build_family: str = "standard",
                      warm_step_s: float | None = None, powered_for_s: float | None = None,
                      deadbands: bool = False) -> TwinCalibrationRun:
    """Run the calibration plan on the twin of ``model``.

    Parameters
    ----------
    seed : int
        Run seed: sensor noise, the floor's slope direction, the servos' stop points.
    build_seed : int
        Which physical robot (:func:`hexopt.sim.as_built.draw`).
    ideal : bool
        The robot as drawn instead (its truth: no errors at all).
    build_family : str
        The family the robot is drawn from (:data:`hexopt.sim.as_built.FAMILIES`).
    device_number : int, optional
        Talk to the twin's Maestro (factory device number 12) in the Pololu protocol.
    warm_step_s : float, optional
        The warm step (:meth:`hexopt.calibration.procedure.Calibrator.run`): after the floor's
        poses the IMU stays powered this long (s; the die warms on, nothing else happens), then
        the stand's reversal is placed and measured again (:data:`WARM_PLACEMENTS`).
    powered_for_s : float, optional
        The IMU's time since power-on at the first placement, s, instead of the drawn one
        (0: a calibration started straight after power-on, the whole warm-up ahead of it).
    deadbands : bool
        Measure each knee's (femur's) dead band at the first floor heading
        (:meth:`hexopt.calibration.procedure.Calibrator.run_deadbands`; ``hexopt calibrate
        --deadbands``); the recording's ``deadbands``.

    A ``[controller] kind = "pca9685"`` model's boards start cold at each placement: the
    driver commands the stance first (:func:`hexopt.sim.session.servo_driver`), and the
    procedure ramps on the host (the boards have no speed limit or moving flag).
    """
    from hexopt.imu import MPU6050
    from hexopt.servo import ServoMap
    from hexopt.sim.as_built import RunConditions, conditions_rng, draw_run_conditions, seed_key
    from hexopt.sim.level_run import twin_build
    from hexopt.sim.session import servo_driver
    from hexopt.sim.stand import Stand

    build = twin_build(model, build_seed, ideal, build_family)
    stand = Stand.for_feet(model, stance_feet(model))

    robot = None if build is None else build.build_seed  # each robot its own conditions
    floor_yaw = float(np.random.default_rng([*seed_key(seed, robot), 0xCA1]).uniform(-math.pi, math.pi))
    recording, sim_time, self_test, serial_number = Recording(), 0.0, None, None
    conditions = None if build is None else draw_run_conditions(build.spec, conditions_rng(seed, "calibration", robot))
    if conditions is not None and powered_for_s is not None:
        conditions = RunConditions(ambient_c=conditions.ambient_c, powered_for_s=float(powered_for_s))
    spec = None if build is None else build.spec
    bumps = calibration_floor(seed, spec, robot)
    probe = _ClockProbe(model, recording)
    for k, placement in enumerate(draw_placements(seed, spec, WARM_PLACEMENTS if warm_step_s else PLACEMENTS, robot)):
        place, heading = placement.where, placement.heading
        if k == len(PLACEMENTS) and conditions is not None:  # the warm step: powered, the die warming
            conditions = RunConditions(ambient_c=conditions.ambient_c,
                                       powered_for_s=conditions.powered_for_s + warm_step_s)
        with placement_twin(model, build, placement, floor_yaw, seed + 1000 * k, stand, bumps) as twin:
            if conditions is not None:  # the same IMU, still powered: its temperature runs on
                twin.conditions = conditions
                # the gyro's turn-on bias is drawn anew with the placement's seed; its drift
                # with temperature counts from here (the twin has no public way to continue
                # the first placement's power-on: Twin draws its run conditions itself)
                twin.imu_signal.gyro_t0_c = twin.die_temperature(0.0)
            twin.settle()
            imu = MPU6050(twin.bus, bus_id="twin", time_source=twin.clock.now, sleep=twin.clock.sleep)
            self_test = self_test or imu.read_self_test()
            with servo_driver(model, twin, ServoMap(model), device_number, **probe.driver_args(twin)) as (maestro, _):
                read_serial = getattr(maestro, "usb_serial_number", None)
                serial_number = serial_number or (read_serial() if callable(read_serial) else None)
                t0 = twin.clock.now()
                calibrator = Calibrator(model, imu, maestro, ServoMap(model), now=twin.clock.now,
                                        sleep=twin.clock.sleep, recording=recording, deadbands=deadbands)
                (calibrator.run_stand if place == "stand" else calibrator.run_heading)(heading)
                sim_time += twin.clock.now() - t0
            if twin.conditions is not None:
                conditions = RunConditions(ambient_c=twin.conditions.ambient_c,
                                           powered_for_s=twin.conditions.powered_for_s
                                           + twin.clock.now() + TURN_S)
    truth = _truth(model, build, recording)
    return TwinCalibrationRun(recording=recording, sim_time_s=sim_time, truth=truth, imu_self_test=self_test,
                              maestro_serial_number=serial_number)

