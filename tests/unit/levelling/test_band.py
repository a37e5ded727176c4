"""The band's rule for "levelled" and for "measured well enough to tell" (hexopt.levelling.band)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexopt.levelling.band import Band

DEG = math.pi / 180
angle = st.floats(-1.0 * DEG, 1.0 * DEG)
stderr = st.floats(0.0, 0.1 * DEG)


def test_outside_is_precise_enough_at_the_precision_or_the_scatter_whichever_is_larger():
    tol = 0.035 * DEG
    plain, scattered = Band(tol), Band(tol, scatter=0.03 * DEG)
    assert plain.enough() == pytest.approx(0.5 * tol) and scattered.enough() == pytest.approx(0.03 * DEG)
    far = 0.2 * DEG
    assert not plain.decided(far, 0.0, 0.025 * DEG) and scattered.decided(far, 0.0, 0.025 * DEG)
    assert not scattered.decided(far, 0.0, 0.031 * DEG)
    assert Band(tol, scatter=0.001 * DEG).enough() == pytest.approx(0.5 * tol)  # a small scatter changes nothing


@given(angle, angle, stderr, st.floats(0.0, 0.1 * DEG))
def test_the_scatter_never_changes_an_inside_verdict_nor_what_is_inside(roll, pitch, se, scatter):
    tol = 0.035 * DEG
    plain, scattered = Band(tol), Band(tol, scatter=scatter)
    assert plain.contains(roll, pitch) == scattered.contains(roll, pitch)
    inside = plain.worst(roll, pitch) + se <= tol
    if inside:
        assert plain.decided(roll, pitch, se) and scattered.decided(roll, pitch, se)
    elif plain.decided(roll, pitch, se):
        assert scattered.decided(roll, pitch, se)  # it only ever decides sooner


@pytest.mark.parametrize("bad", [-1e-4, math.nan, math.inf])
def test_a_scatter_that_is_no_angle_is_refused(bad):
    with pytest.raises(ValueError, match="scatter"):
        Band(0.3 * DEG, scatter=bad)
