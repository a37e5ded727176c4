r"""The fastest 3-DOF walk on a ground, pure (m, s, m/s).

For each stride of a grid: the gait the statics choose (:func:`hexopt.walking.serial_choice.choose`),
then the shortest slot (whole ticks) whose plan (:func:`hexopt.walking.serial_plan.plan`) keeps
every joint within its limits, pulse limits and servo speed, a standing femur's or tibia's
speed taken under its load (:func:`hexopt.walking.serial_choice.check_loaded_steps`). A joint's largest tick step
falls nearly as 1 / slot length (the swing's speed), so the search starts from the slot a
probe plan's step predicts and lengthens it one tick at a time until the plan passes. The
speed is stride / (duty × period); the fastest over the grid is the walk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hexopt.walking import serial_gait as sg
from hexopt.walking.serial_choice import GaitChoice, check_loaded_steps, choose
from hexopt.walking.serial_plan import SPEED_FRACTION, SerialGaitError, plan

#: Strides tried, m: 5 mm apart from 10 mm to the coxa's reach.
DEFAULT_STRIDES = tuple(round(0.01 + 0.005 * k, 3) for k in range(25))
#: The probe plan's slot, ticks, and the longest slot tried.
_PROBE_TICKS, _MAX_TICKS = 25, 200


@dataclass(frozen=True)
class StrideResult:
    """One stride's fastest walk.

    Attributes
    ----------
    stride_m : float
    choice : GaitChoice
    gait : SerialGait or None
        The fastest timing of the chosen pattern (None: no pattern, or no timing, fits).
    problem : str or None
        Why there is no gait (else None).
    """

    stride_m: float
    choice: GaitChoice
    gait: sg.SerialGait | None
    problem: str | None = None

    @property
    def speed_m_s(self) -> float:
        return self.gait.speed_m_s if self.gait is not None else 0.0


def fastest_timing(model, pattern: sg.GaitPattern, stride_m: float, grnd: sg.Ground, step_height_m: float,
                   speed_fraction: float = SPEED_FRACTION) -> sg.SerialGait:
    """The shortest-slot timing of ``pattern`` at ``stride_m`` whose plan passes (module doc).

    Raises
    ------
    SerialGaitError
        A joint or pulse limit (not the speed) fails at every timing, or no slot up to
        :data:`_MAX_TICKS` ticks is slow enough.
    """
    probe_ticks = _PROBE_TICKS
    while True:  # a probe slow enough for the servos, its steps scaled to the allowed step
        try:
            probe = plan(model, sg.SerialGait(pattern, stride_m, probe_ticks, step_height_m), grnd,
                         speed_fraction=speed_fraction)
            break
        except SerialGaitError as e:
            if e.reason != "speed" or probe_ticks >= _MAX_TICKS:
                raise
            probe_ticks *= 2
    ticks = max(1, math.ceil(probe_ticks * probe.max_step / probe.allowed_step) - 1)
    while True:
        gait = sg.SerialGait(pattern, stride_m, ticks, step_height_m)
        try:
            check_loaded_steps(model, plan(model, gait, grnd, speed_fraction=speed_fraction))
            return gait
        except SerialGaitError as e:
            if e.reason != "speed" or ticks >= _MAX_TICKS:
                raise
            ticks += 1


def fastest(model, grnd: sg.Ground, strides=DEFAULT_STRIDES, step_height_m: float | None = None,
            speed_fraction: float = SPEED_FRACTION) -> tuple[StrideResult | None, list]:
    """(the fastest stride's result or None, every stride's results) on ``grnd``."""
    height = sg.default_step_height(model) if step_height_m is None else step_height_m
    rows = []
    for stride in strides:
        choice = choose(model, float(stride), grnd, height)
        if choice.chosen is None:
            rows.append(StrideResult(float(stride), choice, None, "no gait within the servos"))
            continue
        try:
            gait = fastest_timing(model, choice.chosen, float(stride), grnd, height, speed_fraction)
            rows.append(StrideResult(float(stride), choice, gait))
        except SerialGaitError as e:
            rows.append(StrideResult(float(stride), choice, None, str(e)))
    ok = [r for r in rows if r.gait is not None]
    best = max(ok, key=lambda r: r.speed_m_s) if ok else None
    return best, rows
