"""The joint probes of a 3-DOF robot before "beyond reach": the pure part
(:mod:`hexopt.levelling.serial_probe`) checked against the scripted plant's own rigid fit of the
feet (Kabsch, not the feet's plane), and the give-up on that plant: every leg probed and the
pose left where it was on a healthy robot, a jammed femur named, every probe's pulses within
limits. No MuJoCo."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from conftest import ROOT
from hexopt.levelling import serial_probe as sp
from hexopt.levelling.serial_path import feet_of
from hexopt.loop.config import RunnerConfig
from hexopt.loop.level_job import LevelJob
from hexopt.loop.probe import PROBE_RAD
from hexopt.loop.session import Session
from hexopt.record import RunLog
from hexopt.robot.model import load_model

from scripted import kabsch, serial_rig, tilted_up

DEG = math.pi / 180


@pytest.fixture(scope="module")
def freenove():
    return load_model(ROOT / "models" / "freenove_big_hexapod.toml")


@pytest.fixture(scope="module")
def stance(freenove):
    return np.array([leg.stance for leg in freenove.legs])


def _plant_up(model, q0, q1, up0):
    """Gravity-up after the pose moves from ``q0`` to ``q1``, as the scripted plant has it: the
    body the rigid fit of the new feet onto the old."""
    R, _ = kabsch(feet_of(model, q1), feet_of(model, q0))
    return R.T @ up0


@pytest.mark.parametrize("leg", range(6))
def test_a_probe_turns_one_femur_and_its_foot_goes_down(freenove, stance, leg):
    step = sp.down_step(freenove, stance, leg, PROBE_RAD)
    q, moved = sp.probe_pose(freenove, stance, leg, step)
    femur = freenove.joint_names.index("femur")
    changed = q - stance
    assert changed[leg, femur] == pytest.approx(step) and np.count_nonzero(changed) == 1
    feet = feet_of(freenove, q) - feet_of(freenove, stance)
    assert np.allclose(np.delete(feet, leg, axis=0), 0.0) and np.allclose(feet[leg], moved)
    assert -4.5e-3 < moved[2] < -2.5e-3  # 2 deg of femur on a ~100 mm lever: ~3.6 mm down
    _, back = sp.probe_pose(freenove, stance, leg, -step)
    assert back[2] > 2.5e-3


@pytest.mark.parametrize("leg", range(6))
def test_a_tibia_turns_its_foot_mostly_along_the_ground(freenove, stance, leg):
    """The tibia's probe pose turns the tibia alone, and at the Freenove stance (femur 20 deg up,
    tibia flexed 100 deg: the tibia 80 deg below horizontal) moves its foot along body z by
    the closed form's L3 (sin(a - c - d) - sin(a - c)), a sixth of the femur's, the rest of its
    move along the ground: why the probes turn femurs (docs/levelling.md)."""
    step = math.radians(2.0)
    q, moved = sp.probe_pose(freenove, stance, leg, step, "tibia")
    tibia = freenove.joint_names.index("tibia")
    changed = q - stance
    assert changed[leg, tibia] == pytest.approx(step) and np.count_nonzero(changed) == 1
    links = freenove.legs[leg].links
    elevation = stance[leg, 1] - stance[leg, 2]
    assert moved[2] == pytest.approx(links.tibia * (math.sin(elevation - step) - math.sin(elevation)), rel=1e-6)
    _, femur = sp.probe_pose(freenove, stance, leg, step, "femur")
    assert abs(moved[2]) < abs(femur[2]) / 5 and abs(moved[2]) < 0.2 * np.linalg.norm(moved[:2])
    assert sp.down_step(freenove, stance, leg, step, "tibia") == step  # short of vertical: folding it lowers the foot


@pytest.mark.parametrize("up_deg,azimuth", [(0.0, 0.0), (10.0, 30.0), (25.0, 200.0)])
def test_the_prediction_is_the_rigid_fit_of_the_feet(freenove, stance, up_deg, azimuth):
    """The feet's plane (the prediction) against the plant's Kabsch fit of the feet, from the
    probe down to the probe up of every leg: within 5 % of the turn."""
    up = tilted_up(up_deg, azimuth)
    for leg in range(6):
        qa, _ = sp.probe_pose(freenove, stance, leg, -PROBE_RAD)
        qb, _ = sp.probe_pose(freenove, stance, leg, PROBE_RAD)
        along, size, fraction = sp.turn_along(_plant_up(freenove, stance, qa, up), _plant_up(freenove, stance, qb, up),
                                              sp.predicted_up(freenove, stance, qa, up),
                                              sp.predicted_up(freenove, stance, qb, up))
        assert 0.4 * DEG < size < 0.8 * DEG
        assert fraction == pytest.approx(1.0, abs=0.05)


def test_turn_along_measures_along_the_prediction():
    """An independent case: predicted from level to 1 deg about x (tilt vector (0, 1 deg)...),
    measured half of it plus a turn across it."""
    a = np.array([0.0, 0.0, 1.0])
    pred_b = np.array([0.0, math.sin(DEG), math.cos(DEG)])
    up_b = np.array([math.sin(0.3 * DEG), math.sin(0.5 * DEG), 1.0])
    along, size, fraction = sp.turn_along(a, up_b / np.linalg.norm(up_b), a, pred_b)
    assert size == pytest.approx(DEG, rel=1e-6)
    assert along == pytest.approx(0.5 * DEG, rel=1e-3) and fraction == pytest.approx(0.5, rel=1e-3)
    assert sp.turn_along(a, up_b, a, a) == (0.0, 0.0, 1.0)


def _run(model, up, tmp_path, *, limit_lf_femur_us=None, **plant):
    """The levelling job on the scripted plant; ``limit_lf_femur_us``: LF's femur servo's
    upper pulse limit (as a calibration's table may shrink it; a model file may not)."""
    import dataclasses

    servo, imu, servo_map, clock = serial_rig(model, up, **plant)
    if limit_lf_femur_us is not None:
        servo_map.joints = tuple((kind, i, dataclasses.replace(cal, max_us=limit_lf_femur_us)
                                  if (kind, i) == ("femur", 0) else cal, lims)
                                 for kind, i, cal, lims in servo_map.joints)
    path = tmp_path / "run.csv"
    log = RunLog(path, model.leg_names)
    ses = Session(model, imu, servo, servo_map, config=RunnerConfig(method="closed_form", tolerance=0.3 * DEG),
                  log=log, now=clock.now, sleep=clock.sleep)
    summary = ses.run(LevelJob(ses))
    log.close()
    rows = [r for r in csv.DictReader(path.open(newline="")) if r["event"] != "sample"]
    return summary, servo, servo_map, rows


def _sent_joints(model, servo_map, sent):
    """The joints (6, 3) of each send (the pulses held after it)."""
    pulses, out = {}, []
    for s in sent:
        pulses.update({ch: q / 4 for ch, q in s.items()})
        angles = servo_map.angles_from_pulses(pulses)
        out.append(np.column_stack([angles[j] for j in model.joint_names]))
    return out


def test_beyond_reach_every_leg_is_probed_and_the_pose_comes_back(freenove, stance, tmp_path):
    s, servo, servo_map, rows = _run(freenove, tilted_up(35.0), tmp_path)
    assert s.outcome == "gave_up" and "slope beyond reach" in s.message, s.message
    probes = [r for r in rows if r["event"] == "probe"]
    assert sorted(p["detail"].split()[0] for p in probes) == sorted(f"{n}.femur" for n in freenove.leg_names)
    fractions = [float(p["detail"].split("(")[-1].split("%")[0]) for p in probes]
    # the plant is the rigid fit: each pair makes its turn, to two 40-sample windows' noise
    # (~6 % of 0.5 deg)
    assert min(fractions) >= 70.0 and max(fractions) <= 130.0, fractions
    assert all(" mm along body z" in p["detail"] and " deg and +" in p["detail"] for p in probes)
    joints = _sent_joints(freenove, servo_map, servo.sent)
    femur = freenove.joint_names.index("femur")
    for q in joints[:2 * len(probes)]:  # one femur turned by the probe, the rest at the stance
        changed = np.argwhere(np.abs(q - stance) > 1e-3)
        assert len(changed) == 1 and changed[0][1] == femur
    assert np.allclose(joints[2 * len(probes)], stance, atol=1e-3)  # back where it was, then the path
    commands = [r["detail"] for r in rows if r["event"] == "command"]
    assert sum("probe: " in c for c in commands) == 2 * len(probes)
    assert sum("the pose before the probes" in c for c in commands) == 1


def test_a_jammed_femur_is_named_by_the_give_up(freenove, stance, tmp_path):
    """LR's femur held where it stood (the plant): the probes find it; the run is a fault
    naming it, and the pose is back where it was."""
    s, servo, servo_map, rows = _run(freenove, tilted_up(35.0), tmp_path, jammed_joints=("LR.femur",))
    assert s.outcome == "fault", s.message
    assert "probing the joints before giving up, LR.femur moved by -2.0 deg and +2.0 deg" in s.message
    assert np.allclose(_sent_joints(freenove, servo_map, servo.sent)[-1], stance, atol=1e-3)
    probes = [r["detail"] for r in rows if r["event"] == "probe"]
    assert probes[-1].startswith("LR.femur")
    assert abs(float(probes[-1].split("(")[-1].split("%")[0])) < 20.0  # noise about nothing


def test_a_jammed_tibia_is_not_what_the_probes_find(freenove, tmp_path):
    """A tibia held where it stood: the probes turn the femurs alone, which move the body as
    predicted: beyond reach, no fault."""
    s, *_ = _run(freenove, tilted_up(35.0), tmp_path, jammed_joints=("LR.tibia",))
    assert s.outcome == "gave_up" and "beyond reach" in s.message, s.message


@pytest.mark.parametrize("limit", ["joint", "pulse"])
def test_a_probe_outside_the_limits_is_not_sent(freenove, stance, tmp_path, limit):
    """LF's femur 1 deg (10 us) inside a limit on the side its foot goes down (its stance is at
    1550 us, the probe down at 1570): that end is the pose held, not sent past it, the other
    end is, and no pulse sent passes the limit."""
    model, max_us = freenove, None
    if limit == "joint":
        text = (ROOT / "models" / "freenove_big_hexapod.toml").read_text()
        path = tmp_path / "limited.toml"
        path.write_text(text.replace("femur_limits_deg = [-60.0, 80.0]", "femur_limits_deg = [19.0, 80.0]", 1))
        model = load_model(path)  # LF's, the first leg's
        assert model.leg("LF").limits("femur")[0] == pytest.approx(19 * DEG)
    else:
        max_us = 1560.0
    down = sp.down_step(model, stance, 0, PROBE_RAD)
    assert down < 0  # the femur turns down to push the foot down
    s, servo, servo_map, rows = _run(model, tilted_up(35.0), tmp_path, limit_lf_femur_us=max_us)
    lf = [r["detail"] for r in rows if r["event"] == "probe" and r["detail"].startswith("LF.femur")]
    assert len(lf) == 1 and lf[0].startswith(f"LF.femur by +0.0 deg and {math.degrees(-down):+.1f} deg"), lf
    femur = model.leg("LF").servo("femur")
    angles = [a[0, 1] for a in _sent_joints(model, servo_map, servo.sent)]
    assert min(angles) >= model.leg("LF").limits("femur")[0] - 1e-6
    assert max(femur.pulse_us(a) for a in angles) <= (max_us or femur.max_us) + 1e-6


def test_the_probes_keep_to_the_give_ups_budget(freenove, tmp_path, monkeypatch):
    """Legs whose probes take 3 s each: the give-up stops probing in time, says which femurs it
    left ("joints ... not probed"), and ends within its 9 s of the measurement that decided it
    before the give-up's path (the path itself is longer on this robot); the pose comes back
    before the path."""
    import hexopt.loop.probe as probe

    real = probe._probe_leg

    def slow(session, *args):
        session.sleep(3.0)
        return real(session, *args)

    monkeypatch.setattr(probe, "_probe_leg", slow)
    s, servo, servo_map, rows = _run(freenove, tilted_up(35.0), tmp_path)
    probes = [r for r in rows if r["event"] == "probe"]
    assert s.outcome == "gave_up" and 1 <= len(probes) < 6
    give_up = next(r for r in rows if r["event"] == "give_up")
    assert "not probed: the give-up's 9 s are spent" in give_up["detail"]
    unprobed = give_up["detail"].split("; joints ")[1].split(" not probed")[0].split(", ")
    assert len(unprobed) == 6 - len(probes) and all(u.endswith(".femur") for u in unprobed)
    decided = float(next(r for r in rows if r["event"] == "measure")["t_s"])
    assert float(give_up["t_s"]) - decided <= probe.SERIAL_GIVE_UP_BUDGET_S - probe.GIVE_UP_RESERVE_S + 1e-9
    back = rows[[r["event"] for r in rows].index("give_up") - 1]
    assert back["event"] == "command" and "the pose before the probes" in back["detail"]
