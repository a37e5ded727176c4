"""No pulse a PCA9685 emits leaves the model's pulse limits, however its clock is off within
what the driver is told (``clock_tolerance``): every pose the shrunk model allows, sent through
the servo map and the driver, measured at the register emulator's output (its own clock)."""

from __future__ import annotations

import numpy as np
import pytest

import hexopt
from conftest import ROOT
from hexopt.calibration import clock
from hexopt.emulators.i2c_bus import I2cBus
from hexopt.emulators.pca9685_emulator import Pca9685Emulator
from hexopt.servo import ServoMap
from hexopt.servo.pca9685 import Pca9685


@pytest.fixture(scope="module")
def pca():
    return hexopt.load_model(ROOT / "models" / "paper_hexapod_pca9685.toml")


def _poses(model, rng, n=40):
    """Each joint at both ends of its limits (every combination of the two kinds), and random
    poses inside them."""
    lo_k, hi_k = model.limits_array("knee")
    lo_h, hi_h = model.limits_array("hip")
    out = [(k, h) for k in (lo_k, hi_k) for h in (lo_h, hi_h)]
    out += [(rng.uniform(lo_k, hi_k), rng.uniform(lo_h, hi_h)) for _ in range(n)]
    return out


def _emitted_within_limits(drawn, limited, driver, emu, poses):
    servo_map = ServoMap(limited)
    worst = 0.0
    for knees, hips in poses:
        driver.set_targets(servo_map.targets(knees, hips))
        for cal in drawn.servos:
            us = emu.pulse_us(cal.channel)
            assert cal.min_us <= us <= cal.max_us, (cal.name, us)
            worst = max(worst, us - cal.max_us, cal.min_us - us)
    return worst


@pytest.mark.parametrize("error", [-0.05, -0.02, 0.0, 0.031, 0.05])
def test_an_uncalibrated_board_never_emits_outside_the_limits(pca, error):
    """The driver as opened for an uncalibrated model (the nominal clock, ±5 %) on a board
    whose clock is ``error`` off; at ±5 % the extreme commands come within a count of the
    limits."""
    emu = Pca9685Emulator(0x40, oscillator_error=error)
    driver = Pca9685(I2cBus(emu), [0x40], bus_id=1, sleep=lambda s: None, **clock.driver_clock(pca))
    limited, cut = clock.clock_limited(pca, driver.clock_tolerance, driver.oscillator_hz)
    assert cut  # the knees' extension is among them
    worst = _emitted_within_limits(pca, limited, driver, emu, _poses(limited, np.random.default_rng(1)))
    if abs(error) == 0.05:
        assert worst > -driver.count_us[0] * 1.06


def test_without_the_shrink_a_slow_board_emits_past_the_limits(pca):
    """The same commands inside the model's own limits, 5 % slow: beyond them (what the
    shrink prevents)."""
    emu = Pca9685Emulator(0x40, oscillator_error=-0.05)
    driver = Pca9685(I2cBus(emu), [0x40], bus_id=1, sleep=lambda s: None)
    with pytest.raises(AssertionError):
        _emitted_within_limits(pca, pca, driver, emu, _poses(pca, np.random.default_rng(1), 0))


@pytest.mark.parametrize("true_error", [0.031, 0.049, 0.067])
def test_a_calibrated_board_stays_inside_within_three_sigma(pca, true_error):
    """Calibrated at +4.9 % ± 0.6 %: run at its clock, the limits shrunk by 3σ only, a board
    really 4.9 ± 1.8 % fast stays inside, and full extension stays commandable."""
    from types import SimpleNamespace

    cal = SimpleNamespace(clock_factor=(1.049,), clock_factor_sigma=(0.006,))  # what driver_clock reads
    kw = clock.driver_clock(pca, cal)
    emu = Pca9685Emulator(0x40, oscillator_error=true_error)
    driver = Pca9685(I2cBus(emu), [0x40], bus_id=1, sleep=lambda s: None, **kw)
    limited, _ = clock.clock_limited(pca, driver.clock_tolerance, driver.oscillator_hz)
    assert all(limited.knee_limits(n)[0] == pca.knee_limits(n)[0] for n in pca.leg_names)
    _emitted_within_limits(pca, limited, driver, emu, _poses(limited, np.random.default_rng(2)))
