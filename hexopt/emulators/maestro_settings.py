"""The settings a Maestro keeps in its flash, as the emulated Maestro needs them.

Pololu Maestro Servo Controller User's Guide (the PDF edition; section numbers differ in the
web edition, so each citation also gives the title):

- §3 "Getting Started", "Default Settings": the factory values below (device number 12, Mini
  SSC offset 0, serial timeout and CRC disabled, every channel a servo with Min 992 µs and
  Max 2000 µs, 8-bit neutral 1500 µs and 8-bit range 476.25 µs, "On startup or error" Off, no
  speed or acceleration limit, servo period 20 ms).
- §4.b "Channel Settings": Min/Max, "On startup or error" (Off: pulses stop; Ignore: the
  servo is initially off and its value does not change on error; Go to: the target is set to
  the home position on start-up and on an error), Speed, Acceleration, 8-bit neutral and
  8-bit range (127 ↦ neutral, 0 ↦ neutral − range, 254 ↦ neutral + range).
- §5.a "Serial Settings": device number (Pololu protocol), Mini SSC offset, timeout (0.01 s
  resolution, 0 = off), Enable CRC.

Granularity, as the Maestro stores the values (Pololu's USB SDK writes Min and Max divided by
64 and the 8-bit range divided by 127, in quarter-µs): Min and Max are multiples of 16 µs,
the range a multiple of 31.75 µs. That is why the factory Min is 992 µs (62 × 16) rather than
1000 µs, and why a builder cannot set Min/Max to an arbitrary calibrated limit:
:func:`channel_limits_covering` rounds outward, as the Control Center forces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hexopt.robot.leg_kinds import ROD_LINKAGE_2DOF


#: "On startup or error" modes (§4.b); a float home (µs) is "Go to".
HOME_OFF = "off"
HOME_IGNORE = "ignore"

#: Min/Max step of the Maestro's flash, µs (64 quarter-µs).
MIN_MAX_STEP_US = 16.0
#: 8-bit range step, µs (127 quarter-µs).
RANGE_STEP_US = 127 / 4
#: Widest Min/Max the settings allow, µs.
SETTINGS_MIN_US = 64.0
SETTINGS_MAX_US = 4080.0

#: Factory values (§3 "Default Settings").
FACTORY_DEVICE_NUMBER = 12
FACTORY_MIN_US = 992.0
FACTORY_MAX_US = 2000.0
FACTORY_NEUTRAL_US = 1500.0
FACTORY_RANGE_US = 476.25


def _multiple(value, step):
    return math.isclose(value / step, round(value / step), abs_tol=1e-9)


@dataclass(frozen=True)
class ChannelSettings:
    """One servo channel's Channel Settings (§4.b).

    Attributes
    ----------
    min_us, max_us : float or None
        Targets are clamped to ``[min_us, max_us]``; multiples of 16 µs in 64…4080 µs. Both
        None: no clamp at all (a test idealisation no real Maestro has; only the bare
        ``MaestroEmulator()`` constructor uses it).
    home : {"off", "ignore"} or float
        "On startup or error": ``"off"``, ``"ignore"`` or a "Go to" position in µs (inside
        Min/Max).
    neutral_us, range_us : float
        8-bit neutral and range (Mini SSC mapping); range a multiple of 31.75 µs.
    speed, acceleration : int
        Start-up speed ((0.25 µs)/(10 ms), 0 = none) and acceleration
        ((0.25 µs)/(10 ms)/(80 ms), 0…255, 0 = none) at the default 20 ms servo period.
    """

    min_us: float | None = FACTORY_MIN_US
    max_us: float | None = FACTORY_MAX_US
    home: str | float = HOME_OFF
    neutral_us: float = FACTORY_NEUTRAL_US
    range_us: float = FACTORY_RANGE_US
    speed: int = 0
    acceleration: int = 0

    def __post_init__(self):
        if (self.min_us is None) != (self.max_us is None):
            raise ValueError("min_us and max_us: both None (no clamp) or both set")
        if self.min_us is not None:
            for name in ("min_us", "max_us"):
                v = getattr(self, name)
                if not (SETTINGS_MIN_US <= v <= SETTINGS_MAX_US and _multiple(v, MIN_MAX_STEP_US)):
                    raise ValueError(f"{name} {v!r}: a Maestro stores a multiple of 16 us in "
                                     f"{SETTINGS_MIN_US:g}..{SETTINGS_MAX_US:g} us")
            if not self.min_us < self.max_us:
                raise ValueError(f"min_us {self.min_us} must be below max_us {self.max_us}")
        if self.home not in (HOME_OFF, HOME_IGNORE):
            h = float(self.home)
            if not math.isfinite(h) or (self.min_us is not None
                                        and not self.min_us <= h <= self.max_us):
                raise ValueError(f"home {self.home!r} us outside Min/Max "
                                 f"[{self.min_us}, {self.max_us}] us")
        if not (self.range_us > 0 and _multiple(self.range_us, RANGE_STEP_US)):
            raise ValueError(f"range_us {self.range_us!r}: a multiple of 31.75 us")
        if not 0 <= int(self.speed) <= 0x3FFF or not 0 <= int(self.acceleration) <= 255:
            raise ValueError("speed 0..16383, acceleration 0..255")

    @property
    def goes_to(self):
        """True for "Go to" (a home position)."""
        return self.home not in (HOME_OFF, HOME_IGNORE)


#: The bare constructor's channel: no clamp, "Ignore" (how the emulator behaved before it
#: had settings; tests that check framing rather than clamping use it).
UNCONFIGURED = ChannelSettings(min_us=None, max_us=None, home=HOME_IGNORE)


@dataclass(frozen=True)
class MaestroSettings:
    """A Maestro's serial settings (§5.a) and channel settings (§4.b).

    Attributes
    ----------
    channels : tuple of ChannelSettings
        One per channel (6, 12, 18 or 24).
    device_number : int
        Pololu protocol device number, 0…127.
    mini_ssc_offset : int
        Mini SSC servo number of channel 0, 0…254.
    crc : bool
        "Enable CRC": every packet except Mini SSC ends with a CRC-7 byte (§5.d).
    serial_timeout_s : float
        0 = off; else a Serial timeout error after that long without a valid command.
    """

    channels: tuple = field(default_factory=lambda: (ChannelSettings(),) * 12)
    device_number: int = FACTORY_DEVICE_NUMBER
    mini_ssc_offset: int = 0
    crc: bool = False
    serial_timeout_s: float = 0.0

    def __post_init__(self):
        if len(self.channels) not in (6, 12, 18, 24):
            raise ValueError(f"{len(self.channels)} channels: a Maestro has 6, 12, 18 or 24")
        if not 0 <= self.device_number <= 127:
            raise ValueError(f"device number {self.device_number} out of 0..127")
        if not 0 <= self.mini_ssc_offset <= 254:
            raise ValueError(f"Mini SSC offset {self.mini_ssc_offset} out of 0..254")
        if not (self.serial_timeout_s >= 0 and self.serial_timeout_s <= 655.35):
            raise ValueError("serial timeout 0..655.35 s")

    @classmethod
    def factory(cls, n_channels=12):
        """The settings a new Maestro ships with (§3 "Default Settings")."""
        return cls(channels=(ChannelSettings(),) * n_channels)


def mini_maestro_for(n_needed):
    """Channel count of the smallest Mini Maestro (12, 18, 24) with ``n_needed`` channels."""
    for n in (12, 18, 24):
        if n >= n_needed:
            return n
    raise ValueError(f"{n_needed} channels: no Mini Maestro has that many (24 at most)")


def channel_limits_covering(min_us, max_us):
    """The Maestro Min/Max (µs) a builder sets to cover calibrated limits ``[min_us, max_us]``:
    Min rounded down and Max rounded up to the 16 µs the Maestro stores (README, "Pololu Mini
    Maestro 12 (servos)")."""
    lo = math.floor(min_us / MIN_MAX_STEP_US + 1e-9) * MIN_MAX_STEP_US
    hi = math.ceil(max_us / MIN_MAX_STEP_US - 1e-9) * MIN_MAX_STEP_US
    return max(lo, SETTINGS_MIN_US), min(hi, SETTINGS_MAX_US)


def builder_settings(model, n_channels=None, *, on_error="go to", home_angles=None):
    """The Channel Settings the README ("Pololu Mini Maestro 12 (servos)") tells a builder to
    make for ``model``, of either leg kind.

    Every servo channel: Min/Max covering the servo's calibrated pulse limits (rounded outward
    to 16 µs), "On startup or error" = Go to the pulse of ``home_angles`` (default the model's
    stance) by the servo's calibration, or Ignore; start-up speed and acceleration 0, the
    factory's (the runner sets its speed limit over serial). Channels without a servo keep the
    factory settings (Off).

    Parameters
    ----------
    model : hexopt.Model
    n_channels : int, optional
        Default: the smallest Mini Maestro with every servo's channel.
    on_error : {"go to", "ignore"}
        The servo channels' "On startup or error".
    home_angles : optional
        The joint angles to home to, rad: ``(knees, hips)``, each (6,), for rod-linkage legs;
        (6, 3) rows the legs, columns (coxa, femur, tibia), for serial legs (the twin's
        layout). Default the model's stance. None entries are not allowed.

    Returns
    -------
    MaestroSettings
    """
    needed = 1 + max(cal.channel for cal in model.servos)
    n = mini_maestro_for(needed) if n_channels is None else int(n_channels)
    if n < needed:
        raise ValueError(f"model {model.name} uses channel {needed - 1}: a {n}-channel Maestro "
                         f"has none (use {mini_maestro_for(needed)} channels)")
    if on_error not in ("go to", "ignore"):
        raise ValueError(f"on_error {on_error!r}: 'go to' or 'ignore'")
    chans = [ChannelSettings() for _ in range(n)]
    for leg, angles in zip(model.legs, _home_angles(model, home_angles)):
        for joint, angle in zip(leg.joint_names, angles):
            cal = leg.servo(joint)
            lo, hi = channel_limits_covering(cal.min_us, cal.max_us)
            home = min(max(round(float(cal.pulse_us(angle)) * 4) / 4, cal.min_us), cal.max_us)
            chans[cal.channel] = ChannelSettings(
                min_us=lo, max_us=hi, home=home if on_error == "go to" else HOME_IGNORE)
    return MaestroSettings(channels=tuple(chans))


def _home_angles(model, home_angles):
    """Each leg's home angles in its ``joint_names`` order, rad (a list per leg)."""
    if home_angles is None:
        return [[leg.stance_angle(j) for j in leg.joint_names] for leg in model.legs]
    if getattr(model, "leg_kind", ROD_LINKAGE_2DOF) == ROD_LINKAGE_2DOF:
        knees, hips = home_angles
        return [[hips[k], knees[k]] for k in range(len(model.legs))]
    rows = [list(map(float, row)) for row in home_angles]
    if len(rows) != len(model.legs) or any(len(r) != len(model.joint_names) for r in rows):
        raise ValueError(f"home_angles: one row of {len(model.joint_names)} angles "
                         f"({', '.join(model.joint_names)}) per leg")
    return rows
