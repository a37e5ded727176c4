"""The calibration plan's knee loads (hexopt.calibration.knee_load) and the builders' model
files the plan is made for: the sagged torque against an independent solve, the statics without
sag, the friction's share, which planes the plan keeps, moves or leaves out."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

import hexopt
from conftest import ROOT
from hexopt.calibration import knee_load as kl
from hexopt.calibration import plan as pl
from hexopt.calibration.estimate import PROPORTIONAL_BAND_RAD, CalibrationError
from hexopt.robot import kinematics as kin
from hexopt.robot import statics

MODELS = ROOT / "models"
REFERENCE = MODELS / "paper_hexapod.toml"
LONG_THIGH = MODELS / "paper_hexapod_long_thigh.toml"
WIDE_STANCE = MODELS / "paper_hexapod_wide_stance.toml"
UP = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def long_thigh():
    return hexopt.load_model(LONG_THIGH)


def _extended(model):
    """The plan's level pose at 2 % of the stroke, as planned before any knee-load rule."""
    return pl.plan(model, planes=((0.02, 0, 0, None),), knee_load=False)[0]


def _vertical_lever(model, name, knee, hip, h=1e-5):
    tip = lambda q: np.asarray(kin.foot_position(model, name, q, hip))  # noqa: E731
    return float((tip(knee + h) - tip(knee - h))[2] / (2 * h))


def _bisect(f, lo, hi, n=200):
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def test_the_sagged_torque_solves_its_own_equation(long_thigh):
    """τ = N · lever(θ + τ/k): each knee's torque against a bisection of that equation on the
    sag, with its own (coarser) difference step."""
    pose = _extended(long_thigh)
    tau, _, _ = kl.knee_loads(long_thigh, pose.knees, pose.hips, UP)
    loads = statics.support_loads(long_thigh, pose.knees, pose.hips, UP)
    k = long_thigh.stall_torque / PROPORTIONAL_BAND_RAD
    for i, name in enumerate(long_thigh.leg_names):
        lever = lambda s: _vertical_lever(long_thigh, name, pose.knees[i] + s, pose.hips[i])  # noqa: E731
        s = _bisect(lambda s: k * s - loads[i] * lever(s), 0.0, math.radians(20.0))
        assert tau[i] == pytest.approx(loads[i] * lever(s), rel=1e-4)
        assert math.radians(2.0) < s < math.radians(6.3)  # a standard servo's sag, short of stall


def test_with_stiff_servos_the_torque_is_the_statics(long_thigh):
    """No sag (a servo a million times stronger): the torque is hexopt.robot.statics' knee
    torque at the commanded pose."""
    stiff = dataclasses.replace(long_thigh, stall_torque=long_thigh.stall_torque * 1e6)
    pose = pl.plan(long_thigh, planes=((0.3, 1, -1, None),), knee_load=False)[0]
    up = kl.plane_up(*pose.tilt_xy)
    tau, _, _ = kl.knee_loads(stiff, pose.knees, pose.hips, up)
    expected = statics.knee_loads(stiff, pose.knees, pose.hips, up).torques
    np.testing.assert_allclose(tau, expected, rtol=1e-6)


def test_the_worst_share_adds_the_friction_on_the_tips_travel_along_the_floor(long_thigh):
    """τ̂ − τ = N μ |∂(tip x, y)/∂θ| on a level floor, at the sagged knee."""
    pose = _extended(long_thigh)
    tau, worst, _ = kl.knee_loads(long_thigh, pose.knees, pose.hips, UP)
    loads = statics.support_loads(long_thigh, pose.knees, pose.hips, UP)
    k = long_thigh.stall_torque / PROPORTIONAL_BAND_RAD
    for i, name in enumerate(long_thigh.leg_names):
        sagged = pose.knees[i] + tau[i] / k
        h = 1e-5
        d = (np.asarray(kin.foot_position(long_thigh, name, sagged + h, pose.hips[i]))
             - np.asarray(kin.foot_position(long_thigh, name, sagged - h, pose.hips[i]))) / (2 * h)
        assert worst[i] - tau[i] == pytest.approx(loads[i] * kl.FOOT_FRICTION * math.hypot(d[0], d[1]), rel=1e-4)


def test_the_lever_grows_towards_full_extension_only(long_thigh):
    """The growth over one band of sag: large near full extension, none past mid-stroke (the
    tip height's slope has its maximum near 60°)."""
    low = _extended(long_thigh)
    mid, high = pl.plan(long_thigh, planes=((0.5, 0, 0, None), (0.98, 0, 0, None)), knee_load=False)
    growth = [kl.knee_loads(long_thigh, p.knees, p.hips, UP)[2] for p in (low, mid, high)]
    assert np.all(growth[0] > 0.2)
    assert np.all(growth[1] < 0.0) and np.all(np.abs(growth[2]) < 0.05)


@pytest.mark.parametrize("path", ["paper_hexapod.toml", "paper_hexapod_pca9685.toml", "paper_hexapod_hs645mg.toml",
                                  "paper_hexapod_wide_stance.toml"])
def test_the_rule_leaves_the_reference_linkages_plan_as_it_was(path):
    model = hexopt.load_model(MODELS / path)
    poses, before = pl.plan(model), pl.plan(model, knee_load=False)
    assert len(poses) == len(before) == len(pl.PLANES)
    for p, q in zip(poses, before):
        np.testing.assert_array_equal(p.knees, q.knees)
        assert p.within_load and p.height_fraction == q.height_fraction


def test_the_long_thighs_extended_pose_moves_towards_mid_stroke(long_thigh):
    """Its extended pose's worst share is over the limit where the lever grows: the plane moves
    up to the first height within the limits; every other plane stays, every pose is within."""
    ok, _ = kl.within_limits(long_thigh, *(_extended(long_thigh).knees, _extended(long_thigh).hips))
    assert not ok
    poses = pl.plan(long_thigh)
    assert len(poses) == len(pl.PLANES) and all(p.within_load for p in poses)
    moved = [p for p in poses if p.height_fraction not in (0.5, 0.98)]
    assert len(moved) == 1 and 0.1 <= moved[0].height_fraction <= 0.2
    below = pl.plan(long_thigh, planes=((moved[0].height_fraction - pl.HEIGHT_STEP, 0, 0, None),), knee_load=False)[0]
    assert not kl.within_limits(long_thigh, below.knees, below.hips)[0]


def test_a_tilted_plane_beyond_the_limits_is_left_out(long_thigh):
    poses = pl.plan(long_thigh, planes=((0.5, 0, 0, None), (0.15, 1, 1, None)))
    assert [p.tilt_xy for p in poses] == [(0.0, 0.0)]


def test_servos_too_weak_for_any_pose_are_refused_with_the_load():
    weak = dataclasses.replace(hexopt.load_model(REFERENCE), stall_torque=0.2)
    with pytest.raises(CalibrationError, match=r"93 % of their stall torque at mid-stroke, at most 80 %"):
        pl.plan(weak)


def _differences(a, b, prefix=""):
    if isinstance(a, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{prefix}{k}.")]
    return [] if a == b else [prefix.rstrip(".")]


def test_the_builders_files_are_the_reference_but_for_what_their_header_says():
    ref = tomllib.loads(REFERENCE.read_text())
    assert _differences(ref, tomllib.loads(LONG_THIGH.read_text())) == ["linkage.EG_mm", "linkage.FD_mm", "name"]
    wide = tomllib.loads(WIDE_STANCE.read_text())
    assert _differences(ref, wide) == ["body.size_mm"] + [f"legs.{n}.hip_mm" for n in sorted(ref["legs"])] + ["name"]
    for n, leg in wide["legs"].items():
        assert abs(leg["hip_mm"][1]) - abs(ref["legs"][n]["hip_mm"][1]) == pytest.approx(17.5)
    for path in (LONG_THIGH, WIDE_STANCE):
        model = hexopt.load_model(path)
        assert model.name == path.stem
