"""Pololu Mini Maestro driver over USB serial (pyserial; port injected): the compact protocol,
or the Pololu protocol with a device number (for daisy-chained controllers; user's guide §5.c).

The Maestro must be in serial mode "USB Dual Port" (or "USB Chained"); the command port is
the first ACM device it creates (``/dev/ttyACM0`` on Linux when it is the only one).
Targets and positions are quarter-microseconds (``*_q``) or microseconds (``*_us``).

Replies are checked: a Get Moving State other than 0 or 1, a Get Position outside what a
Maestro channel can report, error bits the Maestro does not have, or bytes nobody asked for
are garbage on the line and raise :class:`MaestroError` (never read as "still moving").

The Maestro's USB serial number (:func:`usb_serial_number`, :meth:`Maestro.usb_serial_number`)
comes from pyserial's port listing, not from the protocol: the calibration file's
``[identity] maestro_serial_number``.
"""

from __future__ import annotations

import os

from hexopt.hardware import MAESTRO
from hexopt.robot.servo import MAESTRO_MAX_US, MAESTRO_MIN_US, QUARTERS_PER_US, quarter_us
from hexopt.servo import protocol as proto
from hexopt.servo.errors import MaestroError, MaestroTimeout

try:  # pyserial's POSIX backend lets termios.error (not an OSError) escape from tcflush
    from termios import error as _TermiosError
except ImportError:  # pragma: no cover - Windows
    _TermiosError = OSError

#: What a vanished port raises (serial.SerialException is an OSError subclass).
_PORT_ERRORS = (OSError, _TermiosError)
#: Largest Get Position any channel reports, quarter-µs: a servo's pulse (at most the
#: Maestro's 4080 µs); an input channel reports 0…1023 (user's guide, Get Position).
MAX_POSITION_Q = int(MAESTRO_MAX_US * QUARTERS_PER_US)
#: Smallest Get Position of a servo channel that outputs pulses, quarter-µs (0 = off).
MIN_SERVO_POSITION_Q = int(MAESTRO_MIN_US * QUARTERS_PER_US)
#: The error register's defined bits (protocol.ERROR_BITS: 0…8).
_ERROR_MASK = sum(1 << b for b in proto.ERROR_BITS)


def usb_serial_number(device, list_ports=None) -> str | None:
    """The USB serial number of the serial port at path ``device``, from pyserial's port listing.

    ``device`` is resolved first (``/dev/serial/by-id/usb-Pololu_…-if00`` is a symlink to
    ``/dev/ttyACM0``), then matched against each listed port's ``device``, resolved too.
    ``list_ports()`` returns ``serial.tools.list_ports_common.ListPortInfo``-like objects
    (``device``, ``serial_number``); default ``serial.tools.list_ports.comports``. On Linux it
    lists the ``/sys/class/tty`` devices: a USB device's ``serial_number`` is its USB serial
    string; a UART's is None, and a pseudo-terminal (the twin's Maestro, ``hexopt emulate
    maestro``) is not listed at all.

    Returns
    -------
    str or None
        None when no listed port is at that path, it has no serial number (not a USB device),
        or the listing failed (an OSError): the identity is then unknown, never wrong.
    """
    if list_ports is None:
        from serial.tools.list_ports import comports as list_ports  # pyserial
    target = os.path.realpath(device)
    try:
        ports = list(list_ports())
    except OSError:
        return None
    for info in ports:
        path = getattr(info, "device", None)
        if path and os.path.realpath(path) == target:
            serial_number = getattr(info, "serial_number", None)
            return str(serial_number) if serial_number else None
    return None


class Maestro:
    """A Maestro on a serial port.

    Parameters
    ----------
    port : str or serial.Serial-like
        A device path (opened as ``serial.Serial(path, baudrate=115200, timeout=timeout,
        exclusive=True)``: another process holding it open exclusively is refused; the baud
        rate does not matter for the USB virtual port) or an open object with
        ``write(bytes)``, ``read(n)`` and ``close()``, whose read must time out.
    timeout : float, optional
        Read timeout for replies, s (used when opening a path).
    n_channels : int, optional
        If given (12 for a Mini Maestro 12), channels outside 0…n−1 raise ValueError before
        anything is sent.
    device_number : int, optional
        None (default): the compact protocol. 0…127: every packet goes in the Pololu protocol
        to that device number (``0xAA``, device number, command with its MSB cleared, data;
        the Maestro's factory device number is 12), so only the Maestro with that number on
        a daisy chain obeys.
    list_ports : callable, optional
        The port listing :meth:`usb_serial_number` reads (``serial.tools.list_ports.comports``
        by default; a test gives a list of fakes).

    Raises
    ------
    MaestroError
        The path cannot be opened, or another process has it open exclusively (the message
        names it).
    """

    #: Every optional part of the hardware interface's servo port: Get Position, Get Moving
    #: State, Get Errors, and its own speed and acceleration ramps.
    capabilities = MAESTRO

    def __init__(self, port, *, timeout=0.1, n_channels=None, device_number=None, list_ports=None):
        self.n_channels = n_channels
        self._list_ports = list_ports
        #: The path opened, None for a port object given.
        self.device_path = port if isinstance(port, str) else None
        if device_number is not None and not 0 <= int(device_number) <= 0x7F:
            raise ValueError(f"device number {device_number!r} out of 0..127")
        self.device_number = None if device_number is None else int(device_number)
        if isinstance(port, str):
            import serial  # pyserial; imported here so an injected port needs none

            self.port_name = port
            try:  # exclusive: a second process opening the port is refused, not interleaved
                self._port = serial.Serial(port, baudrate=115200, timeout=timeout, exclusive=True)
            except (serial.SerialException, ValueError) + _PORT_ERRORS as exc:
                if "exclusively lock" in str(exc):  # pyserial's flock(LOCK_EX | LOCK_NB) failed
                    raise MaestroError(f"cannot open Maestro port {port}: another process has it "
                                       f"open (the robot is in use)", port=port) from exc
                raise MaestroError(
                    f"cannot open Maestro port {port}: {exc} (is the Maestro plugged in, in "
                    f"serial mode 'USB Dual Port', and is this its command port?)",
                    port=port) from exc
        else:
            self._port = port
            self.port_name = getattr(port, "port", None) or getattr(port, "name", None) \
                or repr(port)
        self._queried = False  # stale input before the first query is flushed, not an error

    def usb_serial_number(self) -> str | None:
        """The USB serial number of the port this Maestro was opened on (:func:`usb_serial_number`):
        None for a port object given, a pseudo-terminal or a port that is no USB device."""
        if self.device_path is None:
            return None
        return usb_serial_number(self.device_path, self._list_ports)

    # -- transport -------------------------------------------------------------------------

    def _io_error(self, what, exc):
        return MaestroError(f"Maestro port {self.port_name}: {what} failed: {exc} "
                            f"(unplugged or reset?)", port=self.port_name)

    def _frame(self, packet):
        """One compact-protocol packet in the protocol this driver speaks."""
        if self.device_number is None:
            return bytes(packet)
        return proto.pololu(self.device_number, packet)

    def _write(self, data):
        data = bytes(data)
        try:
            n = self._port.write(data)
        except _PORT_ERRORS as exc:
            raise self._io_error(f"write of {data.hex(' ')}", exc) from exc
        if n is not None and n != len(data):
            raise MaestroError(f"Maestro port {self.port_name}: wrote {n} of {len(data)} bytes",
                               port=self.port_name)

    def _garbage(self, what):
        return MaestroError(f"Maestro port {self.port_name}: {what}: garbage on the line (serial "
                            f"noise, a reset Maestro, or another device on this port?)",
                            port=self.port_name)

    def _unexpected_input(self) -> int:
        """Bytes waiting that no query asked for (0 when the port cannot tell)."""
        try:
            return int(getattr(self._port, "in_waiting", 0) or 0)
        except _PORT_ERRORS + (TypeError, ValueError):
            return 0

    def _query(self, packet, n_reply, what):
        waiting = self._unexpected_input()
        if waiting and self._queried:  # a Maestro answers queries only: extra bytes are garbage
            raise self._garbage(f"{waiting} unexpected byte(s) waiting before {what}")
        reset = getattr(self._port, "reset_input_buffer", None)
        try:
            if reset is not None:
                reset()
        except _PORT_ERRORS as exc:
            raise self._io_error("input flush", exc) from exc
        self._queried = True
        self._write(self._frame(packet))
        try:
            reply = self._port.read(n_reply)
        except _PORT_ERRORS as exc:
            raise self._io_error(f"read of the {what} reply", exc) from exc
        reply = bytes(reply or b"")
        if len(reply) != n_reply:
            hint = "wrong port, or serial mode not 'USB Dual Port'?" if self.device_number is None \
                else (f"wrong port, serial mode not 'USB Dual Port', or is {self.device_number} "
                      f"not the Maestro's device number (Serial Settings)?")
            raise MaestroTimeout(
                f"Maestro port {self.port_name}: {what} expected {n_reply} reply byte(s), got "
                f"{len(reply)} before the read timeout ({hint})", port=self.port_name)
        return reply

    def _channel(self, channel):
        channel = int(channel)
        limit = 0x80 if self.n_channels is None else self.n_channels
        if not 0 <= channel < limit:
            raise ValueError(f"channel {channel} out of 0..{limit - 1}")
        return channel

    # -- commands --------------------------------------------------------------------------

    def set_target(self, channel, target_q):
        """Set Target (0x84): one channel, quarter-µs (``0`` stops its pulses)."""
        self._write(self._frame(proto.set_target(self._channel(channel), int(target_q))))

    def limp(self, channels) -> None:
        """Target 0 on every one of ``channels``: no more pulses there, the servos go limp
        (``[controller] on_fault = "limp"``)."""
        self.set_targets({int(ch): 0 for ch in channels})

    def set_target_us(self, channel, pulse_us):
        """Set Target in µs (rounded to the nearest quarter-µs; NaN refused)."""
        self.set_target(channel, quarter_us(float(pulse_us)))

    def set_multiple_targets(self, first_channel, targets_q):
        """Set Multiple Targets (0x9F) for channels first…first+len−1, quarter-µs."""
        targets_q = [int(t) for t in targets_q]
        self._channel(first_channel + len(targets_q) - 1)
        self._write(self._frame(proto.set_multiple_targets(self._channel(first_channel),
                                                          targets_q)))

    def set_targets(self, targets_q):
        """Send a whole pose in one write: ``{channel: quarter-µs}``.

        Contiguous channel runs go as one Set Multiple Targets packet each, lone channels as
        Set Target. Pairs with :meth:`hexopt.servo.servo_map.ServoMap.targets`.
        """
        packet = bytearray()
        for first, values in proto.contiguous_runs({self._channel(c): int(v)
                                                    for c, v in targets_q.items()}):
            if len(values) == 1:
                packet += self._frame(proto.set_target(first, values[0]))
            else:
                packet += self._frame(proto.set_multiple_targets(first, values))
        if packet:
            self._write(packet)

    def set_targets_us(self, targets_us):
        """:meth:`set_targets` with ``{channel: µs}`` (rounded to quarter-µs)."""
        self.set_targets({c: quarter_us(float(v)) for c, v in targets_us.items()})

    def set_speed(self, channel, speed):
        """Set Speed (0x87): limit in (0.25 µs)/(10 ms); 0 = unlimited."""
        self._write(self._frame(proto.set_speed(self._channel(channel), int(speed))))

    def set_acceleration(self, channel, accel):
        """Set Acceleration (0x89): (0.25 µs)/(10 ms)/(80 ms), 0…255; 0 = unlimited."""
        self._write(self._frame(proto.set_acceleration(self._channel(channel), int(accel))))

    def get_position(self, channel, *, servo=True):
        """Get Position (0x90): current pulse of a channel, quarter-µs.

        Parameters
        ----------
        channel : int
        servo : bool, optional
            The channel drives a servo (default): its position is 0 (off) or a pulse inside
            the Maestro's range, 64…4080 µs. False: any channel (an input reports 0…1023).

        Raises
        ------
        MaestroTimeout
            Fewer than 2 reply bytes within the timeout.
        MaestroError
            The port failed, or the reply is a position no such channel can have.
        """
        what = f"Get Position (channel {channel})"
        reply = self._query(proto.get_position(self._channel(channel)), 2, what)
        q = reply[0] | reply[1] << 8
        lowest = MIN_SERVO_POSITION_Q if servo else 1
        if q > MAX_POSITION_Q or 0 < q < lowest:
            kind = "a servo channel" if servo else "a channel"
            raise self._garbage(f"{what} replied {reply.hex(' ')} = {q / QUARTERS_PER_US:g} us, "
                                f"which {kind} cannot report (0 = off, else "
                                f"{lowest / QUARTERS_PER_US:g}..{MAESTRO_MAX_US:g} us)")
        return q

    def get_position_us(self, channel, *, servo=True):
        """Get Position in µs (see :meth:`get_position`)."""
        return self.get_position(channel, servo=servo) / QUARTERS_PER_US

    def get_moving_state(self):
        """Get Moving State (0x93): True while any servo has not reached its target.

        Only meaningful on channels with a speed or acceleration limit.

        Raises
        ------
        MaestroError
            The reply is neither 0x00 nor 0x01 (garbage, not "still moving").
        """
        reply = self._query(bytes([proto.GET_MOVING_STATE]), 1, "Get Moving State")
        if reply[0] not in (0, 1):
            raise self._garbage(f"Get Moving State replied 0x{reply[0]:02X}, not 0x00 or 0x01")
        return reply[0] == 1

    def get_errors(self):
        """Get Errors (0xA1): the 16-bit error register (reading clears it on the Maestro).

        Raises
        ------
        MaestroError
            A bit the Maestro does not define (9…15) is set: garbage.
        """
        reply = self._query(bytes([proto.GET_ERRORS]), 2, "Get Errors")
        bits = reply[0] | reply[1] << 8
        if bits & ~_ERROR_MASK:
            raise self._garbage(f"Get Errors replied 0x{bits:04X}, with bits the Maestro does not "
                                f"define (only 0..{max(proto.ERROR_BITS)})")
        return bits

    def get_error_names(self):
        """:meth:`get_errors` decoded to names (empty list when there is none)."""
        return proto.decode_errors(self.get_errors())

    def go_home(self):
        """Go Home (0xA2): every channel to its configured home (or off/ignore) setting."""
        self._write(self._frame(bytes([proto.GO_HOME])))

    def close(self):
        """Close the port."""
        try:
            self._port.close()
        except _PORT_ERRORS as exc:
            raise self._io_error("close", exc) from exc

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
