r"""Each servo's dead band from the body's turn when its pulse is stepped (pure logic, no I/O).

The physics. A hobby servo ignores a command within half its dead band ``h`` of the setpoint
it holds; when the command leaves that band it moves, and (an analog servo) stops anywhere
inside the band about the new command. So while the pulse is stepped by ``δ`` one way, the
servo moves at the first command ``c_j`` with ``d_j (c_j − s_j) > h`` (``d_j = ±1`` the
stepping direction, ``s_j`` the setpoint it held): ``s_j = c_j − d_j h − d_j u_j``, ``u_j`` in
``[0, δ)`` how far the step overshot the band's edge. Between two such *triggers* the setpoint
changes by the move ``m_j`` of trigger ``j``, so

    c_{j+1} − c_j = m_j + (d_{j+1} − d_j) h + (d_{j+1} u_{j+1} − d_j u_j)

Two triggers the same way give the move in µs (``h`` cancels); a reversal (up, then down)
gives ``c_j − c_{j+1} = B − m_j`` with ``B = 2h`` the full band. The moves are not known in
µs, only through the body: a knee (or femur) lifts or lowers its foot and the body turns by
``T_j = k m_j`` over its feet. The gyro sees that turn far better than the accelerometer sees
the tilt it leaves (integrated over a quarter-second window the MPU-6050's rate noise is
about 0.002°, where averaging the accelerometer to the same 0.002° takes some 90 s), so
each step's window is integrated and projected on the servo's own turn axis. With the
overshoot's mean ``δ/2`` taken out, every pair of successive triggers is one row of a linear
least-squares problem in ``(1/k, B)``::

    c_{j+1} − c_j − (d_{j+1} − d_j) δ/2 = T_j / k + (d_{j+1} − d_j) / 2 · B

whatever the stop point inside the band is, as long as where the band's edge falls between
two steps is as likely anywhere (a servo that stops at its band's edge follows each step by one
step once it moves: its overshoot is a whole ``δ``, and its band reads up to one step wide).
The same-way pairs fix ``1/k`` (µs of setpoint per rad of body turn, the servos' sag
included), the reversals ``B``. A move too small to see (under the detection threshold)
merges two triggers into one: the row is then off by that move, at most the threshold's
worth of µs (0.7–1.2 µs on the paper's robot), which the prior and the residuals carry into
``σ``.

The probe (:class:`BandProbe`) decides the next pulse from each window's turn: it steps by
:data:`STEP_US` in the direction :data:`PATTERN` says until a turn beyond the threshold (the
trigger), then goes on to the next entry of the pattern (two triggers each way: reversals and
same-way pairs alternate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Pulse step on a Maestro, µs: two of its quarter-µs (a step's overshoot past the band's edge
#: is uniform in [0, δ): 0.14 µs rms per trigger; a quarter-µs step would halve that and
#: double the time).
STEP_US = 0.5
#: The trigger directions in order (+1: increasing pulse): two each way, so the pairs of
#: successive triggers alternate between same-way (the scale ``1/k``) and reversals (the band).
PATTERN = (1, 1, -1, -1, 1, 1, -1, -1, 1)
#: A window's turn along the servo's axis beyond this many of its noise σ is a move (some
#: 50-100 windows a servo: at 5σ a false trigger is about a one-in-30 000 event per servo).
DETECT_SIGMAS = 5.0
#: Give up a direction after stepping this far without a trigger, µs: no servo's band is
#: this wide (the twin's widest is 8 µs); the body does not turn with this servo.
MAX_TRAVEL_US = 16.0
#: Fewer rows than this (pairs of successive triggers) leave the band unmeasured.
MIN_ROWS = 4


@dataclass(frozen=True)
class Trigger:
    """One move seen: the pulse that started it (µs), the stepping direction (±1) and the body's
    turn in its window along the servo's axis (rad, positive for a move of increasing pulse)."""

    command_us: float
    direction: int
    turn_rad: float


@dataclass(frozen=True)
class BandEstimate:
    """A servo's measured dead band.

    Attributes
    ----------
    band_us, sigma_us : float
        The full dead band and its 1σ, µs of pulse.
    us_per_rad : float
        The fitted ``1/k``: µs of setpoint per rad of the body's turn about the servo's axis.
    rows, reversals : int
        Pairs of successive triggers used, and how many of them were reversals.
    """

    band_us: float
    sigma_us: float
    us_per_rad: float
    rows: int
    reversals: int


def fit_band(triggers, step_us: float, turn_sigma_rad: float) -> BandEstimate | None:
    """The band from successive triggers (:class:`Trigger`, in the order they happened).

    Parameters
    ----------
    step_us : float
        The pulse step the triggers were found with, µs (the overshoot's mean is half of it).
    turn_sigma_rad : float
        1σ of one window's turn, rad (the rows' noise in the turn; the pulses' own is the
        overshoot's, ``δ/√12`` per trigger).

    Returns
    -------
    BandEstimate or None
        None with fewer than :data:`MIN_ROWS` rows, or without both a reversal and a same-way
        pair (then ``1/k`` or the band is not determined), or with a scale ``1/k`` that is not
        positive (the turns do not follow the pulse: not this servo's doing).
    """
    rows, rhs = [], []
    for a, b in zip(triggers, triggers[1:]):
        rev = (b.direction - a.direction) / 2.0
        rows.append((a.turn_rad, rev))
        rhs.append(b.command_us - a.command_us - rev * step_us)
    n_rev = sum(1 for _, r in rows if r != 0)
    if len(rows) < MIN_ROWS or n_rev == 0 or n_rev == len(rows):
        return None
    A, y = np.array(rows, float), np.array(rhs, float)
    x, *_ = np.linalg.lstsq(A, y, rcond=None)
    if not x[0] > 0:
        return None
    resid = y - A @ x
    # a priori: each row has two overshoots (δ²/12 each), one window's turn through 1/k, and
    # may have merged a move too small to see (uniform up to the threshold's worth of µs)
    missed = DETECT_SIGMAS * turn_sigma_rad * x[0]
    prior = 2.0 * step_us ** 2 / 12.0 + (x[0] * turn_sigma_rad) ** 2 + missed ** 2 / 12.0
    dof = len(rows) - 2
    scale = max(prior, float(resid @ resid) / dof) if dof > 0 else prior
    cov = scale * np.linalg.inv(A.T @ A)
    return BandEstimate(band_us=float(x[1]), sigma_us=math.sqrt(float(cov[1, 1])), us_per_rad=float(x[0]),
                        rows=len(rows), reversals=n_rev)


@dataclass
class BandProbe:
    """Where to put one servo's pulse next, from each window's turn (no I/O: the calibrator
    sends :attr:`command_us`, measures the window, calls :meth:`observe`).

    Parameters
    ----------
    start_us : float
        The pulse the servo holds now, µs.
    threshold_rad : float
        A window's turn beyond this (in the stepping direction) is a move, rad.
    limits_us : (float, float)
        The pulses the probe may send, µs.
    step_us : float
    pattern : tuple of ±1
    max_travel_us : float
    """

    start_us: float
    threshold_rad: float
    limits_us: tuple
    step_us: float = STEP_US
    pattern: tuple = PATTERN
    max_travel_us: float = MAX_TRAVEL_US
    #: The moves seen so far, in order.
    triggers: list = field(default_factory=list, init=False)
    #: Why the probe stopped early (None: it ran its pattern, or is still running).
    stopped: str | None = field(default=None, init=False)

    def __post_init__(self):
        self.command_us = float(self.start_us)
        self._travel = 0.0
        self._advance()

    @property
    def done(self) -> bool:
        """The pattern is through, or the probe gave up (:attr:`stopped`)."""
        return self.stopped is not None or len(self.triggers) >= len(self.pattern)

    @property
    def direction(self) -> int:
        """The stepping direction now (±1)."""
        return self.pattern[min(len(self.triggers), len(self.pattern) - 1)]

    def observe(self, turn_rad: float) -> bool:
        """The turn (rad, along the servo's axis) of the window after :attr:`command_us` was
        sent; moves the probe to its next pulse (or ends it). True: a move (a trigger, whose
        turn :meth:`settled` may replace with the body's net turn once it has stopped
        swaying)."""
        d = self.direction
        moved = d * turn_rad > self.threshold_rad
        if moved:
            self.triggers.append(Trigger(self.command_us, d, float(turn_rad)))
            self._travel = 0.0
        if not self.done:
            self._advance()
        return moved

    def settled(self, turn_rad: float) -> None:
        """The last trigger's move turned the body by ``turn_rad`` in all (rad, along the
        servo's axis), measured once the body stopped swaying on its feet."""
        last = self.triggers[-1]
        self.triggers[-1] = Trigger(last.command_us, last.direction, float(turn_rad))

    def _advance(self) -> None:
        d = self.direction
        nxt = self.command_us + d * self.step_us
        lo, hi = self.limits_us
        if not lo <= nxt <= hi:
            self.stopped = f"the pulse limit {lo if d < 0 else hi:.1f} us"
        elif self._travel + self.step_us > self.max_travel_us:
            self.stopped = f"no move seen over {self.max_travel_us:g} us of pulse"
        else:
            self.command_us, self._travel = nxt, self._travel + self.step_us

    def estimate(self, turn_sigma_rad: float) -> BandEstimate | None:
        """:func:`fit_band` of the triggers so far."""
        return fit_band(self.triggers, self.step_us, turn_sigma_rad)
