"""The build families (hexopt.sim.as_built.FAMILIES): the validation family's per-build figures
stay inside their bounds, the standard figures of a build seed are the same in both families,
and the standard family draws none of them."""

from __future__ import annotations

import numpy as np
import pytest

from hexopt.robot.model import load_model
from hexopt.sim.as_built import (AS_BUILT, REFERENCE_TEMPERATURE_C, VALIDATION, draw, family_of,
                                 family_spec)

MODELS = ["models/paper_hexapod.toml", "models/freenove_big_hexapod.toml"]


@pytest.fixture(scope="module", params=MODELS, ids=["rod-linkage", "serial"])
def model(request):
    return load_model(request.param)


@pytest.mark.parametrize("seed", [0, 7, 31])
def test_validation_figures_stay_inside_their_bounds(model, seed):
    robot = draw(model, seed, VALIDATION)
    band = robot.servo_deadband_us
    assert band.shape == (len(model.servos),)
    assert np.all(band >= VALIDATION.deadband_us - 3.0) and np.all(band <= VALIDATION.deadband_us + 3.0)
    assert np.ptp(band) > 1.0  # each servo its own
    assert np.all(np.abs(robot.accel_tempco2) <= 0.01e-3 * 9.80665)
    if model.leg_kind == "rod-linkage-2dof":
        mismatch = np.array([link.FD - link.EG for link in robot.linkages])
        assert np.all(np.abs(mismatch) <= 1.5e-3) and np.max(np.abs(mismatch)) > 0.2e-3


@pytest.mark.parametrize("seed", [0, 5])
def test_a_build_seed_is_the_same_robot_in_both_families_but_for_the_validation_figures(model, seed):
    std, val = draw(model, seed), draw(model, seed, VALIDATION)
    for name in ("servo_offset", "servo_gain", "accel_offset", "accel_scale", "hip_positions"):
        np.testing.assert_array_equal(getattr(std, name), getattr(val, name))
    assert [link.EG for link in std.linkages] == [link.EG for link in val.linkages] \
        if model.leg_kind == "rod-linkage-2dof" else True
    assert len(std.servo_deadband_us) == 0 and not np.any(std.accel_tempco2)
    assert all(std.deadband_us(k) == std.spec.deadband_us for k in range(len(model.servos)))
    if model.leg_kind == "rod-linkage-2dof":
        assert all(link.FD == link.EG for link in std.linkages)


def test_the_quadratic_drift_adds_to_the_linear_one(model):
    val = draw(model, 3, VALIDATION)
    lin = lambda t: val.accel_offset + val.accel_tempco * (t - REFERENCE_TEMPERATURE_C)  # noqa: E731
    for t in (15.0, 25.0, 33.0):
        np.testing.assert_allclose(val.accel_offset_at(t) - lin(t),
                                   val.accel_tempco2 * (t - REFERENCE_TEMPERATURE_C) ** 2, atol=1e-15)


def test_family_names_round_trip_and_an_unknown_name_is_refused(model):
    assert draw(model, 2).family == "standard" and draw(model, 2, VALIDATION).family == "validation"
    assert family_spec("validation") is VALIDATION and family_of(AS_BUILT) == "standard"
    with pytest.raises(ValueError, match="unknown build family 'bogus'"):
        family_spec("bogus")
