"""hexopt calibrate's maths: the measurement model, the fit, the file and what it corrects."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hexopt
from hexopt.calibration import estimate as es
from hexopt.calibration import observation as ob
from hexopt.calibration import plan as pl
from hexopt.calibration.file import Calibration, CalibrationFileError, read
from hexopt.calibration.result import calibration_from
from hexopt.robot import tilt

D = math.radians


def truth_vector(seed):
    rng = np.random.default_rng(seed)
    th = np.array(ob.nominal_parameters())
    th[ob.LEVEL] = np.radians(rng.uniform(-2.5, 2.5, 2))
    th[ob.GAIN] = 1 + rng.uniform(-0.03, 0.03, 6)
    th[ob.OFFSET] = np.radians(rng.uniform(-1.0, 1.0, 6))
    th[ob.SLOPE] = np.radians(rng.uniform(-0.5, 0.5, 2))
    th[ob.COMPLIANCE] = rng.uniform(2.0, 8.0)
    th[ob.COM] = rng.uniform(-0.005, 0.005, 2)
    return th


def synthetic(model, theta, noise_deg=0.0, seed=0, poses=None, stop_points=False):
    """Measurements of the plan on a robot with parameters ``theta``: IMU noise of
    ``noise_deg`` per axis and, with ``stop_points``, each knee landing anywhere within half
    its dead band of the command on every pose (what the twin's analog servos do)."""
    rng = np.random.default_rng(seed)
    sigma = D(max(noise_deg, 1e-4))
    half = [leg.knee_servo.deadband_us / 2 / leg.knee_servo.us_per_rad for leg in model.legs]
    out = []
    for heading in pl.HEADINGS:
        for p in (pl.plan(model) if poses is None else poses):
            th = np.array(theta, float)
            if stop_points:
                th[ob.OFFSET] += rng.uniform(-1, 1, 6) * half
            r, q = ob.predicted_reading(model, p.knees, p.hips, heading, list(th), p.support)
            out.append(es.Measurement(p.knees, p.hips, heading, r + rng.normal(0, D(noise_deg)),
                                      q + rng.normal(0, D(noise_deg)), sigma, p.support))
    return out


@pytest.mark.parametrize("heading", [0.0, math.pi, 0.7], ids=["0", "180", "40deg"])
def test_measurement_model_matches_an_independent_construction(model, heading):
    """Cramer's rule and Rodrigues by hand vs NumPy's linear algebra and tilt.rotation_between,
    on a robot with errors on a sloping floor, compliant and rigid; on coplanar feet the floor
    is tilt.fit_plane's (SVD) plane through them, whatever the weights."""
    knees = model.stance()[0] + np.radians([3, -2, 5, -4, 1, 2])
    hips = model.stance()[1]
    for rigid in (False, True):
        th = truth_vector(3)
        if rigid:
            th[ob.COMPLIANCE] = 0.0
        roll, pitch = ob.predicted_reading(model, knees, hips, heading, list(th))
        ka = np.array(ob.actual_knees(model, knees, th))
        tips = hexopt.feet(model, ka, hips)
        eps = 1e-6
        dh = (hexopt.feet(model, ka + eps, hips)[:, 2] - hexopt.feet(model, ka - eps, hips)[:, 2]) / (2 * eps)
        X = np.c_[tips[:, :2], np.ones(6)]
        W = np.diag(1 / dh ** 2)
        load = th[ob.COMPLIANCE] * np.array([th[ob.COM][0], th[ob.COM][1], 1.0])
        a, b, _ = np.linalg.solve(X.T @ W @ X, X.T @ W @ tips[:, 2] + load)
        sx, sy = th[ob.SLOPE]
        c, s = math.cos(heading), math.sin(heading)
        up_h = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) @ np.array([sx, sy, math.sqrt(1 - sx * sx - sy * sy)])
        for n_f, tol in [(tilt.unit([-a, -b, 1.0]), 1e-9)]:
            up_b = tilt.rotation_between(n_f, tilt.Z).T @ up_h
            r2, p2 = tilt.paper_roll_pitch(model.imu_rotation.T @ up_b)
            assert roll == pytest.approx(r2 + th[0], abs=tol)
            assert pitch == pytest.approx(p2 + th[1], abs=tol)


def test_coplanar_rigid_feet_stand_on_their_own_plane(model):
    th = np.array(ob.nominal_parameters())
    for p in pl.plan(model):
        n_f, _ = tilt.fit_plane(hexopt.feet(model, p.knees, p.hips))
        r, q = ob.predicted_reading(model, p.knees, p.hips, 0.0, list(th))
        assert (r, q) == pytest.approx(tilt.paper_roll_pitch(model.imu_rotation.T @ (tilt.rotation_between(n_f, tilt.Z).T @ tilt.Z)), abs=1e-12)


def test_compliance_tilts_the_body_towards_its_centre_of_mass(model):
    """Servos that give under load: the side carrying the centre of mass sinks."""
    th = np.array(ob.nominal_parameters())
    th[ob.COMPLIANCE] = 5.5
    knees, hips = model.stance()
    th[ob.COM] = (0.005, 0.0)   # forward: the nose sinks, paper pitch < 0 (nose up is > 0)
    assert ob.predicted_reading(model, knees, hips, 0.0, list(th))[1] < -D(0.02)
    th[ob.COM] = (0.0, 0.005)   # to the left: the left side sinks, paper roll > 0
    assert ob.predicted_reading(model, knees, hips, 0.0, list(th))[0] > D(0.02)


def test_a_perfect_robot_on_a_level_floor_reads_zero(model):
    for p in pl.plan(model):
        r, q = ob.predicted_reading(model, p.knees, p.hips, 0.0, ob.nominal_parameters(), p.support)
        expected = (0.0, 0.0) if p.tilt_xy == (0.0, 0.0) else None
        if expected:
            assert (r, q) == pytest.approx(expected, abs=1e-12)


def test_plan_puts_the_standing_feet_on_one_plane(model):
    poses = pl.plan(model)
    assert len(poses) == len(pl.PLANES)
    for p in poses:
        tips = hexopt.feet(model, p.knees, p.hips)[list(p.support)]
        n, d = tilt.fit_plane(tips)
        assert np.abs(tips @ n - d).max() < 1e-9
        for name, k in zip(model.leg_names, p.knees):
            lo, hi = model.knee_limits(name)
            assert lo <= k <= hi
        if not all(p.support):  # the lifted foot is well above the plane
            lifted = hexopt.feet(model, p.knees, p.hips)[[not s for s in p.support]][0]
            assert lifted @ n - d > 0.01


#: Priors that pin what tilt measurements cannot tell from the level reference and the gains
#: (the IMU's tilt sensitivity, the feet's height and linkage errors) at their true value, 0.
PINNED = es.PRIOR_SIGMA.copy()
for _sl in (ob.IMU_SCALE, ob.FOOT_HEIGHT, ob.LINK):
    PINNED[_sl] = 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2], ids=["robot0", "robot1", "robot2"])
def test_fit_recovers_known_errors_without_noise(model, seed):
    th = truth_vector(seed)
    poses = pl.plan(model, planes=pl.PLANES + pl.FIVE_LEGGED, knee_load=False)  # as test_five_legged_poses_...
    est = es.estimate(model, synthetic(model, th, poses=poses),
                      prior_sigma=PINNED, stop_point_noise=False)
    assert np.abs(est.theta[ob.LEVEL] - th[ob.LEVEL]).max() < D(1e-4)
    assert np.abs(est.theta[ob.GAIN] - th[ob.GAIN]).max() < 1e-4
    # a common offset on all six knees only raises the body: not observed, left at its prior
    common = np.mean(est.theta[ob.OFFSET] - th[ob.OFFSET])
    assert np.abs(est.theta[ob.OFFSET] - th[ob.OFFSET] - common).max() < D(1e-3)


@pytest.mark.slow
def test_fit_with_noise_is_within_its_own_uncertainty(model):
    """0.01 deg per axis of IMU noise (about a second of MPU-6050 averaging) and the knees'
    random stop points inside their dead bands (the fit's noise model counts both)."""
    errors = []
    for seed in range(6):
        th = truth_vector(10 + seed)
        est = es.estimate(model, synthetic(model, th, noise_deg=0.01, seed=seed, stop_points=True))
        errors.append((est.theta[:th.size] - th) / est.fit_sigma[:th.size])
        # 44 residuals; the stroke's two ends each take two of them for their own floor tilt
        # (the rms is over the other 40), and ~20 parameters the data determine take more
        # (the rest held by their priors)
        assert est.own_floors == 2
        assert 0.6 < est.rms_residual < 1.3
        assert np.all(np.abs(est.theta[ob.LEVEL] - th[ob.LEVEL]) < 3.5 * est.fit_sigma[ob.LEVEL])
    z = np.array(errors)[:, :ob.OFFSET.start]  # level and gains
    assert np.sqrt(np.mean(z ** 2)) < 1.6  # the stated 1 sigma is honest


@pytest.mark.slow
def test_five_legged_poses_make_the_middle_pair_and_the_warp_observable(model):
    """Feet on six-leg planes alone cannot see the middle legs' offsets moving together nor the
    alternating gain 'warp': the fit names them; the five-leg poses remove both."""
    six_only = pl.plan(model)
    assert all(all(p.support) for p in six_only)
    est = es.estimate(model, synthetic(model, truth_vector(5), noise_deg=0.01, poses=six_only),
                      stop_point_noise=False)
    text = " | ".join(est.unobserved)
    assert "knee_offset_1" in text and "knee_offset_4" in text
    assert "knee_gain_1" in text and "knee_gain_4" in text
    # the measurement model's question only: the reference's own servos cannot carry the body
    # on five legs, so its plan leaves these out (hexopt.calibration.knee_load)
    five = pl.plan(model, planes=pl.PLANES + pl.FIVE_LEGGED, knee_load=False)
    full = es.estimate(model, synthetic(model, truth_vector(5), noise_deg=0.01, poses=five),
                       stop_point_noise=False)
    gains = [ob.GAIN.start + 1, ob.GAIN.start + 4]
    assert np.all(full.sigma[gains] < 0.5 * est.sigma[gains])
    # the middle offsets less so: a lifted leg's tilt also carries the other feet's height and
    # linkage errors (the fit's priors on those stay), 0.53-0.54 of the six-leg σ here
    offsets = [ob.OFFSET.start + 1, ob.OFFSET.start + 4]
    assert np.all(full.sigma[offsets] < 0.6 * est.sigma[offsets])


@pytest.mark.slow
def test_feet_heights_that_tilt_the_body_are_read_as_level_reference_within_its_sigma(model):
    """Left feet 0.3 mm low, right feet 0.3 mm high (hip holes drilled to tolerance): the body
    stands tilted over its feet in every pose and at both headings, exactly as a level
    reference would read. No tilt measurement separates them — the fit takes most of it into
    the level reference — and the stated 1σ of the level reference covers it."""
    th = truth_vector(7)
    th[ob.FOOT_HEIGHT] = np.array([-1, -1, -1, 1, 1, 1]) * 0.3e-3
    knees, hips = model.stance()
    flat = np.array(ob.nominal_parameters())
    tilted = flat.copy()
    tilted[ob.FOOT_HEIGHT] = th[ob.FOOT_HEIGHT]
    body_roll = (ob.predicted_reading(model, knees, hips, 0.0, list(tilted))[0]
                 - ob.predicted_reading(model, knees, hips, 0.0, list(flat))[0])
    assert abs(body_roll) > D(0.05)
    est = es.estimate(model, synthetic(model, th, noise_deg=0.002, seed=3), stop_point_noise=False)
    err = est.theta[ob.LEVEL] - th[ob.LEVEL]
    assert abs(err[0]) > 0.5 * abs(body_roll)  # not separated from the level reference
    assert abs(err[0]) < 3 * est.fit_sigma[ob.LEVEL][0]  # and the stated 1σ says so
    assert est.fit_sigma[ob.LEVEL][0] > 0.5 * abs(body_roll)


@pytest.mark.parametrize("heading", [0.0, math.pi, 0.7], ids=["0", "180", "40deg"])
def test_stand_reading_matches_an_independent_construction(model, heading):
    """The body on a stand: the plate's normal (body axes) is the stand's top normal, whatever
    the legs; built by NumPy's rotation_between and the paper's eqs. 1-2 in tilt, against the
    model's symbolic-capable float path."""
    th = truth_vector(3)
    th[ob.STAND_SLOPE] = np.radians([0.4, -0.7])
    th[ob.PLATE] = np.radians([0.03, -0.02])
    th[ob.IMU_SCALE] = [0.02, -0.01, 0.015, -0.02]
    c, s_ = math.cos(heading), math.sin(heading)
    sx, sy = th[ob.STAND_SLOPE]
    up_stand = np.array([c * sx + s_ * sy, -s_ * sx + c * sy, math.sqrt(1 - sx * sx - sy * sy)])
    plate = np.array([*th[ob.PLATE], math.sqrt(1 - th[ob.PLATE] @ th[ob.PLATE])])
    up_body = tilt.rotation_between(tilt.Z, plate) @ up_stand
    r, p = tilt.paper_roll_pitch(model.imu_rotation.T @ up_body)
    E = np.array(th[ob.IMU_SCALE]).reshape(2, 2)
    expected = np.array([r, p]) + E @ [r, p] + th[ob.LEVEL]
    np.testing.assert_allclose(ob.stand_reading(model, heading, list(th)), expected, atol=1e-12)
    # the knees play no part; the plate's tilt does
    moved = th.copy()
    moved[ob.OFFSET] += D(2.0)
    assert ob.stand_reading(model, heading, list(moved)) == ob.stand_reading(model, heading, list(th))
    flat = th.copy()
    flat[ob.PLATE] = 0.0
    assert np.abs(np.subtract(ob.stand_reading(model, heading, list(flat)),
                              ob.stand_reading(model, heading, list(th)))).max() > D(0.015)


def stand_measurements(model, theta, noise_deg, seed):
    """The stand step's two readings of a robot with parameters ``theta``."""
    rng = np.random.default_rng(seed)
    knees, hips = model.stance()
    out = []
    for heading in pl.HEADINGS:
        r, q = ob.stand_reading(model, heading, list(theta))
        out.append(es.Measurement(knees, hips, heading, r + rng.normal(0, D(noise_deg)),
                                  q + rng.normal(0, D(noise_deg)), D(noise_deg), (False,) * 6,
                                  on_stand=True))
    return out


@pytest.mark.slow
def test_the_stand_separates_the_feet_heights_from_the_level_reference(model):
    """The case above with the stand step added: on the stand the feet play no part, so the
    level reference comes out within the plate's tolerance of the truth while the feet's
    tilt stays in the feet's height errors; its 1σ shrinks to about that tolerance."""
    th = truth_vector(7)
    th[ob.FOOT_HEIGHT] = np.array([-1, -1, -1, 1, 1, 1]) * 0.3e-3
    th[ob.STAND_SLOPE] = np.radians([0.5, -0.3])
    th[ob.PLATE] = np.radians([0.02, -0.01])
    feet_only = es.estimate(model, synthetic(model, th, noise_deg=0.002, seed=3), stop_point_noise=False)
    both = es.estimate(model, synthetic(model, th, noise_deg=0.002, seed=3)
                       + stand_measurements(model, th, 0.01, seed=4), stop_point_noise=False)
    err_feet = np.abs(feet_only.theta[ob.LEVEL] - th[ob.LEVEL])
    err_both = np.abs(both.theta[ob.LEVEL] - th[ob.LEVEL])
    assert err_feet[0] > D(0.05)
    assert np.all(err_both < D(0.03)) and err_both[0] < 0.3 * err_feet[0]
    assert np.all(both.fit_sigma[ob.LEVEL] < D(0.04)) and np.all(both.fit_sigma[ob.LEVEL] < 0.3 * feet_only.fit_sigma[ob.LEVEL])
    assert np.all(err_both < 3 * both.fit_sigma[ob.LEVEL])


def test_no_measurements_is_an_error(model):
    with pytest.raises(es.CalibrationError, match="no calibration measurements"):
        es.estimate(model, [])


# -- the file and what it corrects ------------------------------------------------------------

_ESTIMATES: dict = {}  # (model, seed) -> the fit of its noise-free synthetic measurements


def make_calibration(model, seed=4):
    """A fresh calibration of robot ``seed`` and its truth; the fit (deterministic: no noise,
    seeded truth) is made once per model and seed, the calibration built anew each call."""
    th = truth_vector(seed)
    key = (model.sha256, seed)
    if key not in _ESTIMATES:
        _ESTIMATES[key] = es.estimate(model, synthetic(model, th))
    return calibration_from(model, _ESTIMATES[key], temperature_c=31.5, method="test"), th


def test_file_round_trip(model, tmp_path):
    cal, _ = make_calibration(model)
    path = tmp_path / "cal.toml"
    cal.write(path)
    back = read(path, model)
    assert back.model_sha256 == model.sha256 and back.temperature_c == pytest.approx(31.5)
    for leg in model.leg_names:
        assert back.knee_gain[leg] == pytest.approx(cal.knee_gain[leg], abs=1e-6)
        assert back.knee_offset[leg] == pytest.approx(cal.knee_offset[leg], abs=D(1e-5))
    assert back.imu_level == pytest.approx(cal.imu_level, abs=D(1e-5))
    assert cal.imu_tilt_sensitivity is not None
    assert back.imu_tilt_sensitivity == pytest.approx(cal.imu_tilt_sensitivity, abs=1e-6)


def test_a_calibration_for_another_model_is_refused(model, model_text, tmp_path):
    cal, _ = make_calibration(model)
    path = tmp_path / "cal.toml"
    cal.write(path)
    other = tmp_path / "other.toml"
    other.write_text(model_text + "\n# another robot\n")
    with pytest.raises(CalibrationFileError, match="made for model 'paper_hexapod'.*run hexopt calibrate again"):
        read(path, hexopt.load_model(other))


@pytest.mark.parametrize("old,new,match", [
    ("[joints.LF.knee]\ngain = 1.", "[joints.LF.knee]\ngain = 3.", r"joints\.LF\.knee\.gain = 3"),
    ("\noffset_deg = ", "\n# offset_deg = ", r"joints\.LF\.knee\.offset_deg is missing"),
    ("level_roll_deg = ", "level_roll_deg = nan #", "imu.level_roll_deg: expected a finite number"),
    ("model_name", "# model_name", "model_name: expected a string"),
    ("tilt_sensitivity = [", "tilt_sensitivity = [0.5, 0, 0, 0] # [", "imu.tilt_sensitivity = .*an entry beyond"),
    ("tilt_sensitivity = [", "tilt_sensitivity = [[0.0], ", "imu.tilt_sensitivity: expected 4 numbers"),
], ids=["gain-out-of-range", "missing-entry-key", "nan", "missing-key", "sensitivity-too-big",
        "sensitivity-shape"])
def test_malformed_files_name_the_key(model, tmp_path, old, new, match):
    cal, _ = make_calibration(model)
    text = cal.to_toml()
    assert old in text
    path = tmp_path / "cal.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(CalibrationFileError, match=match):
        read(path, model)


def test_corrected_servo_map_commands_the_angle_the_joint_really_takes(model):
    """A servo whose actual angle is n + o + g (cmd - n): the corrected calibration's pulse for
    an angle makes the servo take exactly that angle."""
    cal, th = make_calibration(model)
    corrected, _ = cal.apply(model)
    assert corrected.sha256 == model.sha256  # the compiled solver still matches
    for i, leg in enumerate(model.legs):
        nominal, new = leg.knee_servo, corrected.legs[i].knee_servo
        for want in np.radians([45.0, 60.0, 75.0]):
            cmd = float(nominal.angle_rad(new.pulse_us(want)))   # what the nominal map reads it as
            actual = nominal.neutral_angle + th[ob.OFFSET][i] + th[ob.GAIN][i] * (cmd - nominal.neutral_angle)
            fit_error = (abs(cal.knee_offset[leg.name] - th[ob.OFFSET][i])
                         + abs(cal.knee_gain[leg.name] - th[ob.GAIN][i]) * abs(cmd - nominal.neutral_angle))
            assert actual == pytest.approx(want, abs=1e-9 + fit_error)


def test_limits_shrink_when_the_calibrated_servo_cannot_reach_them(model):
    cal, _ = make_calibration(model)
    big = dataclasses.replace(cal, knee_gain={**cal.knee_gain, "LF": 0.85})
    corrected, notes = big.apply(model)
    lo, hi = corrected.knee_limits("LF")
    assert (lo, hi) != model.knee_limits("LF")
    assert any(n.startswith("LF.knee: limits shrink") for n in notes)
    c = corrected.leg("LF").knee_servo
    for a in (lo, hi):
        assert c.min_us - 1e-6 <= c.pulse_us(a) <= c.max_us + 1e-6


def test_imu_correction_maps_the_level_reading_onto_a_perfect_imu(model):
    cal, _ = make_calibration(model)
    C = cal.imu_correction(model)
    r, p = cal.imu_level
    u0 = np.array([math.sin(r), math.sin(p), math.sqrt(1 - math.sin(r) ** 2 - math.sin(p) ** 2)])
    assert tilt.paper_roll_pitch(u0) == pytest.approx((r, p), abs=1e-12)
    assert C @ u0 == pytest.approx(model.imu_rotation.T @ tilt.Z, abs=1e-12)


@pytest.mark.parametrize("roll_deg,pitch_deg", [(5.0, -3.0), (-1.0, 7.0), (0.3, 0.2)],
                         ids=["5,-3", "-1,7", "small"])
def test_imu_correction_undoes_the_tilt_sensitivity(model, roll_deg, pitch_deg):
    """What the measurement model says the IMU reads — (I + E) × the true paper roll and pitch +
    the level reference — comes back as the true roll and pitch through imu_correction, to its
    linearisation (a rotation for the reference, a scale of x and y against z for E: 0.005 deg
    at 5 deg here, against 0.1-0.2 deg that E moves), and not without E."""
    from hexopt.calibration.file import Calibration
    from hexopt.levelling.attitude import up_from_paper_roll_pitch

    th = np.array(ob.nominal_parameters())
    th[ob.LEVEL] = np.radians([1.2, -0.8])
    th[ob.IMU_SCALE] = [0.025, -0.012, 0.01, -0.02]
    truth = np.radians([roll_deg, pitch_deg])
    read_ = truth + np.reshape(th[ob.IMU_SCALE], (2, 2)) @ truth + th[ob.LEVEL]
    cal, _ = make_calibration(model)
    cal = dataclasses.replace(cal, imu_level=tuple(th[ob.LEVEL]), imu_tilt_sensitivity=tuple(th[ob.IMU_SCALE]))
    raw = up_from_paper_roll_pitch(*read_)
    back = tilt.paper_roll_pitch(cal.imu_correction(model) @ raw)
    np.testing.assert_allclose(back, truth, atol=D(0.01))
    plain = dataclasses.replace(cal, imu_tilt_sensitivity=None)
    off = np.subtract(tilt.paper_roll_pitch(plain.imu_correction(model) @ raw), truth)
    if max(abs(roll_deg), abs(pitch_deg)) > 1:
        assert np.abs(off).max() > D(0.05)
    assert isinstance(cal, Calibration)


def test_temperature_warning(model):
    cal, _ = make_calibration(model)
    assert cal.temperature_note(33.0) is None
    assert "from the calibration's 31.5 C" in cal.temperature_note(45.0)
    # 0.5 mg/C (datasheet: 35 mg over 0-70 C): 2 C is 0.057 deg, beyond half a +-0.035 band,
    # within half a +-0.3 band
    assert math.degrees(cal.reference_drift_bound(33.5)) == pytest.approx(math.degrees(math.atan(1e-3)), rel=1e-9)
    assert cal.temperature_note(33.5, math.radians(0.3)) is None
    note = cal.temperature_note(33.5, math.radians(0.035))
    assert "0.057 deg" in note and "more than half the +-0.035 deg band" in note


def test_the_compliance_the_plan_barely_sees_is_named_unobserved(model):
    """The planned six-foot poses load the feet almost equally: the compliance's posterior stays
    near its prior (0.90 of it here), and the fit says so in ``unobserved`` (the sag aim then
    works with about the model's servos' figure). Five-legged poses, which shift a leg's load to
    the others, pin it (0.26 of the prior, 3.8 against the truth's 3.7 rad/m) and it is not named."""
    th = truth_vector(3)
    k = ob.COMPLIANCE
    prior_sigma = es.prior(model)[1][k]
    six = es.estimate(model, synthetic(model, th, noise_deg=0.01, seed=1, stop_points=True))
    assert six.sigma[k] > es.UNOBSERVED_RATIO * prior_sigma
    assert [u for u in six.unobserved if u.startswith("compliance (its posterior sigma 0.")] != []
    five = pl.plan(model, planes=pl.PLANES + pl.FIVE_LEGGED, knee_load=False)
    est = es.estimate(model, synthetic(model, th, noise_deg=0.01, seed=1, poses=five, stop_points=True))
    assert est.sigma[k] < 0.3 * prior_sigma and abs(est.theta[k] - th[k]) < 2 * est.sigma[k]
    assert not [u for u in est.unobserved if u.startswith("compliance")]


@pytest.mark.parametrize("turn_deg, shift_mm", [(0.0, 0.0), (7.0, 0.0), (-3.0, 25.0)])
def test_feet_the_body_moves_over_do_not_slide(turn_deg, shift_mm):
    """A rigid horizontal turn and shift of the feet is no slide; spreading six feet on a
    circle radially by d slides each foot d, whatever the turn and shift on top."""
    ang = np.radians([30, 90, 150, 210, 270, 330])
    a = 0.2 * np.c_[np.cos(ang), np.sin(ang)] + [0.01, -0.02]
    c, s = math.cos(math.radians(turn_deg)), math.sin(math.radians(turn_deg))
    R = np.array([[c, -s], [s, c]])
    moved = a @ R.T + [1e-3 * shift_mm, 0.0]
    assert es._slide(a, moved) < 1e-12
    centre = a.mean(axis=0)
    spread = centre + (a - centre) * (1 + 0.004 / np.linalg.norm(a - centre, axis=1))[:, None]
    assert es._slide(a, spread @ R.T + [1e-3 * shift_mm, 0.0]) == pytest.approx(0.004, abs=1e-9)


def test_the_stroke_ends_stand_on_floors_of_their_own(model):
    """The plan's mid-stroke poses keep the first pose's floor (their feet move under 1 mm);
    each stroke end (7.5-8 mm) gets its own, shared by its two headings; the stand none."""
    ms = synthetic(model, truth_vector(1))
    stand = dataclasses.replace(ms[0], on_stand=True)
    floors = es.pose_floors(model, [stand] + ms)
    heights = [p.height_fraction for p in pl.plan(model)]
    ends = [i for i, h in enumerate(heights) if abs(h - 0.5) > 0.2]
    assert floors[0] is None and len(ends) == 2
    per_heading = [floors[1:1 + len(heights)], floors[1 + len(heights):]]
    assert per_heading[0] == per_heading[1]
    assert sorted(per_heading[0][i] for i in ends) == [1, 2]
    assert all(g == 0 for i, g in enumerate(per_heading[0]) if i not in ends)


@pytest.mark.slow
def test_a_bump_under_the_stroke_ends_is_the_floors_not_the_robots(model, monkeypatch):
    """Readings of a robot whose stroke-end poses stand 0.15 deg tilted on their patches of
    floor (a tilt that turns with the heading, as the reversal sees a floor): the fit with the
    poses' own floors describes them and recovers the level reference and gains within their
    sigma; one floor for every pose cannot (its rms above the gate)."""
    th = truth_vector(12)
    ms = synthetic(model, th, noise_deg=0.01, seed=3)
    heights = [p.height_fraction for p in pl.plan(model)] * 2
    # each end's patch of floor tilted its own way, in the frame of heading 0
    tilt = {"extended": np.radians([0.12, -0.09]), "retracted": np.radians([0.09, 0.12])}
    bumped = []
    for m, h in zip(ms, heights):
        if abs(h - 0.5) > 0.2:
            x, y = tilt["extended" if h < 0.5 else "retracted"]
            c, s = math.cos(m.heading), math.sin(m.heading)  # as the robot turned by the heading sees it
            m = dataclasses.replace(m, roll=m.roll + c * x + s * y, pitch=m.pitch - s * x + c * y)
        bumped.append(m)
    est = es.estimate(model, bumped, stop_point_noise=False)
    assert est.own_floors == 2 and est.rms_residual < 1.5
    assert np.all(np.abs(est.theta[ob.LEVEL] - th[ob.LEVEL]) < 3 * est.fit_sigma[ob.LEVEL])
    assert np.all(np.abs(est.theta[ob.GAIN] - th[ob.GAIN]) < 3 * est.fit_sigma[ob.GAIN])
    monkeypatch.setattr(es, "FOOTPRINT_SLIDE_M", 1.0)  # every pose on the first floor
    one = es.estimate(model, bumped, stop_point_noise=False)
    assert one.own_floors == 0 and one.rms_residual > es.RESIDUAL_GATE
