"""One walk on the MuJoCo twin, through the real drivers (``hexopt walk --sim``, the walking
benchmark, notebook 04).

The twin stands on the slope (or, with ``terrain="ramp"``, on the flat start of
:class:`hexopt.sim.terrain.Ramp`), serves its emulated MPU-6050 and Maestro, and the
:class:`hexopt.walking.walker.WalkRunner` walks it exactly as it walks a robot. What only the
twin knows is added here, never fed to the runner: the body's true attitude and position after
every clock advance, the stance feet's slip (:class:`hexopt.sim.slip.StanceSlip`, told of each
lift and landing), whether the body touched the ground.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field

import numpy as np

from hexopt.robot import tilt
from hexopt.runner import RunLog, RunnerConfig
from hexopt.sim.run import twin_build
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
    terrain : str or None
    slope_deg, yaw_deg : float
        Where the twin stands (the ramp's full slope).
    """

    true_tilt_deg: float | None = None
    true_tilt_rms_deg: float | None = None
    true_tilt_max_deg: float | None = None
    foot_slip_median_mm: float | None = None
    body_touched_ground: bool = False
    build_seed: int | None = None
    terrain: str | None = None
    slope_deg: float = 0.0
    yaw_deg: float = 0.0


@dataclass
class TwinWalk:
    """Outcome of :func:`walk_on_twin`: the summary and the truth trace (arrays of equal
    length, one entry per clock advance: ``t`` s, ``tilt_deg``, ``x``, ``y``, ``z`` m world,
    ``roll_deg``, ``pitch_deg`` the paper's of the true attitude); the feet's world positions
    every :data:`FOOT_EVERY` advances (``feet_t``, ``feet`` (N, 6, 3)); wall time."""

    summary: TwinWalkSummary
    truth: dict = field(default_factory=dict)
    feet_t: list = field(default_factory=list)
    feet: list = field(default_factory=list)
    wall_s: float = 0.0
    log_path: str | None = None


#: Keep the feet's positions every this many clock advances (for the paths seen from above).
FOOT_EVERY = 5


def walk_on_twin(model, *, inclination: float, yaw: float, walk: WalkConfig = WalkConfig(),
                 config: RunnerConfig = RunnerConfig(), seed: int = 0, build_seed: int = 0,
                 ideal: bool = False, terrain: str | None = None, log_path: str | None = None,
                 log: RunLog | None = None, calibration=None, calibration_path: str | None = None,
                 device_number: int | None = None, faults=()) -> TwinWalk:
    """Walk ``model``'s twin on a slope of ``inclination`` at ``yaw`` (rad), as
    :class:`~hexopt.walking.walker.WalkRunner` does on a robot.

    ``terrain``: None (the plane slope) or ``"ramp"`` (:class:`hexopt.sim.terrain.Ramp`: the
    robot starts on flat ground and walks onto the slope). Other parameters as
    :func:`hexopt.sim.run.run_on_twin`. ``log``: an open log with :data:`WALK_COLUMNS` (the
    caller closes it).
    """
    from hexopt.imu import MPU6050
    from hexopt.servo import Maestro, ServoMap
    from hexopt.sim import Twin
    from hexopt.sim.faults import FaultSet
    from hexopt.sim.slip import StanceSlip
    from hexopt.walking.walker import WalkRunner

    ramp = None
    placed = inclination
    if terrain == "ramp":
        from hexopt.sim.terrain import Ramp

        ramp = Ramp.for_walk(inclination, yaw, walk.heading, walk.distance_m)
        placed = 0.0
    elif terrain is not None:
        raise ValueError(f"terrain: 'ramp' or None, got {terrain!r}")
    fault_set = FaultSet(faults, seed=seed, calibration_samples=config.gyro_bias_samples)
    wall0 = time.perf_counter()
    own_log = log is None
    if own_log:
        log = RunLog(log_path, model.leg_names, columns=WALK_COLUMNS)
    rows, feet_t, feet_xyz = [], [], []
    try:
        build = twin_build(model, build_seed, ideal)
        with Twin(model, inclination=placed, yaw=yaw, seed=seed, build=build, terrain=ramp) as twin:
            fault_set.install(twin)
            twin.settle()
            clock = twin.clock
            pos = {"p": twin.body_position()}
            for i, c in enumerate("xyz"):
                log.set_source(f"body_{c}_m", lambda i=i: float(pos["p"][i]))
            meter = SleepMeter(clock.sleep)  # the ticks' cost leaves the simulator out
            imu = MPU6050(twin.i2c_bus, bus_id="twin", time_source=clock.now, sleep=meter, dlpf=WALK_DLPF)
            touched = {"any": False}
            R_imu = model.imu_rotation
            count = {"n": 0}

            def record(_t_old, t_new):
                p = twin.body_position()
                pos["p"] = p
                up = twin.true_up_body()
                roll, pitch = tilt.paper_roll_pitch(R_imu.T @ up)
                rows.append((float(t_new), math.degrees(tilt.angle_between(up, tilt.Z)), *map(float, p),
                             math.degrees(roll), math.degrees(pitch)))
                touched["any"] = touched["any"] or twin.body_touches_ground()
                count["n"] += 1
                if count["n"] % FOOT_EVERY == 0:
                    feet_t.append(float(t_new))
                    feet_xyz.append(twin.foot_positions_world())

            with Maestro(twin.maestro_port, device_number=device_number) as maestro:
                feet = StanceSlip(twin)
                runner = WalkRunner(model, imu, maestro, ServoMap.from_model(model), config=config,
                                    log=log, now=clock.now, sleep=meter, sleep_meter=meter, walk=walk, feet=feet,
                                    slip=lambda: max((m for _, m in feet.stances), default=feet()),
                                    calibration=calibration, calibration_path=calibration_path)
                clock.subscribe(record)
                try:
                    summary = runner.run()
                finally:
                    clock.unsubscribe(record)
                    feet.close()
            true_tilt = math.degrees(twin.body_tilt())
    finally:
        if own_log:
            log.close()
    truth = {k: np.array(v) for k, v in zip(("t", "tilt_deg", "x", "y", "z", "roll_deg", "pitch_deg"),
                                            zip(*rows))} if rows else {}
    s = TwinWalkSummary(**vars(summary), true_tilt_deg=true_tilt, build_seed=None if ideal else int(build_seed),
                        terrain=None if ramp is None else ramp.describe(),
                        slope_deg=math.degrees(inclination), yaw_deg=math.degrees(yaw))
    s.body_touched_ground = touched["any"]
    s.fell = s.fell or touched["any"] or (truth and float(truth["tilt_deg"].max()) > 30.0)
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
    walking = [m for _, m in feet.stances]
    if walking:
        s.max_foot_slip_mm = 1e3 * max(walking)
        s.foot_slip_median_mm = 1e3 * statistics.median(walking)
    return TwinWalk(summary=s, truth=truth, feet_t=feet_t, feet=feet_xyz,
                    wall_s=time.perf_counter() - wall0, log_path=log_path)
