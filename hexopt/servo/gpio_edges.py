"""Rising edges on a host GPIO line, timestamped by the kernel: the Linux GPIO character device,
uAPI v2 (``<linux/gpio.h>``, kernel 5.10 on; Raspberry Pi OS Bullseye and later), from the
standard library alone (``os``, ``fcntl``, ``select``, ``struct``: the onboard install has no
libgpiod).

The line is requested as an input with rising-edge events; the kernel stamps each edge in its
interrupt handler (``CLOCK_MONOTONIC``, ns), so what user space adds — scheduling delays,
Python's pace — does not reach the timestamps; what does is the interrupt's latency, a few µs
with tens-of-µs outliers on a busy Pi, and an edge lost when the event buffer overflows
(:func:`hexopt.calibration.clock_probe.fit_frame_period` takes both).

The structures' layout is the uAPI's (``struct gpio_v2_line_request``, 592 bytes;
``struct gpio_v2_line_event``, 48): tests check it against python-periphery's ctypes
definitions of the same header.
"""

from __future__ import annotations

import errno as errno_mod
import os
import select
import struct
import time

from hexopt.errors import HexoptError

_LINES_MAX = 64
_NAME_SIZE = 32
_ATTRS_MAX = 10
#: ``struct gpio_v2_line_config``: flags, num_attrs, padding[5], attrs[10] of
#: (id, padding, value u64, mask u64).
_CONFIG = "<QI5I" + "IIQQ" * _ATTRS_MAX
#: ``struct gpio_v2_line_request``: offsets[64], consumer[32], config, num_lines,
#: event_buffer_size, padding[5], fd.
REQUEST = struct.Struct(f"<{_LINES_MAX}I{_NAME_SIZE}s" + _CONFIG[1:] + "II5Ii")
#: ``struct gpio_v2_line_event``: timestamp_ns, id, offset, seqno, line_seqno, padding[6].
EVENT = struct.Struct("<QIIII6I")
FLAG_INPUT = 1 << 2
FLAG_EDGE_RISING = 1 << 4
EVENT_RISING_EDGE = 1


def _iowr(kind: int, nr: int, size: int) -> int:
    """Linux's ``_IOWR(kind, nr, size)``: read and write (3), the size, the type, the number."""
    return (3 << 30) | (size << 16) | (kind << 8) | nr


#: ``GPIO_V2_GET_LINE_IOCTL``: ``_IOWR(0xB4, 0x07, struct gpio_v2_line_request)``.
GET_LINE_IOCTL = _iowr(0xB4, 0x07, REQUEST.size)
#: Events the kernel buffers for the line (its default is 16 per line): a 2 s probe at 50 Hz
#: is 100 edges, read as they come.
EVENT_BUFFER = 256


class GpioError(HexoptError):
    """A GPIO line cannot be opened or read (the message names the chip and the line)."""


def line_request(line: int, consumer: str = "hexopt") -> bytes:
    """The ``gpio_v2_line_request`` for one input ``line`` with rising-edge events."""
    fields = [line] + [0] * (_LINES_MAX - 1) + [consumer.encode()[:_NAME_SIZE - 1]]
    fields += [FLAG_INPUT | FLAG_EDGE_RISING, 0] + [0] * 5 + [0] * (4 * _ATTRS_MAX)
    fields += [1, EVENT_BUFFER] + [0] * 5 + [0]
    return REQUEST.pack(*fields)


def parse_events(data: bytes) -> list[tuple[int, int, int]]:
    """``(timestamp_ns, id, line_seqno)`` of each whole event in ``data``."""
    n = len(data) // EVENT.size
    return [(ts, kind, lseq) for ts, kind, _off, _seq, lseq, *_ in
            (EVENT.unpack_from(data, i * EVENT.size) for i in range(n))]


class GpioEdgeLine:
    """One GPIO line's rising edges, kernel-timestamped.

    Parameters
    ----------
    chip : str
        The character device, e.g. ``/dev/gpiochip0``.
    line : int
        The line's offset on the chip (a Pi's BCM number on ``gpiochip0``).
    opener, ioctl : callable, optional
        ``os.open`` and ``fcntl.ioctl`` (tests inject theirs).

    Raises
    ------
    GpioError
        The chip cannot be opened or the line requested (busy, absent, no permission).
    """

    def __init__(self, chip: str, line: int, *, opener=None, ioctl=None):
        import fcntl

        self.chip, self.line = chip, int(line)
        opener, ioctl = opener or os.open, ioctl or fcntl.ioctl
        try:
            chip_fd = opener(chip, os.O_RDWR | os.O_CLOEXEC)
        except OSError as exc:
            raise GpioError(f"cannot open GPIO chip {chip}: {exc.strerror or exc} (is it the "
                            f"right chip, and is this user in the gpio group?)") from None
        try:
            buf = bytearray(line_request(self.line))
            ioctl(chip_fd, GET_LINE_IOCTL, buf, True)
        except OSError as exc:
            busy = " (another program holds it)" if exc.errno == errno_mod.EBUSY else ""
            raise GpioError(f"cannot request GPIO line {self.line} of {chip}: "
                            f"{exc.strerror or exc}{busy}") from None
        finally:
            os.close(chip_fd)
        self.fd = REQUEST.unpack(bytes(buf))[-1]
        self._lost = 0

    @property
    def lost(self) -> int:
        """Edges the kernel dropped so far (gaps in its per-line sequence numbers)."""
        return self._lost

    def read_edges(self, duration_s: float, *, now=time.monotonic) -> list[int]:
        """The rising edges' timestamps (ns, the kernel's ``CLOCK_MONOTONIC``) seen over the
        next ``duration_s`` seconds, in order; events already queued are dropped first."""
        self._drain()
        out, last_seq, end = [], None, now() + duration_s
        while (left := end - now()) > 0:
            ready, _, _ = select.select([self.fd], [], [], left)
            if not ready:
                break
            for ts, kind, seq in parse_events(os.read(self.fd, EVENT.size * 64)):
                if last_seq is not None and seq > last_seq + 1:
                    self._lost += seq - last_seq - 1
                last_seq = seq
                if kind == EVENT_RISING_EDGE:
                    out.append(ts)
        return out

    def _drain(self) -> None:
        while select.select([self.fd], [], [], 0)[0]:
            if not os.read(self.fd, EVENT.size * 64):
                break

    def close(self) -> None:
        """Release the line."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
