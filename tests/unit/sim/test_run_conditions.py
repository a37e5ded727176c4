"""The run conditions a twin run draws (hexopt.sim.as_built.conditions_rng): each robot as built
its own ambient temperature under one run seed, so a benchmark's population meets the whole
18-30 °C range rather than one draw per seed."""

from __future__ import annotations

import numpy as np

from hexopt.bench.twin_job import calibration_ambient_c
from hexopt.robot.model import load_model
from hexopt.sim.as_built import AS_BUILT, conditions_rng, draw_run_conditions


def _ambient(seed, purpose, build_seed):
    return draw_run_conditions(AS_BUILT, conditions_rng(seed, purpose, build_seed)).ambient_c


def test_one_robot_one_seed_one_ambient_and_robots_apart():
    assert _ambient(2, "run", 7) == _ambient(2, "run", 7)
    assert _ambient(2, "run", 7) != _ambient(2, "run", 8)
    assert _ambient(2, "run", 7) != _ambient(2, "calibration", 7)  # calibrated on another day


def test_the_benchmarks_calibrations_spread_over_the_ambient_range():
    model = load_model("models/paper_hexapod.toml")
    temps = np.array([calibration_ambient_c(model, bs) for bs in range(40)])
    lo, hi = AS_BUILT.ambient_c
    assert temps.min() >= lo and temps.max() <= hi
    assert len(set(np.round(temps, 6))) == 40
    assert temps.min() < lo + 2.0 and temps.max() > hi - 2.0
