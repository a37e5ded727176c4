"""Host GPIO lines wired to emulated PCA9685 outputs: the rising edges a line would see, as the
kernel would timestamp them, for :meth:`hexopt.servo.gpio_edges.GpioEdgeLine.read_edges`'s
callers (:func:`hexopt.servo.clock_measure.measure_clocks`).

An output makes one rising edge a frame at its ON count while the board runs and the output is
neither full on nor full off (data sheet §7.3.3); the frame is the board's true one
(:attr:`~hexopt.emulators.pca9685_emulator.Pca9685Emulator.frame_us`). The host stamps each
edge by its own clock, ``1 + host_clock_error`` times true time, late by the interrupt's
latency. [assumed] Latency 2 µs plus an exponential of mean 8 µs (a Raspberry Pi's GPIO
interrupt, idle); 2 % of edges late by 50-500 µs more (a busy core); 1 % lost (the event
buffer, a masked interrupt). No figure is published for a Pi; these are wider than the few µs
reported for idle ones, so the measurement is not judged on a kinder host than a real one.

A line that no output drives sees no edge.
"""

from __future__ import annotations

import numpy as np

from hexopt.servo import pca9685_registers as reg

LATENCY_S = 2e-6
LATENCY_MEAN_S = 8e-6
LATE_FRACTION = 0.02
LATE_S = (50e-6, 500e-6)
LOST_FRACTION = 0.01


class EmulatedEdgeLine:
    """One GPIO line: the edges of ``board``'s ``output`` (None: nothing wired), on the clock
    ``now`` / ``sleep`` (s) of the twin; interface of :class:`hexopt.servo.gpio_edges.GpioEdgeLine`."""

    def __init__(self, chip: str, line: int, board=None, output: int = 0, *, now, sleep, rng,
                 host_clock_error: float = 0.0):
        self.chip, self.line = chip, int(line)
        self.board, self.output = board, int(output)
        self._now, self._sleep, self._rng = now, sleep, rng
        self.host_clock_error = float(host_clock_error)
        self.lost = 0
        self.closed = False
        self._phase = float(rng.uniform(0.0, 1.0))  # where the board's frame starts, in frames

    def _edge_offset(self) -> float | None:
        """The rising edge's place in the frame (a fraction), None when the output makes none."""
        b = self.board
        if b is None or not b.running or self.output in b.stuck_us:
            return None
        regs = b.led(self.output)
        if reg.high_counts(regs) in (0, 4096):  # full off, full on, or ON = OFF: no edge
            return None
        return ((regs[1] & 0x0F) << 8 | regs[0]) / 4096.0

    def read_edges(self, duration_s: float, **_) -> list[int]:
        """The edges over the next ``duration_s`` s of the twin's clock (it advances), ns by the
        host's clock."""
        t0 = self._now()
        offset = self._edge_offset()
        self._sleep(duration_s)
        if offset is None:
            return []
        frame = self.board.frame_us * 1e-6
        first = np.ceil(t0 / frame - self._phase - offset)
        k = np.arange(first, np.floor((t0 + duration_s) / frame - self._phase - offset) + 1)
        t = (k + self._phase + offset) * frame
        rng = self._rng
        t = t + LATENCY_S + rng.exponential(LATENCY_MEAN_S, t.size)
        late = rng.random(t.size) < LATE_FRACTION
        t[late] += rng.uniform(*LATE_S, np.count_nonzero(late))
        kept = rng.random(t.size) >= LOST_FRACTION
        self.lost += int(t.size - np.count_nonzero(kept))
        t = np.sort(t[kept]) * (1.0 + self.host_clock_error)
        return [int(round(x * 1e9)) for x in t]

    def close(self) -> None:
        self.closed = True


class EmulatedGpio:
    """The host's GPIO lines as wired: ``wiring`` maps ``(chip, line)`` to ``(board emulator,
    output)``; :meth:`open_line` has :class:`hexopt.servo.gpio_edges.GpioEdgeLine`'s
    signature, so it stands in as the measurement's line factory."""

    def __init__(self, wiring: dict, *, now, sleep, seed=0, host_clock_error: float = 0.0):
        self.wiring = dict(wiring)
        self._now, self._sleep = now, sleep
        self._rng = np.random.default_rng(seed)
        self.host_clock_error = host_clock_error
        self.opened: list[EmulatedEdgeLine] = []

    def open_line(self, chip: str, line: int) -> EmulatedEdgeLine:
        board, output = self.wiring.get((chip, int(line)), (None, 0))
        edge_line = EmulatedEdgeLine(chip, line, board, output, now=self._now, sleep=self._sleep, rng=self._rng,
                                     host_clock_error=self.host_clock_error)
        self.opened.append(edge_line)
        return edge_line


def probe_wiring(model, boards) -> dict:
    """The wiring ``model``'s ``[controller] clock_probes`` declare, on emulated ``boards``."""
    return {(p.gpio_chip, p.gpio_line): (boards[p.board], p.output) for p in model.controller.clock_probes}
