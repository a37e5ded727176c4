"""The 3-DOF repositioning job on the scripted plant (tests/unit/loop/scripted.py: no MuJoCo):
a lift the statics refuse is a fault before anything is sent; otherwise every Set Target while
the feet step changes one leg's three channels only, each leg moved once, and the feet end where
the plan put them (forward kinematics of the pulses sent); the summary counts the steps."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conftest import ROOT
from scripted import serial_rig

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"


@pytest.fixture(scope="module")
def model():
    from hexopt.robot.model import load_model

    return load_model(FREENOVE)


def _plan(moves):
    """A plan that moves each foot by ``moves`` (6, 3) m along the ground, as on_ground puts it."""
    from hexopt.levelling.serial_placement import on_ground
    from hexopt.levelling.serial_path import feet_of
    from hexopt.robot import tilt

    def plan(model, ground, joints, up):
        R = tilt.rotation_between(tilt.Z, up)
        level = (feet_of(model, joints) + moves) @ R  # into the levelled frame: on_ground turns it back
        return on_ground(model, level, up, joints), "scripted"

    return plan


def _run(model, tmp_path, plan):
    from hexopt.loop.config import RunnerConfig
    from hexopt.record import RunLog
    from hexopt.robot import tilt
    from hexopt.stepping.serial_reposition_run import SerialRepositionRunner

    up = tilt.up_on_slope(math.radians(20.0), math.radians(30.0))
    servo, imu, servo_map, clock = serial_rig(model, up)
    log = RunLog(tmp_path / "run.csv", model.leg_names, joint_names=model.joint_names)
    runner = SerialRepositionRunner(model, imu, servo, servo_map, plan=plan, log=log, now=clock.now,
                                    sleep=clock.sleep, config=RunnerConfig(method="closed_form", max_iterations=1))
    summary = runner.run()
    log.close()
    return summary, servo, servo_map


def test_a_refused_lift_sends_nothing(model, tmp_path):
    strict = dataclasses.replace(model, min_stability_margin=0.2)
    summary, servo, _ = _run(strict, tmp_path, _plan(np.full((6, 3), 0.01)))
    assert summary.outcome == "fault" and "stability margin" in summary.message and "refused" in summary.message
    assert servo.sent == []


def test_one_leg_at_a_time_to_where_the_plan_put_it(model, tmp_path):
    from hexopt.levelling.serial_path import feet_of
    from hexopt.robot import tilt

    rng = np.random.default_rng(5)
    plan = _plan(rng.uniform(-0.015, 0.015, (6, 3)))
    q0 = np.array([leg.stance for leg in model.legs])
    up = tilt.up_on_slope(math.radians(20.0), math.radians(30.0))
    want = plan(model, None, q0, up)[0].feet
    moved = [n for n, d in zip(model.leg_names, np.linalg.norm(want - feet_of(model, q0), axis=1)) if d >= 0.002]
    summary, servo, servo_map = _run(model, tmp_path, plan)
    assert summary.steps == len(moved) >= 4
    channels = {n: set() for n in model.leg_names}
    for _, i, cal, _ in servo_map.joints:
        channels[model.leg_names[i]].add(cal.channel)
    held = dict(serial_rig(model, tilt.Z)[0].pulses_us)  # the stance's pulses
    legs = []  # the leg each send changes, until a send changes several (the levelling)
    for sent in servo.sent:
        changed = {ch for ch, q in sent.items() if abs(q / 4 - held[ch]) > 0.13}  # beyond quarter-µs rounding
        owner = [n for n, chs in channels.items() if changed and changed <= chs]
        if not owner and changed:
            break
        legs.extend(owner)
        held.update({ch: q / 4 for ch, q in sent.items()})
    order = [n for k, n in enumerate(legs) if k == 0 or legs[k - 1] != n]
    assert sorted(order) == sorted(moved)  # one leg at a time, each once
    angles = servo_map.angles_from_pulses(held)
    q = np.column_stack([angles[j] for j in model.joint_names])
    assert np.abs(feet_of(model, q) - want).max() < 2e-4  # the quarter-µs pulses: 0.2 mm
