"""The meter: everything the loop learns from the IMU (docs/design.md §10.1, §10.6).

It reads and records samples (the calibration's accelerometer correction applied, every sample
logged, the complementary filter fed), measures the gyro bias while still, measures gravity-up
over a still window as long as the band needs (:meth:`Meter.measure_up`, with the gyro's
carry across the last move as a prior), waits for the body to settle after a move and looks
(a fixed still average, for the step primitive and the probes). Each measurement comes back as
a value (:class:`Measurement`); nothing the loop decides is kept here.

Every still measurement's |a| is checked against the MPU-6050 datasheet's worst case (a fault
beyond it) and, with a calibration, judged against the scale it measured
(:meth:`Meter.judge_scale`): the first that contradicts it is a calibration note, not a fault.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from hexopt.imu import GravityEstimator, StillnessDetector, calibrate_gyro_bias
from hexopt.imu.attitude import body_roll_pitch
from hexopt.imu.errors import ImuError, NotStillError
from hexopt.imu.fusion import ComplementaryFilter
from hexopt.imu.registers import STANDARD_GRAVITY
from hexopt.levelling.carry import GyroCarry, fuse
from hexopt.levelling.hold import filtered_stderr
from hexopt.robot import tilt

#: Gain of the complementary filter that draws the logged trace between still measurements
#: (1/s: the accelerometer pulls the gyro-propagated attitude back with a 0.5 s time constant).
FILTER_GAIN = 2.0

#: After a move the body counts as still once the bias-corrected gyro rate, averaged over a
#: chunk of :data:`SETTLE_CHUNK` samples, stays below this in two chunks in a row, rad/s.
#: Why: the Maestro's moving flag ends with its pulse ramp, while a loaded servo arrives
#: later (>20 ms on the as-built twin, more on a real one under load); what is left to move
#: once the rate is below r is about r times the servo's closing time constant (its
#: proportional band over its no-load speed, 6.3° / 316 °/s ≈ 20 ms for an HS-311-class
#: servo): 0.2 °/s leaves ~0.004° of body turn, a tenth of the tight ±0.035° band. It is ~8
#: times the noise of a 5-sample mean of the MPU-6050 gyro (0.005 °/s/√Hz through the 44 Hz
#: DLPF: ~0.03 °/s per sample and axis), so noise does not keep a still body "moving".
SETTLE_RATE_RAD_S = math.radians(0.2)
#: Samples per settle chunk (50 ms at 100 Hz: several of the servo's 20 ms time constants).
SETTLE_CHUNK = 5
#: A correction of tilt c lands no better than about this fraction of c (servo gains known to
#: ~1 % rms after calibration, stated goal of hexopt calibrate; knee sag under a changing load
#: and the ±0.2 mm link tolerances add a few per cent: on the twin the first correction of a
#: calibrated robot leaves 1-2 % of it with the sag aim on the best-calibrated robots, a few per
#: cent on others, 5-7 % without the aim), so measuring a tilt far outside the band more
#: precisely than 2 % of it only costs time; the next iteration measures precisely.
CORRECTION_PRECISION = 0.02


@dataclass(frozen=True)
class Measurement:
    """One still measurement of gravity-up.

    Attributes
    ----------
    est : hexopt.imu.UpEstimate
        What the leveller is fed: ``up_body`` and ``up_imu`` in the target frame (the body and
        IMU frames when levelling), its standard error.
    up_body : (3,) array
        Gravity-up in the body frame (the ground estimate's and the summary's).
    window_rate : (3,) array
        Mean bias-corrected gyro rate over the window, IMU frame, rad/s: what turned the body
        while it was "still" (a moving ground's drift; noise on still ground).
    sample_stderr : float
        Per-sample noise of the accelerometer's direction, rad.
    """

    est: object
    up_body: np.ndarray
    window_rate: np.ndarray
    sample_stderr: float


def coarse_enough(band, roll: float, pitch: float, stderr: float) -> bool:
    """Far outside the band, a measurement need not be more precise than the correction it
    feeds can be: clearly outside (by ``confidence`` standard errors) and its standard error
    below :data:`CORRECTION_PRECISION` of the tilt. The band's own rule
    (:meth:`~hexopt.levelling.band.Band.decided`) still decides every measurement near it."""
    worst = band.worst(roll, pitch)
    margin = band.confidence * stderr
    return worst - margin > band.tolerance and stderr <= CORRECTION_PRECISION * worst


class Meter:
    """Reads, records and measures the IMU for the loop.

    Parameters
    ----------
    model : Model
    imu : hexopt.hardware.ImuPort
    recorder : hexopt.loop.recorder.Recorder
    config : RunnerConfig
    correction : (3, 3) array, optional
        The calibration's accelerometer correction (:meth:`Calibration.imu_correction`),
        applied to every raw accelerometer vector; None: none.
    accel_scale : hexopt.imu.plausibility.AccelScale, optional
        The calibration's measured accelerometer scale: every still measurement's magnitude is
        judged against it (:meth:`judge_scale`: a note, not a fault; the datasheet's worst case
        is the fault).
    """

    def __init__(self, model, imu, recorder, config, correction=None, accel_scale=None):
        self.model, self.imu, self.recorder, self.config = model, imu, recorder, config
        self.correction = correction
        self.accel_scale = accel_scale
        #: The note of the first still measurement whose |a| contradicted :attr:`accel_scale`
        #: (:meth:`judge_scale`), None while none has.
        self.scale_note = None
        self.detector = StillnessDetector(gyro_threshold_rad_s=config.still_gyro,
                                          accel_std_threshold_m_s2=config.still_accel_std,
                                          min_samples=min(10, config.still_window))
        self.gyro_bias = np.zeros(3)
        self.filter = ComplementaryFilter(gain=FILTER_GAIN)
        #: Whether the gyro bias is known (the trace then comes from the filter).
        self.has_bias = False
        #: The last measurement carried across the move by the gyro (:meth:`start_carry`).
        self.carry = None
        #: The gyro-propagated attitude at every sample, (t, up in the trace's frame), while
        #: :meth:`start_trace` is on; None otherwise.
        self.trace = None
        self._trace_frame = None
        self._last_t = None
        self._still_samples = []

    # -- reading -----------------------------------------------------------------------------

    def read(self, n: int, period: float | None = None) -> list:
        """Read and record ``n`` samples; when the read fails, the samples it got are recorded
        before the fault propagates (the log holds every sample read)."""
        try:
            samples = self._corrected(self.imu.read_samples(n, period))
        except ImuError as exc:
            self._record(self._corrected(getattr(exc, "samples", ())))
            raise
        self._record(samples)
        return samples

    def _corrected(self, samples) -> list:
        """The samples with the calibration's IMU correction applied to the accelerometer
        (IMU axes; the gyro and the saturation flags are the sensor's own)."""
        if self.correction is None:
            return list(samples)
        C = self.correction
        return [dataclasses.replace(s, accel=C @ np.asarray(s.accel, float)) for s in samples]

    def _record(self, samples) -> None:
        """Log each sample (the trace): the paper's roll/pitch of the fused attitude, or of the
        accelerometer alone until the gyro bias is known (the uncorrected MPU-6050 gyro can be
        off by tens of deg/s)."""
        for s in samples:
            dt = 0.0 if self._last_t is None else max(0.0, s.t_s - self._last_t)
            self._last_t = s.t_s
            if self.has_bias:
                self.filter.update(s.gyro, s.accel, dt)
                roll, pitch = tilt.paper_roll_pitch(self.filter.up_imu())
                if self.trace is not None:
                    self.trace.append((s.t_s, self.filter_up(self._trace_frame)))
            else:
                roll, pitch = tilt.paper_roll_pitch(s.accel)
            self.recorder.sample(s, roll, pitch)
        if self.carry is not None:
            self.carry.add(samples)

    # -- the gyro ----------------------------------------------------------------------------

    def measure_gyro_bias(self):
        """Wait until still, then measure the gyro bias; the filter starts from the still
        samples' mean, and the first :meth:`measure_up` from the samples themselves.

        Returns
        -------
        hexopt.imu.GyroBias, float
            The bias and its standard error, and the die temperature over the window, °C.

        Raises
        ------
        ImuError
            Not still within ``still_timeout``.
        """
        cfg = self.config
        deadline = self.recorder.now() + cfg.still_timeout + cfg.gyro_bias_samples / self.imu.sample_rate_hz
        while True:
            samples = self.read(cfg.gyro_bias_samples)
            try:
                bias = calibrate_gyro_bias(samples, detector=self.detector)
                break
            except NotStillError as exc:
                if self.recorder.now() > deadline:
                    raise ImuError(f"gyro bias calibration: {exc}") from None
        self.gyro_bias = np.asarray(bias.bias_rad_s, float)
        self.filter = ComplementaryFilter(gain=FILTER_GAIN, gyro_bias=self.gyro_bias)
        self.filter.reset(np.mean([s.accel for s in samples], axis=0))
        self.has_bias = True
        self._still_samples = list(samples)  # the robot was still: the first measurement's start
        return bias, float(np.mean([s.temp_c for s in samples]))

    def start_carry(self, bias_stderr: float, temp_c: float, offset: dict) -> None:
        """Carry each still measurement across the next move (:class:`GyroCarry`)."""
        self.carry = GyroCarry(self.gyro_bias, bias_stderr, temp_c, 1.0 / self.imu.sample_rate_hz,
                               accel_from_gyro=self.correction, **offset)

    def forget_still_samples(self) -> None:
        """The gyro calibration's still samples are stale (the robot moved since): the next
        measurement starts afresh."""
        self._still_samples = []

    def _carry_prior(self):
        """(up, stderr) the gyro carried since the last measurement (IMU axes; rad), or None."""
        return None if self.carry is None else self.carry.prior()

    # -- measuring ---------------------------------------------------------------------------

    def measure_up(self, band, frame, leveller, resync: Callable[[str], bool]) -> Measurement:
        """Gravity-up averaged while still, as long as it takes to tell (:meth:`Band.decided`).

        Samples accumulate in chunks of ``still_window``; the measurement ends as soon as the
        band's verdict on it is clear (inside, or outside and precise enough to act on:
        :func:`coarse_enough`), or at ``max_window`` samples. A wide band is decided in one
        chunk; a tight one gets the long average it needs. Motion (:class:`NotStillError`)
        restarts the average; so does a pose changed behind the loop's back (``resync``, asked
        once the verdict is in, returns True).

        Parameters
        ----------
        band : Band
        frame : hexopt.levelling.frame.LevelFrame
            The run's target frame.
        leveller : Leveller
            Its band rule (an attitude's error from the target).
        resync : callable
            ``resync(where) -> bool`` (:meth:`hexopt.loop.commander.Commander.resync`).
        """
        cfg = self.config
        estimator = GravityEstimator(self.model.imu_rotation, detector=self.detector, gyro_bias=self.gyro_bias)
        deadline = self.recorder.now() + cfg.still_timeout
        # The gyro calibration's samples were taken while still, just before: the first
        # measurement starts from them instead of from zero (then only once).
        window, self._still_samples = self._still_samples[-cfg.max_window:], []
        reuse = bool(window)
        # What the gyro carried across the move since the last measurement: a prior, taken as
        # the window starts (the body is still through the window: the estimator checks).
        prior = self._carry_prior()
        while True:
            if not reuse:
                window += self.read(cfg.still_window)
            reuse = False
            try:
                est = estimator.estimate(window)
            except NotStillError as exc:
                window = []
                prior = self._carry_prior()  # after the motion
                if self.recorder.now() > deadline:
                    raise ImuError(f"the robot did not come to rest within {cfg.still_timeout:g} s "
                                   f"({exc})") from None
                continue
            sample_stderr = est.stderr_rad * math.sqrt(est.n)  # the window's own, per sample
            est, carried, prior = self._with_prior(est, prior)
            roll, pitch = frame.band_angles(est.up_imu, est.up_body, leveller)
            if (band.decided(roll, pitch, est.stderr_rad) or coarse_enough(band, roll, pitch, est.stderr_rad)
                    or len(window) >= cfg.max_window):
                if resync("during the measurement"):
                    window, deadline = [], self.recorder.now() + cfg.still_timeout  # measure the new pose
                    prior = self._carry_prior()  # the gyro saw it
                    continue
                return self._finish(est, window, carried, frame, sample_stderr)

    def _with_prior(self, est, prior):
        """``est`` fused with the gyro's ``prior`` (or not, when they disagree): the estimate,
        a note for the log and the prior still in use."""
        if prior is None:
            return est, "", None
        fused = fuse(prior[0], prior[1], est.up_imu, est.stderr_rad)
        if fused is None:
            return est, (f"; the gyro's prior ({math.degrees(prior[1]):.4f} deg) disagrees with "
                         f"the new average by {math.degrees(tilt.angle_between(prior[0], est.up_imu)):.3f} "
                         f"deg: not used"), None
        note = (f"; with the gyro's prior across the move (stderr {math.degrees(prior[1]):.4f} deg; "
                f"this window alone {math.degrees(est.stderr_rad):.4f} deg)")
        return self._with_up(est, *fused), note, prior

    def _finish(self, est, window, carried: str, frame, sample_stderr: float) -> Measurement:
        """Judge its |a| (:meth:`judge_scale`), log the measurement, start the carry from it,
        return it."""
        note = self.judge_scale(window)
        warning = f"; warning: {note}" if note else ""
        self.recorder.event("measure", f"{len(window)} samples, up stderr "
                                       f"{math.degrees(est.stderr_rad):.4f} deg{carried}{warning}",
                            *tilt.paper_roll_pitch(est.up_imu))
        if self.carry is not None:
            self.carry.start(est.up_imu, est.stderr_rad, window[-1].t_s)
        # what turned the body while it was "still": a moving ground's drift, the settle wait's
        # zero after the next command (noise, ~0.003 deg/s, on still ground)
        rate = np.mean([np.asarray(c.gyro, float) for c in window], axis=0) - self.gyro_bias
        seen = est if frame.target is None else self._in_frame(est, frame)
        return Measurement(seen, est.up_body, rate, sample_stderr)

    def _with_up(self, est, up_imu, stderr: float):
        """``est`` with another gravity-up (IMU axes) and standard error."""
        up_body = self.model.imu_rotation @ up_imu
        roll, pitch = body_roll_pitch(up_body)
        return dataclasses.replace(est, up_body=up_body, up_imu=up_imu, stderr_rad=stderr,
                                   roll_rad=roll, pitch_rad=pitch)

    def _in_frame(self, est, frame):
        """``est`` seen from the commanded attitude: ``up_body`` turned into the target's frame
        (what the solver levels to body z), ``up_imu`` and the REP-103 angles to match."""
        up = frame.to_target(est.up_body)
        roll, pitch = body_roll_pitch(up)
        return dataclasses.replace(est, up_body=up, up_imu=self.model.imu_rotation.T @ up,
                                   roll_rad=roll, pitch_rad=pitch)

    def estimate(self, samples):
        """Gravity-up of ``samples`` (still, bias-corrected): an UpEstimate, body frame.

        Raises
        ------
        NotStillError
        """
        est = GravityEstimator(self.model.imu_rotation, detector=self.detector,
                               gyro_bias=self.gyro_bias).estimate(samples)
        self.judge_scale(samples)
        return est

    def look(self, samples: int, timeout_s: float, what: str):
        """Gravity-up averaged over ``samples`` still samples, body frame (an UpEstimate).

        Raises
        ------
        ImuError
            Not still within ``timeout_s``: the message starts with ``what``.
        """
        est = GravityEstimator(self.model.imu_rotation, detector=self.detector, gyro_bias=self.gyro_bias)
        deadline = self.recorder.now() + timeout_s
        while True:
            try:
                window = self.read(samples)
                up = est.estimate(window)
                self.judge_scale(window)
                return up
            except NotStillError as exc:
                if self.recorder.now() > deadline:
                    raise ImuError(f"{what}: the robot did not come to rest within "
                                   f"{timeout_s:g} s ({exc})") from None

    def judge_scale(self, window) -> str | None:
        """The note when ``window`` (still samples, the calibration's correction applied) is the
        first still measurement whose |a| contradicts the calibration's measured scale
        (:attr:`accel_scale`) beyond its stated uncertainty; None otherwise (and once one has:
        it is noted once, in the summary's ``calibration_notes``).

        Beyond: outside :meth:`hexopt.imu.plausibility.AccelScale.bounds`, the scale ± (4σ of
        the difference, √(σ² + the window's own standard error²), + the datasheet's drift over
        the die temperature's distance from the calibration's + the datasheet's tilt rate ×
        (this reading's angle from the level reference + the calibration's poses')). No
        temperature correction is applied to |a| (the datasheet bounds the drift, it does not
        give it): the bound widens instead. Not a fault: a different robot's calibration, or an
        IMU changed since, reads another |a|; the datasheet's worst case, which every
        measurement is checked against, stays the fault."""
        if self.accel_scale is None or self.scale_note is not None or not window:
            return None
        scale = self.accel_scale
        accel = np.array([np.asarray(s.accel, float) for s in window])
        raw = accel if scale.raw_from_corrected is None else accel @ np.asarray(scale.raw_from_corrected).T
        ratios = np.linalg.norm(raw, axis=1) / STANDARD_GRAVITY
        se = float(np.std(ratios, ddof=1)) / math.sqrt(len(ratios)) if len(ratios) > 1 else 0.0
        temp = float(np.mean([s.temp_c for s in window]))
        ratio, lo, hi, tilt_rad = scale.judge(accel.mean(axis=0), STANDARD_GRAVITY,
                                              self.model.imu_rotation.T @ tilt.Z, temp, se)
        if lo <= ratio <= hi:
            return None
        self.scale_note = (
            f"the accelerometer reads |a| = {ratio:.4f} g at rest, where the calibration's "
            f"{scale.scale:.4f} +- {scale.sigma:.4f} g allows {lo:.4f} to {hi:.4f} g (4 sigma with this "
            f"window's {se:.4f}, the drift over {temp - scale.temperature_c:+.1f} C, "
            f"{math.degrees(tilt_rad):.1f} deg from the level reference): a different robot's "
            f"calibration, or this IMU changed since (calibrate this robot: hexopt calibrate)")
        notes = getattr(self.recorder.summary, "calibration_notes", None)
        if notes is not None:
            notes.append(self.scale_note)
        return self.scale_note

    def settle(self, rate_threshold: float, base_rate=None) -> None:
        """After the servos' moving flag: read until the body is still (bias-corrected gyro rate
        less ``base_rate`` below ``rate_threshold`` in two chunks of :data:`SETTLE_CHUNK` in a
        row), or ``still_timeout`` (then the measurement's own stillness test decides). The
        gyro only: the accelerometer's spread is the measurement's business.

        Parameters
        ----------
        rate_threshold : float
            rad/s.
        base_rate : (3,) array, optional
            What counts as still, IMU frame, rad/s: a moving ground's drift (the body rides on
            it); None: zero.
        """
        if not self.config.settle or not self.has_bias:
            return
        base = np.zeros(3) if base_rate is None else base_rate
        deadline = self.recorder.now() + self.config.still_timeout
        quiet = 0
        while quiet < 2 and self.recorder.now() < deadline:
            chunk = self.read(SETTLE_CHUNK, self.config.poll_period)
            rate = np.mean([np.asarray(c.gyro, float) for c in chunk], axis=0) - self.gyro_bias - base
            quiet = quiet + 1 if float(np.linalg.norm(rate)) < rate_threshold else 0

    # -- the gyro-propagated attitude --------------------------------------------------------

    def filter_up(self, frame) -> np.ndarray:
        """Gravity-up of the gyro-propagated attitude (:attr:`filter`), ``frame``'s target frame."""
        return frame.to_target(self.model.imu_rotation @ self.filter.up_imu())

    def filter_stderr(self, sample_stderr: float) -> float:
        """Standard error of :meth:`filter_up`, rad: the accelerometer's per-sample noise
        ``sample_stderr`` (rad, from the last still measurement) through the filter's gain."""
        return filtered_stderr(sample_stderr, self.filter.gain, 1.0 / self.imu.sample_rate_hz)

    def start_trace(self, frame) -> list:
        """Record the gyro-propagated attitude (``frame``'s target frame) at every sample from
        now on: the list it fills."""
        self._trace_frame, self.trace = frame, []
        return self.trace
