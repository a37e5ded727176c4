"""The twin bench's robots: ``--build-seeds`` N, N-M, comma lists and random:N (drawn from a
seeded generator, unfiltered), and a calibration that fails counted as the calibrated robot's
faults, not left out."""

from __future__ import annotations

import pytest

from hexopt.bench import twin_bench as tb
from hexopt.bench.twin_job import TwinJob


@pytest.mark.parametrize("text,seeds", [("2", [2]), ("0-4", [0, 1, 2, 3, 4]), ("0,3,7", [0, 3, 7])])
def test_ranges_and_lists_still_work(text, seeds):
    assert tb.parse_build_seeds(text) == seeds


def test_random_seeds_are_drawn_wide_distinct_and_repeatable():
    a = tb.parse_build_seeds("random:40")
    assert a == tb.parse_build_seeds("random:40") and len(set(a)) == 40
    assert max(a) > 1000 and all(0 <= s < tb.RANDOM_SEED_RANGE for s in a)
    assert tb.parse_build_seeds("random:5") == a[:5]


@pytest.mark.parametrize("text", ["random:0", "random:x", "random:", "4-2", "a-b"])
def test_bad_seeds_refused(text):
    with pytest.raises(ValueError, match="--build-seeds"):
        tb.parse_build_seeds(text)


def test_a_failed_calibration_is_a_failure_in_the_statistics():
    job = TwinJob("m.toml", 7.6, 0.5, seed=0, build_seed=12, robot=tb.CALIBRATED, band_deg=0.3)
    ok = {"yaw_deg": 1.0, "build_seed": 3, "seed": 0, "success": True, "outcome": "done", "iterations": 1,
          "time_to_band_s": 1.0, "true_tilt_deg": 0.1, "max_foot_slip_mm": 1.0, "solve_ms_median": 1.0,
          "wall_s": 1.0}
    stats = tb._stats([ok, tb._calibration_fault(job, "error: build seed 12: accelerometer magnitude")])
    assert stats["success_rate"] == 0.5 and stats["outcomes"] == {"done": 1, "fault": 1}
    assert tb.count_outcomes(stats["runs"])["fault"] == 1


class _Inline:
    """An executor that records the tasks and answers each run with its own job's fields."""

    def __init__(self):
        self.tasks = []

    def map(self, fn, tasks, **_):
        tasks = list(tasks)
        self.tasks += tasks
        return [{"yaw_deg": 0.0, "build_seed": t.build_seed, "build_family": t.build_family, "seed": t.seed,
                 "success": True, "outcome": "done", "iterations": 1, "time_to_band_s": 1.0,
                 "true_tilt_deg": 0.1, "max_foot_slip_mm": 1.0, "solve_ms_median": 1.0, "wall_s": 1.0}
                for t in tasks]


def test_two_families_run_side_by_side_on_the_same_seeds_and_yaws(monkeypatch):
    """``--build-family standard,validation``: each family's robots as built and calibrated on
    the same build seeds and yaws, the robot as drawn once, the validation robots named so and
    calibrated apart (a failed validation calibration is that family's fault, not the other's)."""
    from hexopt.robot.model import load_model

    model = load_model("models/paper_hexapod.toml")
    asked = []

    def calibrate(_ex, robots, warm_step_min=None):
        assert warm_step_min is None
        asked.extend((bs, fam) for _, bs, fam in robots)
        return ["error: the fit" if (bs, fam) == (2, "validation") else f"/c/{fam}{bs}.toml"
                for _, bs, fam in robots]

    monkeypatch.setattr(tb, "calibrate_builds", calibrate)
    monkeypatch.setattr(tb, "with_calibration_text", list)
    ex = _Inline()
    doc = tb.run_bench(model, n_yaws=2, slope_deg=7.6, method="compiled", build_seeds=[1, 2],
                       robots=[tb.AS_DRAWN, tb.AS_BUILT, tb.CALIBRATED], executor=ex,
                       families=["standard", "validation"])
    assert asked == [(1, "standard"), (2, "standard"), (1, "validation"), (2, "validation")]
    assert list(doc["robots"]) == ["as drawn", "as built", "as built calibrated", "as built calibrated, 18-30 C",
                                   "as built [validation]", "as built calibrated [validation]",
                                   "as built calibrated, 18-30 C [validation]"]
    assert doc["build_families"] == ["standard", "validation"]
    assert doc["calibrations"] == {"1": "/c/standard1.toml", "2": "/c/standard2.toml",
                                   "validation:1": "/c/validation1.toml", "validation:2": "error: the fit"}
    fams = {(t.robot, t.build_family) for t in ex.tasks}
    assert ("as built [validation]", "validation") in fams and ("as built", "standard") in fams
    assert all(t.build_seed is None for t in ex.tasks if t.robot == "as drawn")
    val = doc["robots"]["as built calibrated [validation]"]
    assert val["build_family"] == "validation" and val["build_seeds"] == [1]
    assert val["bands"]["0.3"]["success_rate"] == pytest.approx(2 / 4)  # seed 2's two yaws are faults
    assert doc["robots"]["as built calibrated"]["bands"]["0.3"]["success_rate"] == 1.0
    assert doc["bands"] == doc["robots"]["as built"]["bands"]


def test_a_warm_step_reaches_every_calibration_and_is_cached_apart(monkeypatch):
    """``--warm-step MIN``: the calibrations are asked for with it, the document and the table
    say so, and a warm-step calibration has its own cache file and method (a cached calibration
    without the warm step is not taken for one with it)."""
    from hexopt.bench import twin_job as tj
    from hexopt.robot.model import load_model

    model = load_model("models/paper_hexapod.toml")
    warm = []

    def calibrate(_ex, robots, warm_step_min=None):
        warm.append(warm_step_min)
        return [f"/c/{bs}.toml" for _, bs, _ in robots]

    monkeypatch.setattr(tb, "calibrate_builds", calibrate)
    monkeypatch.setattr(tb, "with_calibration_text", list)
    doc = tb.run_bench(model, n_yaws=1, slope_deg=7.6, method="compiled", build_seeds=[1],
                       robots=[tb.CALIBRATED], executor=_Inline(), calibration_warm_step_min=10.0)
    assert warm == [10.0] and doc["calibration_warm_step_min"] == 10.0
    assert "calibrated from power-on with a 10 min warm step" in tb.format_table(doc).splitlines()[0]
    paths = {tj.calibration_path(model, 5, fam, w).name for fam in ("standard", "validation") for w in (None, 10.0)}
    assert paths == {"calibration_build5.toml", "calibration_validation_build5.toml",
                     "calibration_warm10_build5.toml", "calibration_warm10_validation_build5.toml"}
    assert tj.calibration_method(model, 5, "standard", 10.0).endswith(
        "build seed 5, from power-on with a 10 min warm step")
    assert tj.calibration_method(model, 5) != tj.calibration_method(model, 5, warm_step_min=10.0)


@pytest.mark.parametrize("text,want", [("standard", ["standard"]), ("validation, standard", ["validation", "standard"]),
                                       ("validation,validation", ["validation"])])
def test_build_family_lists(text, want):
    assert tb.parse_families(text) == want


@pytest.mark.parametrize("text", ["", "bogus", "standard,bogus"])
def test_bad_build_families_refused(text):
    with pytest.raises(ValueError, match="--build-family"):
        tb.parse_families(text)


def test_the_cli_knows_every_family():
    from hexopt.cli.args import BUILD_FAMILIES
    from hexopt.sim.as_built import FAMILIES

    assert BUILD_FAMILIES == tuple(FAMILIES)


@pytest.mark.parametrize("slope_deg,beyond", [(5.0, False), (12.0, True)])
def test_the_oracle_judges_a_give_up_from_the_robots_true_start(slope_deg, beyond):
    """``beyond_true_reach``: the model's NLP from the robot's true stance knees and the twin's
    first true attitude: a 5 deg slope at yaw 45 deg is within reach, 12 deg is not (the
    envelope is about 8 deg there)."""
    import math
    from types import SimpleNamespace

    from hexopt.robot import tilt
    from hexopt.robot.model import load_model

    model = load_model("models/paper_hexapod.toml")
    up = tilt.up_on_slope(math.radians(slope_deg), math.radians(45.0))
    roll, pitch = tilt.paper_roll_pitch(model.imu_rotation.T @ up)
    run = SimpleNamespace(truth=SimpleNamespace(roll_deg=[math.degrees(roll)], pitch_deg=[math.degrees(pitch)]))
    job = TwinJob("models/paper_hexapod.toml", slope_deg, math.radians(45.0), build_seed=3, band_deg=0.3)
    assert tb.beyond_true_reach(model, job, run) is beyond


@pytest.mark.parametrize("task,want", [(("models/paper_hexapod.toml", 3), ("standard", None)),
                                       (("models/paper_hexapod.toml", 3, "validation"), ("validation", None)),
                                       (("models/paper_hexapod.toml", 3, "standard", 10.0), ("standard", 10.0))])
def test_a_calibration_task_carries_its_family_and_warm_step(monkeypatch, task, want):
    from hexopt.bench import twin_job as tj

    seen = []

    def fit(model, build_seed, family, warm_step_min):
        seen.append((build_seed, family, warm_step_min))
        return tj.TwinFit(None, "error: not run", None, None)

    monkeypatch.setattr(tj, "fit_on_twin", fit)
    assert tj.make_calibration(task) == "error: not run"
    assert seen == [(3, *want)]
