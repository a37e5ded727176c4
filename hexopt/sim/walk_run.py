"""One walk on the MuJoCo twin, through the real drivers (``hexopt walk --sim``, the walking
benchmark, notebook 04).

The twin stands on the slope (or, with ``terrain="ramp"``, on the flat start of
:class:`hexopt.sim.terrain.Ramp`), serves its emulated MPU-6050 and Maestro, and the walk's
front for the model's legs (:func:`hexopt.walking.serial_walker.walk_runner`: the rod-linkage
:class:`~hexopt.walking.walker.WalkRunner` or the 3-DOF
:class:`~hexopt.walking.serial_walker.SerialWalkRunner`) walks it exactly as it walks a robot.
What only the twin knows is added here, never fed to the runner: the body's true attitude and
position after every clock advance, the stance feet's slip (:class:`hexopt.sim.slip.StanceSlip`,
told of each lift and landing), whether the body touched the ground.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field

import numpy as np

from hexopt.robot import tilt
from hexopt.runner import RunLog, RunnerConfig
from hexopt.sim.level_run import twin_build
from hexopt.sim.session import twin_session
from hexopt.walking.walker import LOG_COLUMNS, WALK_DLPF, SleepMeter, WalkConfig, WalkSummary

#: The log's extra columns of a walk: the gait phase, the swinging leg, and on the twin the
#: body's position (world, m).
WALK_COLUMNS = LOG_COLUMNS + ("body_x_m", "body_y_m", "body_z_m")


@dataclass
class TwinWalkSummary(WalkSummary):
    """The walk's summary plus the twin's truth.

    Attributes
    ----------
    distance_m, speed_m_s : float
        The body's true horizontal displacement from the first tick to the end, m, and that
        over the walk's time, m/s (the gait's odometry stays in ``odometry_m``).
    true_tilt_deg : float or None
        Angle between body z and the vertical at the end, deg.
    true_tilt_rms_deg, true_tilt_max_deg : float or None
        The same over the walk (first tick to the last landing), time-weighted rms and max.
    max_foot_slip_mm : float or None
        Largest slip of a stance foot along the ground over any one stance, mm.
    foot_slip_median_mm : float or None
        Median over every stance of the walk of that stance's largest slip, mm (one stance
        per foot per stride: the per-stride figure).
    body_touched_ground : bool
    build_seed : int or None
    build_family : str or None
        ``--build-family`` (None: the robot as drawn).
    terrain : str or None
        The ground walked on when it is not the plane geom (the ramp; an uneven floor, on the
        plane or the ramp, :func:`hexopt.sim.terrain.floor_for_run`), described; None: the plane.
    slope_deg, yaw_deg : float
        Where the twin stands (the ramp's full slope).
    """

    true_tilt_deg: float | None = None
    true_tilt_rms_deg: float | None = None
    true_tilt_max_deg: float | None = None
    foot_slip_median_mm: float | None = None
    body_touched_ground: bool = False
    build_seed: int | None = None
    build_family: str | None = None
    terrain: str | None = None
    slope_deg: float = 0.0
    yaw_deg: float = 0.0


@dataclass
class TwinWalk:
    """Outcome of :func:`walk_on_twin`: the summary and the truth trace (arrays of equal
    length, one entry per clock advance: ``t`` s, ``tilt_deg``, ``x``, ``y``, ``z`` m world,
    ``roll_deg``, ``pitch_deg`` the paper's of the true attitude); the feet's world positions
    every :data:`FOOT_EVERY` advances (``feet_t``, ``feet`` (N, 6, 3)); the session clock at
    each walking tick (``tick_t``, s: its differences are the loop's periods); wall time."""

    summary: TwinWalkSummary
    truth: dict = field(default_factory=dict)
    feet_t: list = field(default_factory=list)
    feet: list = field(default_factory=list)
    tick_t: list = field(default_factory=list)
    wall_s: float = 0.0
    log_path: str | None = None


#: Keep the feet's positions every this many clock advances (for the paths seen from above).
FOOT_EVERY = 5


def walk_on_twin(model, *, inclination: float, yaw: float, walk: WalkConfig = WalkConfig(),
                 config: RunnerConfig = RunnerConfig(), seed: int = 0, build_seed: int = 0,
                 ideal: bool = False, terrain: str | None = None, log_path: str | None = None,
                 log: RunLog | None = None, calibration=None, calibration_path: str | None = None,
                 device_number: int | None = None, faults=(), build_family: str = "standard") -> TwinWalk:
    """Walk ``model``'s twin on a slope of ``inclination`` at ``yaw`` (rad), as
    :class:`~hexopt.walking.walker.WalkRunner` does on a robot.

    ``terrain``: None (the plane slope) or ``"ramp"`` (:class:`hexopt.sim.terrain.Ramp`: the
    robot starts on flat ground and walks onto the slope). Other parameters as
    :func:`hexopt.sim.level_run.run_on_twin`. ``log``: an open log with :data:`WALK_COLUMNS` (the
    caller closes it).
    """
    from hexopt.sim.slip import StanceSlip
    from hexopt.walking.serial_walker import walk_runner

    ground, placed = _terrain(terrain, inclination, yaw, walk)
    wall0 = time.perf_counter()
    with twin_session(model, inclination=placed, yaw=yaw, seed=seed,
                      build=twin_build(model, build_seed, ideal, build_family), faults=faults,
                      calibration_samples=config.gyro_bias_samples, log=log, log_path=log_path,
                      log_columns=WALK_COLUMNS, twin_options={"terrain": ground},
                      device_number=device_number, sleep_wrapper=SleepMeter,
                      imu_options={"dlpf": WALK_DLPF}, truth=_WalkTruth, calibration=calibration) as s:
        truth = s.truth
        for i, c in enumerate("xyz"):
            s.log.set_source(f"body_{c}_m", lambda i=i: float(truth.position[i]))
        feet = StanceSlip(s.twin)
        meter = s.sleep  # the ticks' cost leaves the simulator out
        runner = walk_runner(model, s.imu, s.maestro, s.servo_map, config=config, log=s.log,
                            now=s.clock.now, sleep=meter, sleep_meter=meter, walk=walk, feet=feet,
                            slip=lambda: max((m for _, m in feet.stances), default=feet()),
                            calibration=calibration, calibration_path=calibration_path)
        try:
            summary = s.run(runner)
        finally:
            feet.close()
        true_tilt = s.true_tilt_deg()
        walked_on = None if s.twin.terrain is None else s.twin.terrain.describe()
    trace = truth.trace()
    summary = TwinWalkSummary(**vars(summary), true_tilt_deg=true_tilt,
                              build_seed=None if ideal else int(build_seed),
                              build_family=None if ideal else build_family,
                              terrain=walked_on,
                              slope_deg=math.degrees(inclination), yaw_deg=math.degrees(yaw))
    _add_truth(summary, runner, trace, truth.touched, [m for _, m in feet.stances])
    return TwinWalk(summary=summary, truth=trace, feet_t=truth.feet_t, feet=truth.feet,
                    tick_t=[t for t, _ in runner.walk_trace], wall_s=time.perf_counter() - wall0,
                    log_path=log_path)


def _terrain(terrain, inclination: float, yaw: float, walk: WalkConfig) -> tuple:
    """(the ground, the slope the twin is placed on, rad) for ``terrain``: the ramp, or the plane
    under the walk (:meth:`hexopt.sim.terrain.Plane.for_walk`: the twin's plane geom, unless the
    robot's family has an uneven floor, which then covers the walk).

    Raises
    ------
    ValueError
        ``terrain`` is neither None nor ``"ramp"``.
    """
    if terrain == "ramp":
        from hexopt.sim.terrain import Ramp

        return Ramp.for_walk(inclination, yaw, walk.heading, walk.distance_m), 0.0
    if terrain is not None:
        raise ValueError(f"terrain: 'ramp' or None, got {terrain!r}")
    from hexopt.sim.terrain import Plane

    return Plane.for_walk(inclination, yaw, walk.heading, walk.distance_m), inclination


class _WalkTruth:
    """A clock subscriber keeping the twin's truth after every advance: the body's true tilt,
    position (world, m) and paper roll and pitch, whether it touched the ground, and the feet's
    world positions every :data:`FOOT_EVERY` advances."""

    def __init__(self, twin, model):
        self.twin, self.R_imu = twin, model.imu_rotation
        self.position = twin.body_position()
        self.rows, self.feet_t, self.feet = [], [], []
        self.touched = False
        self.count = 0

    def __call__(self, _t_old, t_new):
        twin = self.twin
        p = twin.body_position()
        self.position = p
        up = twin.true_up_body()
        roll, pitch = tilt.paper_roll_pitch(self.R_imu.T @ up)
        self.rows.append((float(t_new), math.degrees(tilt.angle_between(up, tilt.Z)), *map(float, p),
                          math.degrees(roll), math.degrees(pitch)))
        self.touched = self.touched or twin.body_touches_ground()
        self.count += 1
        if self.count % FOOT_EVERY == 0:
            self.feet_t.append(float(t_new))
            self.feet.append(twin.foot_positions_world())

    def trace(self) -> dict:
        """The rows as arrays: ``t`` s, ``tilt_deg``, ``x``, ``y``, ``z`` m, ``roll_deg``,
        ``pitch_deg`` (empty without a row)."""
        names = ("t", "tilt_deg", "x", "y", "z", "roll_deg", "pitch_deg")
        return {k: np.array(v) for k, v in zip(names, zip(*self.rows))} if self.rows else {}


def _add_truth(s: TwinWalkSummary, runner, truth: dict, touched: bool, stance_slips: list) -> None:
    """Fill ``s`` with what the twin knows: whether the body touched the ground or fell, the
    true tilt and distance over the walk (``runner.t_walk0`` .. ``t_walk1``), and the stance
    feet's slip (``stance_slips``: each stance's largest, m)."""
    s.body_touched_ground = touched
    s.fell = s.fell or touched or (truth and float(truth["tilt_deg"].max()) > 30.0)
    if runner.t_walk0 is not None and truth:
        t1 = runner.t_walk1 if runner.t_walk1 is not None else float(truth["t"][-1])
        i = np.flatnonzero((truth["t"] >= runner.t_walk0) & (truth["t"] <= t1))
        if i.size:
            t, e = truth["t"][i], truth["tilt_deg"][i]
            w = np.diff(t, append=t[-1])
            s.true_tilt_rms_deg = float(np.sqrt(np.sum(w * e * e) / max(np.sum(w), 1e-12)))
            s.true_tilt_max_deg = float(e.max())
            d = np.array([truth["x"][i[-1]] - truth["x"][i[0]], truth["y"][i[-1]] - truth["y"][i[0]]])
            s.distance_m = float(np.hypot(*d))
            s.speed_m_s = s.distance_m / s.walk_s if s.walk_s > 0 else 0.0
    if stance_slips:
        s.max_foot_slip_mm = 1e3 * max(stance_slips)
        s.foot_slip_median_mm = 1e3 * statistics.median(stance_slips)
