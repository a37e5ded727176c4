"""The Maestro's USB serial number from pyserial's port listing (``[identity]
maestro_serial_number``): matched by the opened port's path with symlinks resolved, absent for a
port that is no USB device or not listed (a pty: the twin's and the emulator's Maestro). The
listing is injected as a list of pyserial's own ``ListPortInfo`` objects, filled as
``serial.tools.list_ports_linux`` fills them."""

from __future__ import annotations

import errno
import os

import pytest
from serial.tools.list_ports_common import ListPortInfo

from hexopt.emulators import MaestroEmulator, ManualClock, PtyMaestroServer
from hexopt.servo.maestro import Maestro, usb_serial_number

SERIAL = "00123456"


def _port(device, serial_number=None):
    """A ListPortInfo as list_ports_linux reports it: a USB ACM device has its USB serial string,
    a UART none."""
    info = ListPortInfo(device, skip_link_detection=True)
    info.serial_number = serial_number
    if serial_number is not None:
        info.vid, info.pid = 0x1FFB, 0x0089  # Pololu, Mini Maestro 12
    return info


@pytest.fixture
def by_id(tmp_path):
    """A device node and the by-id symlink udev makes to it (both plain files here)."""
    dev = tmp_path / "ttyACM0"
    dev.write_bytes(b"")
    link_dir = tmp_path / "by-id"
    link_dir.mkdir()
    link = link_dir / "usb-Pololu_Corporation_Pololu_Mini_Maestro_12-Channel_USB_Servo_Controller_00123456-if00"
    os.symlink(dev, link)
    return str(dev), str(link)


def test_the_port_opened_gives_its_serial_number(by_id):
    dev, _ = by_id
    ports = [_port("/dev/ttyS0"), _port(dev, SERIAL), _port("/dev/ttyACM7", "00999999")]
    assert usb_serial_number(dev, lambda: ports) == SERIAL


def test_a_by_id_symlink_is_resolved(by_id):
    """The builder's guide recommends the stable /dev/serial/by-id/… path: it names the
    listed /dev/ttyACM0 through a symlink."""
    dev, link = by_id
    assert os.path.realpath(link) == dev
    assert usb_serial_number(link, lambda: [_port(dev, SERIAL)]) == SERIAL
    assert usb_serial_number(link, lambda: [_port(dev + "x", SERIAL)]) is None  # another node


def test_a_port_that_is_no_usb_device_has_none(by_id):
    dev, _ = by_id
    assert usb_serial_number(dev, lambda: [_port(dev)]) is None              # a UART
    assert usb_serial_number(dev, lambda: [_port(dev, "")]) is None          # an empty string
    assert usb_serial_number(dev, lambda: []) is None                        # not listed: a pty


def test_a_listing_that_fails_leaves_the_identity_unknown(by_id):
    def broken():
        raise OSError(errno.EACCES, "Permission denied")

    assert usb_serial_number(by_id[0], broken) is None


@pytest.fixture
def pty_path():
    with PtyMaestroServer(MaestroEmulator(12, clock=ManualClock())) as server:
        yield server.port_path


def test_the_driver_reads_its_own_ports_number(pty_path):
    """The Maestro opened on a path asks the listing about that path: a listing that has the
    pty (as a USB device would be) gives its number; pyserial's real listing does not list a
    pty, so the twin's and the emulator's Maestro have none."""
    listed = Maestro(pty_path, list_ports=lambda: [_port(pty_path, SERIAL)])
    try:
        assert listed.usb_serial_number() == SERIAL
    finally:
        listed.close()
    real = Maestro(pty_path)
    try:
        assert real.usb_serial_number() is None
    finally:
        real.close()


def test_a_port_object_given_has_none():
    class Port:
        port = "/dev/ttyACM0"

        def write(self, data):
            return len(data)

        def read(self, n):
            return b""

        def close(self):
            pass

    assert Maestro(Port(), list_ports=lambda: [_port("/dev/ttyACM0", SERIAL)]).usb_serial_number() is None
