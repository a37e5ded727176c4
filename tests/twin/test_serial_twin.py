"""The MuJoCo twin of the 3-DOF Freenove robot (models/freenove_big_hexapod.toml): its
kinematics against a forward chain written here from the model file's own numbers, standing on
flat ground and on the 7.6° slope as built, pulses through the real Maestro driver moving the
joints the servo map means, and its standing torques against hexopt.robot.serial_statics.

Each twin is built once per module (a fixture) or per case; a case costs well under a second
of physics (~0.1 s per simulated second here)."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import hexopt  # noqa: E402
from conftest import ROOT  # noqa: E402
from hexopt.robot import serial_statics as ss  # noqa: E402
from hexopt.robot.servo import pulse_to_angle  # noqa: E402
from hexopt.servo import Maestro, ServoMap  # noqa: E402
from hexopt.sim.as_built import AsBuiltSpec, draw  # noqa: E402
from hexopt.sim.servo_model import actual_angle  # noqa: E402
from hexopt.sim.twin import Twin  # noqa: E402
from hexopt.sim.twin_serial import SerialTwin  # noqa: E402

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"
RAW = tomllib.loads(FREENOVE.read_text())
DEG = math.radians(1.0)
G = 9.80665
LEGS = ("LF", "LM", "LR", "RF", "RM", "RR")
JOINTS = ("coxa", "femur", "tibia")


@pytest.fixture(scope="module")
def freenove():
    return hexopt.load_model(FREENOVE)


@pytest.fixture(scope="module")
def ideal_flat(freenove):
    """The robot as drawn on flat ground, settled (shared by the tests that read it)."""
    with Twin(freenove, inclination=0.0, yaw=0.0, seed=1) as tw:
        tw.settle(0.5)
        yield tw


def _stance_deg(leg):
    return [RAW["stance"][f"{j}_deg"][leg] for j in JOINTS]


# -- kinematics: an independent chain from the TOML's numbers --------------------------------

def _raw_chain(leg: str, q_deg):
    """(femur joint, knee, foot), body frame, m, from the model file's mm and degrees, by docs/design.md
    §2.6's words: coxa = yaw from the mount's direction, counter-clockwise from above; femur =
    elevation above horizontal, up positive; tibia = flexion from the femur's line, folding the
    foot down positive (the tibia's elevation is femur − tibia − bend)."""
    tab, shared = RAW["legs"][leg], RAW["linkage"]
    length = {k: tab.get(f"{k}_mm", shared.get(f"{k}_mm")) / 1000.0 for k in JOINTS}
    bend = math.radians(tab.get("tibia_bend_deg", shared.get("tibia_bend_deg", 0.0)))
    coxa, femur, tibia = (math.radians(a) for a in q_deg)
    heading = math.radians(tab["mount_yaw_deg"]) + coxa
    out = np.array([math.cos(heading), math.sin(heading), 0.0])   # horizontal, along the leg
    up = np.array([0.0, 0.0, 1.0])
    joint = np.array(tab["mount_mm"]) / 1000.0 + length["coxa"] * out
    knee = joint + length["femur"] * (math.cos(femur) * out + math.sin(femur) * up)
    t = femur - tibia - bend
    return joint, knee, knee + length["tibia"] * (math.cos(t) * out + math.sin(t) * up)


def _raw_fk(leg: str, q_deg):
    """(knee, foot) of :func:`_raw_chain`."""
    return _raw_chain(leg, q_deg)[1:]


def _sites_at(tw, joints_deg):
    """The feet and knees (6, 3) each, body frame, of ``tw``'s MJCF posed at ``joints_deg``
    (kinematics only, on a data copy: the twin itself does not move)."""
    m = tw.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = tw.mj_data.qpos
    d.qpos[tw._joint_q.ravel()] = np.radians(np.asarray(joints_deg, float)).ravel()
    mujoco.mj_kinematics(m, d)
    body = m.body("body").id
    R, o = d.xmat[body].reshape(3, 3), d.xpos[body]
    feet = np.array([(d.site_xpos[m.site(f"{n}_tip").id] - o) @ R for n in LEGS])
    knees = np.array([(d.xpos[m.body(f"{n}_tibia").id] - o) @ R for n in LEGS])
    return feet, knees


def _poses():
    rng = np.random.default_rng(7)
    stance = [_stance_deg(n) for n in LEGS]
    lims = np.array([[RAW["legs"][n][f"{j}_limits_deg"] for j in JOINTS] for n in LEGS])
    yield "stance", stance
    yield "zero-femur", [[0.0, 0.0, 90.0]] * 6
    yield "limits", [[lo[0], hi[1], lo[2]] if i % 2 else [hi[0], lo[1], hi[2]]
                     for i, (lo, hi) in enumerate(zip(lims[:, :, 0], lims[:, :, 1]))]
    for k in range(3):
        yield f"random{k}", rng.uniform(lims[:, :, 0], lims[:, :, 1]).tolist()


@pytest.mark.parametrize("name, joints_deg", list(_poses()), ids=[p[0] for p in _poses()])
def test_sites_match_an_independent_chain_from_the_model_file(ideal_flat, name, joints_deg):
    assert isinstance(ideal_flat, SerialTwin)
    feet, knees = _sites_at(ideal_flat, joints_deg)
    for i, n in enumerate(LEGS):
        knee, foot = _raw_fk(n, joints_deg[i])
        assert np.linalg.norm(feet[i] - foot) < 0.5e-3, (n, feet[i], foot)
        assert np.linalg.norm(knees[i] - knee) < 0.5e-3, (n, knees[i], knee)


def test_the_chain_has_the_designs_signs(ideal_flat):
    """Femur up lifts the knee, more tibia lowers the foot, more coxa turns the foot
    counter-clockwise seen from above (about the mount), on a left and a right leg."""
    base = [_stance_deg(n) for n in LEGS]
    feet0, knees0 = _sites_at(ideal_flat, base)
    for i, n in ((0, "LF"), (4, "RM")):
        mount = np.array(RAW["legs"][n]["mount_mm"]) / 1000.0
        for j, check in ((1, lambda f, k: k[i, 2] > knees0[i, 2] + 1e-3),
                         (2, lambda f, k: f[i, 2] < feet0[i, 2] - 1e-3),
                         (0, lambda f, k: np.cross(feet0[i] - mount, f[i] - mount)[2] > 0)):
            q = [row[:] for row in base]
            q[i][j] += 5.0
            f, k = _sites_at(ideal_flat, q)
            assert check(f, k), (n, JOINTS[j])


def test_the_twin_as_built_follows_its_own_legs(freenove):
    """As built (build seed 0) the sites follow the serial kinematics of its links and mounts
    as cut and drilled (SerialTwin.feet_as_built), which differ from the drawing by the
    tolerances' order (0.2 mm links, 0.5 mm mounts)."""
    build = draw(freenove, 0)
    with Twin(freenove, inclination=0.0, yaw=0.0, build=build) as tw:
        for name, joints_deg in list(_poses())[:3]:
            feet, _ = _sites_at(tw, joints_deg)
            np.testing.assert_allclose(feet, tw.feet_as_built(np.radians(joints_deg)), atol=1e-9)
            drawn = np.array([_raw_fk(n, joints_deg[i])[1] for i, n in enumerate(LEGS)])
            off = np.linalg.norm(feet - drawn, axis=1)
            assert 0.05e-3 < off.max() < 2e-3, (name, off)


def test_the_twin_is_the_model_files_robot(freenove, ideal_flat):
    m = ideal_flat.mj_model
    assert sum(m.body_mass) == pytest.approx(RAW["body"]["mass_kg"])  # the whole robot's
    np.testing.assert_allclose(2 * m.geom("body_box").size, np.array(RAW["body"]["size_mm"]) / 1000.0)
    assert m.nu == 18 and m.njnt == 1 + 18 and m.neq == 0
    assert len(ideal_flat.maestro.positions_us()) == RAW["controller"]["channels"] == 24
    assert ideal_flat.joint_angles().shape == ideal_flat.servo_angles().shape == (6, 3)
    assert ideal_flat.servo_torques().shape == ideal_flat.foot_positions_body().shape == (6, 3)


# -- standing ---------------------------------------------------------------------------------

def _underside_clearance(tw):
    """The body box's lowest corner above the ground plane, m."""
    half = tw.mj_model.geom("body_box").size
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    world = tw.body_position() + corners @ tw.body_rotation().T
    return float((world @ tw.ground_normal()).min())


@pytest.mark.parametrize("slope_deg, yaw_deg", [(0.0, 0.0), (7.6, -57.6), (7.6, 150.0)],
                         ids=["flat", "slope-fig7", "slope-yaw150"])
def test_stands_as_built_without_bellying_or_slipping(freenove, slope_deg, yaw_deg):
    """The robot as built (build seed 0: servo errors, sag, play, tolerances) stands at its
    stance: after the drop and 1 s of settling, over 2 s no foot moves more than 1 mm in the
    ground plane, the body's underside stays > 40 mm clear, no link touches the ground, and
    the body lies within 1.5° of the slope (the legs sag unequally; measured ≤ 0.4° over build
    seeds 0-2: slip ≤ 0.08 mm, underside 58 mm clear)."""
    with Twin(freenove, inclination=slope_deg * DEG, yaw=yaw_deg * DEG, seed=2,
              build=draw(freenove, 0)) as tw:
        tw.settle(1.0)
        tw.clock.advance(2.0)
        assert tw.max_foot_slip() < 1e-3, tw.max_foot_slip()
        assert not tw.body_touches_ground() and tw.links_touching_ground() == []
        assert _underside_clearance(tw) > 0.040
        assert abs(math.degrees(tw.body_tilt()) - slope_deg) < 1.5
        assert float(np.abs(tw.mj_data.qvel).max()) < 1e-2


# -- pulses through the real Maestro driver ---------------------------------------------------

MOVES = {("LF", "coxa"): 8.0, ("LF", "femur"): -10.0, ("LF", "tibia"): 7.0,
         ("RM", "femur"): 9.0, ("RR", "tibia"): -6.0, ("LM", "coxa"): -5.0}


def _pose_with_moves(model):
    q = np.array([leg.stance for leg in model.legs])
    for (n, j), d in MOVES.items():
        q[LEGS.index(n), JOINTS.index(j)] += d * DEG
    return q


def test_pulses_through_the_maestro_move_the_joints_the_servo_map_means(freenove, ideal_flat):
    """A pose sent by the real driver on the twin's pty (ServoMap targets, quarter-µs): every
    servo ends within its dead band (half of 5 µs: 0.25°) plus a quarter-µs of the servo map's
    angle; the moved joints by the intended angle; the physics' joints follow the shafts within
    0.1° (the stiff position actuators under the standing load)."""
    tw = ideal_flat
    smap = ServoMap(freenove)
    before = tw.servo_angles()
    want = _pose_with_moves(freenove)
    targets = smap.targets(joints={j: want[:, k] for k, j in enumerate(JOINTS)})
    with Maestro(tw.maestro_port, timeout=0.5) as maestro:
        maestro.set_targets(targets)
        tw.clock.advance(0.5)
        for ch, q in targets.items():
            assert maestro.get_position(ch) == q
    for (n, j) in MOVES:  # the servo map's pulses are the model file's servo tables
        tab = RAW["legs"][n][f"{j}_servo"]
        angle = want[LEGS.index(n), JOINTS.index(j)]
        raw = tab["neutral_us"] + tab["direction"] * tab["us_per_rad"] * (angle - math.radians(tab["neutral_deg"]))
        assert targets[tab["channel"]] == round(4 * raw)
    half = tw.config.servo.deadband_half_rad(572.958) + 0.25 / 572.958 + 1e-9
    shafts = tw.servo_angles()
    assert np.abs(shafts - want).max() <= half
    for (n, j), d in MOVES.items():
        i, k = LEGS.index(n), JOINTS.index(j)
        assert abs(shafts[i, k] - before[i, k] - d * DEG) <= 2 * half, (n, j)
    assert np.abs(tw.joint_angles() - shafts).max() < 0.1 * DEG
    np.testing.assert_allclose(tw.foot_positions_body(), tw.feet_as_built(), atol=1e-6)


def test_the_servos_as_built_turn_pulses_into_their_own_angles(freenove):
    """As built every one of the 18 servos maps a pulse through its own neutral offset and gain
    (AsBuilt, per joint) after the model's calibration, and each move stops inside its dead
    band around that."""
    build = draw(freenove, 3)
    with Twin(freenove, inclination=0.0, yaw=0.0, seed=4, build=build) as tw, \
            Maestro(tw.maestro_port, timeout=0.5) as maestro:
        tw.settle(0.3)
        want = _pose_with_moves(freenove)
        maestro.set_targets(ServoMap(freenove).targets(joints={j: want[:, k] for k, j in enumerate(JOINTS)}))
        tw.clock.advance(0.5)
        cals = freenove.servos
        nominal = np.array([pulse_to_angle(maestro.get_position_us(c.channel), c.neutral_us,
                                           c.neutral_angle, c.us_per_rad, c.direction) for c in cals])
        assert np.abs(nominal - want.ravel()).max() < 0.13 / 572.958  # the quarter-µs rounding
        truth = actual_angle(nominal, np.array([c.neutral_angle for c in cals]),
                             build.servo_offset, build.servo_gain)
        np.testing.assert_allclose(tw.servos.command, truth, atol=1e-12)
        half = tw.servos.deadband_half
        assert np.all(np.abs(tw.servos.setpoint - truth) <= half + 1e-12)
        assert np.abs(truth - want.ravel()).max() > 0.3 * DEG  # the errors are there
        assert len(build.servo_offset) == 18


# -- statics ----------------------------------------------------------------------------------

def _contact_forces(tw):
    """The ground's force on each foot, (6, 3) N, and where it acts, (6, 3) m, body frame (the
    contact point: the foot sphere's bottom, its radius below the tip the kinematics name)."""
    m, d = tw.mj_model, tw.mj_data
    R, o = tw.body_rotation(), tw.body_position()
    f6, out, at = np.zeros(6), np.zeros((6, 3)), np.zeros((6, 3))
    for c in range(d.ncon):
        con = d.contact[c]
        for i, n in enumerate(LEGS):
            g = m.geom(f"{n}_tip").id
            if g in (con.geom1, con.geom2):
                mujoco.mj_contactForce(m, d, c, f6)
                out[i] += (1.0 if con.geom2 == g else -1.0) * (R.T @ (con.frame.reshape(3, 3).T @ f6[:3]))
                at[i] = (con.pos - o) @ R
    return out, at


def _moment_about_the_tip(forces, at, tips, q):
    """The femur's and tibia's share, (6, 3) N·m (coxa column 0), of each contact force's
    moment about the tip: the force acts at the sphere's bottom, not at the tip. The femur
    turns about −y′, the tibia about +y′, y′ = the horizontal 90° counter-clockwise of the leg."""
    out = np.zeros((6, 3))
    for i, n in enumerate(LEGS):
        heading = math.radians(RAW["legs"][n]["mount_yaw_deg"]) + q[i, 0]
        side = np.array([-math.sin(heading), math.cos(heading), 0.0])
        moment = np.cross(at[i] - tips[i], forces[i])
        out[i, 1], out[i, 2] = -side @ moment, side @ moment
    return out


def _leg_weight_torques(tw, q, up):
    """The torque the servos hold against the leg's own weight, (6, 3) N·m: +∂U/∂q of the
    masses beyond each joint, U = Σ m g (p · up), by central differences of this file's chain
    (the femur and tibia capsules' centres, the tibia servo on the knee, the foot)."""
    from hexopt.sim import mjcf_serial as ms

    def energy(i, qi):
        joint, knee, foot = _raw_chain(LEGS[i], np.degrees(qi))
        short = 1.0 - ms.TIBIA_CAPSULE_GAP_M / float(np.linalg.norm(foot - knee))
        masses = ((ms.FEMUR_LINK_KG, (joint + knee) / 2), (ms.SERVO_KG, knee),
                  (ms.TIBIA_LINK_KG, knee + short * (foot - knee) / 2), (ms.FOOT_KG, foot))
        return sum(mass * G * float(p @ up) for mass, p in masses)

    out = np.zeros((6, 3))
    h = 1e-6
    for i in range(6):
        for k in range(3):
            dq = np.zeros(3)
            dq[k] = h
            out[i, k] = (energy(i, q[i] + dq) - energy(i, q[i] - dq)) / (2 * h)
    return out


@pytest.mark.parametrize("slope_deg, yaw_deg, load_tol", [(0.0, 0.0, 0.02), (7.6, -57.6, 0.25)],
                         ids=["flat", "slope-fig7"])
def test_standing_torques_against_serial_statics(freenove, slope_deg, yaw_deg, load_tol):
    """Torque servos (nothing else as built), at rest. (1) The feet's loads along gravity-up
    against serial_statics' minimum-norm rule with the twin's mass (1.8 kg, the model's) and
    centre of mass: within ``load_tol`` N of ~2.9 N (measured 0.0003 N flat; on the slope the
    legs sag unequally and friction carries part of the load across: 0.16 N). (2) Each femur
    and tibia servo's torque against serial_statics.joint_torques_expr, J(q)ᵀ f, of the foot's
    whole contact force, plus that force's moment about the tip (it acts at the bottom of the
    3 mm foot sphere) and the leg's own weight (this file's chain and mjcf_serial's masses):
    within 0.1 % + 1e-5 N·m (measured 2e-7 N·m). The ground's push is not along gravity-up alone: after the drop friction
    holds each foot against the legs' sag with a radial force (~1.4 N, half the load), which
    serial_statics' loads along up leave out — so the femur carries 0.13 N·m where the
    loads along up alone would need 0.30 N·m, and the tibia's torque changes sign."""
    build = draw(freenove, 0, dataclasses.replace(AsBuiltSpec.perfect(), rigid_servos=False))
    with Twin(freenove, inclination=slope_deg * DEG, yaw=yaw_deg * DEG, build=build) as tw:
        tw.settle(1.5)
        assert float(np.abs(tw.mj_data.qvel).max()) < 1e-4
        m, d = tw.mj_model, tw.mj_data
        up, q = tw.true_up_body(), tw.joint_angles()
        body = m.body("body").id
        mass = float(m.body_subtreemass[body])
        com = (d.subtree_com[body] - d.xpos[body]) @ tw.body_rotation()
        forces, at = _contact_forces(tw)
        rule = np.array(ss.min_norm_loads_expr(list(tw.foot_positions_body()), com, up, mass * G))
        assert mass == pytest.approx(RAW["body"]["mass_kg"])
        np.testing.assert_allclose(forces @ up, rule, atol=load_tol)
        statics = np.array([ss.joint_torques_expr(leg, q[i], 1.0, forces[i])
                            for i, leg in enumerate(freenove.legs)])
        tips = tw.foot_positions_body()
        want = -(statics + _moment_about_the_tip(forces, at, tips, q)) + _leg_weight_torques(tw, q, up)
        got = tw.servo_torques()
        np.testing.assert_allclose(got[:, 1:], want[:, 1:], rtol=1e-3, atol=1e-5)
        radial = np.abs(forces - np.outer(forces @ up, up)).max()
        assert radial > 0.2  # the friction's share is there: the loads along up are not all
