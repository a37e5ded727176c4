"""What a Raspberry Pi builder sees when the I²C bus answers nothing (docs/raspberry-pi.md): each
robot command run as the ``hexopt`` program, its ``smbus2.SMBus(n)`` opening an emulated bus on
which an address nobody acknowledges fails as Linux's i2c-dev does, ``OSError(121, 'Remote I/O
error')`` (EREMOTEIO). Each ends in exactly one ``error:`` line on stderr, exit 2, no traceback,
naming the device, the address, the bus and what to check. A bus that cannot be opened:
test_i2c_bus_open_errors.py."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from conftest import ROOT, one_error_line

PCA = str(ROOT / "models" / "paper_hexapod_pca9685.toml")

#: ``python WRAPPER BUS_KIND hexopt-args…``: ``smbus2.SMBus`` replaced before hexopt starts.
WRAPPER = r'''
import errno, os, sys
import numpy as np
import smbus2
from hexopt.clock import RealClock
from hexopt.emulators import Mpu6050Emulator
from hexopt.emulators.i2c_bus import I2cBus

kind = sys.argv.pop(1)

def open_bus(n):
    if kind == "no-device-node":
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), f"/dev/i2c-{n}")
    if kind == "not-permitted":
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), f"/dev/i2c-{n}")
    devices = []
    if kind == "imu-only":  # an MPU-6050 lying level, no PCA9685 board
        devices.append(Mpu6050Emulator(lambda t: (np.array([0.0, 0.0, 9.81]), np.zeros(3)), clock=RealClock(),
                                       seed=1, accel_noise_std_m_s2=0.03, gyro_noise_std_rad_s=0.001))
    return I2cBus(*devices).open()

smbus2.SMBus = open_bus
from hexopt.cli import main
sys.exit(main(sys.argv[1:]))
'''

MPU_NO_ACK = ("error: MPU-6050 on I2C bus 1 address 0x68: read of register 0x75 failed after 4 attempt(s): "
              "errno 121 (EREMOTEIO): Remote I/O error (no ACK: no device acknowledges 0x68: check its 3.3 V "
              "supply, SDA/SCL and pull-ups, the AD0 pin (low 0x68, high 0x69) and the bus number; "
              "`i2cdetect -y 1` lists what answers)")
STATUS_NO_ACK = ("error: PCA9685 at 0x40 on I2C bus 1: read of register 0x00 failed (Remote I/O error): no device "
                 "acknowledges 0x40: check its power, SDA/SCL, its address pins (0x40 + A5..A0) and the bus "
                 "number (`i2cdetect -y 1` lists what answers)")
@pytest.fixture
def run(tmp_path):
    wrapper = tmp_path / "pi_bus.py"
    wrapper.write_text(WRAPPER, encoding="utf-8")
    env = {**os.environ, "HEXOPT_LOCK_DIR": str(tmp_path)}

    def hexopt(kind, *argv):
        return subprocess.run([sys.executable, str(wrapper), kind, *argv], cwd=ROOT, env=env, capture_output=True,
                              text=True, timeout=120, stdin=subprocess.DEVNULL)

    return hexopt


def _exactly(r, line):
    one_error_line(r)
    assert r.stderr.splitlines() == [line]


@pytest.mark.parametrize("argv", [
    ("imu", "--bus", "1", "--count", "1"),
    ("imu", "--model", PCA, "--count", "1"),
    ("level", "--model", PCA),
    ("calibrate", "--model", PCA, "-o", "cal.toml"),
    ("walk", "--model", PCA, "--distance", "0.1"),
], ids=["imu", "imu-model", "level", "calibrate", "walk"])
def test_an_imu_nobody_acknowledges_is_one_line(run, argv):
    _exactly(run("empty", *argv), MPU_NO_ACK)


def test_servo_status_of_a_board_nobody_acknowledges_is_one_line(run):
    _exactly(run("empty", "servo", "--model", PCA, "--status"), STATUS_NO_ACK)


@pytest.mark.parametrize("argv", [("level", "--model", PCA),
                                  ("servo", "--model", PCA, "--channel", "0", "--us", "1500")], ids=["level", "servo-us"])
def test_a_board_nobody_acknowledges_is_one_line_naming_it(run, argv):
    """The IMU answers, the PCA9685 at 0x40 does not: the driver's line, after its 4 attempts."""
    r = run("imu-only", *argv)
    one_error_line(r, "PCA9685 board 0 (0x40) on I2C bus 1:", "(Remote I/O error): no device acknowledges 0x40",
                   "`i2cdetect -y 1` lists what answers", "tried 4 times")
