r"""Gaits of a 3-DOF serial-leg robot, pure: the swing groups, their timing, and where every
foot is at any instant (body frame, m; time s; angles rad; docs/walking.md, "The 3-DOF gait").

**Patterns.** A cycle is cut into as many equal *slots* as the pattern has swing groups; in
slot k the legs of group k swing and the others stand, so the duty factor (the fraction of a
cycle a foot stands) is 1 − 1/slots:

* **tripod** (LF, RM, LR) and (RF, LM, RR): three feet carry the body, duty ½;
* **tetrapod** (LR, RM), (LM, RF), (LF, RR): four feet, duty ⅔ — the front-to-back order on
  each side is the wave's, the right side one slot behind the left, and no two feet of one
  end or one side are up together;
* **wave** LR, LM, LF, RR, RM, RF (:data:`hexopt.walking.gait.WAVE_ORDER`): five feet, duty ⅚.

**The frame: the body's.** The closed-form inverse takes a foot in the body frame, and with
the body level and moving parallel to the ground (levelling while walking: the body stays
level, the feet follow the slope) the ground is one fixed plane ``n · p = c`` in the body
frame. A stance foot moving back along the walking direction ``d`` (in that plane) at exactly
the body's speed is then fixed in the world W (the body frame at t = 0, which the body
translates through as ``v t d`` and never turns in): ``p_W = p_B + v t d``.

**Trajectories.** Each leg has a neutral foot point ``N`` on the plane (its stance foot's x
and y, dropped vertically onto the plane). Along ``d`` the foot is ``a`` ahead of ``N``, and
``h`` above the plane along ``n``::

    stance (s: 0 → 1):  a = S/2 − S s,   h = 0                     (S: the stride)
    swing  (s: 0 → 1):  a = Hermite cubic from −S/2 to +S/2 with end slopes −S/(slots − 1)
                        h = H · 64 s³ (1 − s)³                      (H: the step height)

The swing's end slopes are the stance's velocity in swing-s units (v · swing time), so the
foot's velocity is continuous at lift-off and touch-down in both ``a`` and ``h`` (``h`` also
has zero acceleration there): no jolt of the servos and no scuff at the ends of the swing.
The Hermite curve runs 9.6 % of the stride behind the lift-off point and ahead of the
touch-down point before it turns (the foot keeps moving back as it lifts): the plan's joint
checks cover that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.robot import serial_leg as sl
from hexopt.walking.gait import WAVE_ORDER

#: The loop's tick, s (50 Hz, as the 2-DOF walk's).
TICK_S = 0.02


@dataclass(frozen=True)
class GaitPattern:
    """Which legs swing together: one group a slot, each leg in exactly one group."""

    name: str
    groups: tuple[tuple[str, ...], ...]

    def __post_init__(self):
        legs = [n for g in self.groups for n in g]
        if len(self.groups) < 2 or len(legs) != len(set(legs)):
            raise ValueError(f"{self.name}: every leg in exactly one of at least two groups, got {self.groups!r}")

    @property
    def slots(self) -> int:
        """Slots (swing groups) per cycle."""
        return len(self.groups)

    @property
    def duty(self) -> float:
        """Fraction of a cycle each foot stands."""
        return 1.0 - 1.0 / self.slots

    def slot_of(self, leg: str) -> int:
        """The slot in which ``leg`` swings."""
        for k, group in enumerate(self.groups):
            if leg in group:
                return k
        raise KeyError(f"{self.name}: no leg {leg!r} in {self.groups!r}")

    def stance_legs(self, slot: int, names) -> tuple[str, ...]:
        """The legs of ``names`` standing during ``slot``."""
        return tuple(n for n in names if n not in self.groups[slot % self.slots])


TRIPOD = GaitPattern("tripod", (("LF", "RM", "LR"), ("RF", "LM", "RR")))
TETRAPOD = GaitPattern("tetrapod", (("LR", "RM"), ("LM", "RF"), ("LF", "RR")))
WAVE = GaitPattern("wave", tuple((n,) for n in WAVE_ORDER))
#: Fastest first: the gait choice takes the first the statics allow.
PATTERNS = (TRIPOD, TETRAPOD, WAVE)


@dataclass(frozen=True)
class SerialGait:
    """A pattern's timing and stride.

    Attributes
    ----------
    pattern : GaitPattern
    stride_m : float
        How far a foot moves back relative to the body over its stance (= how far the body
        moves per cycle), m, along the ground.
    ticks_per_slot : int
        Ticks of :data:`TICK_S` per slot: the period is a whole number of ticks, so one cycle
        of ticks repeats exactly and checking it checks the whole walk.
    step_height_m : float
        Peak lift of a swinging foot above the ground, along its normal, m.
    tick_s : float
        The loop's tick, s.
    """

    pattern: GaitPattern
    stride_m: float
    ticks_per_slot: int
    step_height_m: float
    tick_s: float = TICK_S

    def __post_init__(self):
        for key in ("stride_m", "step_height_m", "tick_s"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key}: must be finite and > 0, got {v!r}")
        if not (isinstance(self.ticks_per_slot, int) and self.ticks_per_slot >= 1):
            raise ValueError(f"ticks_per_slot: must be a whole number >= 1, got {self.ticks_per_slot!r}")

    @property
    def swing_s(self) -> float:
        """One slot (a swing), s."""
        return self.ticks_per_slot * self.tick_s

    @property
    def period_s(self) -> float:
        """One cycle, s."""
        return self.pattern.slots * self.swing_s

    @property
    def ticks_per_cycle(self) -> int:
        return self.pattern.slots * self.ticks_per_slot

    @property
    def speed_m_s(self) -> float:
        """The body's speed along the ground, m/s: a stride per stance."""
        return self.stride_m / (self.pattern.duty * self.period_s)

    def phase(self, leg: str, slot_time: float) -> tuple[bool, float, int]:
        """(swinging, s in [0, 1), slot) of ``leg`` at ``slot_time`` slots (t / swing_s)
        after the start; the slot is the one running then (which group swings)."""
        slot = math.floor(slot_time + 1e-12)
        frac = min(max(slot_time - slot, 0.0), 1.0)
        n = self.pattern.slots
        m = (slot - self.pattern.slot_of(leg)) % n
        if m == 0:
            return True, frac, slot
        return False, (m - 1 + frac) / (n - 1), slot

    def offsets(self, leg: str, slot_time: float) -> tuple[float, float, bool]:
        """(a, h, swinging): the foot ``a`` m ahead of its neutral point along the walking
        direction and ``h`` m above the ground (module doc)."""
        swinging, s, _ = self.phase(leg, slot_time)
        half = 0.5 * self.stride_m
        if not swinging:
            return half - self.stride_m * s, 0.0, False
        slope = -self.stride_m / (self.pattern.slots - 1)
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        a = -half * h00 + half * h01 + slope * (h10 + h11)
        return a, self.step_height_m * 64.0 * s**3 * (1.0 - s) ** 3, True


@dataclass(frozen=True)
class Ground:
    """The ground and the walk's direction in the body frame of a level body.

    Attributes
    ----------
    normal : numpy.ndarray, (3,)
        Unit normal of the ground, out of it, body frame.
    offset : float
        ``normal · p`` on the ground, m (negative: below the body).
    direction : numpy.ndarray, (3,)
        Unit walking direction, in the ground's plane, body frame.
    inclination, yaw, heading : float
        The slope, rad; the walking direction from uphill (CCW seen from above), rad; the
        walking direction from the body's +x (CCW), rad.
    """

    normal: np.ndarray
    offset: float
    direction: np.ndarray
    inclination: float
    yaw: float
    heading: float

    def neutral(self, xy) -> np.ndarray:
        """The point of the ground vertically below (or above) body-frame ``xy``, m."""
        n = self.normal
        return np.array([xy[0], xy[1], (self.offset - n[0] * xy[0] - n[1] * xy[1]) / n[2]])


def ground(model, inclination: float = 0.0, yaw: float = 0.0, heading: float = 0.0,
           height: float | None = None) -> Ground:
    """The :class:`Ground` of a level body walking at ``heading`` (rad, from body +x) on a
    plane slope of ``inclination`` (rad, < 45°) with the walking direction ``yaw`` rad from
    uphill (0: straight up, π: down, π/2: uphill on the walk's right).

    ``height`` is the body origin's height above the ground along the vertical, m (default:
    the stance feet's mean depth below it), so the ground passes through (0, 0, −height).
    """
    if not (math.isfinite(inclination) and 0.0 <= inclination < math.pi / 4):
        raise ValueError(f"inclination: must lie in [0, 45) deg, got {math.degrees(inclination)!r} deg")
    if height is None:
        height = -float(np.mean([sl.foot_position(leg, leg.stance)[2] for leg in model.legs]))
    if not (math.isfinite(height) and height > 0):
        raise ValueError(f"height: must be a finite height > 0 m above the ground, got {height!r}")
    up_hill = heading - yaw  # uphill's bearing in the body frame
    n = np.array([-math.sin(inclination) * math.cos(up_hill), -math.sin(inclination) * math.sin(up_hill),
                  math.cos(inclination)])
    w = np.array([math.cos(heading), math.sin(heading), 0.0])
    d = w - (w @ n) * n
    return Ground(normal=n, offset=float(n @ np.array([0.0, 0.0, -height])), direction=d / np.linalg.norm(d),
                  inclination=float(inclination), yaw=float(yaw), heading=float(heading))


def ground_of_plane(normal, offset: float, heading: float) -> Ground:
    """The :class:`Ground` of a level body whose feet stand on the plane ``normal · p = offset``
    (body frame, m; the normal turned up if given down), walking at ``heading`` (rad, from body
    +x): the plane a robot measures under its feet, where :func:`ground` draws one.

    Raises
    ------
    ValueError
        A normal that is not finite, or a plane at 45 deg or steeper.
    """
    n = np.asarray(normal, float)
    if not (n.shape == (3,) and np.all(np.isfinite(n)) and np.linalg.norm(n) > 0 and math.isfinite(offset)):
        raise ValueError(f"the ground plane: a finite normal and offset, got {normal!r}, {offset!r}")
    sign = 1.0 if n[2] >= 0 else -1.0
    n, offset = sign * n / np.linalg.norm(n), sign * float(offset) / float(np.linalg.norm(normal))
    inclination = math.atan2(math.hypot(n[0], n[1]), n[2])
    if not inclination < math.pi / 4:
        raise ValueError(f"the ground plane: must be under 45 deg, got {math.degrees(inclination):.1f} deg")
    up_hill = math.atan2(-n[1], -n[0]) if math.hypot(n[0], n[1]) > 1e-12 else heading
    w = np.array([math.cos(heading), math.sin(heading), 0.0])
    d = w - (w @ n) * n
    return Ground(normal=n, offset=offset, direction=d / np.linalg.norm(d), inclination=float(inclination),
                  yaw=float(math.remainder(heading - up_hill, 2 * math.pi)), heading=float(heading))


def neutral_feet(model, grnd: Ground) -> np.ndarray:
    """Each leg's neutral foot point (6, 3), body frame, m: its stance foot's x and y on the
    ground (``model.leg_names`` order)."""
    return np.array([grnd.neutral(sl.foot_position(leg, leg.stance)[:2]) for leg in model.legs])


def default_step_height(model) -> float:
    """Half the stance's clearance, m: the body's underside (``[body] size_mm``, the box
    centred on the body origin) above the lowest stance foot. A foot lifted that high keeps
    the other half between it and the underside (28.8 mm on the Freenove robot)."""
    lowest = min(float(sl.foot_position(leg, leg.stance)[2]) for leg in model.legs)
    return 0.5 * (-0.5 * model.body_size[2] - lowest)


def feet_at(model, gait: SerialGait, grnd: Ground, slot_time: float,
            neutral: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(feet (6, 3) body frame m, stance (6,) bool) at ``slot_time`` slots into the walk."""
    base = neutral_feet(model, grnd) if neutral is None else neutral
    feet, stance = np.empty((len(model.legs), 3)), np.empty(len(model.legs), bool)
    for i, name in enumerate(model.leg_names):
        a, h, swinging = gait.offsets(name, slot_time)
        feet[i] = base[i] + a * grnd.direction + h * grnd.normal
        stance[i] = not swinging
    return feet, stance


def body_in_world(gait: SerialGait, grnd: Ground, t: float) -> np.ndarray:
    """The body origin in W (the body frame at t = 0) ``t`` s into the walk, m."""
    return gait.speed_m_s * t * grnd.direction
