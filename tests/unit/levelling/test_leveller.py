"""The pure iteration logic on a toy plant (no I/O)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hexopt
from hexopt.robot import kinematics as kin
from hexopt.robot import tilt
from hexopt.levelling.leveller import COMMAND, DONE, GIVE_UP, Leveller


class ToyPlant:
    """A robot on a plain slope whose body tilts the shortest way when its foot plane turns.

    ``offsets`` (6,) rad make the plant disagree with the model: each knee really sits that far
    from what it was told (a servo calibration error); ``bias`` adds a fixed tilt error
    (rad, about body x) to what the IMU reports.
    """

    def __init__(self, model, inclination, yaw, offsets=None, bias=0.0):
        self.model = model
        self.offsets = np.zeros(6) if offsets is None else np.asarray(offsets, float)
        self.knees, self.hips = model.stance()   # what the servos were told
        n_feet, _ = tilt.fit_plane(kin.feet(model, self.actual(self.knees), self.hips))
        self.up = tilt.up_on_slope(inclination, yaw, n_feet)
        self.bias = bias
        self.commands = 0

    def actual(self, knees):
        lo, hi = self.model.limits_array("knee")
        return np.clip(np.asarray(knees) + self.offsets, lo, hi)

    def measure(self):
        return tilt.axis_angle([1, 0, 0], self.bias) @ self.up

    def apply(self, knees, hips):
        old, _ = tilt.fit_plane(kin.feet(self.model, self.actual(self.knees), self.hips))
        new, _ = tilt.fit_plane(kin.feet(self.model, self.actual(knees), hips))
        # The ground normal seen from the body turns old -> new: the body turned with it.
        self.up = tilt.rotation_between(old, new) @ self.up
        self.knees, self.hips = np.array(knees), np.array(hips)
        self.commands += 1


OFFSETS = np.radians([1.0, -0.5, 0.8, -1.0, 0.6, -0.7])


def run(leveller, plant, max_steps=20):
    for _ in range(max_steps):
        d = leveller.step(plant.measure(), plant.knees, plant.hips)
        if d.action == COMMAND or (d.action == GIVE_UP and d.knees is not None):
            plant.apply(d.knees, d.hips)
        if d.action != COMMAND:
            return d
    raise AssertionError("leveller never stopped")


@pytest.mark.parametrize("yaw_deg", [0.0, 40.0, 122.4, 200.0, 290.0])
def test_exact_plant_levels_in_one_step(model, yaw_deg):
    plant = ToyPlant(model, math.radians(7.6), math.radians(yaw_deg))
    leveller = Leveller(model, tolerance=math.radians(0.035))
    d = run(leveller, plant)
    assert d.action == DONE
    assert plant.commands == 1 and d.iteration == 1
    assert tilt.angle_between(plant.up, tilt.Z) < 1e-8


def test_disagreeing_plant_gives_up_at_the_limit(model):
    plant = ToyPlant(model, math.radians(7.6), math.radians(30.0), offsets=3 * OFFSETS)
    leveller = Leveller(model, tolerance=math.radians(0.035), max_iterations=1)
    d = run(leveller, plant)
    assert d.action == GIVE_UP and "iteration limit 1" in d.reason
    assert plant.commands == 1 and d.knees is None


def test_partial_plant_converges_with_enough_iterations(model):
    plant = ToyPlant(model, math.radians(7.6), math.radians(30.0), offsets=3 * OFFSETS)
    d = run(Leveller(model, tolerance=math.radians(0.035), max_iterations=6), plant)
    assert d.action == DONE and 1 < plant.commands <= 6


def test_a_biased_imu_levels_the_measurement(model):
    # The loop levels what the IMU reports: a 0.5 degree roll bias leaves the body 0.5 off.
    plant = ToyPlant(model, math.radians(5.0), 0.0, bias=math.radians(0.5))
    d = run(Leveller(model, tolerance=math.radians(0.035), max_iterations=4), plant)
    assert d.action == DONE
    assert math.degrees(tilt.angle_between(plant.up, tilt.Z)) == pytest.approx(0.5, abs=0.035)


def test_beyond_reach_gives_up_holding_the_best_pose(model):
    plant = ToyPlant(model, math.radians(14.0), math.radians(45.0))
    d = run(Leveller(model), plant)
    assert d.action == GIVE_UP and "beyond reach" in d.reason
    assert d.result is not None and not d.result.reachable
    assert d.knees is not None and plant.commands == 1
    lo, hi = model.limits_array("knee")
    assert np.all(d.knees >= lo) and np.all(d.knees <= hi)
    # The best pose is better than the start.
    assert tilt.angle_between(plant.up, tilt.Z) < math.radians(14.0) - math.radians(5.0)


def test_already_level_is_done_without_a_command(model):
    knees, hips = model.stance()
    d = Leveller(model).step([0.001, -0.002, 1.0], knees, hips)
    assert d.action == DONE and d.iteration == 0 and d.knees is None


def test_roll_and_pitch_are_the_papers(model):
    # Nose up 2 degrees (gravity-up leans forward in the body frame): the paper's pitch is +2,
    # roll 0 (IMU y forward). Left side down 3 degrees: roll +3.
    up = np.array([math.sin(math.radians(2.0)), 0.0, math.cos(math.radians(2.0))])
    _, roll, pitch = Leveller(model).in_band(up)
    assert math.degrees(pitch) == pytest.approx(2.0) and abs(roll) < 1e-12
    up = np.array([0.0, -math.sin(math.radians(3.0)), math.cos(math.radians(3.0))])
    _, roll, pitch = Leveller(model).in_band(up)
    assert math.degrees(roll) == pytest.approx(3.0) and abs(pitch) < 1e-12


@pytest.mark.parametrize("kwargs", [dict(tolerance=0.0), dict(max_iterations=0)], ids=["tolerance", "iterations"])
def test_bad_settings(model, kwargs):
    with pytest.raises(ValueError):
        Leveller(model, **kwargs)


def test_solver_failure_beyond_reach_commands_the_closed_form_then_gives_up(model):
    """The NLP fails where the closed form finds the slope beyond reach: its most level pose is
    commanded once to solve again from there; failing again, the leveller gives up there."""
    def failing(*_):
        raise hexopt.SolverError("stalled")

    plant = ToyPlant(model, math.radians(14.0), math.radians(45.0))
    lev = Leveller(model, solve=failing)
    ref = hexopt.solve_levelling_closed_form(model, plant.knees, plant.hips, plant.measure())
    d = lev.step(plant.measure(), plant.knees, plant.hips)
    assert d.action == COMMAND and "the NLP failed (stalled)" in d.reason and "to solve again" in d.reason
    np.testing.assert_allclose(d.knees, ref.knees)
    plant.apply(d.knees, d.hips)
    d = lev.step(plant.measure(), plant.knees, plant.hips)
    assert d.action == GIVE_UP and d.knees is not None
    assert "the NLP failed: stalled" in d.result.status
    lev.reset()  # a new run may retry again
    assert lev.step(ToyPlant(model, math.radians(14.0), 0.5).measure(), *model.stance()).action == COMMAND
    # with no command left after this one there is nothing to solve again from: it gives up
    last = Leveller(model, solve=failing, max_iterations=1).step(plant.measure(), plant.knees, plant.hips)
    assert last.action == GIVE_UP


def test_solver_failure_on_a_reachable_target_is_a_fault(model):
    def failing(*_):
        raise hexopt.SolverError("stalled")

    plant = ToyPlant(model, math.radians(5.0), 0.0)
    with pytest.raises(hexopt.SolverError):
        Leveller(model, solve=failing).step(plant.measure(), plant.knees, plant.hips)


class WiderPlant(ToyPlant):
    """A plant whose knees follow the command plus their offsets past the model's limits: a
    robot whose calibration puts its limits where they are not, so that its true reach differs
    from the model's."""

    def actual(self, knees):
        return np.asarray(knees) + self.offsets


def _edge(model, yaw_deg: float) -> float:
    from hexopt.levelling.envelope import envelope

    return float(envelope(model, [math.radians(yaw_deg)]).max_inclination[0])


def test_just_beyond_the_models_reach_the_measurement_judges_the_most_level_pose(model, monkeypatch):
    """0.3 deg beyond the model's edge at 45 deg on a robot whose knees extend 1 deg further
    than the model believes: the most level pose (predicted 0.31 deg from level) is commanded,
    and the robot ends inside the band; the same robot given up at once without the attempt."""
    import hexopt.levelling.leveller as lv

    def level(attempts):
        monkeypatch.setattr(lv, "EDGE_ATTEMPTS", attempts)
        plant = WiderPlant(model, _edge(model, 45.0) + math.radians(0.3), math.radians(45.0),
                           offsets=np.radians([-1.0] * 6))
        leveller = Leveller(model, tolerance=math.radians(0.3))
        first = leveller.step(plant.measure(), plant.knees, plant.hips)
        plant.apply(first.knees, first.hips)
        return first, run(leveller, plant)

    first, last = level(2)
    assert first.action == COMMAND and not first.result.reachable
    assert math.radians(0.3) < first.result.residual_tilt <= lv.EDGE_MAX_RESIDUAL
    assert "beyond reach by the model" in first.reason and "attempt 1 of 2" in first.reason
    assert last.action == DONE
    first, last = level(0)
    assert first.action == GIVE_UP and "slope beyond reach" in first.reason


def test_an_attempt_from_the_most_level_pose_itself_gives_up(model):
    """On the model's own robot the attempt lands where predicted; the solve from there finds
    the same pose, which moves nothing: beyond reach, after one attempt."""
    plant = ToyPlant(model, _edge(model, 45.0) + math.radians(0.5), math.radians(45.0))
    leveller = Leveller(model, tolerance=math.radians(0.3))
    d = run(leveller, plant)
    assert d.action == GIVE_UP and d.reason.startswith("slope beyond reach")
    assert leveller.edge_attempts == 1 and d.iteration == 2 and plant.commands == 2
