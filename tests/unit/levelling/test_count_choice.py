"""The counts of a pose on coarse-stepped boards chosen for the plane: the split search against
a brute force, the chosen pulses whole counts inside the limits, and the first-order tilt they
claim against the plane of the feet they really give."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from hexopt.levelling import count_choice as cc
from hexopt.levelling.serial_path import feet_of
from hexopt.robot.model import load_model
from hexopt.robot.tilt import fit_plane

COUNT_US = 1e6 * 122 / 25e6  # 50 Hz at 25 MHz: PRE_SCALE 121, 4.88 us


@pytest.fixture(scope="module")
def freenove():
    return load_model("models/freenove_big_hexapod_pca9685.toml")


@pytest.mark.parametrize("seed", range(4))
def test_the_split_search_finds_the_brute_forces_best(seed):
    rng = np.random.default_rng(seed)
    slopes = rng.normal(0, 5.0, (2, 6))
    dz = rng.normal(0, 1e-3, (6, 3))
    choice, tilt = cc.best_choice(slopes, dz)
    best = min(itertools.product(range(3), repeat=6),
               key=lambda c: float(np.sum((slopes @ dz[np.arange(6), list(c)]) ** 2)))
    assert tilt == pytest.approx(math.sqrt(float(np.sum((slopes @ dz[np.arange(6), list(best)]) ** 2))), abs=1e-15)
    assert tilt == pytest.approx(float(np.linalg.norm(slopes @ dz[np.arange(6), choice])), abs=1e-15)


def _pose(model, seed):
    """A levelling's end: the body tilted by up to 8° and shifted over the stance's feet."""
    from hexopt.calibration.serial_plan import joints_at, stance_joints
    from hexopt.robot.tilt import from_rotation_vector

    rng = np.random.default_rng(seed)
    rot = from_rotation_vector(np.r_[rng.uniform(-1, 1, 2) * math.radians(8.0) / math.sqrt(2), 0.0])
    return joints_at(model, feet_of(model, stance_joints(model)), rot, rng.uniform(-0.01, 0.01, 3))


def _nearest(model, q):
    """Each joint's nearest whole count, µs by channel."""
    return {leg.servo(j).channel: round(float(leg.servo(j).pulse_us(a)) / COUNT_US) * COUNT_US
            for leg, row in zip(model.legs, q) for j, a in zip(leg.joint_names, row)}


def _angles(model, pulses):
    return np.array([[float(leg.servo(j).angle_rad(pulses[leg.servo(j).channel])) for j in leg.joint_names]
                     for leg in model.legs])


@pytest.mark.parametrize("seed", range(3))
def test_the_pulses_are_whole_counts_near_the_exact_ones_and_level_better(freenove, seed):
    q = _pose(freenove, seed)
    pulses, tilt, nearest = cc.choose_pulses(freenove, q, lambda x: feet_of(freenove, x), lambda ch: COUNT_US)
    for leg, row in zip(freenove.legs, q):
        for j, angle in zip(leg.joint_names, row):
            s = leg.servo(j)
            p = pulses[s.channel]
            assert p / COUNT_US == pytest.approx(round(p / COUNT_US), abs=1e-9)  # a whole count
            assert abs(p - float(s.pulse_us(angle))) < COUNT_US and s.in_pulse_limits(p)
    assert tilt <= nearest
    # the tilt claimed, against the plane the chosen angles' feet really lie on (rigid, body frame)
    n_asked, _ = fit_plane(feet_of(freenove, q))
    n_got, _ = fit_plane(feet_of(freenove, _angles(freenove, pulses)))
    real = math.acos(min(1.0, abs(float(np.dot(n_asked, n_got)))))
    # first order: the counts move each foot by < 0.5 mm over a ~0.15 m lever, whose square
    # (1e-5 rad) bounds what the linearisation leaves; and the real plane gains what it claims
    assert real == pytest.approx(tilt, abs=1e-5)
    real_nearest = math.acos(min(1.0, abs(float(np.dot(n_asked, fit_plane(feet_of(freenove, _angles(
        freenove, _nearest(freenove, q))))[0])))))
    assert real < real_nearest


def test_the_chosen_counts_level_the_feet_better_than_the_nearest_over_many_poses(freenove):
    """Over 20 poses: the nearest counts leave 0.02-0.1 deg of tilt, the chosen ones a tenth."""
    got, near = [], []
    for seed in range(20):
        _, tilt, nearest = cc.choose_pulses(freenove, _pose(freenove, 100 + seed), lambda x: feet_of(freenove, x),
                                            lambda ch: COUNT_US)
        got.append(tilt)
        near.append(nearest)
    assert np.median(got) < 0.1 * np.median(near)
    assert math.degrees(np.median(near)) > 0.01  # the problem is real at 50 Hz
