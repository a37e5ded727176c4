"""The twin-bench scenario set's bookkeeping (hexopt.bench.twin_scenarios): which runs a
scenario makes and how a row is judged against the issue's targets. (The figures themselves
are benchmarks, measured by ``hexopt twin-bench --scenario ...``, not tests.)"""

import math

import pytest

from hexopt.bench import twin_scenarios as sc


def test_ground_runs_every_slope_at_every_yaw():
    yaws = [0.1, -1.0]
    jobs = sc.jobs("m.toml", "ground", ["as drawn", "as built calibrated"], yaws, 0, "cal.toml", 3.0)
    assert len(jobs) == 2 * len(yaws) * len(sc.GROUND_SLOPES_DEG)
    drawn = [j for j in jobs if j.robot == "as drawn"]
    assert {(j.slope_deg, j.yaw) for j in drawn} == {(s, y) for s in sc.GROUND_SLOPES_DEG for y in yaws}
    # the robot as drawn: no build, no calibration
    assert all(j.build_seed is None and j.calibration_path is None for j in drawn)
    assert all(j.build_seed == 0 and j.calibration_path == "cal.toml" for j in jobs if j.robot != "as drawn")
    assert [j.seed for j in drawn if j.slope_deg == sc.GROUND_SLOPES_DEG[0]] == [0, 1]
    assert {j.scenario for j in jobs} == {"ground"}


@pytest.mark.parametrize("slope, inc_err, yaw_err, ok", [
    (7.6, 0.29, 2.9, True),
    (7.6, -0.31, 0.0, False),   # inclination beyond 0.3 deg
    (5.0, 0.0, 3.1, False),     # yaw beyond 3 deg on a slope >= 5
    (3.0, 0.1, 25.0, True),     # yaw not judged below 5 deg
    (7.6, 0.1, None, False),    # no yaw on a 7.6 deg slope is a miss
    (3.0, None, None, False),   # no estimate at all
], ids=["inside", "inclination", "yaw", "shallow-yaw-free", "no-yaw", "no-estimate"])
def test_ground_target(slope, inc_err, yaw_err, ok):
    row = {"slope_deg": slope, "inclination_error_deg": inc_err, "yaw_error_deg": yaw_err}
    assert sc.ground_pass(row) is ok


@pytest.mark.parametrize("est, truth, err", [(-179.0, 179.0, 2.0), (179.0, -179.0, -2.0),
                                             (10.0, -350.0, 0.0), (None, 5.0, None)],
                         ids=["across+180", "across-180", "full-turn", "none"])
def test_yaw_error_is_taken_on_the_circle(est, truth, err):
    got = sc.yaw_error_deg(est, truth)
    assert got == err if err is None else math.isclose(got, err, abs_tol=1e-12)


def test_several_robots_as_built_each_with_its_calibration_and_a_failed_one_fails_its_runs():
    yaws = [0.1]
    cal = {3: "c3.toml", 8: "error: build seed 8: the fit"}
    jobs = sc.jobs("m.toml", "ground", ["as drawn", "as built calibrated"], yaws, [3, 8], cal, 3.0, "validation")
    built = [j for j in jobs if j.robot != "as drawn"]
    assert len([j for j in jobs if j.robot == "as drawn"]) == len(sc.GROUND_SLOPES_DEG)  # once, not per seed
    assert {(j.build_seed, j.calibration_path) for j in built} == set(cal.items())
    assert {j.build_family for j in built} == {"validation"}
    failed = [sc.failed_row(j, j.calibration_path) for j in built if j.build_seed == 8]
    ok = [{**sc.failed_row(j, ""), "calibration_failed": False, "success": True, "outcome": "done",
           "inclination_error_deg": 0.1, "yaw_error_deg": 1.0} for j in built if j.build_seed == 3]
    result = sc.summarise("ground", ok + failed)["as built calibrated"]
    assert (result["passed"], result["runs"]) == (len(ok), len(ok) + len(failed))
    table = sc.format_table("ground", {"as built calibrated": result})
    assert "build seed 8: calibration failed, its runs fail" in table
