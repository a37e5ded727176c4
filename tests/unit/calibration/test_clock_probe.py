"""A board's frame period from the edges a host timestamps, and its clock factor: synthetic
edges with a known period (interrupt latency, late and lost edges), the factor against the
register emulator's own frame (data sheet §7.3.5: (PRE_SCALE + 1) × 4096 oscillator periods),
and the calibration's factor through a timed clock."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexopt.calibration.clock import fitted_clock
from hexopt.calibration.clock_probe import (HOST_CLOCK_TOLERANCE, ClockMeasurement, ClockProbeError, clock_factor,
                                            fit_frame_period)
from hexopt.emulators.pca9685_emulator import Pca9685Emulator
from hexopt.robot.servo import pca9685_prescale

NOMINAL = 0.02


@pytest.fixture(scope="module")
def freenove_pca9685_model():
    import hexopt
    from conftest import ROOT

    return hexopt.load_model(ROOT / "models" / "freenove_big_hexapod_pca9685.toml")


def _edges(period, n, rng, *, latency=8e-6, late=0.02, lost=0.01, phase=0.0043):
    t = phase + period * np.arange(n) + 2e-6 + rng.exponential(latency, n)
    bad = rng.random(n) < late
    t[bad] += rng.uniform(50e-6, 500e-6, np.count_nonzero(bad))
    return np.sort(t[rng.random(n) >= lost])


@pytest.mark.parametrize("error", [-0.05, -0.013, 0.0, 0.029, 0.05])
def test_the_period_of_jittered_edges_is_found_to_a_few_ppm(error):
    rng = np.random.default_rng(7)
    period = NOMINAL / (1 + error)
    frame = fit_frame_period(_edges(period, 100, rng), NOMINAL, 0.07)
    assert abs(frame.period_s / period - 1) < 1e-5
    assert abs(frame.period_s - period) < 5 * frame.sigma_s
    assert frame.rejected >= 1 and frame.edges + frame.rejected + frame.missed == 100


def test_the_stated_sigma_covers_the_error():
    """Over many draws the period's error is about its stated σ (not ten times it)."""
    rng = np.random.default_rng(11)
    z = []
    for _ in range(200):
        frame = fit_frame_period(_edges(0.0195, 100, rng), NOMINAL, 0.07)
        z.append((frame.period_s - 0.0195) / frame.sigma_s)
    z = np.asarray(z)
    assert 0.6 < np.std(z) < 1.6
    assert np.mean(np.abs(z) < 3) > 0.97


@settings(max_examples=60, deadline=None)
@given(error=st.floats(-0.05, 0.05), phase=st.floats(0, 0.02), lost=st.floats(0, 0.1), seed=st.integers(0, 2**31))
def test_any_clock_phase_and_lost_edges(error, phase, lost, seed):
    period = NOMINAL / (1 + error)
    frame = fit_frame_period(_edges(period, 150, np.random.default_rng(seed), lost=lost, phase=phase),
                             NOMINAL, 0.07)
    assert abs(frame.period_s / period - 1) < 2e-5


@pytest.mark.parametrize("edges, fragment", [
    (np.arange(10) * 0.02, "at least 20 needed"),
    (np.arange(100) * 0.01, "expected a frame of 20.000 ms"),
    (np.arange(100) * 0.0005, "expected a frame"),
])
def test_edges_that_make_no_frame_are_refused(edges, fragment):
    with pytest.raises(ClockProbeError, match=fragment):
        fit_frame_period(edges, NOMINAL, 0.07)


@pytest.mark.parametrize("error", [-0.05, -0.02, 0.0, 0.031, 0.05])
def test_the_factor_is_the_emulated_boards_oscillator(error):
    """The frame the register emulator makes at the prescale the driver writes, timed exactly:
    the factor is the board's clock over the nominal."""
    prescale = pca9685_prescale(25e6, 50.0)
    emu = Pca9685Emulator(0x40, oscillator_error=error)
    emu.regs[0xFE] = prescale
    t = np.arange(100) * emu.frame_us * 1e-6
    k, sk = clock_factor(fit_frame_period(t, NOMINAL, 0.07), prescale, 25e6)
    assert k == pytest.approx(1 + error, rel=1e-9)
    assert sk == pytest.approx(k * HOST_CLOCK_TOLERANCE / math.sqrt(3), rel=1e-3)


def test_the_calibrated_factor_is_the_timed_one_times_the_fit(freenove_pca9685_model):
    from hexopt.calibration.estimate import layout

    model = freenove_pca9685_model
    at = layout(model).CLOCK
    theta, sigma = np.zeros(at + 2), np.zeros(at + 2)
    theta[at:] = 0.001, -0.002
    sigma[at:] = 3e-5, 4e-5
    timed = ClockMeasurement(factors=(1.03, 0.96), sigmas=(3e-5, 3e-5), frames=())
    out = fitted_clock(model, theta, sigma, timed)
    assert out["clock_factor"] == pytest.approx((1.03 * 1.001, 0.96 * 0.998))
    assert out["clock_factor_sigma"] == pytest.approx((1.03 * 3e-5, 0.96 * 4e-5))
    assert fitted_clock(model, theta, sigma)["clock_factor"] == pytest.approx((1.001, 0.998))


def test_the_driver_runs_at_the_timed_clock(freenove_pca9685_model):
    timed = ClockMeasurement(factors=(1.03, 0.96), sigmas=(3e-5, 6e-5), frames=())
    kw = timed.driver_clock(freenove_pca9685_model)
    assert kw["oscillator_hz"] == pytest.approx([25.75e6, 24.0e6])
    assert kw["clock_tolerance"] == pytest.approx([3 * 3e-5 / 1.03, 3 * 6e-5 / 0.96])
    assert timed.relative_sigmas() == pytest.approx((3e-5 / 1.03, 6e-5 / 0.96))
