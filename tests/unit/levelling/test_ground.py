"""The ground estimate (hexopt.levelling.ground): the slope under the feet and the robot's
heading from uphill, against closed forms built independently with rotation matrices, as
properties, and against the twin's truth (its --slope and --yaw).

The tests that run the twin are in tests/twin/test_ground_twin.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexopt.levelling.ground import (YAW_MIN_INCLINATION_DEG, estimate_ground, feet_normal,
                                     ground_from_normal)
from hexopt.robot import kinematics as kin


# -- an independent construction: rotations written out, no hexopt.robot.tilt --------------------

def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot(axis, angle):
    """Rotation about ``axis`` by ``angle``: cos·I + sin·[k]× + (1 − cos)·k kᵀ."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    return (math.cos(angle) * np.eye(3) + math.sin(angle) * np.cross(np.eye(3), k)
            + (1 - math.cos(angle)) * np.outer(k, k))


def z_from(n):
    """The rotation about the horizontal axis n × z taking unit ``n`` onto z (by its angle)."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    axis = np.cross(n, [0.0, 0.0, 1.0])
    s = np.linalg.norm(axis)
    if s < 1e-15:
        return np.eye(3)
    return rot(axis, math.atan2(s, n[2]))


def wrap_deg(a):
    return (a + 180.0) % 360.0 - 180.0


def test_rot_is_a_right_handed_rotation():
    """The test's own helper: 90° about z takes x to y; about x takes y to z."""
    assert rot([0, 0, 1], math.pi / 2) @ [1, 0, 0] == pytest.approx([0, 1, 0], abs=1e-15)
    assert rot([1, 0, 0], math.pi / 2) @ [0, 1, 0] == pytest.approx([0, 0, 1], abs=1e-15)
    assert z_from([math.sin(0.3), 0, math.cos(0.3)]) @ [math.sin(0.3), 0, math.cos(0.3)] == \
        pytest.approx([0, 0, 1], abs=1e-15)


@pytest.mark.parametrize("inclination_deg,yaw_deg", [(3.0, 0.0), (7.6, -57.6), (7.6, -13.7),
                                                     (10.0, 90.0), (12.0, 150.0), (5.0, -120.0),
                                                     (20.0, 180.0)],
                         ids=["3-facing-uphill", "fig7", "fig8", "10-uphill-right", "12-150",
                              "5-minus120", "20-downhill"])
def test_heading_of_a_body_parallel_to_the_ground(inclination_deg, yaw_deg):
    """A body whose feet plane is its own x-y plane, on a slope whose uphill direction and
    the body's heading are placed in the world independently: the heading is body x, the
    uphill direction the ground plane's steepest ascent; yaw = their signed angle about the
    ground normal, counter-clockwise from above."""
    i, psi = math.radians(inclination_deg), math.radians(yaw_deg)
    uphill_azimuth = math.radians(37.0)  # anywhere in the world: only the difference counts
    uphill = np.array([math.cos(uphill_azimuth) * math.cos(i), math.sin(uphill_azimuth) * math.cos(i),
                       math.sin(i)])
    n_w = np.array([-math.sin(i) * math.cos(uphill_azimuth), -math.sin(i) * math.sin(uphill_azimuth),
                    math.cos(i)])
    assert uphill @ n_w == pytest.approx(0.0, abs=1e-15)
    heading = rot(n_w, psi) @ uphill                     # body x: yaw CCW from uphill
    R_wb = np.column_stack([heading, np.cross(n_w, heading), n_w])  # body z = ground normal
    assert np.linalg.det(R_wb) == pytest.approx(1.0)
    up_body = R_wb.T @ [0.0, 0.0, 1.0]
    g = ground_from_normal([0.0, 0.0, 1.0], up_body)
    assert g.inclination_deg == pytest.approx(inclination_deg, abs=1e-12)
    assert wrap_deg(g.yaw_deg - yaw_deg) == pytest.approx(0.0, abs=1e-10)


def test_the_readme_signs():
    """README: yaw 0 facing uphill (nose up: up has +x in the body), 90° uphill on the robot's
    right (the right side is up: up has -y)."""
    s = math.sin(math.radians(5.0))
    assert ground_from_normal([0, 0, 1], [s, 0, 1]).yaw_deg == pytest.approx(0.0, abs=1e-12)
    assert ground_from_normal([0, 0, 1], [0, -s, 1]).yaw_deg == pytest.approx(90.0)
    assert ground_from_normal([0, 0, 1], [0, s, 1]).yaw_deg == pytest.approx(-90.0)
    assert abs(ground_from_normal([0, 0, 1], [-s, 0, 1]).yaw_deg) == pytest.approx(180.0)


KNEES = st.lists(st.floats(math.radians(37.0), math.radians(86.0)), min_size=6, max_size=6)


@settings(max_examples=60, deadline=None)
@given(knees=KNEES, inclination=st.floats(1.5, 25.0), yaw=st.floats(-179.0, 179.0))
def test_recovers_the_twin_placement_from_any_pose(model, knees, inclination, yaw):
    """The twin's placement (hexopt/sim/mjcf.py), written out: world_from_body = Rz(-yaw)
    Ry(-i) Rz(yaw) R(n_feet -> z), for feet from the kinematics at random knees (a foot plane
    tilted in the body). The feet then lie on the world's slope, and the estimate returns
    (i, yaw) from the joint angles and up alone."""
    _, hips = model.stance()
    i, psi = math.radians(inclination), math.radians(yaw)
    tips = kin.feet(model, knees, hips)
    n_b = np.linalg.svd(tips - tips.mean(axis=0))[2][-1]
    n_b = n_b if n_b[2] > 0 else -n_b
    R_wb = rz(-psi) @ ry(-i) @ rz(psi) @ z_from(n_b)
    n_w = rz(-psi) @ ry(-i) @ [0.0, 0.0, 1.0]  # the slope's normal in the world
    assert R_wb @ n_b == pytest.approx(n_w, abs=1e-12)
    up = R_wb.T @ [0.0, 0.0, 1.0]
    g = estimate_ground(model, knees, hips, up)
    assert g.inclination_deg == pytest.approx(inclination, abs=1e-9)
    assert wrap_deg(g.yaw_deg - yaw) == pytest.approx(0.0, abs=1e-7)


UNIT = st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4))


@settings(max_examples=80, deadline=None)
@given(n=UNIT, u=UNIT, turn=st.floats(-math.pi, math.pi), scale=st.floats(0.01, 100.0))
def test_properties(n, u, turn, scale):
    """Inclination and yaw do not depend on the vectors' lengths; mirroring the robot left to
    right (y -> -y) mirrors the yaw; turning the body by δ about the ground normal keeps the
    inclination and turns the yaw by δ."""
    n_b = np.array([n[0], n[1], 1.0])
    up = np.array([u[0], u[1], 1.0])
    g = ground_from_normal(n_b, up)
    s = ground_from_normal(scale * n_b, up / scale)
    assert s.inclination == pytest.approx(g.inclination, abs=1e-12)
    if math.isnan(g.yaw):
        assert g.inclination_deg < YAW_MIN_INCLINATION_DEG and math.isnan(s.yaw)
        return
    assert wrap_deg(math.degrees(s.yaw - g.yaw)) == pytest.approx(0.0, abs=1e-9)
    m = ground_from_normal(n_b * [1, -1, 1], up * [1, -1, 1])
    assert wrap_deg(m.yaw_deg + g.yaw_deg) == pytest.approx(0.0, abs=1e-8)
    # the body turned by δ about the ground normal: world-fixed vectors turn by -δ in the body
    nu = n_b / np.linalg.norm(n_b)
    turned = ground_from_normal(nu, rot(nu, -turn) @ up)
    assert turned.inclination == pytest.approx(g.inclination, abs=1e-12)
    assert wrap_deg(turned.yaw_deg - g.yaw_deg - math.degrees(turn)) == pytest.approx(0.0, abs=1e-7)


@pytest.mark.parametrize("inclination_deg,defined", [(0.0, False), (0.99, False), (1.0, True), (4.0, True)],
                         ids=["level", "just-below", "at-threshold", "sloped"])
def test_yaw_is_undefined_on_flat_ground(inclination_deg, defined):
    t = math.radians(inclination_deg)
    g = ground_from_normal([0, 0, 1], [math.sin(t), 0, math.cos(t)])
    assert g.inclination_deg == pytest.approx(inclination_deg, abs=1e-12)
    assert math.isnan(g.yaw) is (not defined)
    assert (g.yaw_deg is None) is (not defined)


@pytest.mark.parametrize("normal,up,fragment", [
    ([0, 0, 1], [0, 0, 0], "up: zero vector"),
    ([0, 0, 1], [0, float("nan"), 1], "up: expected 3 finite"),
    ([0, 0], [0, 0, 1], "feet_normal: expected 3 finite"),
    ([0, 0, 1], [0, 0, -1], "not standing on its feet"),
], ids=["zero-up", "nan-up", "short-normal", "upside-down"])
def test_bad_input(normal, up, fragment):
    with pytest.raises(ValueError, match=fragment):
        ground_from_normal(normal, up)


def test_stance_subsets(model):
    """Five feet (one lifted) give the plane of those five; fewer than three is refused."""
    knees, hips = model.stance()
    knees = knees.copy()
    knees[0] = math.radians(80.0)  # LF up: its foot is off the plane of the other five
    five = np.array([False, True, True, True, True, True])
    assert feet_normal(model, knees, hips, five) == pytest.approx([0, 0, 1], abs=1e-12)
    assert abs(feet_normal(model, knees, hips)[0]) > 1e-3  # with LF, the plane tilts
    with pytest.raises(ValueError, match="at least 3 feet"):
        feet_normal(model, knees, hips, [True, True, False, False, False, False])


# -- against the twin's truth ------------------------------------------------------------------

TWIN_CASES = [pytest.param(3.0, 30.0, id="3deg-yaw30"), pytest.param(6.0, -57.6, id="6deg-fig7"),
              pytest.param(9.5, 95.0, id="9.5deg-yaw95")]


# -- hexopt imu --ground -----------------------------------------------------------------------

def _imu_ground(model, argv, up_body, port_factory=None):
    """``hexopt imu`` on an emulated MPU-6050 reading ``up_body`` (through the model's mounting)."""
    import argparse
    import io

    from hexopt.cli.drivers import add_imu_parser
    from hexopt.emulators import ManualClock, Mpu6050Emulator

    clock = ManualClock()
    force = model.imu_rotation.T @ (np.asarray(up_body) / np.linalg.norm(up_body)) * 9.80665
    emu = Mpu6050Emulator(lambda t: (force, np.zeros(3)), clock=clock, accel_noise_std_m_s2=2 * 9.80665 / 16384,
                          gyro_noise_std_rad_s=math.radians(2 / 131), seed=1)
    parser = argparse.ArgumentParser(prog="hexopt")
    add_imu_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["imu", *argv])
    out, err = io.StringIO(), io.StringIO()
    code = args.func(args, bus_factory=lambda n: emu, clock=clock, out=out, err=err,
                     model_loader=lambda p: model, port_factory=port_factory)
    return code, out.getvalue(), err.getvalue()


def _number(line, key):
    import re

    return float(re.search(rf"{key}\s+([-+0-9.]+)", line).group(1))


def test_imu_ground_on_the_stance(model):
    """Standing in the model's stance on a 6° slope at yaw 40°: each line carries the slope,
    the yaw and the margin of that pose."""
    from hexopt.robot import tilt
    from hexopt.levelling.stability import stability_margin

    knees, hips = model.stance()
    up = tilt.up_on_slope(math.radians(6.0), math.radians(40.0), feet_normal(model, knees, hips))
    code, out, err = _imu_ground(model, ["--model", "m.toml", "--ground", "--count", "3"], up)
    assert code == 0 and err == "", err
    lines = out.splitlines()
    assert "[stance]" in lines[0]
    last = lines[-1]
    assert _number(last, "ground") == pytest.approx(6.0, abs=0.05)
    assert _number(last, "yaw") == pytest.approx(40.0, abs=1.0)
    assert _number(last, "margin") == pytest.approx(stability_margin(model, knees, hips, up).margin_mm, abs=0.5)


def test_imu_ground_of_a_3dof_robot_from_its_feet():
    """A 3-DOF robot in its stance on a 6° slope at yaw 40°: the ground is the plane of its
    feet under gravity-up, the margin their support polygon's (computed here from the feet)."""
    from hexopt.levelling.serial_path import feet_of
    from hexopt.levelling.stability import support_margin
    from hexopt.robot import tilt
    from hexopt.robot.model import load_model

    from conftest import ROOT

    freenove = load_model(ROOT / "models" / "freenove_big_hexapod.toml")
    feet = feet_of(freenove, np.array([leg.stance for leg in freenove.legs]))
    up = tilt.up_on_slope(math.radians(6.0), math.radians(40.0), tilt.fit_plane(feet)[0])
    code, out, err = _imu_ground(freenove, ["--model", "m.toml", "--ground", "--count", "3"], up)
    assert code == 0 and err == "", err
    last = out.splitlines()[-1]
    assert _number(last, "ground") == pytest.approx(6.0, abs=0.05)
    assert _number(last, "yaw") == pytest.approx(40.0, abs=1.0)
    assert _number(last, "margin") == pytest.approx(
        support_margin(feet, freenove.com, up, freenove.leg_names).margin_mm, abs=0.5)


def test_imu_ground_reads_the_pose_from_the_maestro(model):
    """With --port the pose is the Maestro's (Get Position through the servo calibrations):
    a pose with the left legs retracted and the right ones extended is not the stance, and
    the slope printed is that pose's; a channel sending no pulse is one error line naming the
    joint."""
    from hexopt.emulators import MaestroEmulator, ManualClock, PtyMaestroServer
    from hexopt.robot import tilt
    from hexopt.servo import Maestro, ServoMap

    knees, hips = model.stance()
    knees = knees.copy()
    knees[:3] = math.radians(80.0)  # the left feet up: the feet plane rolls by ~7 deg
    knees[3:] = math.radians(42.0)
    up = tilt.up_on_slope(math.radians(5.0), math.radians(-100.0), feet_normal(model, knees, hips))
    pulses = ServoMap.from_model(model).pulses_us(knees, hips)
    emu = MaestroEmulator(12, clock=ManualClock(), initial_us=pulses)
    with PtyMaestroServer(emu) as server:
        code, out, err = _imu_ground(model, ["--model", "m.toml", "--ground", "--port", server.port_path,
                                             "--count", "2"], up,
                                     port_factory=lambda port, timeout: Maestro(port, timeout=timeout))
    assert code == 0 and err == "", err
    last = out.splitlines()[-1]
    assert _number(last, "ground") == pytest.approx(5.0, abs=0.05)
    assert _number(last, "yaw") == pytest.approx(-100.0, abs=1.0)
    stance_estimate = estimate_ground(model, *model.stance(), up)
    assert abs(wrap_deg(stance_estimate.yaw_deg + 100.0)) > 30.0  # the stance would have been wrong

    emu = MaestroEmulator(12, clock=ManualClock(), initial_us={**pulses, 3: 0})  # LM knee off
    with PtyMaestroServer(emu) as server:
        code, out, err = _imu_ground(model, ["--model", "m.toml", "--ground", "--port", server.port_path,
                                             "--count", "2"], up,
                                     port_factory=lambda port, timeout: Maestro(port, timeout=timeout))
    assert code == 2 and err.startswith("error: LM.knee: Maestro channel 3 sends no pulse"), err
    assert err.count("\n") == 1


@pytest.mark.parametrize("argv,fragment", [(["--ground"], "--ground needs --model"),
                                           (["--port", "/dev/null"], "--port and --calibration are only used with --ground")],
                         ids=["no-model", "port-without-ground"])
def test_imu_ground_arguments(model, argv, fragment):
    code, _, err = _imu_ground(model, argv + ["--count", "1"], [0, 0, 1])
    assert code == 2 and fragment in err and err.count("\n") == 1


def test_imu_ground_with_the_calibration(model, tmp_path):
    """--calibration: an IMU that reads 1.5° of roll on a level body (its level reference) —
    the calibration's correction takes the raw reading back, and the slope printed is the
    true one; without it the estimate is off by about the level error; a calibration made for
    another model file is one error line."""
    from hexopt.calibration.file import Calibration
    from hexopt.robot import tilt

    names = model.leg_names
    cal = Calibration(model_sha256=model.sha256, model_name=model.name, date="2026-12-16T00:00:00+00:00",
                      method="test", temperature_c=25.0, imu_level=(math.radians(1.5), 0.0),
                      imu_level_sigma=(0.0, 0.0), knee_gain=dict.fromkeys(names, 1.0),
                      knee_gain_sigma=dict.fromkeys(names, 0.0), knee_offset=dict.fromkeys(names, 0.0),
                      knee_offset_sigma=dict.fromkeys(names, 0.0))
    path = tmp_path / "cal.toml"
    cal.write(path)
    knees, hips = model.stance()
    up_true = tilt.up_on_slope(math.radians(6.0), math.radians(150.0), feet_normal(model, knees, hips))
    C = cal.imu_correction(model)
    raw_up_body = model.imu_rotation @ (C.T @ (model.imu_rotation.T @ up_true))  # what the IMU reads
    code, out, err = _imu_ground(model, ["--model", "m.toml", "--ground", "--calibration", str(path),
                                         "--count", "2"], raw_up_body)
    assert code == 0 and err == "" and "calibration" in out.splitlines()[0], err
    assert _number(out.splitlines()[-1], "ground") == pytest.approx(6.0, abs=0.05)
    assert _number(out.splitlines()[-1], "yaw") == pytest.approx(150.0, abs=1.0)
    code, out, err = _imu_ground(model, ["--model", "m.toml", "--ground", "--count", "2"], raw_up_body)
    assert abs(_number(out.splitlines()[-1], "ground") - 6.0) > 0.5  # uncorrected: off
    other = path.read_text().replace(model.sha256, "0" * 64)
    path.write_text(other)
    code, out, err = _imu_ground(model, ["--model", "m.toml", "--ground", "--calibration", str(path),
                                         "--count", "1"], raw_up_body)
    assert code == 2 and "made for model" in err and err.count("\n") == 1, err
