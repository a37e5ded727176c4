"""The four-bar D-F-G-E closed as built (|FD| != |EG|): the circle construction against an
independent Newton solve of the loop-closure equations, its link lengths, its branch and
continuity, and the parallelogram's figures bit for bit when |FD| = |EG|."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hexopt.robot import fourbar as fb
from hexopt.robot import linkage as lk


def _rockers(model, n=41):
    lo, hi = model.legs[0].knee_limits
    return [float(lk.arm_angle(model.linkage, k)) for k in np.linspace(lo, hi, n)]


def _loop_by_newton(link, rocker):
    """(β_G, ζ) solving F(β) = E + |EG| u(β_G) + R(ζ) (D - E) by Newton's method from the
    parallelogram (β_G = β, ζ = 0): angles as unknowns, no circle construction."""
    D, E = np.array(link.D), np.array(link.E)
    F = D + link.FD * np.array([math.cos(rocker), math.sin(rocker)])
    r = D - E
    x = np.array([rocker, 0.0])
    for _ in range(50):
        bg, z = x
        R = np.array([[math.cos(z), -math.sin(z)], [math.sin(z), math.cos(z)]])
        res = E + link.EG * np.array([math.cos(bg), math.sin(bg)]) + R @ r - F
        J = np.column_stack([link.EG * np.array([-math.sin(bg), math.cos(bg)]),
                             np.array([[-math.sin(z), -math.cos(z)], [math.cos(z), -math.sin(z)]]) @ r])
        x = x - np.linalg.solve(J, res)
        if np.linalg.norm(res) < 1e-15:
            break
    return x


@pytest.mark.parametrize("mismatch_mm", [1.5, -1.5, 0.4])
def test_the_loop_matches_an_independent_newton_solve(model, mismatch_mm):
    link = replace(model.linkage, FD=model.linkage.EG + mismatch_mm * 1e-3)
    for rocker in _rockers(model):
        p = fb.pose(link, rocker)
        bar, turn = _loop_by_newton(link, rocker)
        assert p.bar == pytest.approx(bar, abs=1e-12)
        assert p.foot_turn == pytest.approx(turn, abs=1e-12)


@pytest.mark.parametrize("mismatch_mm", [1.5, -1.5])
def test_the_loop_keeps_every_link_length(model, mismatch_mm):
    link = replace(model.linkage, FD=model.linkage.EG + mismatch_mm * 1e-3)
    D, E = np.array(link.D), np.array(link.E)
    for rocker in _rockers(model):
        p = fb.pose(link, rocker)
        F, G, H = map(np.array, (p.F, p.G, p.H))
        assert np.linalg.norm(F - D) == pytest.approx(link.FD, abs=1e-14)
        assert np.linalg.norm(G - E) == pytest.approx(link.EG, abs=1e-14)
        assert np.linalg.norm(F - G) == pytest.approx(np.linalg.norm(D - E), abs=1e-14)
        assert np.linalg.norm(H - G) == pytest.approx(link.GH, abs=1e-14)
        # H is fixed in the foot bar: its angle from G->F is the drawing's
        drawn = math.atan2(*(np.array([-math.sin(link.foot_angle), -math.cos(link.foot_angle)]))[::-1]) \
            - math.atan2(*(D - E)[::-1])
        here = math.atan2(*(H - G)[::-1]) - math.atan2(*(F - G)[::-1])
        assert math.remainder(here - drawn, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_the_branch_is_the_parallelograms_and_continuous(model):
    """Near the parallelogram's pose (not the crossed one: G within a few mm of
    F + (E - D)), and no jump between neighbouring knee angles."""
    link = replace(model.linkage, FD=model.linkage.EG + 1.5e-3)
    poses = [fb.pose(link, b) for b in _rockers(model, 201)]
    for p in poses:
        par = np.array(p.F) + np.subtract(link.E, link.D)
        assert np.linalg.norm(np.array(p.G) - par) < 3e-3
        assert abs(p.bar - p.rocker) < math.radians(3.0)
    turns = np.array([p.foot_turn for p in poses])
    tips = np.array([p.H for p in poses])
    assert np.max(np.abs(np.diff(turns))) < math.radians(0.05)
    assert np.max(np.linalg.norm(np.diff(tips, axis=0), axis=1)) < 1e-3


def test_the_foot_bar_turns_as_the_thigh_moves(model):
    """With 1.5 mm the bar leans ~m/|DE| (2.5°) and its lean changes over the knee range
    (the test fails if the loop is built as a parallelogram)."""
    link = replace(model.linkage, FD=model.linkage.EG + 1.5e-3)
    turns = np.degrees([fb.pose(link, b).foot_turn for b in _rockers(model)])
    lean = math.degrees(1.5e-3 / fb.coupler_length(link))
    assert 0.9 * lean < turns.min() < 1.1 * lean
    assert turns.max() - turns.min() > 0.5
    knees = np.linspace(*model.legs[0].knee_limits, 9)
    gap = [np.hypot(*np.subtract(fb.tip(link, k), lk.tip(model.linkage, k))) for k in knees]
    assert min(gap) > 1.5e-3


def test_a_parallelogram_is_the_models_linkage_bit_for_bit(model):
    link = model.linkage
    assert fb.is_parallelogram(link)
    for k in np.linspace(*model.legs[0].knee_limits, 17):
        beta = float(lk.arm_angle(link, k))
        p = fb.pose(link, beta)
        assert p.H == tuple(float(x) for x in lk.tip(link, k))
        assert fb.tip(link, k) == p.H
        pts = lk.points(link, k)
        assert (p.F, p.G, p.bar, p.foot_turn) == (pts["F"], pts["G"], beta, 0.0)
        general = fb.loop(link, beta)
        assert np.allclose(general.H, p.H, rtol=0, atol=1e-12)
        assert abs(general.bar - beta) < 1e-12 and abs(general.foot_turn) < 1e-12


def test_a_four_bar_that_does_not_close_is_refused(model):
    link = replace(model.linkage, FD=model.linkage.EG + 0.2)
    with pytest.raises(ValueError, match="does not assemble"):
        fb.loop(link, math.pi)
