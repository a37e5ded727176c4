"""Which servo a jam strikes (hexopt.sim.faults: ``servo-stall``, ``pca9685-stuck``): the one
whose *commanded* turn raises its foot most, on either leg kind, cross-checked against the
foot's height from the kinematics; a loaded shaft's sag is no part of the move."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import hexopt
from hexopt.robot.kinematics import tip_height
from hexopt.robot.serial_leg import foot_position
from hexopt.sim.faults import _rising_servo

MODELS = Path(__file__).resolve().parents[3] / "models"
DEG = math.pi / 180


@dataclass
class _Cal:
    name: str
    channel: int


class _Bank:
    """The twin's servo bank as the choice reads it: names, channels, shaft angles."""

    def __init__(self, names, angles):
        self.calibrations = [_Cal(n, i) for i, n in enumerate(names)]
        self.angle = np.asarray(angles, float)


def _serial_bank(model, sag_rad):
    names, angles = [], []
    for leg in model.legs:
        for j, q in zip(leg.joint_names, (0.0, 20 * DEG, 100 * DEG)):
            names.append(f"{leg.name}.{j}")
            angles.append(q + (sag_rad if j == "tibia" else 0.0))  # where the loaded shafts stand
    return _Bank(names, angles)


@pytest.mark.parametrize("sag_deg", [0.0, 3.0])
def test_a_3dof_jam_strikes_the_joint_whose_commanded_turn_lifts_its_foot_most(sag_deg):
    """Every tibia turned 0.5 deg, LF's femur 0.25 deg: the femur lifts its foot about three
    times as far (its lever is the whole leg's reach). With the tibias' shafts sagged 3 deg
    under load, the choice is the same: the sag is not commanded."""
    model = hexopt.load_model(MODELS / "freenove_big_hexapod.toml")
    bank = _serial_bank(model, sag_deg * DEG)
    names = [c.name for c in bank.calibrations]
    before = {i: (0.0, 20 * DEG, 100 * DEG)[i % 3] for i in range(len(names))}
    goal = dict(before)
    for i, n in enumerate(names):
        goal[i] += {"tibia": -0.5 * DEG}.get(n.split(".")[1], 0.0)
    goal[names.index("LF.femur")] += 0.25 * DEG
    lf = model.legs[0]
    femur_rise = foot_position(lf, [0, 20.25 * DEG, 100 * DEG])[2] - foot_position(lf, [0, 20 * DEG, 100 * DEG])[2]
    tibia_rise = foot_position(lf, [0, 20 * DEG, 99.5 * DEG])[2] - foot_position(lf, [0, 20 * DEG, 100 * DEG])[2]
    assert femur_rise > 2 * tibia_rise > 0  # the premise, from the kinematics alone
    assert names[_rising_servo(model, bank, before, goal)] == "LF.femur"


def test_a_rod_linkage_jam_strikes_the_knee_whose_commanded_turn_lifts_its_foot_most(model):
    """Three knees commanded, by different turns: the one whose foot rises most by
    :func:`tip_height` is struck, whatever the shafts' sag."""
    names = [f"{leg}.{j}" for leg in model.leg_names for j in ("hip", "knee")]
    knees = [i for i, n in enumerate(names) if n.endswith(".knee")]
    bank = _Bank(names, np.zeros(len(names)) - 2 * DEG)
    before = {i: 60 * DEG for i in range(len(names))}
    goal = dict(before)
    for i, turn in zip(knees[:3], (1.0, 3.0, -2.0)):
        goal[i] += turn * DEG
    rise = {i: tip_height(model, names[i].split(".")[0], goal[i])
            - tip_height(model, names[i].split(".")[0], before[i]) for i in knees}
    assert _rising_servo(model, bank, before, goal) == max(rise, key=rise.get)
    assert rise[max(rise, key=rise.get)] > 0
