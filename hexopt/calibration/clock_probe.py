"""Each PCA9685 board's clock timed against the host's: the frame period from the rising edges
one of its outputs makes on a host GPIO line (``[controller] clock_probes``), as a clock factor
the driver and the calibration use (docs/pca9685.md "Measuring the clocks").

Why time, not tilt: a femur's or tibia's pulse through a board's clock is a straight line in the
pulse, which that joint's own gain and offset reproduce exactly, so the calibration's tilt
measurements see a board's clock only through its coxas and the offsets' priors (fitted clock
differences 1.7-2.6 % rms off on the population; docs/calibration.md). A frame period timed over
a few seconds is known to parts per million.

A board's frame lasts ``(PRE_SCALE + 1) × 4096`` oscillator periods (data sheet §7.3.5), so its
oscillator runs at ``(PRE_SCALE + 1) × 4096 / T``; its clock factor is that over the model's
``oscillator_hz``. The host timestamps the edges by its own crystal, whose error
(:data:`HOST_CLOCK_TOLERANCE`) the factor inherits; the timestamps' jitter (interrupt latency,
missed and late edges) averages out over the fit.

Functions of floats only (the core); :mod:`hexopt.servo.clock_measure` runs the measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.errors import HexoptError

#: How far the host's own clock may be off, a fraction: [assumed] ±50 ppm, a common crystal's
#: tolerance with its ageing (a Raspberry Pi's crystal is not specified publicly); uniform, so
#: its σ is this / √3.
HOST_CLOCK_TOLERANCE = 50e-6
#: A timestamp further than this from the fitted frame line is a late edge (interrupt latency)
#: and left out, in units of the residuals' robust σ (1.4826 × MAD), with a floor of
#: :data:`MIN_OUTLIER_S`.
OUTLIER_SIGMAS = 5.0
MIN_OUTLIER_S = 20e-6
#: Fewest edges a period is fitted from.
MIN_EDGES = 20


class ClockProbeError(HexoptError):
    """The edges timed on a probe's line do not make a board's frame."""


@dataclass(frozen=True)
class FramePeriod:
    """A frame period fitted to edge timestamps.

    Attributes
    ----------
    period_s, sigma_s : float
        The frame period and its 1σ from the fit's scatter, s (host clock).
    edges : int
        Edges the fit used.
    missed : int
        Frames between the first and last edge without an edge (interrupts lost).
    rejected : int
        Edges left out as late (:data:`OUTLIER_SIGMAS`).
    jitter_s : float
        The used edges' rms residual, s.
    """

    period_s: float
    sigma_s: float
    edges: int
    missed: int
    rejected: int
    jitter_s: float


def _line_fit(n: np.ndarray, t: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Least squares ``t = a + T n``: (T, its 1σ, residuals)."""
    A = np.column_stack([np.ones_like(n), n])
    coef, *_ = np.linalg.lstsq(A, t, rcond=None)
    res = t - A @ coef
    dof = max(len(t) - 2, 1)
    s2 = float(res @ res) / dof
    cov = s2 * np.linalg.inv(A.T @ A)
    return float(coef[1]), math.sqrt(max(float(cov[1, 1]), 0.0)), res


def fit_frame_period(timestamps_s, nominal_s: float, tolerance: float) -> FramePeriod:
    """The frame period of rising edges timed at ``timestamps_s`` (s, host clock, ascending),
    a frame expected to last ``nominal_s`` within ``tolerance`` (a fraction).

    Edges are numbered by frame from the median spacing (a lost edge skips a number), a line is
    fitted through (frame, time), late edges are left out and the line fitted again.

    Raises
    ------
    ClockProbeError
        Fewer than :data:`MIN_EDGES` edges, or a median spacing outside the expected frame
        (another signal on the line, or the wrong output wired).
    """
    t = np.asarray(timestamps_s, float)
    if t.size < MIN_EDGES:
        raise ClockProbeError(f"{t.size} rising edge(s), at least {MIN_EDGES} needed")
    t = t - t[0]
    step = float(np.median(np.diff(t)))
    lo, hi = nominal_s * (1 - tolerance), nominal_s * (1 + tolerance)
    if not lo <= step <= hi:
        raise ClockProbeError(f"edges {1e3 * step:.3f} ms apart (median), expected a frame of "
                              f"{1e3 * nominal_s:.3f} ms +-{100 * tolerance:g} %")
    n = np.round(t / step)
    period, _, res = _line_fit(n, t)
    n = np.round(t / period)  # renumbered through the fitted period (a long record drifts)
    period, _, res = _line_fit(n, t)
    mad = float(np.median(np.abs(res - np.median(res))))
    keep = np.abs(res - np.median(res)) <= max(OUTLIER_SIGMAS * 1.4826 * mad, MIN_OUTLIER_S)
    if np.count_nonzero(keep) < MIN_EDGES or len(np.unique(n[keep])) != np.count_nonzero(keep):
        raise ClockProbeError(f"the edges make no steady frame ({np.count_nonzero(keep)} of {t.size} "
                              f"on one frame line)")
    period, sigma, res = _line_fit(n[keep], t[keep])
    return FramePeriod(period_s=period, sigma_s=sigma, edges=int(np.count_nonzero(keep)),
                       missed=int(n[-1] - n[0]) + 1 - t.size, rejected=int(t.size - np.count_nonzero(keep)),
                       jitter_s=float(np.sqrt(np.mean(res ** 2))))


def clock_factor(frame: FramePeriod, prescale: int, oscillator_hz: float) -> tuple[float, float]:
    """(factor, 1σ): the board's oscillator over ``oscillator_hz`` (the model's nominal, Hz),
    from its frame period at ``prescale``; the σ has the fit's and the host clock's
    (:data:`HOST_CLOCK_TOLERANCE`, uniform) in quadrature."""
    k = (prescale + 1) * 4096 / (frame.period_s * oscillator_hz)
    rel = math.hypot(frame.sigma_s / frame.period_s, HOST_CLOCK_TOLERANCE / math.sqrt(3))
    return k, k * rel


@dataclass(frozen=True)
class ClockMeasurement:
    """Every board's clock factor as timed on its probe (board order).

    Attributes
    ----------
    factors, sigmas : tuple of float
        Each board's oscillator over the model's ``oscillator_hz``, and its 1σ.
    frames : tuple of FramePeriod
        What each factor was fitted from.
    """

    factors: tuple
    sigmas: tuple
    frames: tuple

    def driver_clock(self, model) -> dict:
        """The keyword arguments of :class:`hexopt.servo.pca9685.Pca9685` (and of its
        ``set_clocks``) for boards run at these clocks: as
        :func:`hexopt.calibration.clock.driver_clock` for a calibration with these factors."""
        from hexopt.calibration.clock import clock_at

        return clock_at(model, self.factors, self.sigmas)

    def relative_sigmas(self) -> tuple:
        """Each board's 1σ as a fraction of its factor: the prior 1σ of the calibration's clock
        error relative to the driver's (the driver runs at these clocks)."""
        return tuple(s / k for k, s in zip(self.factors, self.sigmas))
