"""The loop's settings (:class:`RunnerConfig`) and the summary of a levelling run
(:class:`LevelSummary`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hexopt.levelling.hold import HoldPolicy
from hexopt.record import RunSummary
from hexopt.robot.servo import SERVO_SPEED_LIMIT

@dataclass(frozen=True)
class RunnerConfig:
    """Settings of a levelling run (angles rad, times s)."""

    tolerance: float = math.radians(0.3)
    max_iterations: int = 5
    #: Give up (holding the last pose) once this much robot time, s, has passed since the
    #: run's start without reaching the band (the paper's tight band took about 20 s); None:
    #: only the iteration limit.
    max_time_s: float | None = None
    method: str = "compiled"
    #: Maestro speed limit on every channel, (0.25 µs)/(10 ms) (:data:`SERVO_SPEED_LIMIT`).
    servo_speed: int = SERVO_SPEED_LIMIT
    servo_acceleration: int = 0
    gyro_bias_samples: int = 100
    still_window: int = 20          # samples per chunk of an up measurement (0.2 s at 100 Hz)
    max_window: int = 200           # longest up measurement, samples (2 s at 100 Hz)
    confidence: float = 1.0         # z: how many standard errors make a decision clear
    #: Act on a measurement only once its standard error is below this fraction of the band
    #: (the correction is then precise enough to land inside), or at ``max_window``.
    precision: float = 0.5
    #: Count a measurement outside the band precise enough once its standard error is down to
    #: the scatter the correction's own servos add to where it lands (their dead bands' stop
    #: points, :mod:`hexopt.levelling.landing`; every leg kind), when that is above
    #: ``precision``'s; False: ``precision`` alone.
    landing_scatter: bool = True
    #: Approach every servo's target from the same side, backing off first when needed
    #: (:class:`hexopt.servo.deadband.DeadbandApproach`); False sends the targets as they are.
    deadband_compensation: bool = True
    #: On a controller with coarse steps (PCA9685 boards), end a 3-DOF body's path on the whole
    #: counts that stand the body nearest the plane asked for
    #: (:func:`hexopt.levelling.count_choice.choose_pulses`) instead of each joint's nearest
    #: count. Off: on servos whose dead band is about a count (the MG996R's 5 µs against 4.88 µs
    #: at 50 Hz) it levels the tight band less often, not more (``python -m
    #: hexopt.bench.count_bench``, docs/pca9685.md): a joint sent one count off its last pulse
    #: does not move, so the counts chosen are not the pose the servos take.
    count_choice: bool = False
    #: After the Maestro's moving flag ends, wait until the body is still
    #: (:data:`hexopt.loop.meter.SETTLE_RATE_RAD_S`) before measuring; False: measure at once.
    settle: bool = True
    #: Scale down a correction whose predecessor overshot (:data:`hexopt.levelling.response.DAMPING_MIN`).
    damping: bool = True
    #: Carry each still measurement across the next move with the gyro and fuse it, as a
    #: prior, with the next measurement (:mod:`hexopt.levelling.carry`); False: every
    #: measurement after a move starts from zero.
    gyro_carry: bool = True
    #: With a calibration that carries the knees' sag (its ``[load]``), aim the rigid solver
    #: so that the sagging robot lands level (:mod:`hexopt.levelling.sag_aim`).
    sag_compensation: bool = True
    #: Before giving up as "beyond reach", move each knee a little and back and check the body
    #: responds (:func:`hexopt.loop.probe.probe_knees`): a jammed knee is then a fault, not "beyond reach".
    probe_on_give_up: bool = True
    still_timeout: float = 5.0      # give up waiting for stillness after this long
    move_timeout: float = 5.0       # give up waiting for the servos after this long
    poll_period: float | None = None  # sample period while the servos move (None: the IMU's)
    #: Still detector thresholds: gyro rate, accelerometer spread (MPU-6050 noise ~0.03 m/s^2).
    still_gyro: float = math.radians(1.0)
    still_accel_std: float = 0.08
    #: Hold mode: after the first entry into the band keep measuring (the gyro-propagated
    #: attitude) and re-level as the tilt drifts, for this long, s; 0: until Ctrl-C or SIGTERM
    #: (which then end the run normally: success if inside the band at that moment); None: a
    #: one-shot run (the paper's). See :mod:`hexopt.levelling.hold`.
    hold_s: float | None = None
    #: When hold mode re-levels (:class:`hexopt.levelling.hold.HoldPolicy`).
    hold_policy: HoldPolicy = HoldPolicy()
    #: Level to this body attitude instead of horizontal: the paper's (roll, pitch), rad, that
    #: a perfectly mounted IMU reads there (:mod:`hexopt.levelling.attitude`); None: level.
    attitude: tuple | None = None

    def __post_init__(self):
        if self.max_time_s is not None and not (math.isfinite(self.max_time_s) and self.max_time_s > 0):
            raise ValueError(f"max_time_s: must be a finite time > 0 s, got {self.max_time_s!r}")
        if self.hold_s is not None and not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise ValueError(f"hold_s: must be a finite time >= 0 s (0: until Ctrl-C), got {self.hold_s!r}")
        if self.attitude is not None:
            from hexopt.levelling.attitude import up_from_paper_roll_pitch

            roll, pitch = self.attitude  # ValueError for anything but a pair
            up_from_paper_roll_pitch(float(roll), float(pitch))


@dataclass
class LevelSummary(RunSummary):
    """The runner's summary plus the calibration it used.

    Attributes
    ----------
    calibration : str or None
        The calibration file the run used (``--calibration``), None without one.
    calibration_notes : list of str
        What applying it changed that a builder must know (shrunk knee limits, a warning that
        the IMU is far from the calibration's temperature).
    imu_reference_drift_bound_deg : float or None
        How far the IMU's level reference may have drifted from the calibration's, per axis, at
        the die temperature of this run's gyro calibration (0.5 mg/°C, datasheet §6.2): the
        true tilt may exceed what the IMU reports by up to this; None without a calibration.
        With the calibration's temperature coefficient: what its 1σ and the curvature leave
        after the correction (:meth:`hexopt.calibration.file.Calibration.reference_drift_bound`).
    ground_inclination_deg, ground_yaw_deg : float or None
        The slope under the feet at the end (:func:`hexopt.levelling.ground.estimate_ground`,
        from the last measured gravity-up and the pose held); the yaw (heading from uphill,
        counter-clockwise from above) is None on flat ground (below
        :data:`hexopt.levelling.ground.YAW_MIN_INCLINATION_DEG`); both None before any
        measurement.
    stability_margin_mm : float or None
        The centre of mass's vertical against the support polygon at the end
        (:func:`hexopt.levelling.stability.stability_margin`; negative: tipping).
    steps : int or None
        Steps made before levelling (``hexopt level --reposition``,
        :mod:`hexopt.stepping.reposition_run`); None: the hips stayed where they were.
    hold_s : float or None
        Hold mode (``RunnerConfig.hold_s``): how long the body was held after the first entry
        into the band, s; None: a one-shot run.
    relevels : int
        Re-levelling commands during the hold.
    hold_tilt_rms_deg, hold_tilt_max_deg : float or None
        The IMU's tilt from the target over the hold (every sample of the gyro-propagated
        attitude after the first entry into the band), rms and max, deg.
    target_roll_deg, target_pitch_deg : float
        The commanded attitude (paper roll and pitch, ``RunnerConfig.attitude``; 0, 0: level).
    """

    calibration: str | None = None
    calibration_notes: list = field(default_factory=list)
    imu_reference_drift_bound_deg: float | None = None
    hold_s: float | None = None
    relevels: int = 0
    hold_tilt_rms_deg: float | None = None
    hold_tilt_max_deg: float | None = None
    target_roll_deg: float = 0.0
    target_pitch_deg: float = 0.0
    ground_inclination_deg: float | None = None
    ground_yaw_deg: float | None = None
    stability_margin_mm: float | None = None
    steps: int | None = None
