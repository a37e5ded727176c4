"""What a Raspberry Pi builder sees when the I²C bus cannot be opened (docs/raspberry-pi.md): the
bus's device node missing (I²C not enabled, or another bus number) or not permitted (not in group
``i2c``), each robot command run as the ``hexopt`` program with ``smbus2.SMBus(n)`` raising what
Linux raises. Exactly one ``error:`` line saying what to do, exit 2, no traceback."""

from __future__ import annotations

import pytest

from test_i2c_bringup_errors import PCA, _exactly, run  # noqa: F401 (run: the fixture)

NO_NODE = ("error: cannot open I2C bus 1 (/dev/i2c-1): No such file or directory: I2C bus 1 is not enabled, or "
           "has another number (`ls /dev/i2c-*` lists the buses; on a Raspberry Pi: sudo raspi-config nonint "
           "do_i2c 0, or dtparam=i2c_arm=on in /boot/firmware/config.txt, then reboot)")
NOT_PERMITTED = ("error: cannot open I2C bus 1 (/dev/i2c-1): Permission denied: this user may not open it "
                 "(sudo usermod -aG i2c $USER, then log in again; `groups` lists yours)")



@pytest.mark.parametrize("kind,line", [("no-device-node", NO_NODE), ("not-permitted", NOT_PERMITTED)],
                         ids=["i2c-not-enabled", "not-in-group-i2c"])
@pytest.mark.parametrize("argv", [("imu", "--bus", "1", "--count", "1"), ("servo", "--model", PCA, "--status"),
                                  ("level", "--model", PCA)], ids=["imu", "servo-status", "level"])
def test_a_bus_that_cannot_be_opened_is_one_line(run, kind, line, argv):
    _exactly(run(kind, *argv), line)
