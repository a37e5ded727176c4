"""The PCA9685 count on the Freenove robot (:mod:`hexopt.bench.count_size`) against the figures
worked by hand from the model file's numbers: the count from the prescale, the joint from
10 µs per degree, and one femur's count in body tilt from the foot it lifts and the
least-squares plane through six feet."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT
from hexopt.bench.count_size import count_size
from hexopt.errors import HexoptError
from hexopt.robot.model import load_model


@pytest.fixture(scope="module")
def res():
    return count_size(load_model(ROOT / "models" / "freenove_big_hexapod_pca9685.toml"))


def _feet_mm():
    """The stance's feet in the body frame, by hand: each 136.7 mm out from its mount along
    the mount's direction (coxa 0; femur 20° up, tibia 100° flexed: 33 + 90 cos 20° +
    110 cos 80° mm), all in one plane."""
    mounts = {"LF": (76, 55, 36), "LM": (0, 85, 90), "LR": (-76, 55, 144),
              "RF": (76, -55, -36), "RM": (0, -85, -90), "RR": (-76, -55, -144)}
    reach = 33 + 90 * math.cos(math.radians(20)) + 110 * math.cos(math.radians(80))
    return {n: (x + reach * math.cos(math.radians(a)), y + reach * math.sin(math.radians(a)))
            for n, (x, y, a) in mounts.items()}


def test_the_count_and_its_angle_at_a_joint(res):
    # PRE_SCALE round(25e6 / (4096 * 50)) - 1 = 121: 122 / 25 MHz
    assert res["count_us"] == pytest.approx(122 / 25e6 * 1e6)
    # 10 us per degree [Servo.py]: 0.488 deg, not the 0.45 of 500-2500 us over 180 deg
    assert len(res["joint_deg"]) == 18
    assert all(v == pytest.approx(0.488, abs=1e-4) for v in res["joint_deg"].values())
    assert res["maestro_joint_deg"] == pytest.approx(0.025, abs=1e-5)


def test_one_femur_count_tilts_the_body_as_the_plane_through_the_feet_says(res):
    """A femur's count lifts its foot by the count times the foot's horizontal distance from
    the femur axis (90 cos 20° + 110 cos 80° mm); the plane z = a x + b y + c fitted to the six
    feet then tilts by atan |(a, b)|, (AᵀA)⁻¹Aᵀ of that one raised foot."""
    feet = _feet_mm()
    A = np.array([[x, y, 1.0] for x, y in feet.values()])
    lever = 90 * math.cos(math.radians(20)) + 110 * math.cos(math.radians(80))
    dz = math.radians(0.488) * lever
    for k, name in enumerate(feet):
        e = np.zeros(6)
        e[k] = dz
        a, b, _ = np.linalg.solve(A.T @ A, A.T @ e)
        want = math.degrees(math.atan(math.hypot(a, b)))
        assert res["tilt_deg"][f"{name}.femur"] == pytest.approx(want, rel=0.02), name
    # the coxa swings its foot sideways in the plane: no tilt to first order
    assert max(res["tilt_deg"][f"{n}.coxa"] for n in feet) < 1e-3
    # the tibia, nearly vertical (80 deg below horizontal), lifts its foot by a sixth as much
    assert all(res["tilt_deg"][f"{n}.tibia"] < res["tilt_deg"][f"{n}.femur"] / 4 for n in feet)


def test_every_joint_rounded_stays_within_the_sum_of_its_parts(res):
    r = res["rounding_tilt_deg"]
    assert 0 < r["median"] < r["p95"] < r["max"] < sum(res["tilt_deg"].values()) / 2


def test_it_needs_a_3dof_robot_on_pca9685_boards():
    with pytest.raises(HexoptError, match="serial-3dof model on PCA9685"):
        count_size(load_model(ROOT / "models" / "freenove_big_hexapod.toml"))
