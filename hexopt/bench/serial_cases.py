"""Random 3-DOF levelling problems (seeded, reproducible), for the cross-checks in ``tests/``
and ``hexopt bench`` on a ``serial-3dof`` model: the robot in its ``[stance]`` on a plain
slope of random inclination and heading (:func:`hexopt.robot.tilt.up_on_slope`, the
stance's foot plane on the ground, as the 3-DOF envelope has it). NumPy only."""

from __future__ import annotations

import math

import numpy as np

from hexopt.levelling import serial_problem as sp
from hexopt.robot import serial_leg as sl
from hexopt.robot.serial_leg import stance_joints
from hexopt.robot import tilt

#: Inclinations of the problems "within the envelope" (the Freenove envelope starts at 26.5°)
#: and "beyond" it (it ends at 32.5°), rad.
WITHIN = (0.0, math.radians(20.0))
BEYOND = (math.radians(36.0), math.radians(42.0))

Case = tuple[np.ndarray, np.ndarray]  # joints (6, 3) rad, up (3,) body frame


def slope_cases(model, n: int, seed: int, inclinations: tuple[float, float] = WITHIN) -> list[Case]:
    """``n`` problems: the stance on slopes of inclination uniform in ``inclinations`` (rad)
    at a uniform heading."""
    rng = np.random.default_rng(seed)
    joints = stance_joints(model)
    feet = np.array([sl.foot_position(model.leg(name), q) for name, q in zip(model.leg_names, joints)])
    normal = tilt.fit_plane(feet)[0]
    return [(joints.copy(), tilt.up_on_slope(rng.uniform(*inclinations), rng.uniform(0, 2 * math.pi), normal))
            for _ in range(n)]


def level_parameters(model, cases: list[Case]) -> list[np.ndarray]:
    """Each case's NLP parameter vector of the level phase
    (:meth:`~hexopt.levelling.serial_problem.SerialProblem.parameters` with weights (0, 1))."""
    return [sp.make_problem(model, j, u).parameters(0.0, 1.0) for j, u in cases]
