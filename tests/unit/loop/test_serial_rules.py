"""The levelling job on a 3-DOF robot (the Freenove model), driven by the scripted hardware of
``scripted.py`` with a plant whose feet stay where they stood (its body a rigid fit of the feet,
not the solver's pose): from a 5 deg tilt into both of the paper's bands, beyond reach reported
past the envelope, a body that does not turn a fault, and every pose sent along the way keeping
the feet. No MuJoCo."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from conftest import ROOT
from hexopt.loop.config import RunnerConfig
from hexopt.loop.level_job import LevelJob
from hexopt.loop.session import Session
from hexopt.record import RunLog
from hexopt.robot.model import load_model

from scripted import kabsch, serial_rig, tilted_up

DEG = math.pi / 180
#: Largest slip of a foot a sent pose may leave, m: the path keeps them to µm; the quarter-µs
#: pulses round each joint by up to 0.0125 deg (0.125 µs at 573 µs/rad), ~0.05 mm of foot.
SENT_SLIP_M = 0.15e-3


@pytest.fixture(scope="module")
def freenove():
    return load_model(ROOT / "models" / "freenove_big_hexapod.toml")


def _run(model, up, tmp_path=None, *, method="closed_form", tolerance=0.3, **plant):
    servo, imu, servo_map, clock = serial_rig(model, up, **plant)
    path = None if tmp_path is None else tmp_path / "run.csv"
    log = RunLog(path, model.leg_names)
    ses = Session(model, imu, servo, servo_map, config=RunnerConfig(method=method, tolerance=tolerance * DEG),
                  log=log, now=clock.now, sleep=clock.sleep)
    summary = ses.run(LevelJob(ses))
    log.close()
    rows = [] if path is None else [r for r in csv.DictReader(path.open(newline="")) if r["event"] != "sample"]
    return summary, servo, servo_map, imu, rows


def _largest_slip(model, servo, servo_map, imu) -> float:
    """Of every pose sent, the largest miss of a foot from the rigid fit onto the start's feet, m."""
    from hexopt.levelling.serial_path import feet_of

    start = feet_of(model, imu.start_pose)
    pulses, worst = {}, 0.0
    for sent in servo.sent:
        pulses.update({ch: q / 4 for ch, q in sent.items()})
        angles = servo_map.angles_from_pulses(pulses)
        feet = feet_of(model, np.column_stack([angles[j] for j in model.joint_names]))
        R, t = kabsch(feet, start)
        worst = max(worst, float(np.max(np.linalg.norm(feet @ R.T + t - start, axis=1))))
    return worst


@pytest.fixture(params=["closed_form", "compiled"])
def method(request):
    """The NumPy closed form, and the generated C (its build current in build/: the session's
    default build directory)."""
    if request.param == "compiled":
        request.getfixturevalue("freenove_build")
    return request.param


@pytest.mark.parametrize("tolerance", [0.3, 0.035])
def test_a_5_degree_tilt_is_levelled_into_the_band(freenove, method, tolerance, tmp_path):
    s, servo, servo_map, imu, rows = _run(freenove, tilted_up(5.0), tmp_path, method=method, tolerance=tolerance)
    assert s.outcome == "done", s.message
    assert abs(s.final_roll_deg) <= tolerance and abs(s.final_pitch_deg) <= tolerance
    assert 1 <= s.iterations <= 3
    assert _largest_slip(freenove, servo, servo_map, imu) <= SENT_SLIP_M
    commands = [r["detail"] for r in rows if r["event"] == "command"]
    assert commands and all("the body's path in" in c and "the body turned" in c for c in commands)
    assert len(servo.sent) > len(commands)  # a path of several steps per command
    # the ground under the feet: the plant's slope is the start's 5 deg tilt of a flat stance
    assert s.ground_inclination_deg == pytest.approx(5.0, abs=tolerance + 0.05)
    assert s.stability_margin_mm > freenove.min_stability_margin * 1e3


def test_beyond_the_envelope_it_gives_up_holding_the_most_level_pose(freenove, tmp_path):
    """35 deg, past the closed form's and the NLP's reach at this heading (the NLP's envelope
    is 26.5-32.5 deg, docs/design.md §5.1): "beyond reach", the most level pose commanded and
    measured, the residual reported; the feet kept."""
    s, servo, servo_map, imu, rows = _run(freenove, tilted_up(35.0), tmp_path)
    assert s.outcome == "gave_up" and "slope beyond reach" in s.message, s.message
    assert 0 < s.residual_tilt_deg < 35.0
    assert math.hypot(s.final_roll_deg, s.final_pitch_deg) == pytest.approx(s.residual_tilt_deg, abs=0.5)
    probes = [r for r in rows if r["event"] == "probe"]
    assert sorted(p["detail"].split()[0] for p in probes) == sorted(f"{n}.femur" for n in freenove.leg_names)
    # a probe turns one femur alone (its foot 3.6 mm down and up) on purpose: the feet are kept
    # from the return to the pose before the probes on (two sends a leg on this controller)
    servo.sent = servo.sent[2 * len(probes):]
    assert _largest_slip(freenove, servo, servo_map, imu) <= SENT_SLIP_M


@pytest.mark.parametrize("gain", [0.0, 0.3], ids=["still", "30-percent"])
def test_a_body_that_does_not_turn_is_a_fault(freenove, gain):
    s, *_ = _run(freenove, tilted_up(5.0), gain=gain)
    assert s.outcome == "fault" and "did not respond as commanded" in s.message, s.message


def test_an_overshooting_plant_is_damped_along_the_path(freenove, tmp_path):
    """A plant that turns 1.6 times the command: the next correction is a part of its path
    (the feet still kept), and the run ends in the band."""
    s, servo, servo_map, imu, rows = _run(freenove, tilted_up(5.0), tmp_path, gain=1.6)
    solves = [r["detail"] for r in rows if r["event"] == "solve"]
    assert len(solves) >= 2 and "damped to" in solves[1]
    assert s.outcome == "done", s.message
    assert _largest_slip(freenove, servo, servo_map, imu) <= SENT_SLIP_M  # not the joints interpolated


def test_hold_relevels_a_turning_ground_along_the_body_path(freenove, tmp_path):
    """Hold for 6 s while the ground turns at 0.3 deg/s: the 3-DOF robot re-levels (not on every
    look), each re-level a body path with the feet where they stand, and ends inside the band."""
    servo, imu, servo_map, clock = serial_rig(freenove, tilted_up(3.0), ground_rate=np.array([0.0, 0.3 * DEG, 0.0]))
    log = RunLog(tmp_path / "run.csv", freenove.leg_names)
    ses = Session(freenove, imu, servo, servo_map, config=RunnerConfig(method="closed_form", hold_s=6.0),
                  log=log, now=clock.now, sleep=clock.sleep)
    s = ses.run(LevelJob(ses))
    log.close()
    rows = [r for r in csv.DictReader((tmp_path / "run.csv").open(newline="")) if r["event"] != "sample"]
    relevels = [r for r in rows if r["event"] == "relevel"]
    assert s.outcome == "done", s.message
    assert s.relevels == len(relevels) >= 1 and len(relevels) < 6.0 / 0.05 / 4
    assert s.hold_s == pytest.approx(6.0, abs=0.1)
    paths = [r["detail"] for r in rows if r["event"] == "command"]
    assert len(paths) >= 1 + len(relevels) and all("the feet where they stand" in d for d in paths)
    assert _largest_slip(freenove, servo, servo_map, imu) <= SENT_SLIP_M


def test_a_calibration_corrects_the_femurs_and_tibias_and_leaves_the_coxas(freenove):
    """The session runs on the calibrated servo tables: each femur and tibia commanded to an
    angle gets the pulse at which it really takes it (offset 0.5°, gain 1.02), the coxas as
    the model draws them (a 3-DOF calibration has no coxa entries)."""
    from hexopt.calibration.file import Calibration, JointCorrection

    servo, imu, servo_map, clock = serial_rig(freenove, tilted_up(5.0))
    c = JointCorrection(gain=1.02, gain_sigma=0.01, offset=0.5 * DEG, offset_sigma=0.1 * DEG)
    cal = Calibration(freenove.sha256, freenove.name, "2026-12-24T00:00:00+00:00", "test", 25.0, (0.0, 0.0),
                      (1e-3, 1e-3), joints={f"{leg}.{j}": c for leg in freenove.leg_names for j in ("femur", "tibia")})
    ses = Session(freenove, imu, servo, servo_map, config=RunnerConfig(method="closed_form"), calibration=cal)
    for leg, drawn in zip(ses.model.legs, freenove.legs):
        assert leg.coxa_servo == drawn.coxa_servo
        for joint in ("femur", "tibia"):
            s, s0 = leg.servo(joint), drawn.servo(joint)
            angle = drawn.stance_angle(joint) + 3 * DEG
            # the joint really turns n + o + g (θ_cmd − n): the corrected table's pulse makes it `angle`
            commanded = s0.angle_rad(s.pulse_us(angle))  # what the drawn table calls that pulse
            n = s0.neutral_angle
            assert n + c.offset + c.gain * (commanded - n) == pytest.approx(angle, abs=1e-9)


def test_a_path_outside_the_pulse_limits_sends_nothing(freenove):
    from hexopt.servo.errors import ServoLimitError

    servo, imu, servo_map, clock = serial_rig(freenove, tilted_up(0.0))
    ses = Session(freenove, imu, servo, servo_map, config=RunnerConfig(method="closed_form"),
                  now=clock.now, sleep=clock.sleep)
    ses.start_up()
    q = ses.ledger.q
    bad = q.copy()
    bad[4, 2] = 3.0  # RM tibia past its limits
    with pytest.raises(ServoLimitError):
        ses.commander.command_path([q, bad])
    assert servo.sent == []


def test_a_cold_controller_gets_every_joint_of_the_stance(freenove):
    """A controller that cannot report its pose (boards started cold) is sent the stance of all
    18 joints, each joint's own pulse (the servo map's, checked)."""
    from hexopt.loop.rest_pose import start_at_rest
    from hexopt.servo import ServoMap

    class Cold:
        warm = [False]

        def __init__(self):
            self.sent = []

        def get_position_us(self, channel):
            return 0.0

        def set_targets(self, targets):
            self.sent.append(dict(targets))

    servo, smap = Cold(), ServoMap.from_model(freenove)
    assert start_at_rest(servo, smap, freenove, lambda dt: None) is not None
    q = np.array([leg.stance for leg in freenove.legs])
    want = smap.targets(joints={j: q[:, k] for k, j in enumerate(freenove.joint_names)})
    assert servo.sent == [want] and len(want) == 18


def test_the_runner_front_levels_a_3dof_robot(freenove):
    from hexopt.runner import Runner

    servo, imu, servo_map, clock = serial_rig(freenove, tilted_up(4.0, -140.0))
    runner = Runner(freenove, imu, servo, servo_map, config=RunnerConfig(method="closed_form"),
                    now=clock.now, sleep=clock.sleep)
    s = runner.run()
    assert s.outcome == "done", s.message
    assert runner.joints.shape == (6, 3)
    assert not np.allclose(runner.joints, imu.start_pose)  # it moved


def test_past_the_centroids_reach_the_compiled_run_still_levels(freenove, freenove_build, tmp_path):
    """24 deg: the generated level phase starts from the closed form about the feet's centroid,
    which leaves the limits there; the decision's NumPy search moves the body and levels."""
    s, servo, servo_map, imu, rows = _run(freenove, tilted_up(24.0), tmp_path, method="compiled")
    assert s.outcome == "done", s.message
    solves = [r["detail"] for r in rows if r["event"] == "solve"]
    assert solves and s.iterations <= 3
    assert _largest_slip(freenove, servo, servo_map, imu) <= SENT_SLIP_M


def test_a_3dof_band_carries_its_18_joints_landing_scatter(freenove):
    """The session's band knows how far a 3-DOF correction lands from its aim (each joint's
    stop point inside its dead band, through the feet's plane): the measurement outside a
    tight band stops there, and ``landing_scatter=False`` leaves the band's precision alone."""
    from hexopt.levelling.landing import feet_sensitivity, landing_scatter, stop_sigma
    from hexopt.levelling.serial_path import feet_of

    scatter = {}
    for on in (True, False):
        servo, imu, servo_map, clock = serial_rig(freenove, tilted_up(0.0))
        ses = Session(freenove, imu, servo, servo_map, config=RunnerConfig(method="closed_form", landing_scatter=on),
                      now=clock.now, sleep=clock.sleep)
        scatter[on] = ses.band.scatter
    q = ses.ledger.q
    sigma = [stop_sigma(leg.servo(j).deadband_us, leg.servo(j).us_per_rad) for leg in freenove.legs for j in freenove.joint_names]
    assert scatter[True] == pytest.approx(landing_scatter(feet_sensitivity(lambda x: feet_of(freenove, x), q), sigma))
    assert 0.02 * DEG < scatter[True] < 0.06 * DEG and scatter[False] == 0.0
