"""The twin's servo model on its own (no MuJoCo needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexopt.sim.servo_model import S3111, ServoBank, ServoParams

DT = 0.001


def _bank(model, params=S3111, angles=None):
    cals = model.servos
    if angles is None:
        knees, hips = model.stance()
        angles = np.ravel(np.column_stack([hips, knees]))
    return ServoBank(cals, params, angles)


def _pulses(model, bank, angles):
    """Maestro pulse array (by channel) for shaft angles in bank order."""
    out = np.zeros(24)
    for cal, a in zip(bank.calibrations, angles):
        out[cal.channel] = cal.pulse_us(a)
    return out


def test_parameters():
    assert S3111.max_speed_rad_s == pytest.approx(math.radians(60) / 0.19)
    # 5 us dead band width at ~10 us/deg: half of it is 0.25 deg
    assert math.degrees(S3111.deadband_half_rad(572.958)) == pytest.approx(0.25, rel=1e-4)
    with pytest.raises(ValueError):
        ServoParams(speed_s_per_60deg=0.0)
    with pytest.raises(ValueError):
        ServoParams(deadband_us=-1.0)


def test_calibration_round_trip_both_directions(model):
    """Pulses from the model's calibrations (direction +1 and -1) map back to the angles."""
    bank = _bank(model)
    want = bank.angle + np.radians(np.linspace(-10, 10, 12))
    bank.set_pulses(_pulses(model, bank, want))
    np.testing.assert_allclose(bank.command, want, atol=1e-12)
    assert {c.direction for c in bank.calibrations} == {1, -1}


def test_moves_at_finite_speed_and_stops_in_the_dead_band(model):
    bank = _bank(model)
    start = bank.angle.copy()
    target = start.copy()
    target[1] += math.radians(30)  # LF knee
    target[6] -= math.radians(20)  # RF hip, a direction -1 servo
    bank.set_pulses(_pulses(model, bank, target))
    prev = bank.angle.copy()
    t = 0.0
    while bank.step(DT).any():
        speed = np.abs(bank.angle - prev) / DT
        assert speed.max() <= S3111.max_speed_rad_s * (1 + 1e-12)
        prev = bank.angle.copy()
        t += DT
        assert t < 1.0
    half = bank.deadband_half
    err = target - bank.angle
    assert np.all(np.abs(err) <= half + 1e-15)
    # stopped short, on the side it came from
    assert 0 < err[1] <= half[1] and -half[6] <= err[6] < 0
    # the untouched servos never moved
    others = [i for i in range(12) if i not in (1, 6)]
    np.testing.assert_array_equal(bank.angle[others], start[others])
    # 30 deg at full speed is 95 ms; the proportional zone (tau 20 ms) adds a tail
    assert 0.095 < t < 0.2


def test_ignores_changes_inside_the_dead_band(model):
    bank = _bank(model)
    start = bank.angle.copy()
    target = start + 0.9 * bank.deadband_half
    bank.set_pulses(_pulses(model, bank, target))
    for _ in range(100):
        assert not bank.step(DT).any()
    np.testing.assert_array_equal(bank.angle, start)


def test_output_off_holds_position(model):
    bank = _bank(model)
    start = bank.angle.copy()
    bank.set_pulses(np.zeros(24))
    for _ in range(100):
        bank.step(DT)
    np.testing.assert_array_equal(bank.angle, start)


def test_bang_bang_without_time_constant(model):
    params = ServoParams(time_constant_s=0.0)
    bank = _bank(model, params)
    target = bank.angle + math.radians(6)
    bank.set_pulses(_pulses(model, bank, target))
    n = 0
    while bank.step(DT).any():
        n += 1
    # 6 deg minus half the dead band at 5.51 rad/s: ~18 ms
    expected = (math.radians(6) - bank.deadband_half[0]) / params.max_speed_rad_s
    assert n == pytest.approx(expected / DT, abs=1.5)


def test_each_servo_stops_at_the_edge_of_its_own_dead_band(model):
    """Per-servo dead bands (the validation family): a band-edge stop leaves each servo its
    own half band short of the command, in µs of its own calibration."""
    knees, hips = model.stance()
    angles = np.ravel(np.column_stack([hips, knees]))
    bands = np.linspace(2.0, 8.0, len(model.servos))
    bank = ServoBank(model.servos, S3111, angles, deadband_us=bands)
    target = angles + math.radians(5.0)
    bank.set_pulses(_pulses(model, bank, target))
    while bank.step(DT).any():
        pass
    short_us = np.abs(target - bank.angle) * np.array([c.us_per_rad for c in model.servos])
    # it stops on the first step inside its band; near the end a step is dt/tau of the error
    ratio = short_us / (bands / 2)
    assert np.all(ratio <= 1.0) and np.all(ratio >= 1.0 - DT / S3111.time_constant_s), ratio
    with pytest.raises(ValueError, match="deadband_us must be 12 values"):
        ServoBank(model.servos, S3111, angles, deadband_us=bands[:3])
