"""``hexopt servo`` for a model whose servos are on PCA9685 boards (``--model M``, ``[controller]
kind = "pca9685"``): no ``--port``; the boards are on I²C bus ``--i2c-bus N`` (default the model's
``i2c_bus``, else 2).

``--status`` reads each board's register file and changes nothing (it does not start a board):
MODE1 (asleep, RESTART pending, auto-increment, external clock), MODE2, PRE_SCALE and the frame
rate it gives with the model's ``oscillator_hz``, and every output's pulse as set (LEDn counts ×
one count by that clock; "off" for full off). ``--us`` / ``--off`` on ``--channel`` (board × 16 +
output) go through the driver (:class:`hexopt.servo.pca9685.Pca9685`: a board not running as it
sets it up is started cold, every other output off), inside the model's pulse limits for that
channel. ``--clock`` times each board's clock on the GPIO line its ``[controller] clock_probes``
output is wired to (docs/pca9685.md "Measuring the clocks").
"""

from __future__ import annotations

import errno

from hexopt.errors import HexoptError
from hexopt.robot.servo import PCA9685_COUNTS, PCA9685_OUTPUTS, QUARTERS_PER_US, pwm_count_us
from hexopt.servo import pca9685_registers as reg


def _read(bus, address: int, register: int, bus_id) -> int:
    try:
        return bus.read_byte_data(address, register)
    except OSError as exc:
        if exc.errno in (errno.EREMOTEIO, errno.ENXIO):  # Linux i2c-dev: the address got no ACK
            why = (f"no device acknowledges 0x{address:02X}: check its power, SDA/SCL, its address pins "
                   f"(0x40 + A5..A0) and the bus number (`i2cdetect -y {bus_id}` lists what answers)")
        else:
            why = "the bus failed mid-transfer (wiring, noise, or a device holding the bus?)"
        raise HexoptError(f"PCA9685 at 0x{address:02X} on I2C bus {bus_id}: read of register "
                          f"0x{register:02X} failed ({exc.strerror or exc}): {why}") from None


def mode1_text(mode1: int) -> str:
    """MODE1's state in words."""
    bits = [("asleep (oscillator off, no output)" if mode1 & reg.SLEEP else "awake"),
            ("RESTART pending (outputs stopped)" if mode1 & reg.RESTART else ""),
            ("auto-increment" if mode1 & reg.AI else "no auto-increment"),
            ("external clock" if mode1 & reg.EXTCLK else "internal clock"),
            ("All Call on" if mode1 & reg.ALLCALL else "")]
    return ", ".join(b for b in bits if b)


def board_status(bus, address: int, oscillator_hz: float, bus_id, first_channel: int) -> list[str]:
    """Lines describing one board from its registers (reads only)."""
    mode1, mode2, prescale = (_read(bus, address, r, bus_id) for r in (reg.MODE1, reg.MODE2, reg.PRE_SCALE))
    count = pwm_count_us(prescale, oscillator_hz)
    lines = [f"board 0x{address:02X}: MODE1 0x{mode1:02X} ({mode1_text(mode1)}), MODE2 0x{mode2:02X}, "
             f"PRE_SCALE {prescale}: {1e6 / (count * PCA9685_COUNTS):.2f} Hz, one count {count:.3f} us "
             f"(clock {oscillator_hz:g} Hz)",
             "channel  counts  pulse_us"]
    for out in range(PCA9685_OUTPUTS):
        data = [_read(bus, address, reg.led_register(out) + k, bus_id) for k in range(reg.LED_STRIDE)]
        n = reg.high_counts(data)
        pulse = "off" if n == 0 else f"{n * count:8.2f}"
        lines.append(f"{first_channel + out:7d}  {n:6d}  {pulse:>8}")
    return lines


def servo_status(bus, model, bus_id, out) -> None:
    """``hexopt servo --status``: every board of ``model``'s controller, from its registers."""
    c = model.controller
    for b, address in enumerate(c.addresses):
        for line in board_status(bus, address, c.oscillator_hz, bus_id, b * PCA9685_OUTPUTS):
            print(line, file=out)


def servo_command(bus, model, args, limits, out) -> None:
    """``--us`` or ``--off`` on ``args.channel`` through the driver; its errors after the
    command are a fault."""
    from hexopt.servo.pca9685 import Pca9685

    c = model.controller
    servo = Pca9685(bus, c.addresses, frequency_hz=c.frequency_hz, oscillator_hz=c.oscillator_hz,
                    bus_id=args.i2c_bus)
    try:
        q = 0 if args.off else round(args.us * QUARTERS_PER_US)
        servo.set_targets({args.channel: q})
        if args.off:
            print(f"channel {args.channel} off", file=out)
        else:
            print(f"{limits[0]} target {args.us:.2f} us: {servo.counts(args.channel, q)} counts, "
                  f"{servo.get_position_us(args.channel):.2f} us by the model's clock", file=out)
        errors = servo.get_error_names()
        if errors:
            raise HexoptError("; ".join(errors))
    finally:
        servo.close()


def servo_clock(bus, model, args, out, line_factory=None) -> None:
    """``--clock``: every board's clock timed on its probe's GPIO line
    (:func:`hexopt.servo.clock_measure.measure_clocks`), printed; the servo outputs are left as
    they were (a board started cold keeps them off)."""
    from hexopt.cli.robot import clock_lines
    from hexopt.servo import ServoMap
    from hexopt.servo.clock_measure import measure_clocks
    from hexopt.servo.gpio_edges import GpioEdgeLine
    from hexopt.servo.pca9685 import Pca9685

    c = model.controller
    if not c.clock_probes:
        raise HexoptError(f"--clock: {args.model} declares no clock probes: wire a spare output of each board "
                          f"to a GPIO line and list them in [controller] clock_probes (docs/pca9685.md)")
    servo = Pca9685(bus, c.addresses, frequency_hz=c.frequency_hz, oscillator_hz=c.oscillator_hz,
                    channels=ServoMap.from_model(model).channels, bus_id=args.i2c_bus)
    try:
        measured = measure_clocks(model, servo, line_factory or GpioEdgeLine)
    finally:
        servo.close()
    for line in clock_lines(measured, model):
        print(line, file=out)


def run(args, model, out, limits=None, bus_factory=None, line_factory=None) -> None:
    """``hexopt servo`` on ``model``'s PCA9685 boards (``args`` from the servo parser; ``limits``
    = (name, min_us, max_us) of ``--channel``, already checked, with ``--us``)."""
    from hexopt.cli.robot import default_i2c_bus, open_i2c_bus, robot_locks

    if args.port is not None or args.device_number is not None or args.speed is not None \
            or args.accel is not None:
        given = next(o for o, v in (("--port", args.port), ("--device-number", args.device_number),
                                    ("--speed", args.speed), ("--accel", args.accel)) if v is not None)
        raise HexoptError(f"hexopt servo: {given}: {args.model}'s servos are on PCA9685 boards on I2C "
                          f"(no Maestro port, device number or speed limit): leave out {given}")
    if args.i2c_bus is None:
        args.i2c_bus = default_i2c_bus(model)
    with robot_locks(None, None, tuple((args.i2c_bus, a) for a in model.controller.addresses)):
        bus = open_i2c_bus(args.i2c_bus, bus_factory)
        try:
            if args.status:
                servo_status(bus, model, args.i2c_bus, out)
            elif getattr(args, "clock", False):
                servo_clock(bus, model, args, out, line_factory)
            else:
                servo_command(bus, model, args, limits, out)
        finally:
            close = getattr(bus, "close", None)
            if close is not None:
                close()
