"""The body-response rules, pure (hexopt.levelling.response): the verdict on a command, and the
evidence of which knee did not move."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hexopt.levelling.response import (CALIBRATED_SERIAL_BOUND, UNCALIBRATED_BOUND, BodyResponseError, Expectation,
                                       judge, missing_turns, response_bound, tilt_vector)
from hexopt.levelling.sag_aim import predicted_up
from hexopt.loop.probe import SUSPECT_RAD, probe_order

DEG = math.pi / 180


def _up(x, y=0.0):
    """Gravity-up tilted by ``x`` rad towards body +x, then ``y`` towards +y."""
    return np.array([math.sin(x) * math.cos(y), math.sin(y), math.cos(x) * math.cos(y)])


def test_tilt_vector_is_the_tilt_towards_up():
    v = tilt_vector(_up(3 * DEG))
    assert v[0] == pytest.approx(3 * DEG, rel=1e-9) and v[1] == pytest.approx(0.0, abs=1e-15)
    assert np.array_equal(tilt_vector([0.0, 0.0, 1.0]), np.zeros(2))


def test_a_command_that_turned_as_predicted_passes_and_one_that_did_not_is_a_fault():
    expect = Expectation(_up(4 * DEG), 0.0, 1e-4)
    assert judge(expect, _up(0.05 * DEG), 1e-4).damping == 1.0
    with pytest.raises(BodyResponseError, match="did not respond as commanded"):
        judge(expect, _up(2.5 * DEG), 1e-4)  # 38 % of a 4 deg turn, 2.5 deg short


@pytest.mark.parametrize("leg_kind, calibrated, bound", [
    ("serial-3dof", True, CALIBRATED_SERIAL_BOUND), ("serial-3dof", False, UNCALIBRATED_BOUND),
    ("rod-linkage-2dof", True, UNCALIBRATED_BOUND), ("rod-linkage-2dof", False, UNCALIBRATED_BOUND)])
def test_only_a_calibrated_3dof_robot_is_judged_by_the_tight_bound(leg_kind, calibrated, bound):
    assert response_bound(leg_kind, calibrated) == bound


@pytest.mark.parametrize("turned, small_fault, tight_fault", [
    (1.00, False, False), (0.965, False, False),  # the calibrated 3-DOF robots' least, healthy
    (0.93, False, True),                          # a femur jammed as built: 92-93 %
    (0.80, True, True)])                          # below both bounds' fractions, 1.5 deg short
def test_the_tight_bound_names_a_shortfall_the_wide_one_lets_pass(turned, small_fault, tight_fault):
    """A 7.6 deg correction that turned ``turned`` of it: a fault under each bound or not."""
    expect = Expectation(_up(7.6 * DEG), 0.0, 1e-4)
    after = _up((1 - turned) * 7.6 * DEG)
    for bound, fault in ((UNCALIBRATED_BOUND, small_fault), (CALIBRATED_SERIAL_BOUND, tight_fault)):
        if fault:
            with pytest.raises(BodyResponseError, match="did not respond as commanded"):
                judge(expect, after, 1e-4, bound=bound)
        else:
            judge(expect, after, 1e-4, bound=bound)


def test_the_tight_bound_never_judges_a_correction_within_its_shortfall():
    """A 0.35 deg correction that did not turn at all is short by less than the tight bound's
    0.4 deg: noise decides such small turns, so it is no fault."""
    expect = Expectation(_up(0.35 * DEG), 0.0, 1e-4)
    judge(expect, _up(0.35 * DEG), 1e-4, bound=CALIBRATED_SERIAL_BOUND)
    with pytest.raises(BodyResponseError):
        judge(Expectation(_up(0.5 * DEG), 0.0, 1e-4), _up(0.5 * DEG), 1e-4, bound=CALIBRATED_SERIAL_BOUND)


@pytest.mark.parametrize("turned_deg, fault", [
    (7.6, False),   # as the loaded model predicted
    (6.0, False),   # 79 % of the loaded prediction, 91 % of the rigid one: knees that sagged less
    (5.3, True),    # 80 % of the rigid legs' turn and 1.3 deg short of it: a knee that did not move
    (2.0, True)])
def test_a_command_aimed_for_the_sag_is_judged_by_the_lesser_of_the_two_predictions(turned_deg, fault):
    """The sag aim commands a 7.6 deg correction the calibrated (loaded) model predicts to level
    the body, which rigid legs predict to turn 6.6 deg (a long thigh's knees: the loaded model
    puts 16 % of the turn in the sag's change). A body whose knees sag less than the model says
    turns between the two; only below the rigid legs' turn is it a fault."""
    expect = Expectation(_up(7.6 * DEG), 0.0, 1e-4, rigid_after=_up(1.0 * DEG))
    after = _up((7.6 - turned_deg) * DEG)
    if fault:
        with pytest.raises(BodyResponseError, match="6.60 deg with rigid legs") as exc:
            judge(expect, after, 1e-4)
        assert exc.value.predicted == pytest.approx(6.6 * DEG, rel=1e-9)
        assert exc.value.fraction == pytest.approx(turned_deg / 6.6, rel=1e-9)
    else:
        judge(expect, after, 1e-4)
    if turned_deg == 6.0:  # without the rigid prediction the same turn is a fault
        with pytest.raises(BodyResponseError):
            judge(dataclasses.replace(expect, rigid_after=None), after, 1e-4)


@pytest.mark.parametrize("rigid_deg", [8.0, 7.6, -0.5])
def test_a_rigid_prediction_of_more_turn_or_none_leaves_the_loaded_one(rigid_deg):
    """Rigid legs predicting the loaded turn or more (``rigid_after`` past level: 8 deg turned),
    or a turn the wrong way, give no lesser bound: the loaded prediction judges."""
    after = _up(1.6 * DEG)  # 6.0 of 7.6 deg: a fault against the loaded prediction
    rigid = _up((7.6 - rigid_deg) * DEG) if rigid_deg != 8.0 else _up(-0.4 * DEG)
    with pytest.raises(BodyResponseError, match=r"7\.60 deg \(from 7\.60 to 0\.00 deg\)"):
        judge(Expectation(_up(7.6 * DEG), 0.0, 1e-4, rigid_after=rigid), after, 1e-4)


@pytest.mark.parametrize("jammed", range(6))
def test_the_knee_that_did_not_move_carries_its_missing_turn(model, jammed):
    """A command moves every knee; the body turns as the model predicts for the move with one
    knee left where it was: that knee's missing turn is its whole part, and the largest (another
    knee's is the same shortfall seen along its own part: at most the cosine between them)."""
    k0, h0 = (np.asarray(v, float) for v in model.stance())
    k1 = k0 + np.array([-6, 4, -3, 5, -4, 3]) * DEG
    up0 = _up(3 * DEG, -2 * DEG)
    moved = k1.copy()
    moved[jammed] = k0[jammed]
    up1 = predicted_up(model, k0, h0, moved, h0, up0, None)
    out = missing_turns(model, k0, h0, k1, h0, up0, up1, None)
    alone = k0.copy()
    alone[jammed] = k1[jammed]
    part = float(np.linalg.norm(tilt_vector(predicted_up(model, k0, h0, alone, h0, up0, None)) - tilt_vector(up0)))
    assert out[jammed] == pytest.approx(part, rel=0.15)
    assert out[jammed] > SUSPECT_RAD
    # the largest, tied only with a knee whose part turns the body the same way (LM and RM here:
    # one measurement cannot tell them apart, and the probes then take both first)
    assert out[jammed] >= out.max() - 1e-6
    # every knee moved: no evidence against any
    up_all = predicted_up(model, k0, h0, k1, h0, up0, None)
    assert np.all(np.abs(missing_turns(model, k0, h0, k1, h0, up0, up_all, None)) < 1e-9)


def test_probe_order_puts_suspects_first_then_the_largest_moves():
    assert probe_order([0.0] * 6, [1, 5, 2, 0, 4, 3]) == [1, 4, 5, 2, 0, 3]
    suspicion = [0.0, 0.0, 2 * SUSPECT_RAD, 0.0, 0.5 * SUSPECT_RAD, 3 * SUSPECT_RAD]
    assert probe_order(suspicion, [1, 5, 2, 0, 4, 3]) == [5, 2, 1, 4, 0, 3]
