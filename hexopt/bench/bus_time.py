"""``hexopt bench --bus [MODEL] [--json out.json]``: the I²C bus time of a servo command and of
the walking loop's tick, from the bytes on the bus, at 100 kHz and 400 kHz.

Every figure is counted, not timed: the real drivers (:class:`hexopt.servo.pca9685.Pca9685`,
:class:`hexopt.imu.MPU6050`) run on the emulated bus (:class:`hexopt.emulators.i2c_bus.I2cBus`
with the PCA9685 and MPU-6050 emulators), which counts every transfer as its frames
(:mod:`hexopt.emulators.i2c_timing`: bytes, bits, and bit times over the clock rate):

- **commands**: a pose in which every servo moves, sent by the driver: eighteen servos on two
  boards at 0x40 and 0x41 in Freenove's layout (the model file :data:`FREENOVE_MODEL`), the same pose as
  Freenove's own code sends it (Adafruit_PCA9685's ``set_pwm``: four one-register writes per
  servo), the model's servos (the paper robot: twelve on one board), and one IMU sample (its
  INT_STATUS poll and the 14-byte burst);
- **ticks**: what one walking-loop tick puts on the bus, the driver calls of
  :meth:`hexopt.walking.walker.WalkJob._tick`: :data:`~hexopt.walking.walker.TICK_SAMPLES` IMU
  samples, one pose command in which every servo moves, and the boards' mode registers read
  every ``maestro_check_s`` (:meth:`Pca9685.get_error_names`), spread over the ticks between;
  against the 20 ms tick at 50 Hz: the bus's utilisation.

Idealised as :mod:`hexopt.emulators.i2c_timing` states (no clock stretching, no gap between
transactions beyond the STOP's bus-free time); a Pi's real clock may run below the rate asked
(:data:`REPORTED_PI_HZ`).
"""

from __future__ import annotations

import numpy as np

from hexopt.emulators.i2c_timing import FAST_MODE_HZ, STANDARD_MODE_HZ, BusTraffic

#: The clock rates of the figures, Hz, with their names in the JSON.
CLOCKS = {"100kHz": STANDARD_MODE_HZ, "400kHz": FAST_MODE_HZ}
#: What a Raspberry Pi's I²C clock has been measured at, Hz: the BSC clock is the VPU core
#: clock divided, and the core clock changes under the divider. The default 100 kHz ran at
#: 62.5 kHz on a Pi 3B and 400 kHz asked ran at 250 kHz
#: (https://github.com/raspberrypi/firmware/issues/1281); the default ran at 50 kHz on a Pi 4B
#: under Raspbian Buster (https://github.com/raspberrypi/linux/issues/3257).
REPORTED_PI_HZ = {"pi3b_default_62k5": 62.5e3, "pi4b_buster_default_50k": 50e3,
                  "pi3b_400k_asked_250k": 250e3}
#: The Freenove Big Hexapod on its own two PCA9685 boards, whose eighteen servos are the
#: Freenove rows (each on the board and output Freenove's code drives it from); read from the
#: directory of the model benchmarked.
FREENOVE_MODEL = "freenove_big_hexapod_pca9685.toml"
#: The model of ``hexopt bench --bus`` without one: the paper robot on one PCA9685 board.
DEFAULT_MODEL = "models/paper_hexapod_pca9685.toml"
#: The pulse every servo stands at before the measured command, µs, and the moved pose's.
_STAND_US, _MOVED_US = 1500, 1520


def layout(model) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(the boards' addresses, board order; the servos' channels, sorted) of a PCA9685 ``model``."""
    return tuple(model.controller.addresses), tuple(sorted(c.channel for c in model.servos))


def freenove_layout(model) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """:func:`layout` of :data:`FREENOVE_MODEL`: ``model``'s own when it is that robot, else the
    file beside ``model``'s."""
    from pathlib import Path

    from hexopt.robot.model import load_model

    path = Path(model.path)
    if path.name == FREENOVE_MODEL:
        return layout(model)
    return layout(load_model(path.with_name(FREENOVE_MODEL)))


def figure(traffic: BusTraffic) -> dict:
    """Transactions, bytes, bits and the bus time at each of :data:`CLOCKS`, µs."""
    return {"transactions": traffic.transactions, "bytes": traffic.bytes, "bits": traffic.bits,
            "us": {name: 1e6 * traffic.time_s(hz) for name, hz in CLOCKS.items()}}


def _measure(bus, act) -> BusTraffic:
    before = bus.traffic.snapshot()
    act()
    return bus.traffic.since(before)


def _boards_bus(addresses, imu=None):
    """An emulated bus with PCA9685 boards at ``addresses`` (and the MPU-6050 ``imu``), and the
    driver on it, its boards started."""
    from hexopt.emulators.i2c_bus import I2cBus
    from hexopt.emulators.pca9685_emulator import Pca9685Emulator
    from hexopt.servo.pca9685 import Pca9685

    bus = I2cBus(*([imu] if imu is not None else []), *(Pca9685Emulator(a) for a in addresses))
    return bus, Pca9685(bus, addresses, bus_id=1, sleep=lambda s: None)


def _pose(channels, us: int) -> dict:
    return {int(ch): 4 * us for ch in channels}


def driver_command(addresses, channels) -> dict:
    """One pose in which every channel moves, through the driver (one transfer per board)."""
    bus, servo = _boards_bus(addresses)
    servo.set_targets(_pose(channels, _STAND_US))
    return figure(_measure(bus, lambda: servo.set_targets(_pose(channels, _MOVED_US))))


def per_register_command(addresses, channels) -> dict:
    """The same pose as Adafruit_PCA9685's ``set_pwm`` sends it (Freenove's Servo.py): per
    servo, four ``write_byte_data`` of LEDn_ON_L, ON_H, OFF_L, OFF_H."""
    from hexopt.robot.servo import pwm_counts
    from hexopt.servo import pca9685_registers as reg

    bus, servo = _boards_bus(addresses)
    servo.set_targets(_pose(channels, _STAND_US))

    def send():
        for ch in channels:
            board, out = divmod(int(ch), 16)
            counts = pwm_counts(_MOVED_US, servo.count_us[board])
            for k, byte in enumerate(reg.led_bytes(0, counts)):
                bus.write_byte_data(addresses[board], reg.led_register(out) + k, byte)

    return figure(_measure(bus, send))


def _imu_and_clock():
    from hexopt.emulators import ManualClock, Mpu6050Emulator
    from hexopt.walking.walker import WALK_DLPF

    clock = ManualClock()
    emu = Mpu6050Emulator(lambda t: (np.array([0.0, 0.0, 9.80665]), np.zeros(3)), clock=clock,
                          accel_noise_std_m_s2=0.02, gyro_noise_std_rad_s=1e-3, seed=0)  # a sensor's noise
    return emu, clock, {"dlpf": WALK_DLPF, "retry_delay_s": 0.0, "time_source": clock.now,
                        "sleep": clock.sleep, "bus_id": 1}


def imu_sample() -> dict:
    """One IMU sample as the loop reads it (``MPU6050.read_samples``): INT_STATUS polled for
    DATA_RDY, then the 14-byte burst from ACCEL_XOUT_H."""
    from hexopt.emulators.i2c_bus import I2cBus
    from hexopt.imu import MPU6050

    emu, clock, options = _imu_and_clock()
    bus = I2cBus(emu)
    imu = MPU6050(bus, **options)
    imu.read_samples(3)  # past the start-up: the next read is a loop's
    return figure(_measure(bus, lambda: imu.read_samples(1)))


def walking_tick(addresses, channels) -> dict:
    """One tick's traffic on the shared bus (module doc), the utilisation of the 20 ms tick at
    :data:`CLOCKS` and :data:`REPORTED_PI_HZ`, and whether 50 Hz holds on the bus."""
    from hexopt.imu import MPU6050
    from hexopt.walking.walker import TICK_SAMPLES, WalkConfig

    emu, clock, options = _imu_and_clock()
    bus, servo = _boards_bus(addresses, imu=emu)
    imu = MPU6050(bus, **options)
    imu.read_samples(3)
    servo.set_targets(_pose(channels, _STAND_US))
    tick = _measure(bus, lambda: (imu.read_samples(TICK_SAMPLES), servo.set_targets(_pose(channels, _MOVED_US))))
    check = _measure(bus, servo.get_error_names)
    period_s = TICK_SAMPLES / imu.sample_rate_hz
    ticks_per_check = WalkConfig().maestro_check_s / period_s
    bits = tick.bits + check.bits / ticks_per_check
    rates = {**CLOCKS, **REPORTED_PI_HZ}
    return {"tick_s": period_s, "samples_per_tick": TICK_SAMPLES, "servos": len(channels),
            "boards": len(addresses), "tick": figure(tick), "check": figure(check),
            "ticks_per_check": ticks_per_check, "bits_per_tick": bits,
            "bus_us_per_tick": {n: 1e6 * bits / hz for n, hz in rates.items()},
            "utilisation": {n: bits / hz / period_s for n, hz in rates.items()},
            "holds_50hz_on_the_bus": {n: bits / hz < period_s for n, hz in rates.items()}}


def run_bus_benchmark(model) -> dict:
    """Every figure of the module doc, for Freenove's eighteen servos on two boards and for
    ``model``'s PCA9685 boards and servos.

    Raises
    ------
    HexoptError
        ``model``'s servos are not on PCA9685 boards.
    """
    from hexopt.errors import HexoptError

    if getattr(model.controller, "kind", None) != "pca9685":
        raise HexoptError(f"hexopt bench --bus: {model.path}'s servos are not on PCA9685 boards "
                          f"(try models/paper_hexapod_pca9685.toml)")
    own, freenove = layout(model), freenove_layout(model)
    commands = {"freenove_18_servos_two_boards": driver_command(*freenove),
                "freenove_18_servos_per_register_writes": per_register_command(*freenove)}
    ticks = {"freenove_18_servos_two_boards": walking_tick(*freenove)}
    if own != freenove:  # the Freenove model's own rows are the Freenove rows
        commands[f"{model.name}_{len(own[1])}_servos"] = driver_command(*own)
        ticks[f"{model.name}_{len(own[1])}_servos"] = walking_tick(*own)
    commands["imu_sample"] = imu_sample()
    return {"model": model.name, "clocks_hz": CLOCKS, "reported_pi_clocks_hz": REPORTED_PI_HZ,
            "commands": commands, "ticks": ticks}


def format_table(res: dict) -> str:
    """The figures as text: one line per command, then one per tick."""
    lines = [f"I2C bus time from the bytes on the bus (counted; model {res['model']})",
             f"{'command':44s} {'transfers':>9s} {'bytes':>6s} {'bits':>6s} {'100 kHz us':>11s} {'400 kHz us':>11s}"]
    for name, f in res["commands"].items():
        lines.append(f"{name:44s} {f['transactions']:9d} {f['bytes']:6d} {f['bits']:6d} "
                     f"{f['us']['100kHz']:11.0f} {f['us']['400kHz']:11.0f}")
    lines.append("walking-loop tick (20 ms): bits per tick, bus utilisation")
    for name, t in res["ticks"].items():
        u = t["utilisation"]
        lines.append(f"  {name:42s} {t['bits_per_tick']:8.1f} bits: " + ", ".join(
            f"{n} {100 * v:.1f} %" for n, v in u.items()))
    return "\n".join(lines)


def run(args) -> int:
    """``hexopt bench --bus``: the figures printed (and written as JSON with ``--json``)."""
    from hexopt.bench.solver import _report
    from hexopt.robot.model import load_model

    res = run_bus_benchmark(load_model(args.model or DEFAULT_MODEL))
    return _report(format_table(res), res, args.json)
