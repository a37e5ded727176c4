"""The tolerance band: the one rule for "levelled", and for "measured well enough to tell".

The band is checked on the paper's roll and pitch (eqs. 1–2, in the IMU's axes,
:func:`hexopt.robot.tilt.paper_roll_pitch`), as the paper's robot did: the body is levelled
when ``max(|roll|, |pitch|) ≤ tolerance``.

A measurement is an average with a standard error σ. It is *decided* when that rule gives
the same answer for every value within ``confidence · σ`` of the estimate — clearly inside, or
clearly outside with σ small enough (``σ ≤ precision · tolerance``, or no more than the
``scatter`` the correction's own servos will add to where it lands, whichever is larger) for
the correction computed from it to land inside. The runner keeps averaging until a measurement
is decided (or its window is full); the leveller then applies :meth:`Band.contains` to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Band:
    """A tolerance band on the paper's roll and pitch.

    Attributes
    ----------
    tolerance : float
        Half-width on roll and on pitch, rad (the paper: 0.3° and 0.035°).
    confidence : float
        z: how many standard errors make a measurement's verdict clear.
    precision : float
        Act on a measurement outside the band only once its standard error is below this
        fraction of ``tolerance`` (or below ``scatter``).
    scatter : float
        How far, per axis (rad, a standard deviation), a correction lands from where it was
        aimed however precisely it was measured: its servos' stop points inside their dead
        bands (:func:`hexopt.levelling.landing.landing_scatter`); 0: not known. A measurement
        outside the band is precise enough to act on once its standard error is down to it.
    """

    tolerance: float
    confidence: float = 1.0
    precision: float = 0.5
    scatter: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ValueError(f"tolerance: must be a positive finite angle, got {self.tolerance!r}")
        if not (math.isfinite(self.confidence) and self.confidence >= 0):
            raise ValueError(f"confidence: must be >= 0, got {self.confidence!r}")
        if not (math.isfinite(self.precision) and self.precision > 0):
            raise ValueError(f"precision: must be positive, got {self.precision!r}")
        if not (math.isfinite(self.scatter) and self.scatter >= 0):
            raise ValueError(f"scatter: must be a finite angle >= 0, got {self.scatter!r}")

    @staticmethod
    def worst(roll: float, pitch: float) -> float:
        """The larger of |roll| and |pitch|, rad."""
        return max(abs(roll), abs(pitch))

    def contains(self, roll: float, pitch: float) -> bool:
        """Whether (roll, pitch) is inside the band: levelled."""
        return self.worst(roll, pitch) <= self.tolerance

    def decided(self, roll: float, pitch: float, stderr: float) -> bool:
        """Whether a measurement with standard error ``stderr`` (rad) is good enough to act on:
        clearly inside, or clearly outside and precise enough for its correction to land."""
        worst, margin = self.worst(roll, pitch), self.confidence * stderr
        inside = worst + margin <= self.tolerance
        outside = worst - margin > self.tolerance and stderr <= self.enough()
        return inside or outside

    def enough(self) -> float:
        """The standard error (rad) at which a measurement outside the band is precise enough
        to act on: ``precision · tolerance`` or ``scatter``, the larger."""
        return max(self.precision * self.tolerance, self.scatter)

    def describe(self) -> str:
        """``"+-0.3 deg"``."""
        return f"+-{math.degrees(self.tolerance):g} deg"
