"""Time each PCA9685 board's clock on the GPIO line its probe output is wired to
(``[controller] clock_probes``; docs/pca9685.md "Measuring the clocks").

For each probe: the line is read with the output off (it must stay quiet: a line that sees
edges then is wired to something else), then with the output emitting :data:`PROBE_PULSE_US`
pulses for :data:`PROBE_S`, then the output is turned off again. The frame period is fitted to
the edges (:func:`hexopt.calibration.clock_probe.fit_frame_period`) and turned into the board's
clock factor. Nothing else moves: run it before the first pose (the boards' servo outputs stay
off) and then :meth:`hexopt.servo.pca9685.Pca9685.set_clocks`.
"""

from __future__ import annotations

from hexopt.calibration.clock_probe import ClockMeasurement, ClockProbeError, clock_factor, fit_frame_period
from hexopt.robot.servo import PCA9685_OSCILLATOR_TOLERANCE, QUARTERS_PER_US

#: How long each board's frame is timed, s: 100 frames at 50 Hz (a σ of a few ppm).
PROBE_S = 2.0
#: How long the line is watched with the output off, s.
QUIET_S = 0.2
#: The probe's pulse, µs: any width makes one rising edge a frame.
PROBE_PULSE_US = 1000.0
#: How far a frame may be off the nominal before the edges are taken for another signal: the
#: oscillator's tolerance and a margin.
FRAME_TOLERANCE = PCA9685_OSCILLATOR_TOLERANCE + 0.02


def _where(model, probe) -> str:
    return (f"clock probe of PCA9685 board {probe.board} (0x{model.controller.addresses[probe.board]:02X}) "
            f"output {probe.output} on {probe.gpio_chip} line {probe.gpio_line}")


def _time_board(model, boards, probe, line):
    """The frame period ``probe``'s output makes on ``line``."""
    quiet = line.read_edges(QUIET_S)
    if len(quiet) > 1:
        raise ClockProbeError(f"{_where(model, probe)}: {len(quiet)} edges with the output off: the line "
                              f"is driven by something else")
    boards.set_targets({probe.channel: int(round(PROBE_PULSE_US * QUARTERS_PER_US))})
    try:
        edges = line.read_edges(PROBE_S)
    finally:
        boards.set_targets({probe.channel: 0})
    if not edges:
        raise ClockProbeError(f"{_where(model, probe)}: no edge in {PROBE_S:g} s with the output on: is "
                              f"output {probe.output} wired to line {probe.gpio_line} (and the grounds joined)?")
    try:
        return fit_frame_period([t * 1e-9 for t in edges], boards.frame_us[probe.board] * 1e-6, FRAME_TOLERANCE)
    except ClockProbeError as exc:
        raise ClockProbeError(f"{_where(model, probe)}: {exc}") from None


def measure_clocks(model, boards, open_line) -> ClockMeasurement:
    """Every board's clock factor, timed on its probe.

    Parameters
    ----------
    model : hexopt.Model
        With ``[controller] clock_probes``, one per board.
    boards : hexopt.servo.pca9685.Pca9685
        The boards, open at the model's nominal clock (or any: the factor is against the
        model's ``oscillator_hz``), before the first pose.
    open_line : callable
        ``open_line(chip, line)`` → a line with ``read_edges(duration_s)`` (ns) and ``close()``:
        :class:`hexopt.servo.gpio_edges.GpioEdgeLine`, or the twin's.

    Raises
    ------
    ClockProbeError
        A board without a probe, a line that is not quiet with its output off, no edges, or
        edges that make no frame (the message names board, output, chip and line).
    """
    c = model.controller
    probes = {p.board: p for p in c.clock_probes}
    missing = [b for b in range(c.boards) if b not in probes]
    if missing:
        raise ClockProbeError(f"PCA9685 board {missing[0]} (0x{c.addresses[missing[0]]:02X}) has no clock probe "
                              f"([controller] clock_probes): every board's clock is timed, or none")
    factors, sigmas, frames = [], [], []
    for b in range(c.boards):
        line = open_line(probes[b].gpio_chip, probes[b].gpio_line)
        try:
            frame = _time_board(model, boards, probes[b], line)
        finally:
            line.close()
        k, sk = clock_factor(frame, boards.prescales[b], c.oscillator_hz)
        factors.append(k)
        sigmas.append(sk)
        frames.append(frame)
    return ClockMeasurement(factors=tuple(factors), sigmas=tuple(sigmas), frames=tuple(frames))


def run_at_timed_clocks(model, boards, open_line) -> ClockMeasurement:
    """:func:`measure_clocks`, then every board run at its timed clock
    (:meth:`hexopt.servo.pca9685.Pca9685.set_clocks`): what ``hexopt calibrate`` does before the
    first pose, on the robot and on the twin."""
    measured = measure_clocks(model, boards, open_line)
    boards.set_clocks(**measured.driver_clock(model))
    return measured
