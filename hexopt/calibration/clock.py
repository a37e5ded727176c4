"""The PCA9685 boards' clocks: what the driver runs each board at, and how far inside the
model's pulse limits it commands while the clock is known only so well (docs/pca9685.md).

A board whose oscillator runs at ``k`` times what the host takes it for emits a pulse commanded
as ``p`` µs as ``p / k``. The model's pulse limits are what a servo may be *given* (µs a scope
would read), so until ``k`` is known every command stays inside the limits shrunk by the
oscillator's tolerance (:func:`hexopt.robot.servo.clock_tolerant_limits`: ±5 % for the internal
oscillator), and once ``hexopt calibrate`` has fitted ``k`` (``[controller] clock_factor``) the
driver runs the board at ``oscillator_hz × k`` and the limits shrink by :data:`CLOCK_SIGMAS` of
its σ only. The shrunk limits are rounded inwards to whole counts of the board, so the count
the driver rounds a target to lies inside them too. A joint whose range the shrunk limits cut is
named in one note (:func:`clock_note`).

Functions of floats and the model only (the core): the driver
(:class:`hexopt.servo.pca9685.Pca9685`) takes :func:`driver_clock`; the loop and the
calibration's procedure shrink the model with :func:`clock_limited` from what the driver says.
"""

from __future__ import annotations

import dataclasses
import math

from hexopt.errors import HexoptError
from hexopt.robot.servo import (PCA9685_OSCILLATOR_TOLERANCE, clock_tolerant_limits, pca9685_prescale,
                                pwm_count_us)

#: How many σ of a calibrated clock factor the pulse limits keep clear of (a 0.6 % σ: 1.8 %,
#: 32 µs at 1780 µs).
CLOCK_SIGMAS = 3.0


def is_pca9685(model) -> bool:
    """Whether ``model``'s servos are on PCA9685 boards."""
    return getattr(getattr(model, "controller", None), "kind", None) == "pca9685"


def clock_factors(model, calibration=None) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """``(factors, sigmas)`` per board from ``calibration`` (``[controller] clock_factor``), None
    when it has none (or ``model`` has no PCA9685 boards).

    Raises
    ------
    HexoptError
        The calibration has a factor per board for another number of boards.
    """
    if not is_pca9685(model) or calibration is None or getattr(calibration, "clock_factor", None) is None:
        return None
    factors, sigmas = tuple(calibration.clock_factor), tuple(calibration.clock_factor_sigma)
    if len(factors) != model.controller.boards:
        raise HexoptError(f"calibration: {len(factors)} clock factor(s) for the {model.controller.boards} "
                          f"PCA9685 board(s) of model {model.name!r}")
    return factors, sigmas


def driver_clock(model, calibration=None) -> dict:
    """The keyword arguments of :class:`hexopt.servo.pca9685.Pca9685` for ``model``'s boards:
    ``oscillator_hz`` (the model's nominal ``oscillator_hz``, times each board's calibrated
    factor) and ``clock_tolerance`` (how far each may still be off: ±5 % uncalibrated, else
    :data:`CLOCK_SIGMAS` of the factor's σ, as a fraction of it)."""
    fit = clock_factors(model, calibration)
    if fit is None:
        n = model.controller.boards
        return {"oscillator_hz": [model.controller.oscillator_hz] * n,
                "clock_tolerance": [PCA9685_OSCILLATOR_TOLERANCE] * n}
    return clock_at(model, *fit)


def clock_at(model, factors, sigmas) -> dict:
    """:func:`driver_clock`'s keyword arguments for boards known to run at ``factors`` × the
    model's ``oscillator_hz``, each to its 1σ in ``sigmas`` (a calibration's, or a timing's:
    :meth:`hexopt.calibration.clock_probe.ClockMeasurement.driver_clock`)."""
    nominal = model.controller.oscillator_hz
    return {"oscillator_hz": [nominal * k for k in factors],
            "clock_tolerance": [CLOCK_SIGMAS * s / k for k, s in zip(factors, sigmas)]}


def check_driver(model, calibration, servo) -> None:
    """Refuse to run a calibration that has the boards' clocks with a driver that does not run
    them at those clocks: its knee corrections are relative to the pulses really emitted.

    Raises
    ------
    HexoptError
        One line naming the board, the two clocks and what to do.
    """
    running = getattr(servo, "oscillator_hz", None)
    if running is None or clock_factors(model, calibration) is None:
        return
    for b, (want, have) in enumerate(zip(driver_clock(model, calibration)["oscillator_hz"], running)):
        if not math.isclose(want, have, rel_tol=1e-9):
            raise HexoptError(f"calibration: PCA9685 board {b}'s clock is calibrated at {want:.0f} Hz "
                              f"(clock_factor {calibration.clock_factor[b]:.6f}) but the driver runs it at "
                              f"{have:.0f} Hz: open the boards with "
                              f"hexopt.calibration.clock.driver_clock(model, calibration)")


def _count_us(model, oscillator_hz: float) -> float:
    """One count of a board run at ``oscillator_hz`` (as the host takes it), µs."""
    return pwm_count_us(pca9685_prescale(oscillator_hz, model.controller.frequency_hz), oscillator_hz)


def _shrunk(cal, tolerance: float, count_us: float):
    """``cal`` with its pulse limits shrunk by ``tolerance`` and rounded inwards to whole counts."""
    lo, hi = clock_tolerant_limits(cal.min_us, cal.max_us, tolerance)
    lo, hi = math.ceil(lo / count_us - 1e-9) * count_us, math.floor(hi / count_us + 1e-9) * count_us
    return dataclasses.replace(cal, min_us=lo, max_us=hi)


def clock_limited(model, tolerance, oscillator_hz) -> tuple[object, list[tuple[str, tuple, tuple]]]:
    """``(model', cut)``: ``model`` with every servo's pulse limits shrunk by its board's clock
    ``tolerance`` (fractions, one per board) and rounded inwards to whole counts of the board run
    at ``oscillator_hz`` (Hz, per board), and each joint limit the shrunk servo no longer reaches
    shrunk with it; ``cut`` lists ``(joint name, (lo, hi) before, (lo, hi) after)``, rad, for
    each joint whose range shrank. ``model`` as it is when it has no PCA9685 boards."""
    if not is_pca9685(model):
        return model, []
    counts = [_count_us(model, osc) for osc in oscillator_hz]
    legs, cut = [], []
    for leg in model.legs:
        for joint in leg.joint_names:
            cal = leg.servo(joint)
            board = model.controller.board_output(cal.channel)[0]
            new = _shrunk(cal, float(tolerance[board]), counts[board])
            reach = sorted(float(new.angle_rad(us)) for us in (new.min_us, new.max_us))
            lo, hi = leg.limits(joint)
            limits = (max(lo, reach[0]), min(hi, reach[1]))
            if limits != (lo, hi):
                cut.append((cal.name, (lo, hi), limits))
            leg = leg.with_joint(joint, servo=new, limits=limits)
        legs.append(leg)
    return dataclasses.replace(model, legs=tuple(legs)), cut


def clock_note(model, tolerance, cut, calibration=None) -> str | None:
    """One line for the start of a run and its summary when the clocks' tolerance cuts into a
    joint's range (None when it cuts nothing)."""
    if not cut:
        return None
    deg = math.degrees
    joints = ", ".join(f"{name} to [{deg(b[0]):.2f}, {deg(b[1]):.2f}] deg" for name, _, b in cut)
    tol = max(tolerance)
    if clock_factors(model, calibration) is None:
        return (f"PCA9685 clock uncalibrated (its oscillator known to +-{100 * tol:g} %): every command "
                f"stays {100 * tol:g} % inside the model's pulse limits, which cuts {joints}: calibrate the "
                f"clock (hexopt calibrate) for the full range")
    return (f"PCA9685 clock calibrated to +-{100 * tol:.2f} % ({CLOCK_SIGMAS:g} sigma): every command stays "
            f"that far inside the model's pulse limits, which cuts {joints}")


def fitted_clock(model, theta, sigma, timed=None) -> dict:
    """The calibration's ``clock_factor`` and ``clock_factor_sigma`` from a fit's parameters
    (after the parameters every model of its leg kind has, from its layout's ``CLOCK``: each
    board's clock error ``e``, the factor ``1 + e``, or ``k (1 + e)`` for boards run at clocks
    ``timed`` before, :class:`hexopt.calibration.clock_probe.ClockMeasurement` factors ``k``);
    empty for a model without PCA9685 boards, or a fit without them."""
    from hexopt.calibration.estimate import layout

    n = model.controller.boards if is_pca9685(model) else 0
    k = layout(model).CLOCK
    if not n or len(theta) < k + n:  # a fit without the clocks
        return {}
    base = (1.0,) * n if timed is None else tuple(timed.factors)
    return {"clock_factor": tuple(base[b] * (1.0 + float(theta[k + b])) for b in range(n)),
            "clock_factor_sigma": tuple(base[b] * float(sigma[k + b]) for b in range(n))}


def run_note(model, calibration=None) -> str | None:
    """:func:`clock_note` for a run of ``model`` with ``calibration`` (or none), its boards opened
    with :func:`driver_clock`: what a command line prints before anything moves."""
    if not is_pca9685(model):
        return None
    kw = driver_clock(model, calibration)
    _, cut = clock_limited(model, kw["clock_tolerance"], kw["oscillator_hz"])
    return clock_note(model, kw["clock_tolerance"], cut, calibration)
