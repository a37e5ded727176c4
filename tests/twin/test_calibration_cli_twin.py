"""hexopt calibrate on the command line: one error: line for bad input, and a whole run on the twin.

The fast tests of the same code are in tests/unit/cli/test_calibration_cli.py."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

import hexopt
from conftest import MODEL_PATH, ROOT
from hexopt.calibration.file import read


def hexopt_cli(*args, stdin=subprocess.DEVNULL):
    return subprocess.run([sys.executable, "-m", "hexopt", *args], capture_output=True, text=True,
                          cwd=ROOT, stdin=stdin, timeout=600)


@pytest.mark.slow
def test_calibrating_the_robot_as_drawn_finds_no_errors(tmp_path):
    """The robot as drawn has no level offset and exact servos: what the calibration reports
    must be that, within what its own model and the dead band allow."""
    pytest.importorskip("mujoco")
    out, rep = tmp_path / "cal.toml", tmp_path / "cal.json"
    r = hexopt_cli("calibrate", "--sim", "--ideal", "-o", str(out), "--json", str(rep))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "of that 1 sigma, a person's turns and the plate's seat: " in r.stdout, r.stdout
    cal = read(out, hexopt.load_model(MODEL_PATH))
    report = json.loads(rep.read_text())
    assert set(report) >= {"model_sha256", "estimate", "uncertainty", "truth"}
    for block in ("estimate", "uncertainty", "truth"):
        assert set(report[block]) == {"imu_level_offset_deg", "imu_level_tempco_deg_per_C", "knee_gain",
                                      "knee_offset_deg"}
    assert report["truth"]["imu_level_offset_deg"] == [0.0, 0.0]
    assert report["truth"]["imu_level_tempco_deg_per_C"] == [0.0, 0.0]
    assert max(abs(math.degrees(v)) for v in cal.imu_level) < 0.03  # the stand: noise only (0.01 1 sigma)
    assert max(abs(g - 1) for g in cal.knee_gain.values()) < 0.02
    assert report["sim_time_s"] < 120


@pytest.mark.slow
def test_calibrating_the_robot_as_built_is_honest_and_under_a_minute():
    """Build seed 0 on the as-built twin: the IMU stays powered through the turns (no jump in
    its temperature between the headings: the reversal would read that zero-g drift as the
    robot's tilt), the stand step and the plan take under 60 s of simulated time, the fit
    explains the measurements to their noise, and the level reference is within 3 of its
    stated 1σ and within 0.03°."""
    pytest.importorskip("mujoco")
    import numpy as np

    from hexopt.calibration import observation as ob
    from hexopt.calibration.estimate import estimate
    from hexopt.sim.calibrate import calibrate_on_twin

    model = hexopt.load_model(MODEL_PATH)
    run = calibrate_on_twin(model, seed=0, build_seed=0)
    temps = np.array(run.recording.temperatures_c)
    assert np.abs(np.diff(temps)).max() < 0.5
    assert run.sim_time_s < 60.0
    est = estimate(model, run.recording.measurements)
    assert est.rms_residual < 1.5
    err = np.degrees(est.theta[ob.LEVEL]) - np.array(run.truth["imu_level_offset_deg"])
    assert np.all(np.abs(err) < 3 * np.degrees(est.fit_sigma[ob.LEVEL])), (err, np.degrees(est.fit_sigma[ob.LEVEL]))
    # the stand step: within the 0.03 deg on this robot (its plate tilts the stand's
    # reading by 0.010, 0.003 deg), with a 1 sigma of about the plate's tolerance
    assert np.all(np.abs(err) < 0.03), err
    assert np.all(np.degrees(est.fit_sigma[ob.LEVEL]) < 0.04)
    assert sum(m.on_stand for m in run.recording.measurements) == 2


def test_the_robots_procedure_asks_for_the_stand_then_the_floor():
    """``Calibrator.run``, the robot's flow behind the real drivers (here one twin placement
    stands in for all four): the builder is asked for the stand, turned on it, then the floor
    and the turn there, in that order; the stand's two readings are flagged, one per heading,
    and are taken without moving a servo."""
    pytest.importorskip("mujoco")
    from hexopt.calibration import plan as pl
    from hexopt.calibration.procedure import Calibrator
    from hexopt.imu import MPU6050
    from hexopt.servo import Maestro, ServoMap
    from hexopt.sim import Twin

    model = hexopt.load_model(MODEL_PATH)
    asked = []
    with Twin(model, inclination=0.0, yaw=0.0, seed=0) as twin:
        twin.settle()
        imu = MPU6050(twin.i2c_bus, bus_id="twin", time_source=twin.clock.now, sleep=twin.clock.sleep)
        with Maestro(twin.maestro_port) as maestro:
            cal = Calibrator(model, imu, maestro, ServoMap(model), now=twin.clock.now, sleep=twin.clock.sleep)
            sent = []
            real_set = maestro.set_targets
            maestro.set_targets = lambda targets: (sent.append(len(asked)), real_set(targets))[1]

            def turn(place, heading):
                asked.append((place, heading))

            recording = cal.run(turn)
    assert asked == [("stand", 0.0), ("stand", math.pi), ("floor", 0.0), ("floor", math.pi)]
    stand = [m for m in recording.measurements if m.on_stand]
    assert [m.heading for m in stand] == list(pl.HEADINGS)
    assert len(recording.measurements) == 2 + 2 * len(pl.plan(model))
    assert min(sent) >= 3  # nothing commanded before the floor
