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


def stance_feet(model) -> np.ndarray:
    """The feet (6, 3), body frame, m, at ``model``'s stance, either leg kind."""
    from hexopt.robot.leg_kinds import SERIAL_3DOF

    if getattr(model, "leg_kind", None) == SERIAL_3DOF:
        from hexopt.robot.serial_leg import stance_joints
        from hexopt.levelling.serial_path import feet_of

        return feet_of(model, stance_joints(model))
    from hexopt.robot.kinematics import feet

    return feet(model, *model.stance())


def _truth(model, build, recording) -> dict:
    """The twin's ground truth for the report: the robot as built's (its level reference at the
    recording's temperature, the fitted joints' gains and offsets, each board's clock), or
    the robot as drawn's (no errors at all) for ``build`` None."""
    if build is not None:
        truth = build.truth(model, temperature_c=recording.temperature_c)
        if build.board_clock_error.size:  # each PCA9685 board's oscillator / the model's
            truth["clock_factor"] = [1.0 + float(e) for e in build.board_clock_error]
        return truth
    truth = {"imu_level_offset_deg": [0.0, 0.0]}
    from hexopt.calibration.estimate import fitted_joints

    for joint in fitted_joints(model):
        truth[f"{joint}_gain"] = {n: 1.0 for n in model.leg_names}
        truth[f"{joint}_offset_deg"] = {n: 0.0 for n in model.leg_names}
    return truth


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
                      device_number: int | None = None, build_family: str = "standard") -> TwinCalibrationRun:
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

    A ``[controller] kind = "pca9685"`` model's boards start cold at each placement: the
    driver commands the stance first (:func:`hexopt.sim.session.servo_driver`), and the
    procedure ramps on the host (the boards have no speed limit or moving flag).
    """
    from hexopt.imu import MPU6050
    from hexopt.servo import ServoMap
    from hexopt.sim import Twin
    from hexopt.sim.as_built import RunConditions, conditions_rng, draw_run_conditions
    from hexopt.sim.level_run import twin_build
    from hexopt.sim.session import servo_driver
    from hexopt.sim.stand import Stand

    build = twin_build(model, build_seed, ideal, build_family)
    stand = Stand.for_feet(model, stance_feet(model))

    floor_yaw = float(np.random.default_rng([seed, 0xCA1]).uniform(-math.pi, math.pi))
    recording, sim_time, self_test, serial_number = Recording(), 0.0, None, None
    conditions = None if build is None else draw_run_conditions(build.spec, conditions_rng(seed, "calibration"))
    for k, (place, heading) in enumerate(PLACEMENTS):
        with Twin(model, inclination=FLOOR_INCLINATION, yaw=floor_yaw + heading,
                  seed=seed + 1000 * k, build=build, stand=stand if place == "stand" else None) as twin:
            if conditions is not None:  # the same IMU, still powered: its temperature runs on
                twin.conditions = conditions
                # the gyro's turn-on bias is drawn anew with the placement's seed; its drift
                # with temperature counts from here (the twin has no public way to continue
                # the first placement's power-on: Twin draws its run conditions itself)
                twin.imu_signal.gyro_t0_c = twin.die_temperature(0.0)
            twin.settle()
            imu = MPU6050(twin.bus, bus_id="twin", time_source=twin.clock.now, sleep=twin.clock.sleep)
            self_test = self_test or imu.read_self_test()
            with servo_driver(model, twin, ServoMap(model), device_number) as (maestro, _):
                read_serial = getattr(maestro, "usb_serial_number", None)
                serial_number = serial_number or (read_serial() if callable(read_serial) else None)
                t0 = twin.clock.now()
                calibrator = Calibrator(model, imu, maestro, ServoMap(model), now=twin.clock.now,
                                        sleep=twin.clock.sleep, recording=recording)
                (calibrator.run_stand if place == "stand" else calibrator.run_heading)(heading)
                sim_time += twin.clock.now() - t0
            if twin.conditions is not None:
                conditions = RunConditions(ambient_c=twin.conditions.ambient_c,
                                           powered_for_s=twin.conditions.powered_for_s
                                           + twin.clock.now() + TURN_S)
    truth = _truth(model, build, recording)
    return TwinCalibrationRun(recording=recording, sim_time_s=sim_time, truth=truth, imu_self_test=self_test,
                              maestro_serial_number=serial_number)

