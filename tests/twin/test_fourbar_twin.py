"""The four-bar D-F-G-E closed as built in the twin (FD != EG): MuJoCo's loop, solved by its
own constraint, puts each tip where the NumPy construction (hexopt.robot.fourbar) says and
not where the parallelogram would; a validation-family robot stands on a slope with its
loops closed; the standard family's MJCF keeps the parallelogram's joint equality."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from hexopt.imu.registers import STANDARD_GRAVITY  # noqa: E402
from hexopt.robot import fourbar  # noqa: E402
from hexopt.robot import linkage as lk  # noqa: E402
from hexopt.robot.kinematics import foot_position_expr  # noqa: E402
from hexopt.sim import mjcf  # noqa: E402
from hexopt.sim.as_built import VALIDATION, AsBuilt, draw  # noqa: E402
from hexopt.sim.twin import Twin  # noqa: E402

DEG = math.radians(1.0)
#: FD - EG of each leg of the test robot, m: the validation family's bound, both signs.
MISMATCH = (1.5e-3, -1.5e-3, 1.5e-3, -1.5e-3, 1.5e-3, -1.5e-3)
#: The twin's tip against the NumPy loop at the twin's own rocker angle, m: the connect
#: equality's softness and the solver's tolerance (measured 5e-13 m unloaded).
TIP_TOL_M = 1e-6


def _robot(model) -> AsBuilt:
    """The robot as drawn (rigid position servos) with FD = EG + MISMATCH."""
    ideal = AsBuilt.ideal(model)
    links = tuple(dataclasses.replace(link, FD=link.EG + m) for link, m in zip(ideal.linkages, MISMATCH))
    return dataclasses.replace(ideal, linkages=links)


def _sites(m, d, body, names, suffix):
    R = d.xmat[body].reshape(3, 3)
    return np.array([(d.site_xpos[m.site(f"{n}{suffix}").id] - d.xpos[body]) @ R for n in names])


def test_the_twins_loop_puts_the_tip_where_the_four_bar_says(model):
    """Weightless and without contacts, the rocker servo is moved to five knee angles; the
    bar E->G and the foot bar follow through MuJoCo's connect equality alone. The tip (site,
    body frame) matches AsBuilt.foot_position at the twin's own rocker and hip angles within
    TIP_TOL_M, and lies 1.9-3.5 mm from the parallelogram's tip."""
    robot = _robot(model)
    knees, hips = model.stance()
    m = mujoco.MjModel.from_xml_string(mjcf.twin_mjcf(model, 0.0, 0.0, knees, hips, build=robot))
    m.opt.gravity[:] = 0.0
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    body = m.body("body").id
    names = model.leg_names
    arm_q = [m.jnt_qposadr[m.joint(f"{n}_arm").id] for n in names]
    hip_q = [m.jnt_qposadr[m.joint(f"{n}_hip").id] for n in names]
    lo, hi = model.legs[0].knee_limits
    errors, gaps = [], []
    for target in np.linspace(lo + 3 * DEG, hi - 3 * DEG, 5):
        for i, n in enumerate(names):
            d.ctrl[m.actuator(f"{n}_arm").id] = robot.arm_angle(i, float(target))
        for _ in range(int(0.4 / m.opt.timestep)):
            mujoco.mj_step(m, d)
        tips = _sites(m, d, body, names, "_tip")
        for i, leg in enumerate(model.legs):
            knee = robot.knee_from_arm(model, i, float(d.qpos[arm_q[i]]))
            assert knee == pytest.approx(target, abs=0.5 * DEG)
            hip = float(d.qpos[hip_q[i]])
            loop = robot.foot_position(model, i, knee, hip)
            parallelogram = np.asarray(foot_position_expr(model.linkage, leg.side, robot.hip_positions[i],
                                                          knee, hip), float)
            errors.append(np.linalg.norm(tips[i] - loop))
            gaps.append(np.linalg.norm(tips[i] - parallelogram))
    assert max(errors) < TIP_TOL_M, max(errors)
    assert 1.9e-3 < min(gaps) and max(gaps) < 3.5e-3, (min(gaps), max(gaps))


def test_a_validation_robot_stands_on_a_slope_with_its_loops_closed(model):
    """Build seed 0 of the validation family (every |FD - EG| <= 1.5 mm, torque servos) on
    7.6 deg: after 1.5 s each leg's two F sites are within 10 um (measured 1.3-2.5 um under
    the stance loads), the tips within 10 um of AsBuilt.feet at the twin's joint angles, the
    body off the ground and tilted as the slope, the feet not slipping."""
    robot = draw(model, 0, VALIDATION)
    mismatch = np.array([link.FD - link.EG for link in robot.linkages])
    assert np.all(mismatch != 0.0) and np.max(np.abs(mismatch)) > 0.5e-3
    with Twin(model, inclination=7.6 * DEG, yaw=-57.6 * DEG, build=robot) as tw:
        tw.settle(1.5)
        m, d = tw.mj_model, tw.mj_data
        names = model.leg_names
        gap = np.linalg.norm(d.site_xpos[[m.site(f"{n}_F").id for n in names]]
                             - d.site_xpos[[m.site(f"{n}_foot_F").id for n in names]], axis=1)
        assert np.all(gap < 1e-5), gap
        assert m.neq == 6 and all(m.eq(f"{n}_fourbar").type == mujoco.mjtEq.mjEQ_CONNECT for n in names)
        knees, hips = tw.joint_angles()
        np.testing.assert_allclose(tw.foot_positions_body(), robot.feet(model, knees, hips), atol=1e-5)
        assert not tw.body_touches_ground()
        assert abs(math.degrees(tw.body_tilt()) - 7.6) < 1.0
        assert tw.max_foot_slip() < 1e-3


def test_the_initial_pose_closes_the_loop_and_the_standard_family_keeps_the_parallelogram(model):
    """At t = 0 the loop's two F sites coincide (the keyframe from hexopt.robot.fourbar); a
    standard-family robot's MJCF has the parallelogram's joint equalities, no connect, no
    bar joint."""
    robot = draw(model, 0, VALIDATION)
    knees, hips = model.stance()
    m = mujoco.MjModel.from_xml_string(mjcf.twin_mjcf(model, 0.1, 0.3, knees + 0.2, hips, build=robot))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    body = m.body("body").id
    np.testing.assert_allclose(_sites(m, d, body, model.leg_names, "_F"),
                               _sites(m, d, body, model.leg_names, "_foot_F"), atol=1e-9)
    np.testing.assert_allclose(_sites(m, d, body, model.leg_names, "_tip"),
                               robot.feet(model, knees + 0.2, hips), atol=1e-9)
    assert m.nq == 7 + 6 * 4
    text = mjcf.twin_mjcf(model, 0.1, 0.3, knees, hips, build=draw(model, 0))
    assert "<connect" not in text and "_bar" not in text and text.count("_parallelogram") == 6
    assert lk.arm_angle(model.linkage, 1.0) == fourbar.pose(model.linkage, float(lk.arm_angle(model.linkage, 1.0))).bar


def test_the_knee_servo_carries_the_foot_through_the_loop_by_virtual_work(model):
    """Torque servos, FD - EG as the validation family draws it, legs of 0.5 g (so that the
    ground reaction is nearly all their load): at rest on 7.6 deg each knee servo's torque,
    applied at the rocker's hinge through ArmToKnee, balances the foot's ground reaction
    through the closed loop, tau = -F_foot . d tip / d theta with the tip from
    AsBuilt.foot_position, to 0.1 % (measured < 0.01 %); the parallelogram's lever misses by
    0.9-2 % on five legs of six."""
    from hexopt.sim.as_built import AsBuiltSpec
    from hexopt.sim.config import TwinConfig

    spec = dataclasses.replace(AsBuiltSpec.perfect(), rigid_servos=False, fourbar_mismatch_mm=1.5)
    build = draw(model, 0, spec)
    light = TwinConfig(arm_mass_kg=2e-4, foot_mass_kg=2e-4)
    with Twin(model, inclination=7.6 * DEG, yaw=-57.6 * DEG, build=build, config=light) as tw:
        tw.settle(4.0)
        forces = _foot_forces_body(model, tw)
        # the legs' own weight, ~0.1 % of the load: the foot bar and tip sphere move with
        # the tip, the rocker and bar about half as far (its error is 1e-5 of the torque)
        forces += (light.foot_mass_kg + 1e-4 + 0.5 * light.arm_mass_kg) * -STANDARD_GRAVITY * tw.true_up_body()
        knees, hips = tw.joint_angles()
        torque = tw.servo_torques()[0]
    h = 1e-7
    loop_err, parallelogram_err = [], []
    for i, leg in enumerate(model.legs):
        dloop = (build.foot_position(model, i, knees[i] + h, hips[i])
                 - build.foot_position(model, i, knees[i] - h, hips[i])) / (2 * h)
        par = dataclasses.replace(build.linkages[i], FD=build.linkages[i].EG)
        dpar = (np.asarray(foot_position_expr(par, leg.side, build.hip_positions[i], knees[i] + h, hips[i]), float)
                - np.asarray(foot_position_expr(par, leg.side, build.hip_positions[i], knees[i] - h, hips[i]),
                             float)) / (2 * h)
        loop_err.append(torque[i] / -(forces[i] @ dloop) - 1.0)
        parallelogram_err.append(torque[i] / -(forces[i] @ dpar) - 1.0)
    assert np.max(np.abs(loop_err)) < 1e-3, loop_err
    assert np.sum(np.abs(parallelogram_err) > 5e-3) >= 4, parallelogram_err


def _foot_forces_body(model, tw) -> np.ndarray:
    """(6, 3) N: the ground's force on each foot, body frame."""
    m, d = tw.mj_model, tw.mj_data
    R = tw.body_rotation()
    forces, f6 = np.zeros((6, 3)), np.zeros(6)
    tips = {m.geom(f"{n}_tip").id: i for i, n in enumerate(model.leg_names)}
    for c in range(d.ncon):
        con = d.contact[c]
        for gid, sign in ((con.geom2, 1.0), (con.geom1, -1.0)):
            if gid in tips:
                mujoco.mj_contactForce(m, d, c, f6)
                forces[tips[gid]] += sign * (R.T @ (con.frame.reshape(3, 3).T @ f6[:3]))
    return forces
