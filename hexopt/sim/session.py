"""One run's session on the MuJoCo twin: the sequence every twin run shares.

Faults → log → the robot as built → the twin → the faults installed → the twin settled → the
ground-truth recorder made on the settled twin → the real drivers on its emulated buses; then
the caller builds its runner on :attr:`TwinSession.imu` and :attr:`TwinSession.maestro` and
runs it with :meth:`TwinSession.run`, which keeps the truth recorder subscribed to the twin's
clock for exactly the run. On the way out (however the run ended) the faults' observation is
reported (:meth:`hexopt.sim.faults.FaultSet.report`), the drivers and the twin close, and a log
the session opened is closed.

Used by :func:`hexopt.sim.level_run.run_on_twin` and :func:`hexopt.sim.walk_run.walk_on_twin`.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Callable

from hexopt.record import RunLog


@dataclass
class TwinSession:
    """The twin of one run and everything the run talks through.

    Attributes
    ----------
    twin : hexopt.sim.Twin
        Settled, with the faults installed.
    clock : hexopt.clock.LockStepClock
        The twin's lock-step clock (``now`` s, ``sleep`` advances the twin).
    sleep : callable
        The sleep the IMU driver was given (``clock.sleep``, or the session's wrapper of it).
    imu : hexopt.imu.MPU6050
    maestro : hexopt.servo.Maestro or hexopt.servo.pca9685.Pca9685
        The servo controller's driver: open on the twin's pseudo-terminal, or on its I²C bus
        (``[controller] kind = "pca9685"``).
    servo_map : hexopt.servo.ServoMap
        The model's (the drivers use the model as drawn).
    log : hexopt.record.RunLog
    faults : hexopt.sim.faults.FaultSet
    truth : callable
        The ground-truth recorder, ``truth(t_old, t_new)`` after every clock advance of the run.
    video : hexopt.sim.video.VideoRecorder or None
    """

    twin: object
    clock: object
    sleep: Callable
    imu: object
    maestro: object
    servo_map: object
    log: RunLog
    faults: object
    truth: Callable
    video: object = None
    #: What :func:`hexopt.loop.rest_pose.start_at_rest` did before the run (a PCA9685 started
    #: cold: the stance commanded first), None: nothing.
    rest_pose: str | None = None

    def run(self, runner):
        """``runner.run()`` with :attr:`truth` subscribed to the clock (after the twin, so it
        sees the physics stepped) while it runs; returns the runner's summary."""
        self.clock.subscribe(self.truth)
        try:
            return runner.run()
        finally:
            self.clock.unsubscribe(self.truth)

    def true_tilt_deg(self) -> float:
        """The body's true tilt now: the angle between body z and the vertical, deg."""
        return math.degrees(self.twin.body_tilt())


@contextlib.contextmanager
def twin_session(model, *, inclination: float, yaw: float, truth: Callable, seed: int = 0,
                 build=None, faults=(),
                 calibration_samples: int = 100, log: RunLog | None = None,
                 log_path: str | None = None, log_columns=None, twin_options: dict | None = None,
                 device_number: int | None = None, sleep_wrapper: Callable | None = None,
                 imu_options: dict | None = None, video: str | None = None,
                 video_band: tuple = (math.radians(0.3), None), calibration=None):
    """Open a :class:`TwinSession` of ``model``'s twin on a slope of ``inclination`` at ``yaw``
    (rad, :class:`hexopt.sim.Twin`'s frame).

    Parameters
    ----------
    model : hexopt.Model
        The model as drawn: the drivers' servo map.
    truth : callable
        ``truth(twin, model)`` makes the ground-truth recorder, on the settled twin before the
        drivers start (their start-up advances the clock).
    seed : int
        The run's seed (the twin's noise, the faults' generators).
    build : hexopt.sim.as_built.Build or None
        The robot as built (:func:`hexopt.sim.level_run.twin_build`); None: as drawn.
    faults : sequence of str
        :data:`hexopt.sim.faults.FAULTS` names.
    calibration_samples : int
        The runner's gyro-bias samples (when levelling begins, for the faults' timing).
    log : RunLog, optional
        An open log to write to (the caller closes it); None: one is opened on ``log_path``
        with ``log_columns`` (default the runner's) and closed here.
    twin_options : dict, optional
        More keyword arguments of :class:`hexopt.sim.Twin` (``ground_motion``, ``terrain``).
    device_number : int, optional
        Talk to the twin's Maestro in the Pololu protocol with this device number.
    sleep_wrapper : callable, optional
        ``sleep_wrapper(clock.sleep)`` is the IMU driver's sleep (the walk's sleep meter).
    imu_options : dict, optional
        More keyword arguments of :class:`hexopt.imu.MPU6050` (``dlpf``).
    video : str, optional
        An MP4 file to render the run into (:func:`hexopt.sim.video.record_video`), with
        ``video_band`` = (tolerance rad, target attitude or None) drawn on it.
    calibration : hexopt.calibration.file.Calibration, optional
        The run's calibration: PCA9685 boards are driven at its clocks (:func:`servo_driver`).

    Yields
    ------
    TwinSession
    """
    from hexopt.sim.faults import FaultSet

    fault_set = FaultSet(_faults_of(model, faults), seed=seed, calibration_samples=calibration_samples)
    own_log = log is None
    if own_log:
        extra = {} if log_columns is None else {"columns": log_columns}
        log = RunLog(log_path, model.leg_names, joint_names=model.joint_names, **extra)
    try:
        with _settled_twin(model, inclination, yaw, seed, build, twin_options or {}, fault_set,
                           log, video, video_band) as (twin, recorder):
            recorder_of_truth = truth(twin, model)
            with _drivers(model, twin, device_number, sleep_wrapper, imu_options or {}, calibration) as drivers:
                yield TwinSession(twin=twin, clock=twin.clock, log=log, faults=fault_set,
                                  truth=recorder_of_truth, video=recorder, **drivers)
    finally:
        if own_log:
            log.close()


def _faults_of(model, faults):
    """``faults``, each checked against ``model``'s controller: a fault belongs to the twin of
    one controller (:attr:`hexopt.sim.faults.FaultSpec.controller`); another's is refused
    (HexoptError, one line naming the fault, the model's controller and the faults it takes)."""
    from hexopt.sim.faults import FAULTS

    kind = model.controller.kind
    wrong = [n for n in faults or () if n in FAULTS and FAULTS[n].controller != kind]
    if wrong:
        from hexopt.errors import HexoptError

        own = [n for n, spec in FAULTS.items() if spec.controller == kind]
        theirs = FAULTS[wrong[0]].controller
        names = {"maestro": "a Maestro", "pca9685": "a PCA9685"}
        raise HexoptError(f"--fault {' '.join(wrong)}: a fault of {names.get(theirs, theirs)} twin; "
                          f"{model.name}'s controller is {names.get(kind, kind)} (its faults: "
                          f"{', '.join(own) or 'none'})")
    return faults


@contextlib.contextmanager
def _settled_twin(model, inclination, yaw, seed, build, twin_options, fault_set, log, video, video_band):
    """The twin with the video recorder, the faults installed and the body settled; the
    faults' observation reported on the way out, before the twin closes."""
    from hexopt.sim import Twin
    from hexopt.sim.video import record_video

    with Twin(model, inclination=inclination, yaw=yaw, seed=seed, build=build, **twin_options) as twin, \
            record_video(twin, video, log, *video_band) as recorder:
        fault_set.install(twin)
        try:
            twin.settle()
            yield twin, recorder
        finally:
            fault_set.report()


@contextlib.contextmanager
def _drivers(model, twin, device_number, sleep_wrapper, imu_options, calibration=None):
    """The real MPU-6050 driver and the servo controller's on ``twin``'s emulated bus and port:
    the Maestro on its pty, or the PCA9685 boards on the IMU's bus, at rest
    (:func:`hexopt.loop.rest_pose.start_at_rest`: the stance commanded first)."""
    from hexopt.imu import MPU6050
    from hexopt.servo import ServoMap

    clock = twin.clock
    sleep = clock.sleep if sleep_wrapper is None else sleep_wrapper(clock.sleep)
    imu = MPU6050(twin.bus, bus_id="twin", time_source=clock.now, sleep=sleep, **imu_options)
    servo_map = ServoMap.from_model(model)
    with servo_driver(model, twin, servo_map, device_number, calibration) as (servo, rest):
        yield {"sleep": sleep, "imu": imu, "maestro": servo, "servo_map": servo_map, "rest_pose": rest}


@contextlib.contextmanager
def servo_driver(model, twin, servo_map, device_number=None, calibration=None, *, clock=None, before_rest=None):
    """The servo controller's driver on ``twin``: the Maestro on its pty, or the PCA9685 boards
    on the IMU's bus, at rest (:func:`hexopt.loop.rest_pose.start_at_rest`: the stance
    commanded first), each board at the model's ``oscillator_hz`` times ``calibration``'s clock
    factor, if it has one (:func:`hexopt.calibration.clock.driver_clock`); yields (the driver,
    what the rest pose did or None). Also ``hexopt calibrate --sim``'s (:mod:`hexopt.sim.calibrate`):
    ``clock`` (:func:`~hexopt.calibration.clock.driver_clock`'s keyword arguments) opens the
    boards at clocks measured before, and ``before_rest(boards)`` runs before the rest pose
    (the clocks' measurement, :func:`hexopt.servo.clock_measure.measure_clocks`)."""
    from hexopt.servo import Maestro
    from hexopt.sim.twin import MAESTRO_REPLY_TIMEOUT_S

    if model.controller.kind != "pca9685":
        with Maestro(twin.maestro_port, timeout=MAESTRO_REPLY_TIMEOUT_S, device_number=device_number) as maestro:
            yield maestro, None
        return
    from hexopt.calibration.clock import driver_clock
    from hexopt.loop.rest_pose import start_at_rest
    from hexopt.servo.pca9685 import Pca9685

    c = model.controller
    boards = Pca9685(twin.bus, c.addresses, frequency_hz=c.frequency_hz, channels=servo_map.channels,
                     bus_id="twin", sleep=twin.clock.sleep, **(clock or driver_clock(model, calibration)))
    try:
        if before_rest is not None:
            before_rest(boards)
        yield boards, start_at_rest(boards, servo_map, model, twin.clock.sleep)
    finally:
        boards.close()
