"""The boards' clocks timed through the real PCA9685 driver on register emulators whose outputs
drive emulated GPIO lines (interrupt latency, late and lost edges, the host's own clock off):
the factor is each board's true clock, nothing but the probe output emits, the boards then run
at the timed clock, and every wiring mistake is one line naming board, output, chip and line."""

from __future__ import annotations

import dataclasses

import pytest

import hexopt
from conftest import ROOT
from hexopt.calibration.clock_probe import ClockProbeError
from hexopt.clock import ManualClock
from hexopt.emulators.gpio_edges_emulator import EmulatedGpio, probe_wiring
from hexopt.emulators.i2c_bus import I2cBus
from hexopt.emulators.pca9685_emulator import Pca9685Emulator
from hexopt.servo import ServoMap
from hexopt.servo.clock_measure import measure_clocks
from hexopt.servo.pca9685 import Pca9685


@pytest.fixture(scope="module")
def model():
    return hexopt.load_model(ROOT / "models" / "freenove_big_hexapod_pca9685.toml")


def _robot(model, errors, host=0.0, wiring=None, seed=0):
    clock = ManualClock()
    boards = [Pca9685Emulator(a, oscillator_error=e) for a, e in zip(model.controller.addresses, errors)]
    gpio = EmulatedGpio(probe_wiring(model, boards) if wiring is None else wiring(boards), now=clock.now,
                        sleep=clock.sleep, seed=seed, host_clock_error=host)
    driver = Pca9685(I2cBus(*boards), model.controller.addresses, channels=ServoMap.from_model(model).channels,
                     bus_id=1, sleep=clock.sleep)
    return boards, gpio, driver


@pytest.mark.parametrize("errors, host", [((0.0, 0.0), 0.0), ((0.031, -0.042), 3e-5), ((-0.05, 0.05), -5e-5),
                                          ((0.012, 0.0049), 1e-5)])
def test_each_boards_clock_is_timed_to_its_true_value(model, errors, host):
    boards, gpio, driver = _robot(model, errors, host)
    measured = measure_clocks(model, driver, gpio.open_line)
    for k, s, e in zip(measured.factors, measured.sigmas, errors):
        truth = (1 + e) / (1 + host)  # the host's clock runs 1 + host times true time
        assert abs(k - truth) < 3 * s and s < 1e-4
        assert abs(k - (1 + e)) < 6e-5  # within the host crystal's ±50 ppm of the board's own
    assert all(line.closed for line in gpio.opened) and len(gpio.opened) == 2


def test_nothing_but_the_probe_emits_and_the_probe_ends_off(model):
    boards, gpio, driver = _robot(model, (0.02, -0.01))
    seen = []
    real = gpio.open_line

    def watching(chip, line):
        edge_line = real(chip, line)
        inner = edge_line.read_edges

        def read(duration_s, **kw):
            seen.append([[round(us) for us in b.pulses_us()] for b in boards])
            return inner(duration_s, **kw)
        edge_line.read_edges = read
        return edge_line
    measure_clocks(model, driver, watching)
    probes = {(p.board, p.output) for p in model.controller.clock_probes}
    for snapshot in seen:
        for b, pulses in enumerate(snapshot):
            assert all(us == 0 for o, us in enumerate(pulses) if (b, o) not in probes), snapshot
    assert [b.pulses_us() for b in boards] == [[0.0] * 16] * 2


def test_the_boards_then_run_at_the_timed_clock(model):
    boards, gpio, driver = _robot(model, (0.031, -0.042))
    measured = measure_clocks(model, driver, gpio.open_line)
    driver.set_clocks(**measured.driver_clock(model))
    assert driver.prescales == [b.prescale for b in boards] and driver.warm == [False, False]
    for b, emu in enumerate(boards):  # what the host takes a frame for is the board's true frame
        assert driver.frame_us[b] == pytest.approx(emu.frame_us, rel=1e-4)
        assert abs(emu.frame_us - 20000) < 20000 / (2 * (emu.prescale + 1))  # 50 Hz to half a prescale step
    driver.set_targets({c.channel: 6000 for c in model.servos})  # the first pose: 1500 us everywhere
    for c in model.servos:
        board, output = divmod(c.channel, 16)
        assert boards[board].pulse_us(output) == pytest.approx(1500, abs=driver.count_us[board])
    with pytest.raises(ValueError, match="before the first pose"):
        driver.set_clocks(**measured.driver_clock(model))


def _swap(model):
    p0, p1 = model.controller.clock_probes
    return lambda boards: {(p0.gpio_chip, p0.gpio_line): (boards[1], p1.output),
                           (p1.gpio_chip, p1.gpio_line): (boards[0], p0.output)}


@pytest.mark.parametrize("wiring, fragment", [
    (lambda boards: {}, "board 0 (0x40) output 12 on /dev/gpiochip0 line 5: no edge in 2 s with the output on"),
    (None, "board 0 (0x40) output 12 on /dev/gpiochip0 line 5: no edge"),  # the two wires crossed
    (lambda boards: {("/dev/gpiochip0", 5): (boards[0], 13)}, "edges with the output off: the line is driven by"),
])
def test_a_wiring_mistake_is_one_line(model, wiring, fragment):
    if wiring is None:
        wiring = _swap(model)
    boards, gpio, driver = _robot(model, (0.01, 0.02), wiring=wiring)
    if fragment.startswith("edges with"):  # something else pulses on the line: another output
        driver.set_targets({13: 6000})
    with pytest.raises(ClockProbeError) as info:
        measure_clocks(model, driver, gpio.open_line)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_a_board_without_a_probe_is_refused(model):
    one = dataclasses.replace(model, controller=dataclasses.replace(
        model.controller, clock_probes=model.controller.clock_probes[:1]))
    boards, gpio, driver = _robot(one, (0.0, 0.0))
    with pytest.raises(ClockProbeError, match=r"board 1 \(0x41\) has no clock probe"):
        measure_clocks(one, driver, gpio.open_line)
