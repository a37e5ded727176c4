"""The GPIO character device driver against an independent reading of ``<linux/gpio.h>``:
python-periphery's ctypes structures (``periphery.gpio_cdev2``, its own transcription of the
uAPI v2 header) decode the line request hexopt sends and encode the events it reads, through
a pipe standing in for the line's file descriptor (no GPIO chip on this machine)."""

from __future__ import annotations

import ctypes
import errno
import os
import threading
import time

import pytest

from hexopt.servo import gpio_edges as ge

cdev2 = pytest.importorskip("periphery.gpio_cdev2")


def test_the_layout_is_the_uapis():
    assert ge.REQUEST.size == ctypes.sizeof(cdev2._CGpioV2LineRequest) == 592
    assert ge.EVENT.size == ctypes.sizeof(cdev2._CGpioV2LineEvent) == 48
    assert ge.GET_LINE_IOCTL == cdev2.Cdev2GPIO._GPIO_V2_GET_LINE_IOCTL
    assert ge.FLAG_INPUT == cdev2.Cdev2GPIO._GPIO_V2_LINE_FLAG_INPUT
    assert ge.FLAG_EDGE_RISING == cdev2.Cdev2GPIO._GPIO_V2_LINE_FLAG_EDGE_RISING
    assert ge.EVENT_RISING_EDGE == cdev2.Cdev2GPIO._GPIO_V2_LINE_EVENT_RISING_EDGE


def test_the_request_decodes_as_one_rising_edge_input():
    req = cdev2._CGpioV2LineRequest.from_buffer_copy(ge.line_request(17, "hexopt-clock"))
    assert req.offsets[0] == 17 and req.num_lines == 1
    assert req.consumer == b"hexopt-clock"
    assert req.config.flags == cdev2.Cdev2GPIO._GPIO_V2_LINE_FLAG_INPUT | cdev2.Cdev2GPIO._GPIO_V2_LINE_FLAG_EDGE_RISING
    assert req.config.num_attrs == 0 and req.event_buffer_size == ge.EVENT_BUFFER


def _event(ts_ns, kind, line_seqno, offset=17):
    ev = cdev2._CGpioV2LineEvent()
    ev.timestamp_ns, ev.id, ev.offset, ev.seqno, ev.line_seqno = ts_ns, kind, offset, line_seqno, line_seqno
    return bytes(ev)


class _Kernel:
    """The chip: ``open`` gives a descriptor, the line request gets a pipe's read end."""

    def __init__(self):
        self.read_fd, self.write_fd = os.pipe()
        self.requests = []

    def opener(self, path, flags):
        return os.open(os.devnull, os.O_RDONLY)

    def ioctl(self, fd, request, buf, mutate):
        assert request == cdev2.Cdev2GPIO._GPIO_V2_GET_LINE_IOCTL and mutate
        req = cdev2._CGpioV2LineRequest.from_buffer(buf)
        self.requests.append((req.offsets[0], req.config.flags))
        req.fd = self.read_fd
        return 0


def test_edges_come_back_with_their_kernel_timestamps():
    kernel = _Kernel()
    line = ge.GpioEdgeLine("/dev/gpiochip0", 17, opener=kernel.opener, ioctl=kernel.ioctl)
    os.write(kernel.write_fd, _event(1, 1, 1))  # queued before the read: dropped

    def edges():
        time.sleep(0.05)
        seq = [2, 3, 5, 6, 7]
        events = [_event(1_000_000_000 + 20_000_000 * k, 1, s) for k, s in enumerate(seq)]
        events.insert(2, _event(1_030_000_000, 2, 4))  # a falling edge: not a rising one
        events.append(_event(1_200_000_000, 1, 11))  # 8-10 lost by the kernel
        os.write(kernel.write_fd, b"".join(events))
    writer = threading.Thread(target=edges)
    writer.start()
    got = line.read_edges(0.3)
    writer.join()
    assert got == [1_000_000_000 + 20_000_000 * k for k in range(5)] + [1_200_000_000]
    assert kernel.requests == [(17, ge.FLAG_INPUT | ge.FLAG_EDGE_RISING)]
    assert line.lost == 3
    line.close()
    os.close(kernel.write_fd)


@pytest.mark.parametrize("where, code, fragment", [
    ("open", errno.EACCES, "cannot open GPIO chip /dev/gpiochip0: Permission denied"),
    ("open", errno.ENOENT, "No such file or directory"),
    ("ioctl", errno.EBUSY, "cannot request GPIO line 5 of /dev/gpiochip0: Device or resource busy (another program"),
    ("ioctl", errno.EINVAL, "Invalid argument"),
])
def test_a_line_that_cannot_be_had_is_one_line(where, code, fragment):
    def fail(*a):
        raise OSError(code, os.strerror(code))
    kernel = _Kernel()
    kw = {"opener": fail} if where == "open" else {"opener": kernel.opener, "ioctl": fail}
    with pytest.raises(ge.GpioError) as info:
        ge.GpioEdgeLine("/dev/gpiochip0", 5, **kw)
    assert fragment in str(info.value) and "\n" not in str(info.value)
