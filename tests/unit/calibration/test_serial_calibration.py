"""The 3-DOF robot's calibration maths: its plan, its measurement model against an independent
construction, the fit on synthetic measurements, and the file it writes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hexopt.calibration import estimate as es
from hexopt.calibration import serial_observation as so
from hexopt.calibration import serial_plan as sp
from hexopt.calibration.file import read
from hexopt.calibration.result import calibration_from, report
from hexopt.levelling.serial_path import feet_of
from hexopt.robot.model import load_model

FREENOVE = "models/freenove_big_hexapod.toml"


@pytest.fixture(scope="module")
def model():
    return load_model(FREENOVE)


def independent_feet(model, joints, theta):
    """The feet (6, 3), body frame, of the robot ``theta`` describes, built from the module
    docstring's formulas, and each foot's vertical stiffness 1 / ((∂z/∂α)² + (∂z/∂β)²) by the drawn links."""
    out, weights = [], []
    for i, leg in enumerate(model.legs):
        coxa, femur, tibia = joints[i]
        fs, ts = leg.femur_servo, leg.tibia_servo
        femur = fs.neutral_angle + theta[so.offset_index("femur", i)] + theta[so.gain_index("femur", i)] * (femur - fs.neutral_angle)
        tibia = ts.neutral_angle + theta[so.offset_index("tibia", i)] + theta[so.gain_index("tibia", i)] * (tibia - ts.neutral_angle)
        l1 = leg.links.coxa
        l2 = leg.links.femur + theta[so.LINK.start + 2 * i]
        l3 = leg.links.tibia + theta[so.LINK.start + 2 * i + 1]
        a_t = femur - tibia - leg.links.tibia_bend
        r = l1 + l2 * math.cos(femur) + l3 * math.cos(a_t)
        h = l2 * math.sin(femur) + l3 * math.sin(a_t) + theta[so.FOOT_HEIGHT.start + i]
        yaw = leg.mount_yaw + coxa
        m = leg.mount_position
        out.append((m[0] + r * math.cos(yaw), m[1] + r * math.sin(yaw), m[2] + h))
        dz_femur = leg.links.femur * math.cos(femur) + leg.links.tibia * math.cos(a_t)
        dz_tibia = -leg.links.tibia * math.cos(a_t)
        weights.append(1.0 / (dz_femur ** 2 + dz_tibia ** 2))
    return np.array(out), np.array(weights)


def independent_reading(model, joints, heading, theta, support=(True,) * 6):
    """Rigid feet (κ = 0), no tilt sensitivity: the plane by NumPy's weighted least squares
    (each foot a spring of its stiffness), the body's z turned onto its normal by the smallest
    rotation (Rodrigues), the floor's up through the heading, the paper's roll and pitch plus
    the level reference."""
    tips, w = independent_feet(model, joints, theta)
    tips, w = tips[list(support)], w[list(support)]  # the plane through the feet that stand
    A = np.c_[tips[:, 0], tips[:, 1], np.ones(len(tips))] * np.sqrt(w)[:, None]
    a, b, _ = np.linalg.lstsq(A, tips[:, 2] * np.sqrt(w), rcond=None)[0]
    n = np.array([-a, -b, 1.0]) / math.hypot(a, b, 1.0)
    sx, sy = theta[so.SLOPE]
    c, s = math.cos(heading), math.sin(heading)
    up_h = np.array([c * sx + s * sy, -s * sx + c * sy, math.sqrt(1 - sx * sx - sy * sy)])
    z = np.array([0.0, 0.0, 1.0])
    v, cos = np.cross(z, n), float(n @ z)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    up_b = (np.eye(3) + K + K @ K / (1 + cos)) @ up_h
    up_imu = np.asarray(model.imu_rotation).T @ up_b
    roll = math.atan2(up_imu[0], math.hypot(up_imu[1], up_imu[2]))
    pitch = math.atan2(up_imu[1], math.hypot(up_imu[0], up_imu[2]))
    return roll + theta[so.LEVEL.start], pitch + theta[so.LEVEL.start + 1]


def drawn_truth(model, seed, scale=1.0):
    """A parameter vector drawn from the fit's own prior (``scale`` of its σ), rigid servos."""
    mean, sigma = es.prior(model)
    th = mean + scale * np.random.default_rng(seed).normal(0.0, 1.0, mean.size) * sigma
    th[so.COMPLIANCE] = 0.0
    return th


def test_every_pose_keeps_the_feet_where_the_stance_puts_them_inside_the_limits(model):
    """Every standing foot where the stance put it; a lifted one :data:`LIFT_M` straight above."""
    poses = sp.plan(model)
    # the reference robot reaches every one
    assert len(poses) == len(sp.BODY_POSES) + len(sp.LIFTED_POSES) * len(model.legs)
    stance_feet = feet_of(model, sp.stance_joints(model))
    for pose in poses:
        world = feet_of(model, pose.joints) @ pose.rotation.T + pose.position  # body -> stance frame
        want = stance_feet.copy()
        if pose.lifted is not None:
            want[pose.lifted] += pose.rotation @ [0.0, 0.0, sp.LIFT_M]  # up along body z
            assert pose.support == tuple(i != pose.lifted for i in range(6))
        np.testing.assert_allclose(world, want, atol=1e-9)
        for i, leg in enumerate(model.legs):
            for k, joint in enumerate(leg.joint_names):
                lo, hi = leg.limits(joint)
                assert lo <= pose.joints[i, k] <= hi
    assert sum(p.is_level_reference for p in poses) == 3  # stance height, above and below


def test_a_lift_goes_straight_up_in_small_steps(model):
    q0 = sp.stance_joints(model)
    steps = sp.lift_path(model, q0, 2, sp.LIFT_M, math.radians(1.0))
    assert len(steps) > 1 and np.abs(np.diff(np.concatenate([[q0], steps]), axis=0)).max() <= math.radians(1.0) + 1e-12
    for q in steps:
        f = feet_of(model, q)
        np.testing.assert_allclose(np.delete(f, 2, axis=0), np.delete(feet_of(model, q0), 2, axis=0), atol=1e-12)
        np.testing.assert_allclose(f[2, :2], feet_of(model, q0)[2, :2], atol=1e-9)  # straight up
    assert feet_of(model, steps[-1])[2, 2] - feet_of(model, q0)[2, 2] == pytest.approx(sp.LIFT_M)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_measurement_model_matches_an_independent_construction(model, seed):
    th = drawn_truth(model, seed)
    th[so.IMU_SCALE] = 0.0
    poses = sp.plan(model)
    for pose in poses[:6] + poses[-3:]:  # on six feet, and one leg lifted
        for heading in (0.0, math.pi):
            got = so.predicted_reading(model, pose.joints, heading, list(th), pose.support)
            want = independent_reading(model, pose.joints, heading, th, pose.support)
            np.testing.assert_allclose(got, want, atol=1e-12)


def test_symbols_and_floats_take_one_path(model):
    ca = pytest.importorskip("casadi")
    th = drawn_truth(model, 4)
    th[so.COMPLIANCE] = 3.0
    pose = sp.plan(model)[3]
    x = ca.SX.sym("t", th.size)
    f = ca.Function("r", [x], [ca.vertcat(*so.predicted_reading(model, pose.joints, 0.3, [x[i] for i in range(th.size)]))])
    np.testing.assert_allclose(np.array(f(th)).ravel(), so.predicted_reading(model, pose.joints, 0.3, list(th)), atol=1e-13)


def synthetic(model, th, noise_rad, seed):
    rng = np.random.default_rng(seed)
    out = []
    stand = sp.stance_joints(model)
    for heading in (0.0, math.pi):
        r = so.stand_reading(model, heading, list(th))
        out.append(es.Measurement(None, None, heading, r[0] + rng.normal(0, noise_rad), r[1] + rng.normal(0, noise_rad),
                                  noise_rad, (False,) * 6, True, joints=stand))
        for pose in sp.plan(model):
            r = so.predicted_reading(model, pose.joints, heading, list(th), pose.support)
            out.append(es.Measurement(None, None, heading, r[0] + rng.normal(0, noise_rad),
                                      r[1] + rng.normal(0, noise_rad), noise_rad, pose.support, joints=pose.joints))
    return out


@pytest.mark.parametrize("seed", [5, 6])
def test_the_fit_finds_what_it_says_it_finds(model, seed):
    """On a robot drawn from the fit's own prior, every reported parameter lands within 3.5σ
    of the truth by the fit's own σ, and the level reference to better than 0.05°."""
    th = drawn_truth(model, seed)
    noise = math.radians(0.01)
    est = es.estimate(model, synthetic(model, th, noise, seed), stop_point_noise=False)
    rep = es.reported(model)
    z = (est.theta[rep] - th[rep]) / est.fit_sigma[rep]
    assert np.abs(z).max() < 3.5
    assert np.abs(np.degrees(est.theta[so.LEVEL] - th[so.LEVEL])).max() < 0.05
    assert 0.5 < est.rms_residual < 1.5
    assert est.unobserved  # what the tilt cannot separate is said


def test_the_file_has_femur_and_tibia_entries_and_no_coxa(model, tmp_path):
    th = drawn_truth(model, 7)
    est = es.estimate(model, synthetic(model, th, math.radians(0.01), 7), stop_point_noise=False)
    cal = calibration_from(model, est, temperature_c=25.0, method=es.METHOD)
    assert sorted(cal.joints) == sorted(f"{leg}.{j}" for leg in model.leg_names for j in so.JOINTS)
    path = tmp_path / "cal.toml"
    cal.write(path)
    back = read(path, model)
    assert back.joints.keys() == cal.joints.keys()
    for key, c in cal.joints.items():  # the file's rounding: 6 decimals, 5 of a degree
        assert back.joints[key].gain == pytest.approx(c.gain, abs=1e-6)
        assert back.joints[key].offset == pytest.approx(c.offset, abs=1e-6)
    np.testing.assert_allclose(back.imu_level, cal.imu_level, atol=1e-6)
    corrected, _ = back.apply(model)
    for i, leg in enumerate(corrected.legs):
        assert leg.coxa_servo == model.legs[i].coxa_servo
        c = back.joint(leg.name, "femur")
        assert leg.femur_servo.neutral_angle == pytest.approx(model.legs[i].femur_servo.neutral_angle + c.offset)
    out = report(back)
    assert set(out["estimate"]) >= {"imu_level_offset_deg", "femur_gain", "femur_offset_deg",
                                    "tibia_gain", "tibia_offset_deg"}
    assert "knee_gain" not in out["estimate"]


def test_the_rod_linkage_report_keeps_its_keys():
    model = load_model("models/paper_hexapod.toml")
    mean, sigma = es.prior(model)
    est = es.Estimate(theta=mean, sigma=sigma, covariance=np.diag(sigma ** 2), unobserved=(),
                      rms_residual=1.0, iterations=1)
    out = report(calibration_from(model, est, temperature_c=25.0, method=es.METHOD))
    assert set(out["estimate"]) == {"imu_level_offset_deg", "knee_gain", "knee_offset_deg"}


def test_without_casadi_the_robot_fits_the_same(model, monkeypatch):
    """On the robot (no CasADi) the fit runs on central differences of the same float path and
    lands where the CasADi fit does."""
    th = drawn_truth(model, 8)
    # the stands and the body poses on six feet (the central differences cost a fit per
    # parameter per iteration: the whole plan takes minutes on the robot, this a few seconds)
    meas = [m for m in synthetic(model, th, math.radians(0.01), 8) if all(m.support) or m.on_stand]
    with_ca = es.estimate(model, meas, stop_point_noise=False)
    monkeypatch.setitem(__import__("sys").modules, "casadi", None)  # import casadi now raises
    without = es.estimate(model, meas, stop_point_noise=False)
    rep = es.reported(model)
    np.testing.assert_allclose(without.theta[rep], with_ca.theta[rep], atol=0.05 * with_ca.sigma[rep].min())
    np.testing.assert_allclose(without.sigma[rep], with_ca.sigma[rep], rtol=1e-3)


def test_a_fit_its_model_does_not_describe_writes_nothing(model, tmp_path):
    """Readings 0.2° off what any robot of the model gives (an unmodelled error per pose, twenty
    times the stated noise): the fit's residual is far above the gate, and the command's fit
    step refuses in one line before writing a file; the same robot's true readings pass."""
    from types import SimpleNamespace

    from hexopt.calibration.procedure import Recording
    from hexopt.cli.calibrate import _fit_and_write

    th = drawn_truth(model, 9)
    good = synthetic(model, th, math.radians(0.01), 9)
    rng = np.random.default_rng(9)
    bad = [dataclasses.replace(m, roll=m.roll + math.radians(rng.normal(0, 0.2))) for m in good]
    assert es.estimate(model, good, stop_point_noise=False).rms_residual < es.RESIDUAL_GATE
    args = SimpleNamespace(output=tmp_path / "cal.toml", json=None)
    with pytest.raises(es.CalibrationError, match=r"does not describe this robot: its fit leaves \d+\.\d sigma"):
        _fit_and_write(model, Recording(measurements=bad, temperatures_c=[25.0]), args)
    assert not (tmp_path / "cal.toml").exists()


class _Recorder:
    """The calibrator's part :class:`~hexopt.calibration.procedure._SerialPoses` talks to, keeping
    every pose (6, 3) rad it is sent instead of moving servos."""

    def __init__(self, model):
        from hexopt.servo import ServoMap

        self.model = self.limits = model
        self.servo_map = ServoMap(model)
        self.settle_s = 1.0
        self.sent = []

    def _move_to(self, targets, settle_s):
        self.sent.append((targets, settle_s))


@pytest.mark.parametrize("path", [FREENOVE, "models/freenove_big_hexapod_pca9685.toml"])
def test_every_foot_is_set_down_anew_after_each_move(path):
    """After the body reaches a pose, each foot in turn goes :data:`RESEAT_M` straight up and
    back down (on the Maestro and on PCA9685 boards), one leg off the ground at a time; the
    pose the measurement is taken in is the plan's, and only its last move waits the settle
    time."""
    from hexopt.calibration.procedure import _SerialPoses

    model = load_model(path)
    cal = _Recorder(model)
    poser = _SerialPoses(cal)
    seen = []
    poser._send = lambda steps, arrive: (seen.append((np.array(steps), arrive)), setattr(poser, "joints", steps[-1]))
    pose = sp.plan(model, lifted_poses=())[11]  # shifted along body x
    poser.go(pose)
    body_moves = 2  # the approach from below, then the pose
    assert len(seen) == body_moves + 2 * len(model.legs)
    np.testing.assert_allclose(poser.joints, pose.joints, atol=1e-9)
    assert [arrive for _, arrive in seen] == [False] * (len(seen) - 1) + [True]
    ground = feet_of(model, pose.joints)
    for k, (steps, _) in enumerate(seen[body_moves:]):
        leg, up = divmod(k, 2)
        for q in steps:
            f = feet_of(model, q)
            np.testing.assert_allclose(np.delete(f, leg, axis=0), np.delete(ground, leg, axis=0), atol=1e-9)
            assert -1e-9 <= f[leg, 2] - ground[leg, 2] <= sp.RESEAT_M + 1e-9
        height = feet_of(model, steps[-1])[leg, 2] - ground[leg, 2]
        assert height == pytest.approx(sp.RESEAT_M if up == 0 else 0.0, abs=1e-9)
