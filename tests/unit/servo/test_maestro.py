"""Maestro driver: byte-exact protocol, replies, faults; the emulator; driver over a pty."""

import errno
import os
import threading

import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from hexopt.emulators import MaestroEmulator, ManualClock, PtyMaestroServer
from hexopt.servo import Maestro, MaestroError, MaestroTimeout, decode_errors


class FakePort:
    """Records writes (must be ``bytes``), replays queued replies, can fail."""

    port = "/dev/fake0"

    def __init__(self, replies=b"", fail_write=None, fail_read=None):
        self.writes = []
        self.replies = bytearray(replies)
        self.fail_write = fail_write
        self.fail_read = fail_read
        self.closed = False

    def write(self, data):
        assert type(data) is bytes
        if self.fail_write:
            raise self.fail_write
        self.writes.append(data)
        return len(data)

    def read(self, n):
        if self.fail_read:
            raise self.fail_read
        out, self.replies = bytes(self.replies[:n]), self.replies[n:]
        return out

    def close(self):
        self.closed = True

    @property
    def sent(self):
        return b"".join(self.writes)


# -- byte-exact commands ----------------------------------------------------------------------

@pytest.mark.parametrize("call,expected", [
    (lambda m: m.set_target_us(2, 1500), "84 02 70 2e"),  # the user's guide example
    (lambda m: m.set_target(0, 0), "84 00 00 00"),
    (lambda m: m.set_target(11, 0x3FFF), "84 0b 7f 7f"),
    (lambda m: m.set_target_us(5, 992.25), "84 05 01 1f"),  # 3969 = 31 * 128 + 1
    (lambda m: m.set_speed(5, 140), "87 05 0c 01"),  # guide: speed 140 on channel 5
    (lambda m: m.set_acceleration(1, 255), "89 01 7f 01"),
    (lambda m: m.set_multiple_targets(3, [0, 6000]), "9f 02 03 00 00 70 2e"),  # guide example
    (lambda m: m.go_home(), "a2"),
], ids=["target-1500us-ch2", "target-off", "target-max", "target-quarter-us", "speed",
        "accel", "multiple-guide", "go-home"])
def test_command_bytes(call, expected):
    port = FakePort()
    call(Maestro(port))
    assert port.sent == bytes.fromhex(expected)
    assert len(port.writes) == 1


def test_pose_uses_multiple_targets_for_contiguous_runs_in_one_write():
    port = FakePort()
    Maestro(port).set_targets_us({1: 1500, 0: 1000, 2: 2000, 5: 1250, 8: 1500, 7: 1600})
    assert len(port.writes) == 1
    assert port.sent == bytes.fromhex(
        "9f 03 00 20 1f 70 2e 40 3e"  # channels 0-2: 4000, 6000, 8000
        "84 05 08 27"                 # channel 5 alone: 5000
        "9f 02 07 00 32 70 2e")       # channels 7-8: 6400, 6000


@given(st.dictionaries(st.integers(0, 23), st.integers(0, 0x3FFF), min_size=1))
def test_pose_framing_round_trips_through_emulator(targets):
    emu = MaestroEmulator(24, clock=ManualClock())
    port = FakePort()
    Maestro(port, n_channels=24).set_targets(targets)
    assert emu.feed(port.sent) == b""
    assert emu.errors == 0
    got = emu.targets_us()
    for ch, q in targets.items():
        assert got[ch] * 4 == q


@pytest.mark.parametrize("call", [
    lambda m: m.set_target(12, 6000), lambda m: m.set_target(0, 0x4000),
    lambda m: m.set_targets({11: 6000, 12: 6000}), lambda m: m.set_acceleration(0, 256),
    lambda m: m.set_multiple_targets(10, [6000, 6000, 6000]),
], ids=["channel-12", "target-15bit", "pose-channel-12", "accel-256", "block-past-end"])
def test_out_of_range_raises_before_sending(call):
    port = FakePort()
    with pytest.raises(ValueError):
        call(Maestro(port, n_channels=12))
    assert port.writes == []


# -- replies ----------------------------------------------------------------------------------

def test_replies_decoded():
    port = FakePort(b"\x70\x17" + b"\x01" + b"\x00" + b"\x10\x00" + b"\x00\x00")
    m = Maestro(port)
    assert m.get_position(3) == 6000 and port.writes[-1] == b"\x90\x03"
    assert m.get_moving_state() is True and port.writes[-1] == b"\x93"
    assert m.get_moving_state() is False
    assert m.get_error_names() == ["Serial protocol error"] and port.writes[-1] == b"\xa1"
    assert m.get_errors() == 0


ERROR_NAMES = ["Serial signal error", "Serial overrun error", "Serial buffer full",
               "Serial CRC error", "Serial protocol error", "Serial timeout",
               "Script stack error", "Script call stack error", "Script program counter error"]


@pytest.mark.parametrize("bit,name", list(enumerate(ERROR_NAMES)), ids=ERROR_NAMES)
def test_error_bits_by_name(bit, name):
    value = 1 << bit
    m = Maestro(FakePort(bytes([value & 0xFF, value >> 8])))
    assert m.get_error_names() == [name]


def test_several_error_bits():
    assert decode_errors(0x0111) == ["Serial signal error", "Serial protocol error",
                                     "Script program counter error"]
    assert decode_errors(0) == []
    assert decode_errors(1 << 12) == ["bit 12"]


# -- faults -----------------------------------------------------------------------------------

@pytest.mark.parametrize("reply", [b"", b"\x70"], ids=["none", "one-byte"])
def test_short_read_is_timeout(reply):
    with pytest.raises(MaestroTimeout, match="/dev/fake0") as info:
        Maestro(FakePort(reply)).get_position(0)
    assert info.value.port == "/dev/fake0"


@pytest.mark.parametrize("where,exc", [
    ("write", serial.SerialException("write failed: [Errno 5] Input/output error")),
    ("read", serial.SerialException("device reports readiness to read but returned no data")),
    ("write", OSError(errno.EIO, "Input/output error")),
], ids=["write-serial", "read-serial", "write-oserror"])
def test_port_gone_names_port(where, exc):
    port = FakePort(**{f"fail_{where}": exc})
    with pytest.raises(MaestroError, match="/dev/fake0") as info:
        Maestro(port).get_errors()
    assert type(info.value) is MaestroError  # not a timeout


def test_open_failure_names_port(tmp_path):
    path = str(tmp_path / "ttyACM9")
    with pytest.raises(MaestroError, match="ttyACM9") as info:
        Maestro(path)
    assert info.value.port == path


# -- emulator ---------------------------------------------------------------------------------

def test_emulator_parses_byte_by_byte():
    emu = MaestroEmulator(clock=ManualClock())
    packet = bytes.fromhex("84 02 70 2e 90 02")
    reply = b"".join(emu.feed(bytes([b])) for b in packet)
    assert reply == b"\x70\x17"
    assert emu.errors == 0


@pytest.mark.parametrize("data,target_ch2", [
    (b"\x05", 0),                          # data byte where a command was expected
    (b"\x84\x02\x70\x84\x02\x70\x2e", 1500),  # command byte mid-packet; the new one runs
    (b"\x84\x0c\x70\x2e", 0),              # channel 12 on a 12-channel Maestro
    (b"\x9f\x02\x0b\x70\x2e\x70\x2e", 0),  # block runs past the last channel
    (b"\x9f\x00\x02", 0),                  # empty block
    (b"\xb5\x02\x7f", 0),                  # not a Maestro command (0xFF is Mini SSC's)
], ids=["stray-data", "interrupted", "bad-channel", "block-past-end", "empty-block",
        "unknown-command"])
def test_emulator_protocol_errors(data, target_ch2):
    emu = MaestroEmulator(clock=ManualClock())
    assert emu.feed(data) == b""
    assert emu.feed(b"\xa1") == b"\x10\x00"  # Serial protocol error
    assert emu.feed(b"\xa1") == b"\x00\x00"  # ... cleared by reading
    assert emu.targets_us()[2] == target_ch2


def test_emulator_speed_limit_over_emulated_time():
    clock = ManualClock()
    emu = MaestroEmulator(clock=clock, initial_us={0: 1000})
    emu.feed(bytes.fromhex("87 00 64 00"))  # speed 100 = 25 us per 10 ms
    emu.feed(bytes.fromhex("84 00 70 2e"))  # 1500 us
    assert emu.position_us(0) == 1000 and emu.feed(b"\x93") == b"\x01"
    clock.advance(0.1)
    assert emu.position_us(0) == pytest.approx(1250)
    clock.advance(0.095)
    assert emu.position_us(0) == pytest.approx(1475) and emu.feed(b"\x93") == b"\x01"
    clock.advance(0.005)
    assert emu.position_us(0) == 1500 and emu.feed(b"\x93") == b"\x00"


def test_emulator_speed_zero_is_instant_and_off_channel_jumps():
    clock = ManualClock()
    emu = MaestroEmulator(clock=clock, initial_us={0: 1000})
    emu.feed(bytes.fromhex("84 00 70 2e"))
    assert emu.position_us(0) == 1500
    emu.feed(bytes.fromhex("87 01 01 00 84 01 70 2e"))  # ch1 was off: first target jumps
    assert emu.position_us(1) == 1500


def test_emulator_acceleration_ramps_and_arrives():
    clock = ManualClock()
    emu = MaestroEmulator(clock=clock, initial_us={0: 1000})
    emu.feed(bytes.fromhex("89 00 04 00 84 00 70 2e"))  # accel 4, no speed limit
    trace = []
    for _ in range(200):
        clock.advance(0.01)
        trace.append(emu.position_us(0))
    steps = [b - a for a, b in zip([1000] + trace, trace)]
    assert steps[1] > steps[0] > 0  # speeding up
    assert trace[-1] == 1500 and max(trace) <= 1500  # arrives, no overshoot
    moving = [s for s in steps if s > 0]
    # triangular profile, a = 4/8 quarter-us per tick^2 over d = 2000 quarter-us:
    # peak sqrt(a d) = 31.6 quarter-us/tick half-way, arrival after 2 sqrt(d/a) = 126 ticks
    assert 120 <= len(moving) <= 130
    assert max(moving) * 4 == pytest.approx(31.6, abs=1.0)
    assert abs(moving.index(max(moving)) - len(moving) / 2) <= 3
    assert all(b <= a for a, b in zip(moving[-20:], moving[-19:]))  # slowing down


@settings(max_examples=50, deadline=None)
@given(start=st.integers(3000, 9000), target=st.integers(3000, 9000),
       speed=st.integers(1, 300))
def test_emulator_speed_property(start, target, speed):
    """Monotonic, never past the target, arrives after exactly ceil(distance/speed) ticks."""
    clock = ManualClock()
    emu = MaestroEmulator(clock=clock, initial_us={0: start / 4})
    emu.feed(bytes([0x87, 0, speed & 0x7F, speed >> 7, 0x84, 0, target & 0x7F, target >> 7]))
    ticks = -(-abs(target - start) // speed)
    prev = start
    for k in range(1, ticks + 2):
        clock.advance(0.01)
        q = emu.position_us(0) * 4
        assert min(prev, target) <= q <= max(prev, target)
        assert (q == target) == (k >= ticks)
        prev = q


def test_emulator_goes_home_on_error():
    emu = MaestroEmulator(clock=ManualClock(), home_us={3: 1400}, initial_us={3: 1800, 4: 1700})
    emu.feed(b"\x00")  # a protocol error
    assert emu.targets_us()[3] == 1400 and emu.targets_us()[4] == 1700


# -- the real driver on a pseudo-terminal -----------------------------------------------------

def _pty_threads():
    return [t for t in threading.enumerate() if t.name == "pty-maestro"]


def test_driver_over_pty():
    clock = ManualClock()
    emu = MaestroEmulator(12, clock=clock)
    with PtyMaestroServer(emu) as server:
        assert server.port_path.startswith("/dev/")
        with Maestro(server.port_path, timeout=1.0, n_channels=12) as m:
            m.set_targets_us({c: 1000 + 50 * c for c in range(12)})
            assert [m.get_position_us(c) for c in range(12)] == [1000 + 50 * c
                                                                 for c in range(12)]
            m.set_speed(2, 40)
            m.set_target_us(2, 1500)
            assert m.get_moving_state() is True
            clock.advance(0.5)  # 10 us per 10 ms: 400 us in 0.4 s
            assert m.get_position_us(2) == 1500 and m.get_moving_state() is False
            assert m.get_error_names() == []
            m._write(b"\x05")  # a malformed byte, as a buggy host would send
            assert m.get_error_names() == ["Serial protocol error"]
        assert server.bytes_in > 0 and server.bytes_out > 0
    assert not _pty_threads()
    assert server.error is None


def test_pty_server_shuts_down_cleanly():
    server = PtyMaestroServer(MaestroEmulator(clock=ManualClock())).start()
    fds = [server._master, server._slave, server._wake_r, server._wake_w]
    assert server.running
    server.stop()
    server.stop()  # idempotent
    assert not server.running and not _pty_threads()
    for fd in fds:
        with pytest.raises(OSError):
            os.fstat(fd)


def test_port_gone_over_pty():
    server = PtyMaestroServer(MaestroEmulator(clock=ManualClock())).start()
    m = Maestro(server.port_path, timeout=0.5)
    assert m.get_errors() == 0
    path = server.port_path
    server.stop()  # the Maestro is unplugged
    with pytest.raises(MaestroError, match=path) as info:
        m.get_position(0)
    assert type(info.value) is MaestroError
    with pytest.raises(MaestroError, match=path):
        m.set_target(0, 6000)


class Mute:
    """An emulator that never answers (wrong port / wrong serial mode)."""

    def feed(self, data):
        return b""


def test_timeout_over_pty():
    with PtyMaestroServer(Mute()) as server:
        with Maestro(server.port_path, timeout=0.05) as m:
            with pytest.raises(MaestroTimeout, match="Get Errors"):
                m.get_errors()


def test_pty_server_stops_even_if_the_host_never_reads_replies():
    server = PtyMaestroServer(MaestroEmulator(clock=ManualClock()), poll_s=0.01).start()
    fd = os.open(server.port_path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    sent = 0
    try:
        for _ in range(2000):  # queries whose replies are never read, until the pty is full
            try:
                sent += os.write(fd, b"\x90\x00" * 256)
            except BlockingIOError:
                break
        assert sent > 8192  # the replies alone overflow the pty's buffer
        server.stop()
    finally:
        os.close(fd)
    assert not _pty_threads()


def test_limp_sends_target_zero_on_the_given_channels_only():
    """Set Target 0 stops a channel's pulses (Pololu's Maestro guide, "Set Target"): limp is one
    write, the channels not given keep their targets (the emulator as judge)."""
    emu = MaestroEmulator(12, clock=ManualClock(), initial_us={k: 1500 for k in range(12)})
    port = FakePort()
    m = Maestro(port, n_channels=12)
    m.limp([0, 1, 2, 5])
    assert len(port.writes) == 1 and port.writes[0].startswith(bytes([0x9F, 3, 0, 0, 0]))  # 3 targets from channel 0
    emu.feed(port.writes[0])
    targets = emu.targets_us()
    assert [targets[k] for k in (0, 1, 2, 5)] == [0, 0, 0, 0]
    assert all(targets[k] == 1500 for k in (3, 4, 6, 7, 8, 9, 10, 11))
