"""MPU-6050 register driver over I²C (smbus2-shaped bus injected).

Frames: every vector this module returns is in the IMU's own axes (the X/Y/Z printed on the
chip). Turning them into the robot body frame is the job of the mounting rotation
``R_body_imu`` (see :mod:`hexopt.imu.attitude`); this driver never flips a sign.

Stale data is never returned: the driver enables the Data Ready interrupt (INT_ENABLE
DATA_RDY_EN; INT_PIN_CFG INT_RD_CLEAR = 0, so only reading INT_STATUS clears it) and reads a
sample only after INT_STATUS shows DATA_RDY; no DATA_RDY for :data:`STALE_PERIODS` sample
periods, or :data:`REPEAT_LIMIT` bursts in a row bit-identical to the previous sample (a
working MPU-6050 always shows noise, so that happens only when the data registers did not
update), raises :class:`ImuError` "IMU data not updating"; a single repeated burst is skipped.
"""

from __future__ import annotations

import errno as errno_mod
import struct
import time
from dataclasses import dataclass

import numpy as np

from hexopt.imu import registers as reg
from hexopt.imu.errors import ImuError

#: Sample periods without DATA_RDY before the data counts as not updating (5 = 50 ms at
#: 100 Hz). The chip writes a sample every period; the host's own pauses never reach this
#: because :meth:`MPU6050.read_samples` reads once per period.
STALE_PERIODS = 5
#: INT_STATUS polls per sample period while waiting for DATA_RDY.
POLLS_PER_PERIOD = 4
#: Bursts in a row bit-identical (all six motion axes) to the last sample returned that make
#: the data "not updating"; such bursts are skipped, never returned. One repeat is a chance of
#: ~2e-11 per sample at the default ranges and DLPF (datasheet noise: ~54 LSB rms on the
#: accelerometer, ~5 LSB on the gyro), but up to ~5e-6 at ±16 g, ±2000 °/s and the 5 Hz DLPF
#: (under 1 LSB of gyro noise); three in a row stay below ~1e-16 in every configuration.
REPEAT_LIMIT = 3
#: The six motion words (ax, ay, az, gx, gy, gz) of the burst, by index; the temperature word
#: (index 3) changes slowly and may repeat on a working chip.
_MOTION_WORDS = (0, 1, 2, 4, 5, 6)


@dataclass(frozen=True, eq=False)
class ImuSample:
    """One burst-read sample: all six axes and the temperature come from the same instant.

    Attributes
    ----------
    accel : numpy.ndarray, shape (3,)
        Specific force, IMU frame, m/s². At rest it points *up* with magnitude ≈ 9.81.
    gyro : numpy.ndarray, shape (3,)
        Angular rate, IMU frame, rad/s (bias not removed).
    temp_c : float
        Die temperature, °C.
    accel_saturated, gyro_saturated : tuple of bool
        Per axis: the raw value sat at the int16 rail (−32768 or +32767), so the true value may
        be larger than what was reported.
    raw : tuple of int
        The seven raw int16 words: ax, ay, az, temperature, gx, gy, gz.
    t_s : float
        Time at which the burst read was issued, s, from the driver's ``time_source``.
    """

    accel: np.ndarray
    gyro: np.ndarray
    temp_c: float
    accel_saturated: tuple
    gyro_saturated: tuple
    raw: tuple
    t_s: float

    @property
    def saturated(self):
        """True if any accelerometer or gyroscope axis sat at an int16 rail."""
        return any(self.accel_saturated) or any(self.gyro_saturated)


def _rail(value):
    return value <= reg.INT16_MIN or value >= reg.INT16_MAX


def decode_burst(data, *, accel_range_g, gyro_range_dps, t_s=0.0):
    """Decode the 14 bytes ACCEL_XOUT_H … GYRO_ZOUT_L into an :class:`ImuSample`.

    Parameters
    ----------
    data : sequence of int
        14 bytes, big-endian int16 words in register order.
    accel_range_g : int
        Accelerometer full-scale range in force when the sample was taken, g (2, 4, 8, 16).
    gyro_range_dps : int
        Gyroscope full-scale range, °/s (250, 500, 1000, 2000).
    t_s : float, optional
        Timestamp to store in the sample, s.

    Returns
    -------
    ImuSample
    """
    words = struct.unpack(">7h", bytes(data))
    a_lsb = reg.ACCEL_LSB_PER_G[accel_range_g]
    g_lsb = reg.GYRO_LSB_PER_DPS[gyro_range_dps]
    accel = np.array(words[0:3], dtype=float) * (reg.STANDARD_GRAVITY / a_lsb)
    gyro = np.array(words[4:7], dtype=float) * (reg.DEG / g_lsb)
    temp_c = words[3] / reg.TEMP_LSB_PER_C + reg.TEMP_OFFSET_C
    return ImuSample(
        accel=accel,
        gyro=gyro,
        temp_c=temp_c,
        accel_saturated=tuple(_rail(w) for w in words[0:3]),
        gyro_saturated=tuple(_rail(w) for w in words[4:7]),
        raw=words,
        t_s=t_s,
    )


class MPU6050:
    """Driver for an InvenSense MPU-6050 on an smbus2-shaped I²C bus.

    The constructor checks ``WHO_AM_I``, wakes the device (``PWR_MGMT_1`` resets to 0x40 =
    asleep), writes the sample-rate divider, DLPF and both full-scale ranges, and reads them
    back.

    Parameters
    ----------
    bus : smbus2.SMBus or compatible
        Anything with ``read_byte_data(addr, reg)``, ``write_byte_data(addr, reg, value)`` and
        ``read_i2c_block_data(addr, reg, length)``. The caller owns it (this class does not
        close it unless :meth:`close` is called).
    address : int, optional
        7-bit address: 0x68 with AD0 low (default), 0x69 with AD0 high.
    bus_id : int or str, optional
        Bus number for error messages (``2`` for ``/dev/i2c-2``).
    retries : int, optional
        Extra attempts after a failed I²C transfer (``OSError``); ``retries=3`` means at most
        four attempts per transfer, then :class:`ImuError`.
    sample_rate_div : int, optional
        SMPLRT_DIV (0…255). Sample rate = gyro output rate / (1 + div); the gyro output rate is
        1 kHz with the DLPF on. Default 9 → 100 Hz.
    dlpf : int, optional
        DLPF_CFG (0…6). Default 3: accel 44 Hz / gyro 42 Hz bandwidth, ≈5 ms delay.
    accel_range_g : {2, 4, 8, 16}, optional
        Accelerometer full-scale range, g.
    gyro_range_dps : {250, 500, 1000, 2000}, optional
        Gyroscope full-scale range, °/s.
    retry_delay_s : float, optional
        Pause between attempts, s.
    startup_s : float, optional
        Wait after configuring, s, before the first sample is trusted (gyro start-up, 30 ms
        typical); at least one sample period is always waited.
    time_source : callable, optional
        Returns the current time in s; stamps samples. Pass ``clock.now`` of an emulator
        clock to run in lock-step with a simulator.
    sleep : callable, optional
        ``sleep(seconds)`` used between retries, after start-up and by :meth:`read_samples`.
        With an emulator pass ``clock.now`` and ``clock.sleep`` of the same clock.

    Raises
    ------
    ImuError
        No answer on the bus after the retries, wrong ``WHO_AM_I``, or a configuration that does
        not read back (e.g. the device stays asleep).
    ValueError
        An argument is out of range.
    """

    def __init__(self, bus, address=0x68, *, bus_id=None, retries=3, sample_rate_div=9,
                 dlpf=3, accel_range_g=2, gyro_range_dps=250, retry_delay_s=0.002,
                 startup_s=0.035, time_source=time.monotonic, sleep=time.sleep):
        if not 0 <= int(sample_rate_div) <= 255:
            raise ValueError(f"sample_rate_div must be 0..255, got {sample_rate_div!r}")
        if not 0 <= int(dlpf) <= 6:
            raise ValueError(f"dlpf must be 0..6, got {dlpf!r}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries!r}")
        self._accel_code = reg.fs_sel(accel_range_g, reg.ACCEL_LSB_PER_G)
        self._gyro_code = reg.fs_sel(gyro_range_dps, reg.GYRO_LSB_PER_DPS)
        self.bus = bus
        self.address = int(address)
        self.bus_id = bus_id
        self.retries = int(retries)
        self.retry_delay_s = float(retry_delay_s)
        #: Extra attempts made so far (a transfer that failed once, then went through: 1).
        self.retries_used = 0
        self.sample_rate_div = int(sample_rate_div)
        self.dlpf = int(dlpf)
        self.accel_range_g = accel_range_g
        self.gyro_range_dps = gyro_range_dps
        self._time = time_source
        self._sleep = sleep
        self._init_device()
        self._sleep(max(float(startup_s), 1.0 / self.sample_rate_hz))

    # -- low level -------------------------------------------------------------------------

    def _where(self):
        bus = "?" if self.bus_id is None else self.bus_id
        return f"MPU-6050 on I2C bus {bus} address 0x{self.address:02X}"

    def describe(self) -> str:
        """The chip, its bus and address, for messages (``MPU-6050 on I2C bus 1 address 0x68``)."""
        return self._where()

    def _transfer(self, what, fn, *args):
        last = None
        for attempt in range(self.retries + 1):
            try:
                return fn(self.address, *args)
            except OSError as exc:
                last = exc
                if attempt < self.retries:
                    self.retries_used += 1
                    if self.retry_delay_s > 0:
                        self._sleep(self.retry_delay_s)
        code = last.errno
        name = errno_mod.errorcode.get(code, "?") if code is not None else "no errno"
        bus = "N" if self.bus_id is None else self.bus_id
        hint = ""
        if code in (errno_mod.EREMOTEIO, errno_mod.ENXIO):  # Linux i2c-dev: the address got no ACK
            hint = (f" (no ACK: no device acknowledges 0x{self.address:02X}: check its 3.3 V supply, SDA/SCL "
                    f"and pull-ups, the AD0 pin (low 0x68, high 0x69) and the bus number; `i2cdetect -y "
                    f"{bus}` lists what answers)")
        elif code == errno_mod.EIO:
            hint = " (the bus failed mid-transfer: check SDA/SCL, the pull-ups and the 3.3 V supply)"
        raise ImuError(
            f"{self._where()}: {what} failed after {self.retries + 1} attempt(s): "
            f"errno {code} ({name}): {last.strerror or last}{hint}",
            bus=self.bus_id, address=self.address, errno=code,
        ) from last

    def read_register(self, register):
        """Read one register, with retries. Returns an int 0…255."""
        return self._transfer(f"read of register 0x{register:02X}",
                              self.bus.read_byte_data, register) & 0xFF

    def write_register(self, register, value):
        """Write one register (0…255), with retries."""
        self._transfer(f"write of 0x{value:02X} to register 0x{register:02X}",
                       self.bus.write_byte_data, register, value & 0xFF)

    def read_self_test(self):
        """The four self-test registers SELF_TEST_X … SELF_TEST_A (0x0D-0x10, RM §4.1), read
        in one block: the chip's factory trim, a fingerprint of this IMU (the calibration file's
        ``[identity] imu_self_test``). Returns a tuple of 4 ints 0…255.

        Raises
        ------
        ImuError
            The transfer failed after the retries, or returned the wrong number of bytes.
        """
        n = reg.SELF_TEST_LENGTH
        data = self._transfer(f"read of {n} bytes at 0x{reg.SELF_TEST_X:02X}",
                              self.bus.read_i2c_block_data, reg.SELF_TEST_X, n)
        if len(data) != n:
            raise ImuError(f"{self._where()}: self-test read returned {len(data)} bytes, expected {n}",
                           bus=self.bus_id, address=self.address)
        return tuple(int(b) & 0xFF for b in data)

    def _init_device(self):
        who = self.read_register(reg.WHO_AM_I)
        if who != reg.WHO_AM_I_VALUE:
            raise ImuError(
                f"{self._where()}: WHO_AM_I (0x{reg.WHO_AM_I:02X}) read 0x{who:02X}, expected "
                f"0x{reg.WHO_AM_I_VALUE:02X}: not an MPU-6050 (0x70 = MPU-6500, 0x71 = MPU-9250) "
                f"or another device at this address",
                bus=self.bus_id, address=self.address)
        wanted = {
            reg.PWR_MGMT_1: reg.PWR_CLKSEL_PLL_XGYRO,
            reg.SMPLRT_DIV: self.sample_rate_div,
            reg.CONFIG: self.dlpf,
            reg.GYRO_CONFIG: self._gyro_code << reg.FS_SHIFT,
            reg.ACCEL_CONFIG: self._accel_code << reg.FS_SHIFT,
            reg.INT_PIN_CFG: 0x00,  # INT_RD_CLEAR = 0: only reading INT_STATUS clears it
            reg.INT_ENABLE: reg.DATA_RDY_EN,  # DATA_RDY tells a new sample
        }
        for register, value in wanted.items():
            self.write_register(register, value)
        for register, value in wanted.items():
            got = self.read_register(register)
            if got != value:
                raise ImuError(
                    f"{self._where()}: register 0x{register:02X} reads back 0x{got:02X} after "
                    f"writing 0x{value:02X}" + (" (device still asleep)" if register ==
                                                reg.PWR_MGMT_1 and got & reg.PWR_SLEEP else ""),
                    bus=self.bus_id, address=self.address)
        self._last_motion = None  # motion words of the last burst returned
        self.read_register(reg.INT_STATUS)  # clear: DATA_RDY from now on means a new sample

    # -- samples ---------------------------------------------------------------------------

    @property
    def sample_rate_hz(self):
        """Rate at which the data registers update, Hz."""
        return reg.sample_rate_hz(self.sample_rate_div, self.dlpf)

    def data_ready(self):
        """Return True if a new sample arrived since INT_STATUS was last read (reading clears)."""
        return bool(self.read_register(reg.INT_STATUS) & reg.INT_DATA_RDY)

    def _not_updating(self, why):
        return ImuError(f"{self._where()}: IMU data not updating: {why}; the sample is not used",
                        bus=self.bus_id, address=self.address)

    def _wait_data_ready(self):
        """Poll INT_STATUS until DATA_RDY (a new sample), at most :data:`STALE_PERIODS` periods.

        Raises
        ------
        ImuError
            No DATA_RDY in time: "IMU data not updating"; if PWR_MGMT_1 then reads its reset
            value, the message says the chip reset itself (asleep, default ranges).
        """
        period = 1.0 / self.sample_rate_hz
        polls = STALE_PERIODS * POLLS_PER_PERIOD
        for _ in range(polls + 1):
            if self.data_ready():
                return
            self._sleep(period / POLLS_PER_PERIOD)
        why = (f"no new sample (INT_STATUS DATA_RDY clear) for {STALE_PERIODS} sample periods "
               f"({1e3 * STALE_PERIODS * period:.0f} ms)")
        pwr = self.read_register(reg.PWR_MGMT_1)
        if pwr & reg.PWR_SLEEP:
            why += (f"; PWR_MGMT_1 reads 0x{pwr:02X} (asleep): the chip reset itself (supply "
                    f"glitch?) and lost its configuration")
        raise self._not_updating(why)

    def read_sample(self):
        """Read one sample: a single 14-byte burst from ACCEL_XOUT_H (0x3B).

        Waits for INT_STATUS DATA_RDY first, so the sample is one the host has not read yet.

        Returns
        -------
        ImuSample
            Accelerometer (m/s²) and gyroscope (rad/s) in the IMU frame, temperature (°C),
            saturation flags. Saturated samples are returned (flagged), not rejected: the
            still-robot measurements reject them.

        Raises
        ------
        ImuError
            The transfer failed after the retries, or returned the wrong number of bytes; or
            the data is not updating: no DATA_RDY within :data:`STALE_PERIODS` periods, or
            :data:`REPEAT_LIMIT` bursts in a row bit-identical to the last sample returned on
            all six motion axes (each such burst is skipped, never returned).
        """
        for _ in range(REPEAT_LIMIT):
            self._wait_data_ready()
            t = self._time()
            data = self._transfer(f"burst read of {reg.BURST_LENGTH} bytes at "
                                  f"0x{reg.ACCEL_XOUT_H:02X}", self.bus.read_i2c_block_data,
                                  reg.ACCEL_XOUT_H, reg.BURST_LENGTH)
            if len(data) != reg.BURST_LENGTH:
                raise ImuError(f"{self._where()}: burst read returned {len(data)} bytes, expected "
                               f"{reg.BURST_LENGTH}", bus=self.bus_id, address=self.address)
            sample = decode_burst(data, accel_range_g=self.accel_range_g,
                                  gyro_range_dps=self.gyro_range_dps, t_s=t)
            motion = tuple(sample.raw[i] for i in _MOTION_WORDS)
            if motion != self._last_motion:
                self._last_motion = motion
                return sample
            # bit-identical to the sample returned last: not a new one; skip it
        raise self._not_updating(f"{REPEAT_LIMIT} bursts in a row repeat the previous sample bit "
                                 f"for bit (raw {sample.raw}), which a working MPU-6050's noise "
                                 f"never does")

    def read_samples(self, n, period_s=None):
        """Read ``n`` samples, sleeping ``period_s`` between reads.

        Parameters
        ----------
        n : int
            Number of samples.
        period_s : float, optional
            Pause between reads, s; default one sample period (1 / :attr:`sample_rate_hz`), so
            consecutive reads do not return the same held sample. The pause goes through the
            ``sleep`` given to the constructor, so with an emulator's ``ManualClock.sleep`` it
            advances emulated time instead of waiting.

        Returns
        -------
        list of ImuSample

        Raises
        ------
        ImuError
            As :meth:`read_sample`; its ``samples`` holds the samples this call read before.
        """
        if period_s is None:
            period_s = 1.0 / self.sample_rate_hz
        out = []
        try:
            for _ in range(int(n)):
                # Wait out the rest of the period since the last read (of this call or the one
                # before), so no sample is the held copy of the previous one.
                last = getattr(self, "_last_read_t", None)
                if last is not None:
                    wait = last + period_s - self._time()
                    if wait > 0:
                        self._sleep(wait)
                sample = self.read_sample()
                self._last_read_t = sample.t_s
                out.append(sample)
        except ImuError as exc:
            exc.samples = tuple(out)
            raise
        return out

    def close(self):
        """Put the device to sleep (best effort) and close the bus if it has ``close``."""
        try:
            self.write_register(reg.PWR_MGMT_1, reg.PWR_SLEEP | reg.PWR_CLKSEL_PLL_XGYRO)
        except ImuError:
            pass
        close = getattr(self.bus, "close", None)
        if close is not None:
            close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
