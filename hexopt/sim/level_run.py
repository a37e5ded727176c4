"""One levelling run on the MuJoCo twin, through the real drivers (used by ``hexopt level
--sim``, the twin benchmark script and the notebooks)."""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from hexopt.robot import tilt
from hexopt.runner import LevelSummary, Runner, RunnerConfig, RunLog
from hexopt.sim.session import twin_session


@dataclass
class TwinSummary(LevelSummary):
    """The runner's summary plus what only the twin knows; ``as_json`` (the summary JSON of
    ``hexopt level --sim``) carries both extra keys.

    Attributes
    ----------
    true_tilt_deg : float or None
        Ground truth at the end: the angle between the body's z axis and the vertical, deg.
    build_seed : int or None
        The robot as built (:func:`hexopt.sim.as_built.draw`); None: the robot as drawn
        (``--ideal``).
    build_family : str or None
        The family it was drawn from (``--build-family``: :data:`hexopt.sim.as_built.FAMILIES`);
        None: the robot as drawn.
    true_roll_deg, true_pitch_deg : float or None
        Ground truth at the end: the paper's roll and pitch (eqs. 1–2) a perfectly mounted IMU
        (``model.imu_rotation``) would read on the body's true attitude, deg.
    hold_true_tilt_rms_deg, hold_true_tilt_max_deg : float or None
        Hold mode: the true angle between the body's attitude and the target (the vertical
        when levelling) over the hold, time-weighted rms and max, deg; None without a hold.
    ground_motion : str or None
        What the ground did (``--ground-motion``), None: it stood still.
    """

    true_tilt_deg: float | None = None
    build_seed: int | None = None
    build_family: str | None = None
    true_roll_deg: float | None = None
    true_pitch_deg: float | None = None
    hold_true_tilt_rms_deg: float | None = None
    hold_true_tilt_max_deg: float | None = None
    ground_motion: str | None = None


@dataclass
class TruthTrace:
    """The twin's ground truth after every clock advance (arrays of equal length).

    Attributes
    ----------
    t : list of float
        Twin time, s.
    roll_deg, pitch_deg : list of float
        The paper's roll and pitch of the true attitude (a perfectly mounted IMU), deg.
    error_deg : list of float
        True angle from the target attitude (the tilt, when levelling), deg.
    ground_deg : list of float
        What the ground motion has added to the slope, deg.
    """

    t: list = field(default_factory=list)
    roll_deg: list = field(default_factory=list)
    pitch_deg: list = field(default_factory=list)
    error_deg: list = field(default_factory=list)
    ground_deg: list = field(default_factory=list)

    def window(self, t0: float, t1: float | None = None) -> np.ndarray:
        """Indices of the samples in [t0, t1]."""
        t = np.asarray(self.t)
        return np.flatnonzero((t >= t0) & (t <= (np.inf if t1 is None else t1)))

    def rms_max(self, t0: float, t1: float | None = None) -> tuple[float | None, float | None]:
        """Time-weighted rms and max of :attr:`error_deg` over [t0, t1] (each sample weighs
        the time to the next), deg."""
        i = self.window(t0, t1)
        if i.size == 0:
            return None, None
        t, e = np.asarray(self.t)[i], np.asarray(self.error_deg)[i]
        w = np.diff(t, append=t[-1])
        rms = float(np.sqrt(np.sum(w * e * e) / np.sum(w))) if np.sum(w) > 0 else float(abs(e[0]))
        return rms, float(np.max(np.abs(e)))


def band_recovery_s(trace, t_event: float, tolerance_deg: float,
                    target_deg=(0.0, 0.0), stay_s: float = 1.0) -> float | None:
    """Time from ``t_event`` until the paper roll and pitch of ``trace`` are back inside the
    band of the target and stay there for ``stay_s`` (or to the end of the trace), s; None:
    never. 0 when they never left it. ``trace``: a :class:`TruthTrace`, or anything with
    ``t``, ``roll_deg`` and ``pitch_deg`` (``TwinRun.imu_hold``, a dict, with target 0: its
    angles are already the error from the target)."""
    get = (lambda k: trace[k]) if isinstance(trace, dict) else (lambda k: getattr(trace, k))
    t = np.asarray(get("t"))
    bad = np.maximum(np.abs(np.asarray(get("roll_deg")) - target_deg[0]),
                     np.abs(np.asarray(get("pitch_deg")) - target_deg[1])) > tolerance_deg
    after = np.flatnonzero(t >= t_event)
    if after.size == 0:
        return None
    out = after[bad[after]]
    if out.size == 0:
        return 0.0
    last_out = out[-1]
    if last_out + 1 >= t.size:
        return None  # outside at the end
    # the last exit before a stay of stay_s inside
    for k in out:
        nxt = out[out > k]
        t_in = t[k + 1]
        if nxt.size == 0 or t[nxt[0]] - t_in >= stay_s:
            return float(t_in - t_event)
    return None


@dataclass(frozen=True)
class TwinRun:
    """Outcome of :func:`run_on_twin`."""

    summary: TwinSummary
    true_tilt_deg: float   # the twin's ground truth at the end, deg
    wall_s: float          # wall-clock time of the whole run, twin included
    log_path: str | None
    log_rows: int
    #: What each injected fault did: ``hexopt.sim.faults.FaultSet.records()``.
    faults: tuple = ()
    #: The robot as built (None: as drawn).
    build_seed: int | None = 0
    #: ``--video``: frames, simulated and rendering seconds (:meth:`hexopt.sim.video.VideoRecorder.report`).
    video: dict | None = None
    #: The twin's ground truth through the run (:class:`TruthTrace`).
    truth: TruthTrace | None = None
    #: Twin times of the start of levelling, of the first entry into the band (the hold's
    #: start) and of the hold's end, s (None: not reached).
    t_levelling: float | None = None
    t_hold: float | None = None
    t_hold_end: float | None = None
    #: The IMU's view of the hold (:meth:`hexopt.runner.Runner.hold_trace`).
    imu_hold: dict | None = None
    #: What the rest pose did before the run (PCA9685 boards started cold: the stance
    #: commanded first, :func:`hexopt.loop.rest_pose.start_at_rest`); None: nothing.
    rest_pose: str | None = None


def twin_build(model, build_seed: int = 0, ideal: bool = False, build_family: str = "standard"):
    """The physical robot of a twin run: :func:`hexopt.sim.as_built.draw` of ``build_seed``
    from the family ``build_family`` (:data:`hexopt.sim.as_built.FAMILIES`), or the robot as
    drawn (``ideal``: None, today's twin exactly).

    Raises
    ------
    ValueError
        An unknown family.
    """
    from hexopt.sim.as_built import draw, family_spec

    spec = family_spec(build_family)
    if ideal:
        return None
    return draw(model, int(build_seed), spec)


def run_on_twin(model, *, inclination: float, yaw: float, config: RunnerConfig = RunnerConfig(),
                seed: int = 0, log_path: str | None = None, faults=(), build_seed: int = 0,
                ideal: bool = False, log: RunLog | None = None, calibration=None,
                calibration_path: str | None = None, video: str | None = None,
                ground_motion=None, reposition: dict | None = None,
                device_number: int | None = None, ambient_c: float | None = None,
                build_family: str = "standard") -> TwinRun:
    """Level ``model``'s twin standing on a slope of ``inclination`` at ``yaw`` (rad).

    The twin serves an emulated MPU-6050 bus and a Maestro on a pseudo-terminal; the real
    :class:`hexopt.imu.MPU6050` and :class:`hexopt.servo.Maestro` drivers talk to them, and
    the drivers' sleeps advance the twin's lock-step clock.

    The robot is the one built from ``build_seed`` (:mod:`hexopt.sim.as_built`: servo, IMU
    and geometry errors, torque-limited servos), or with ``ideal`` the robot as drawn;
    ``seed`` draws what changes from run to run (noise, gyro turn-on bias, dead-band stop
    points, temperature). The solver and the drivers always use ``model`` as it is.
    ``build_family``: the family the robot is drawn from (:func:`twin_build`).

    ``faults``: names from :data:`hexopt.sim.faults.FAULTS`, injected on the twin's bus, port
    and physics (never in the runner); see :mod:`hexopt.sim.faults`.

    ``log``: an open :class:`hexopt.runner.RunLog` to write to instead of opening ``log_path``
    (the caller closes it; ``hexopt level`` does, to finish the record of a run that faults
    before its runner starts).

    ``calibration``: a :class:`hexopt.calibration.file.Calibration` of ``model`` (made on
    this twin by ``hexopt calibrate --sim`` with the same build seed), used as on the robot
    (:class:`hexopt.runner.Runner`); ``calibration_path`` names it in the summary.

    ``video``: an MP4 file to render the run into (:mod:`hexopt.sim.video`; from before the
    twin settles to its end, complete after a fault or Ctrl-C too).

    ``ground_motion``: a :class:`hexopt.sim.ground_motion.GroundMotion` (``--ground-motion``),
    started at the runner's ``levelling`` event (the start of levelling). The twin's truth
    reaches the summary from here, never through the runner: after every clock advance the
    true attitude is recorded (:class:`TruthTrace`), and the hold's figures are taken over the
    runner's hold window (``Runner.hold_t0`` .. ``hold_t1``).

    ``reposition``: step the feet to new hips before levelling (``hexopt level --reposition``):
    the keyword arguments of :func:`hexopt.stepping.reposition_run.reposition_runner` (``{}``:
    its defaults; a 3-DOF robot steps its feet to new places); the summary's
    ``max_foot_slip_mm`` is then the stance feet's slip
    (:class:`hexopt.sim.slip.StanceSlip`: a swing foot is not counted while it is up).

    ``device_number``: talk to the twin's Maestro in the Pololu protocol with this device
    number (``--device-number``); its emulated Maestro has the factory's, 12, so another
    number goes unanswered, as on a real daisy chain.

    ``ambient_c``: the ambient temperature, °C, instead of the one the run seed draws (the
    twin benchmark's runs near their calibration's temperature).
    """
    wall0 = time.perf_counter()
    events = {}
    with twin_session(model, inclination=inclination, yaw=yaw, seed=seed,
                      build=twin_build(model, build_seed, ideal, build_family), faults=faults,
                      calibration_samples=config.gyro_bias_samples, log=log, log_path=log_path,
                      twin_options={"ground_motion": ground_motion, "ambient_c": ambient_c}, device_number=device_number,
                      video=video, video_band=(config.tolerance, config.attitude), calibration=calibration,
                      truth=functools.partial(_LevelTruth, target_up=_target_up(model, config))) as s:

        def on_event(event, t):
            if event == "levelling":
                s.twin.start_ground_motion(t)
            events.setdefault(event, t)

        make, feet = Runner, None
        if reposition is not None:
            from hexopt.sim.slip import StanceSlip
            from hexopt.stepping.reposition_run import reposition_runner

            feet = StanceSlip(s.twin)
            make = functools.partial(reposition_runner, feet=feet, **reposition)
        runner = make(model, s.imu, s.maestro, s.servo_map, config=config, log=s.log,
                      now=s.clock.now, sleep=s.clock.sleep,
                      slip=s.twin.max_foot_slip if feet is None else feet,
                      calibration=calibration, calibration_path=calibration_path, on_event=on_event)
        try:
            summary = s.run(runner)
        finally:
            if feet is not None:
                feet.close()
        truth = s.truth.trace()
        ends = _end_truth(s, model)
    summary = _twin_summary(summary, runner, truth, ends, None if ideal else (int(build_seed), build_family),
                            ground_motion)
    return TwinRun(summary=summary, true_tilt_deg=ends[0], wall_s=time.perf_counter() - wall0,
                   log_path=log_path, log_rows=s.log.rows, faults=tuple(s.faults.records()),
                   build_seed=summary.build_seed, video=None if s.video is None else s.video.report(),
                   truth=truth, t_levelling=events.get("levelling"), t_hold=runner.hold_t0,
                   t_hold_end=runner.hold_t1, imu_hold=runner.hold_trace(), rest_pose=s.rest_pose)


def _target_up(model, config: RunnerConfig):
    """Up of the run's target attitude, body frame: the vertical when levelling, else that of
    ``config.attitude`` (the runner's own rule, :class:`hexopt.levelling.attitude.AttitudeTarget`)."""
    if config.attitude is None:
        return tilt.Z
    from hexopt.levelling.attitude import AttitudeTarget

    return AttitudeTarget.from_paper(*map(float, config.attitude), model.imu_rotation).up_body


def _end_truth(session, model) -> tuple:
    """The twin's truth at the end of the run: (tilt, paper roll, paper pitch), deg."""
    roll, pitch = tilt.paper_roll_pitch(model.imu_rotation.T @ session.twin.true_up_body())
    return session.true_tilt_deg(), math.degrees(roll), math.degrees(pitch)


def _twin_summary(summary, runner, truth: TruthTrace, ends: tuple, built, ground_motion) -> TwinSummary:
    """The runner's ``summary`` with the twin's truth: at the end (``ends``), over the hold
    window of ``runner`` (from ``truth``), the robot as built (``built``: (build seed, family),
    None as drawn) and the ground's motion."""
    hold_rms = hold_max = None
    if runner.hold_t0 is not None:
        hold_rms, hold_max = truth.rms_max(runner.hold_t0, runner.hold_t1)
    build_seed, family = (None, None) if built is None else built
    return TwinSummary(**vars(summary), true_tilt_deg=ends[0], build_seed=build_seed, build_family=family,
                       true_roll_deg=ends[1], true_pitch_deg=ends[2],
                       hold_true_tilt_rms_deg=hold_rms, hold_true_tilt_max_deg=hold_max,
                       ground_motion=None if ground_motion is None else ground_motion.describe())


class _LevelTruth:
    """A clock subscriber appending the twin's true attitude to :attr:`rows` after every
    advance (the twin, subscribed first, has stepped its physics by then), as one tuple of the
    :class:`TruthTrace` fields: a stop signal raised in here (the runner's KeyboardInterrupt)
    leaves a whole row or none. ``target_up``: the target attitude's up, body frame."""

    def __init__(self, twin, model, target_up=tilt.Z):
        self.twin, self.R_imu = twin, model.imu_rotation
        self.target_up = target_up
        self.rows = []

    def __call__(self, _t_old, t_new):
        up = self.twin.true_up_body()
        roll, pitch = tilt.paper_roll_pitch(self.R_imu.T @ up)
        self.rows.append((float(t_new), math.degrees(roll), math.degrees(pitch),
                          math.degrees(tilt.angle_between(up, self.target_up)),
                          math.degrees(self.twin.ground_added())))

    def trace(self) -> TruthTrace:
        """The rows as a :class:`TruthTrace`."""
        return TruthTrace(*(list(col) for col in zip(*self.rows))) if self.rows else TruthTrace()
