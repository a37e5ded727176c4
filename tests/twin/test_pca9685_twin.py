"""The twin of the paper's robot on a PCA9685 board: the boards' emulators on the MPU-6050's bus,
the servos driven by what each board really emits (counts × its own period, its clock as
built), the rest pose, and levelling as drawn and as built."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT

MODEL = ROOT / "models" / "paper_hexapod_pca9685.toml"


@pytest.fixture(scope="module")
def model(pca9685_model):
    """The PCA9685 model, its compiled solver current (tests/conftest.py)."""
    return pca9685_model


def test_the_twin_has_no_maestro_and_the_boards_on_the_imus_bus(model):
    from hexopt.sim import Twin
    from hexopt.sim.twin_servos import WatchedBus

    with Twin(model, inclination=0.0, yaw=0.0) as twin:
        assert twin.maestro_port is None and twin.server is None
        assert isinstance(twin.bus, WatchedBus) and twin.bus.scan() == [0x40, 0x68]
        assert twin.boards[0].clock_hz == 25e6  # as drawn: a perfect clock


@pytest.mark.parametrize("build_seed", [None, 0, 1])
def test_the_servos_take_counts_times_the_boards_own_period(model, build_seed):
    """A command reaches the servos at the next physics step: the pulse each board emits is
    counts × (PRE_SCALE + 1) / (25 MHz · (1 + its clock error)), and the servos' commands are
    the angles of that pulse."""
    from hexopt.robot.servo import pulse_to_angle
    from hexopt.servo import ServoMap
    from hexopt.servo.pca9685 import Pca9685
    from hexopt.sim import Twin
    from hexopt.sim.as_built import AsBuiltSpec, draw

    # only the clock as built: the servos map pulses exactly, so the commands can be checked
    clock_only = dataclasses.replace(AsBuiltSpec.perfect(), pca9685_clock_error=0.05)
    build = None if build_seed is None else draw(model, build_seed, clock_only)
    error = 0.0 if build is None else float(build.board_clock_error[0])
    assert build is None or error != 0.0
    with Twin(model, inclination=0.0, yaw=0.0, build=build) as twin:
        twin.settle(0.1)
        servo_map = ServoMap.from_model(model)
        servo = Pca9685(twin.bus, [0x40], channels=servo_map.channels, sleep=twin.clock.sleep)
        knees, hips = model.stance()
        targets = servo_map.targets(knees + 0.05, hips - 0.03)
        servo.set_targets(targets)
        twin.clock.advance(0.001)  # one physics step
        period_us = (servo.prescales[0] + 1) / (25e6 * (1 + error)) * 1e6
        emitted = twin.maestro.positions_us()
        for ch, q in targets.items():
            n = servo.counts(ch, q)
            assert emitted[ch] == pytest.approx(n * period_us, rel=1e-12)
        for i, c in enumerate(model.servos):
            want = pulse_to_angle(emitted[c.channel], c.neutral_us, c.neutral_angle, c.us_per_rad, c.direction)
            assert twin.servos.command[i] == pytest.approx(want, abs=1e-12)


def test_faults_are_refused_on_a_pca9685_twin(model):
    from hexopt.errors import HexoptError
    from hexopt.sim.level_run import run_on_twin

    with pytest.raises(HexoptError, match="PCA9685"):
        run_on_twin(model, inclination=math.radians(7.6), yaw=0.0, faults=["imu-dead"], ideal=True)


def _clock_known(model):
    """The robot as drawn's calibration: nothing to correct, its board's clock known."""
    from hexopt.sim.as_drawn_calibration import as_drawn_calibration

    return as_drawn_calibration(model)


def test_the_twin_levels_the_pca9685_robot_as_drawn_once_its_clock_is_known(model):
    from hexopt.scenarios import PAPER_PLACEMENTS
    from hexopt.sim.level_run import run_on_twin

    fig7 = PAPER_PLACEMENTS["Fig. 7"]
    run = run_on_twin(model, inclination=fig7.inclination, yaw=fig7.yaw, ideal=True, calibration=_clock_known(model))
    assert run.summary.success, run.summary.message
    assert run.true_tilt_deg < 0.3
    assert run.rest_pose and "commanded the model's stance first" in run.rest_pose
    assert run.summary.resyncs == 0  # a read-back in whole counts is not a pose changed behind our back
    assert not run.summary.calibration_notes  # 3 sigma of 0.05 % cuts no joint's range


def test_an_uncalibrated_clock_costs_the_knees_their_range_and_says_so(model, tmp_path):
    """The same robot without the clock known: every command stays 5 % inside the pulse limits,
    which cuts the knees' extension and retraction; the run says so (start row, summary) and
    ends without a fault, the Fig. 7 slope now beyond its reach."""
    from hexopt.scenarios import PAPER_PLACEMENTS
    from hexopt.sim.level_run import run_on_twin

    fig7 = PAPER_PLACEMENTS["Fig. 7"]
    import csv

    log = tmp_path / "l.csv"
    run = run_on_twin(model, inclination=fig7.inclination, yaw=fig7.yaw, ideal=True, log_path=str(log))
    notes = run.summary.calibration_notes
    assert len(notes) == 1 and "PCA9685 clock uncalibrated" in notes[0] and "RR.knee to [41.15, 81.66] deg" in notes[0]
    with log.open(newline="") as f:
        start = next(row for row in csv.DictReader(f) if row["event"] == "start")
    assert notes[0] in start["detail"]
    assert run.summary.outcome in ("done", "gave_up"), run.summary.message


@pytest.mark.parametrize("build_seed", [0, 1])
def test_the_twin_runs_the_pca9685_robot_as_built(model, build_seed):
    """As built and uncalibrated (build seed 0: its board's clock 4.9 % fast) the run ends
    without a fault; whether it levels is what the benchmark reports (docs/benchmarks.md)."""
    from hexopt.scenarios import PAPER_PLACEMENTS
    from hexopt.sim.level_run import run_on_twin

    fig7 = PAPER_PLACEMENTS["Fig. 7"]
    run = run_on_twin(model, inclination=fig7.inclination, yaw=fig7.yaw, build_seed=build_seed)
    assert run.summary.outcome in ("done", "gave_up"), run.summary.message
    assert np.isfinite(run.true_tilt_deg)


def test_hexopt_level_sim_on_the_pca9685_model_end_to_end(model, tmp_path):
    """As drawn, its clock known from a calibration file: the boards run at the file's clock,
    and no line says the clock cut anything."""
    cal = tmp_path / "clock.toml"
    _clock_known(model).write(cal)
    r = subprocess.run([sys.executable, "-m", "hexopt", "level", "--sim", "--ideal", "--model", str(MODEL),
                        "--calibration", str(cal)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "rest pose: PCA9685 board(s) 0 started with every output off" in r.stdout
    assert "PCA9685 clock" not in r.stdout
    assert "outcome:        done" in r.stdout


def test_the_pca9685_robot_walks_at_50_hz_with_the_imu_on_its_bus(model, monkeypatch):
    """5 cm on the flat, as drawn: done, the body went as far as the gait says; every tick's
    period 20 ms (median <= 21 ms, none over 21 ms: two IMU samples, no ramp's extra waits);
    every pose of the walk is one transfer on the bus the MPU-6050 is read on, and the plan
    says its largest tick step fits a servo's turn in a tick."""
    from hexopt.imu import MPU6050
    from hexopt.servo.pca9685 import Pca9685
    from hexopt.sim.walk_run import walk_on_twin
    from hexopt.walking.walker import WalkConfig

    transfers, board_buses, imu_buses = [], set(), set()
    real_set, real_rdwr, real_read = Pca9685.set_targets, Pca9685._rdwr, MPU6050.read_samples
    inside = []

    def set_targets(self, targets):
        transfers.append(0)
        board_buses.add(id(self.bus))
        inside.append(True)
        try:
            return real_set(self, targets)
        finally:
            inside.pop()

    def rdwr(self, board, what, *msgs):
        if inside:  # a transfer of a pose command
            transfers[-1] += 1
        return real_rdwr(self, board, what, *msgs)

    def read_samples(self, n, period=None):
        imu_buses.add(id(self.bus))
        return real_read(self, n, period)

    monkeypatch.setattr(Pca9685, "set_targets", set_targets)
    monkeypatch.setattr(Pca9685, "_rdwr", rdwr)
    monkeypatch.setattr(MPU6050, "read_samples", read_samples)
    run = walk_on_twin(model, inclination=0.0, yaw=0.0, walk=WalkConfig(distance_m=0.05), ideal=True,
                       log_path=None)
    s = run.summary
    assert s.outcome == "done", s.message
    assert not s.fell and s.distance_m == pytest.approx(s.odometry_m, rel=0.15)
    periods = np.diff(run.tick_t)
    assert len(periods) == s.ticks - 1 > 100
    assert np.median(periods) <= 0.021 and periods.max() <= 0.021, (np.median(periods), periods.max())
    assert len(board_buses) == 1 and board_buses == imu_buses  # one bus, the board and the IMU on it
    assert transfers and max(transfers) == 1  # one write per pose (none when nothing changed)
    assert sum(transfers) >= s.ticks * 0.9
