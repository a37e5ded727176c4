"""What the builder's hands add to the calibration's stated σ (hexopt.calibration.handling):
the spreads against draws of the errors they stand for, the propagation against a closed form
and against fits of data with the errors in them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexopt.calibration import estimate as es
from hexopt.calibration import handling
from hexopt.calibration import observation as ob
from hexopt.calibration import plan as pl

D = math.radians


def _m(heading, on_stand):
    z = np.zeros(6)
    return es.Measurement(z, z, heading, 0.0, 0.0, 1e-4, (not on_stand,) * 6, on_stand=on_stand)


def test_placements_are_the_runs_at_one_heading_on_the_stand_or_the_feet():
    ms = [_m(0.0, True), _m(math.pi, True), _m(0.0, False), _m(0.0, False), _m(math.pi, False),
          _m(math.pi, False), _m(0.0, True), _m(math.pi, True)]
    assert handling.placements(ms) == [(0,), (1,), (2, 3), (4, 5), (6,), (7,)]
    assert handling.placements([]) == []


def test_the_sigmas_are_those_of_the_draws_they_stand_for():
    """Uniform ± tolerance for a turn; an angle uniform in [0, tolerance] about a horizontal
    axis of any direction for a seat (the twin's sim.stand.reseat_tilt draws it so), each axis
    taking half its mean square."""
    rng = np.random.default_rng(1)
    turns = rng.uniform(-1, 1, 200_000) * handling.HAND_TURN_TOLERANCE_RAD
    assert np.std(turns) == pytest.approx(handling.turn_sigma(), rel=0.01)
    axis = rng.uniform(-math.pi, math.pi, 200_000)
    angle = rng.uniform(0.0, handling.PLATE_RESEAT_TOLERANCE_RAD, 200_000)
    for seat in (angle * np.cos(axis), angle * np.sin(axis)):
        assert np.sqrt(np.mean(seat ** 2)) == pytest.approx(handling.reseat_sigma(), rel=0.01)


def _truth():
    th = np.array(ob.nominal_parameters())
    th[ob.SLOPE] = np.radians([0.4, -0.3])
    th[ob.STAND_SLOPE] = np.radians([0.3, 0.4])
    return th


def _readings(model, th, poses, rng=None, noise=D(0.002)):
    """The stand's reversal, then the floor's ``poses`` at both headings, of a robot with
    parameters ``th``; with ``rng`` each placement turned by a uniform ± the hand's tolerance
    and each stand placing's plate seated anew (what the fit does not model)."""
    knees, hips = model.stance()
    out = []
    for where in ("stand", "floor"):
        for h in pl.HEADINGS:
            t = th.copy()
            turn = 0.0 if rng is None else rng.uniform(-1, 1) * handling.HAND_TURN_TOLERANCE_RAD
            if where == "stand":
                if rng is not None:
                    ax, ang = rng.uniform(-math.pi, math.pi), rng.uniform(0, handling.PLATE_RESEAT_TOLERANCE_RAD)
                    t[ob.PLATE] += ang * np.array([math.cos(ax), math.sin(ax)])
                r, q = ob.stand_reading(model, h + turn, list(t))
                out.append(es.Measurement(knees, hips, h, r, q, noise, (False,) * 6, on_stand=True))
                continue
            for p in poses:
                r, q = ob.predicted_reading(model, p.knees, p.hips, h + turn, list(t), p.support)
                out.append(es.Measurement(p.knees, p.hips, h, r, q, noise, p.support))
    return out


def test_a_turn_on_a_sloping_stand_moves_the_level_reference_across_the_slope(model):
    """Closed form: the reversal's mean reads the level reference plus (R(ε₀) − R(π + ε₁) + …)
    of the stand's slope s over two, so a turn error leaves |s| (ε₀ − ε₁) / 2 across s:
    1σ |s| σ_ε / √2 across, nothing along it. The floor's poses see the reference through
    the knees as well; the stand's part dominates with these few."""
    th = _truth()
    ms = _readings(model, th, pl.plan(model)[:1])
    est = es.estimate(model, ms, stop_point_noise=False)
    w, v = np.linalg.eigh(est.handling[ob.LEVEL, ob.LEVEL])
    s = (np.array([ms[0].roll, ms[0].pitch]) - [ms[1].roll, ms[1].pitch]) / 2  # the slope as read
    across = math.hypot(*s) * handling.turn_sigma() / math.sqrt(2.0)
    assert math.sqrt(w[1]) == pytest.approx(across, rel=0.15)
    assert math.sqrt(w[0]) < 0.35 * across  # along the slope: the seat's and the floor's share
    assert abs(float(v[:, 1] @ s)) / math.hypot(*s) < 0.2  # the large one across the slope
    assert np.allclose(est.sigma ** 2, np.diag(est.covariance))  # the stated σ carries it
    line = handling.level_line(est, ob.LEVEL, ob.STAND_SLOPE)
    hands = np.degrees(np.sqrt(np.diag(est.handling)[ob.LEVEL]))
    assert f"{hands[0]:.4f} / {hands[1]:.4f} deg" in line and "the stand's top slopes 0.50 deg" in line


@pytest.mark.slow
def test_the_stated_sigma_covers_turns_and_seats_the_fit_takes_as_exact(model):
    """24 fits of data with the hands' errors drawn in (turns, seats; nothing else but 0.002°
    of noise): the level reference's spread about the truth is the handling covariance's
    (within the sampling error of 24 draws); without them the fit lands on the truth."""
    th = _truth()
    poses = pl.plan(model)[:3]
    ref = es.estimate(model, _readings(model, th, poses), stop_point_noise=False)
    errs = np.array([es.estimate(model, _readings(model, th, poses, np.random.default_rng(s)),
                                 stop_point_noise=False).theta[ob.LEVEL] - th[ob.LEVEL] for s in range(24)])
    spread = math.sqrt(float(np.mean(np.sum(errs ** 2, axis=1))))  # rms of the error's length
    stated = math.sqrt(np.trace(ref.handling[ob.LEVEL, ob.LEVEL]))
    assert 0.75 < spread / stated < 1.3
    assert np.linalg.norm(ref.theta[ob.LEVEL] - th[ob.LEVEL]) < 0.1 * spread  # without the hands' errors
