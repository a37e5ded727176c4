"""A Raspberry Pi's I²C bus with emulators on it: the model's PCA9685 boards (each with its
own clock error) and an MPU-6050 whose gravity follows the pose those boards really emit, then
hexopt's own command line run on it in this process. Only numpy, smbus2 and hexopt are
imported, so the onboard install (tests/onboard) runs it as the robot would run hexopt;
the unit layer (tests/unit/cli) imports it.

    python pi_robot.py [--tilt DEG] [--clock-error E ...] [--gpio] -- level --model M ...

``smbus2.SMBus(n)`` opens a handle on the emulated bus (every number opened is printed at
the end, ``buses opened: [1]``), so the real drivers (:class:`hexopt.servo.pca9685.Pca9685`,
:class:`hexopt.imu.MPU6050`) do every transfer; hexopt's exit code is this script's. With ``--gpio`` the model's clock probes' GPIO lines are
emulated too (:func:`wire_gpio`: the kernel's character device is the one part replaced).

The plant is a rigid body on six feet that stay where they stood: the body is the rigid
motion that puts the feet of the joints the boards emit now (the model's servo map read
back from each board's pulse, counts × its own period) onto the feet of the stance, and the
IMU reads the start's gravity-up turned by it. While a board's outputs are off (before the
rest pose) the robot stands at its stance. Real time (:class:`hexopt.clock.RealClock`).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

G = 9.80665


def kabsch(body_points, world_points) -> np.ndarray:
    """R of the rigid motion taking ``body_points`` (n, 3) onto ``world_points`` best in least
    squares (Kabsch, the reflection excluded): world ≈ R body + t."""
    b, w = np.asarray(body_points, float), np.asarray(world_points, float)
    u, _, vt = np.linalg.svd((b - b.mean(axis=0)).T @ (w - w.mean(axis=0)))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


class RigidPlant:
    """The IMU's signal (module doc) for a 3-DOF ``model`` whose servos are on ``boards``
    (:class:`hexopt.emulators.pca9685_emulator.Pca9685Emulator`, board order), tilted at the
    start by ``tilt_deg`` towards ``azimuth_deg`` (body frame)."""

    def __init__(self, model, boards, tilt_deg: float, azimuth_deg: float = 30.0):
        from hexopt.levelling.serial_path import feet_of
        from hexopt.servo import ServoMap

        self.model, self.boards, self._feet_of = model, list(boards), feet_of
        self.servo_map = ServoMap.from_model(model)
        self.stance = np.array([leg.stance for leg in model.legs], float)
        a, b = math.radians(tilt_deg), math.radians(azimuth_deg)
        self.up_start = np.array([math.sin(a) * math.cos(b), math.sin(a) * math.sin(b), math.cos(a)])
        self._last = None

    def joints(self) -> np.ndarray:
        """(6, 3) rad: what the boards emit, or the stance while any output is off."""
        pulses = {}
        for cal in self.model.servos:
            board, output = divmod(cal.channel, 16)
            pulses[cal.channel] = self.boards[board].pulse_us(output)
        if min(pulses.values()) <= 0.0:
            return self.stance
        angles = self.servo_map.angles_from_pulses(pulses)
        return np.column_stack([angles[j] for j in self.model.joint_names])

    def up_body(self) -> np.ndarray:
        R = kabsch(self._feet_of(self.model, self.joints()), self._feet_of(self.model, self.stance))
        return R.T @ self.up_start

    def __call__(self, t: float):
        """(specific force, angular rate) in the IMU's axes at time ``t``, m/s², rad/s."""
        up = self.up_body()
        rate = np.zeros(3)
        if self._last is not None and t > self._last[0]:
            axis = np.cross(up, self._last[1])  # the body turns the other way from its gravity-up
            s = np.linalg.norm(axis)
            if s > 0.0:
                rate = axis / s * math.asin(min(1.0, s)) / (t - self._last[0])
        self._last = (t, up)
        R = self.model.imu_rotation
        return G * (R.T @ up), R.T @ rate


def emulated_pi(model, tilt_deg: float, clock_errors=(), seed: int = 1):
    """(bus, boards, plant): ``model``'s PCA9685 boards at power-on (``clock_errors``: each
    board's, default 0) and the MPU-6050 fed by :class:`RigidPlant`, on one bus as on a Pi."""
    from hexopt.clock import RealClock
    from hexopt.emulators import Mpu6050Emulator
    from hexopt.emulators.i2c_bus import I2cBus
    from hexopt.emulators.pca9685_emulator import Pca9685Emulator

    c = model.controller
    errors = list(clock_errors) + [0.0] * (c.boards - len(clock_errors))
    boards = [Pca9685Emulator(a, oscillator_error=float(e), oscillator_hz=c.oscillator_hz)
              for a, e in zip(c.addresses, errors)]
    plant = RigidPlant(model, boards, tilt_deg)
    imu = Mpu6050Emulator(plant, clock=RealClock(), seed=seed, accel_noise_std_m_s2=0.03,
                          gyro_noise_std_rad_s=0.001)
    return I2cBus(imu, *boards), boards, plant


def open_on(bus, opened: list):
    """``smbus2.SMBus`` in place: each ``SMBus(n)`` appends n to ``opened`` and returns a handle
    on ``bus``."""
    import smbus2

    def open_bus(n=None, *args, **kwargs):
        opened.append(n)
        return bus.open()

    smbus2.SMBus = open_bus


def wire_gpio(model, boards, host_clock_error: float = 0.0):
    """The model's ``[controller] clock_probes`` wired to ``boards``: the kernel's GPIO lines
    (:class:`hexopt.servo.gpio_edges.GpioEdgeLine`, which needs a /dev/gpiochip) replaced by
    emulated ones that see each probe output's edges; returns the emulated GPIO."""
    import hexopt.servo.gpio_edges as gpio_edges
    from hexopt.clock import ManualClock
    from hexopt.emulators.gpio_edges_emulator import EmulatedGpio, probe_wiring

    clock = ManualClock()  # the lines' own time: their edges are computed, not waited for
    gpio = EmulatedGpio(probe_wiring(model, boards), now=clock.now, sleep=clock.sleep, seed=3,
                        host_clock_error=host_clock_error)
    gpio_edges.GpioEdgeLine = gpio.open_line
    return gpio


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tilt", type=float, default=4.0, help="the body's tilt at the start, deg")
    p.add_argument("--clock-error", type=float, nargs="*", default=[], help="each board's, a fraction")
    p.add_argument("--gpio", action="store_true", help="emulate the GPIO lines the model's clock probes are on")
    p.add_argument("hexopt", nargs=argparse.REMAINDER, help="-- then hexopt's arguments")
    args = p.parse_args(argv)
    argv = args.hexopt[1:] if args.hexopt[:1] == ["--"] else args.hexopt
    from hexopt.cli import main as hexopt_main
    from hexopt.robot.model import load_model

    model = load_model(argv[argv.index("--model") + 1])
    bus, boards, _ = emulated_pi(model, args.tilt, args.clock_error)
    opened = []
    open_on(bus, opened)
    if args.gpio:
        wire_gpio(model, boards)
    code = hexopt_main(argv)
    print(f"buses opened: {opened}")
    return code


if __name__ == "__main__":
    sys.exit(main())
