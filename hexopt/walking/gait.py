r"""The wave gait: one leg in the air at a time, five carrying the body (units s, m, rad).

Why a wave gait: at the stance every knee of the reference robot already carries ~75 % of an
S3111's stall torque; with five feet down ~90 %, with four ~112 %, with three ~150 %
(:func:`hexopt.robot.statics.load_table`), so only a gait that lifts one leg at a time is
within the servos (duty factor β = 5/6, the largest a six-legged gait has).

A cycle of ``period_s`` is cut into six equal slots; in slot k the leg ``order[k]`` swings
and the five others stand. Per leg, the phase ψ ∈ [0, 1) runs from the start of its swing::

      ψ:  0 ── swing ── 1/6 ─────────────── stance ─────────────── 1
          lift, hip forward, lower      hip sweeps back at the body's speed

The order is the classic back-to-front wave (LR, LM, LF, RR, RM, RF): each leg lands just
ahead of where the next one on its side lifts, and the two sides alternate half a cycle
apart, so the lifted corner is never next to a leg that has only just landed.

During stance a foot moves backwards along the walking direction (the body's ``heading``)
at the body's speed, ``stride_m`` in the stance's 5/6 of a period: ``speed = stride /
(β period)``. Where the foot is along the stride is :meth:`WaveGait.along`: +½ stride at
touch-down (forward), −½ at lift-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: The swing order, back to front on each side, the sides half a cycle apart.
WAVE_ORDER = ("LR", "LM", "LF", "RR", "RM", "RF")


@dataclass(frozen=True)
class LegPhase:
    """Where one leg is in the gait.

    Attributes
    ----------
    swing : bool
        In the air.
    s : float
        Progress through the current swing or stance, 0 → 1.
    cycle : int
        Whole cycles since the start.
    """

    swing: bool
    s: float
    cycle: int


@dataclass(frozen=True)
class WaveGait:
    """Timing of the wave gait.

    Attributes
    ----------
    period_s : float
        One cycle: every leg swings once, s.
    stride_m : float
        How far a foot moves relative to the body over its stance (= how far the body moves
        per cycle), m.
    order : tuple of str
        The swing order (:data:`WAVE_ORDER`).
    """

    period_s: float
    stride_m: float
    order: tuple = WAVE_ORDER

    def __post_init__(self):
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise ValueError(f"period_s: must be a finite time > 0 s, got {self.period_s!r}")
        if not (math.isfinite(self.stride_m) and self.stride_m > 0):
            raise ValueError(f"stride_m: must be a finite length > 0 m, got {self.stride_m!r}")
        if sorted(self.order) != sorted(set(self.order)) or len(self.order) < 2:
            raise ValueError(f"order: each leg once, got {self.order!r}")

    @classmethod
    def for_speed(cls, speed_m_s: float, stride_m: float, order=WAVE_ORDER) -> "WaveGait":
        """The gait that walks at ``speed_m_s`` with strides of ``stride_m``."""
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise ValueError(f"speed: must be a finite speed > 0 m/s, got {speed_m_s!r}")
        if not (math.isfinite(stride_m) and stride_m > 0):
            raise ValueError(f"stride_m: must be a finite length > 0 m, got {stride_m!r}")
        duty = 1.0 - 1.0 / len(order)
        return cls(period_s=stride_m / (duty * speed_m_s), stride_m=stride_m, order=tuple(order))

    @property
    def duty(self) -> float:
        """Fraction of a cycle each foot stands (5/6)."""
        return 1.0 - 1.0 / len(self.order)

    @property
    def swing_s(self) -> float:
        """Duration of one swing, s."""
        return self.period_s / len(self.order)

    @property
    def speed_m_s(self) -> float:
        """The body's speed over the ground if no foot slips, m/s."""
        return self.stride_m / (self.duty * self.period_s)

    def _slot(self, t: float) -> tuple[int, float]:
        """The slot ``t`` falls in (whole swing times since the start; negative before it) and
        how far into it, s: the one rule :meth:`phase` and :meth:`swinging` both use."""
        slot = math.floor(t / self.swing_s)
        return slot, t - slot * self.swing_s

    def phase(self, leg: str, t: float) -> LegPhase:
        """Where ``leg`` is at ``t`` s after the gait's start."""
        n = len(self.order)
        slot, into = self._slot(t)
        m = slot - self.order.index(leg)  # slots since this leg's first lift
        cycle = math.floor(m / n)
        pos = m - cycle * n
        frac = min(max(into / self.swing_s, 0.0), 1.0)
        if pos == 0:
            return LegPhase(True, frac, cycle)
        return LegPhase(False, (pos - 1 + frac) / (n - 1), cycle)

    def swinging(self, t: float) -> str | None:
        """The leg in the air at ``t`` (None before the start)."""
        if t < 0:
            return None
        return self.order[self._slot(t)[0] % len(self.order)]

    def along(self, ph: LegPhase) -> float:
        """Where the foot is along the stride, m: +½ stride (forward) at touch-down, −½ at
        lift-off; in the swing it goes back to the front (smoothstep in the swing's middle,
        :data:`SWING_MOVE`)."""
        half = 0.5 * self.stride_m
        if not ph.swing:
            return half - self.stride_m * ph.s
        return -half + self.stride_m * swing_progress(ph.s)


#: Fractions of a swing: the foot rises over [0, SWING_LIFT], moves forward over
#: [SWING_LIFT, 1 - SWING_LIFT] (smoothstep), and comes down over the last SWING_LIFT.
SWING_LIFT = 0.2


def swing_progress(s: float) -> float:
    """How far along its forward move a swinging foot is, 0 → 1 (smoothstep between the lift
    and the lowering)."""
    x = min(max((s - SWING_LIFT) / (1.0 - 2.0 * SWING_LIFT), 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def swing_height(s: float) -> float:
    """Fraction of the lift height a swinging foot is at, 0 → 1 → 0 (smoothstep up over the
    first :data:`SWING_LIFT`, held, down over the last)."""
    if s <= SWING_LIFT:
        x = s / SWING_LIFT
    elif s >= 1.0 - SWING_LIFT:
        x = (1.0 - s) / SWING_LIFT
    else:
        return 1.0
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)
