"""Walking (issue 14, ``hexopt walk``): the wave gait's timing, each leg's closed form on the
ground plane, the log's extra columns, the ramp terrain against MuJoCo's own ray cast, walks on
the twin (the HS-645MG knees on 5 deg, the paper's S3111 refused there and walking on the flat),
and the command line in process.

The tests that run the twin are in tests/twin/test_walking_twin.py."""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import math
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import ROOT, one_error_line
from hexopt.record import RunLog
from hexopt.robot import kinematics as kin
from hexopt.robot import tilt
from hexopt.robot.model import load_model
from hexopt.walking import legs as wl
from hexopt.walking.gait import SWING_LIFT, WAVE_ORDER, LegPhase, WaveGait, swing_height, swing_progress

S3111_MODEL = ROOT / "models" / "paper_hexapod.toml"
HS645_MODEL = ROOT / "models" / "paper_hexapod_hs645mg.toml"
AMPLITUDE = math.radians(20.0)  # WalkConfig's default half sweep
LIFT_M = 0.012  # WalkConfig's default lift
KNEE_MARGIN_M = 0.002  # WalkConfig's default knee margin


@pytest.fixture(scope="module")
def hs645():
    """The paper's robot with HS-645MG knees (``hexopt walk``'s default model)."""
    return load_model(HS645_MODEL)


def gait() -> WaveGait:
    """The gait ``hexopt walk`` times by default: 2 cm/s, the 37 mm stride of a 54 mm reach."""
    return WaveGait.for_speed(0.02, 0.0371)


def plane_normal(inclination: float, uphill: float) -> np.ndarray:
    """Body-frame normal of a ground rising ``inclination`` rad towards body angle ``uphill``
    (the body level): the normal leans away from the uphill direction."""
    return tilt.axis_angle([math.sin(uphill), -math.cos(uphill), 0.0], inclination) @ tilt.Z


# -- 1. the gait ----------------------------------------------------------------------------


def test_for_speed_gives_the_speed_back():
    for speed, stride in ((0.02, 0.0371), (0.005, 0.02), (0.15, 0.05)):
        g = WaveGait.for_speed(speed, stride)
        assert g.speed_m_s == pytest.approx(speed, rel=1e-12)
        assert g.duty == pytest.approx(5 / 6) and g.swing_s == pytest.approx(g.period_s / 6)
        # independent: the body covers a stride per cycle
        assert stride / g.period_s == pytest.approx(speed * 5 / 6, rel=1e-12)


def _grid(g: WaveGait, cycles: int = 3, per_cycle: int = 600) -> np.ndarray:
    """Sample times over ``cycles`` cycles, half a step off every slot boundary."""
    return (np.arange(cycles * per_cycle) + 0.5) * g.period_s / per_cycle


def test_exactly_one_leg_swings_and_it_is_swinging():
    g = gait()
    for t in _grid(g):
        in_air = [leg for leg in g.order if g.phase(leg, float(t)).swing]
        assert in_air == [g.swinging(float(t))], t
    assert g.swinging(-1e-9) is None


def test_one_leg_swings_at_the_exact_slot_boundaries():
    g = gait()
    for j in range(19):
        t = j * g.swing_s
        assert [leg for leg in g.order if g.phase(leg, t).swing] == [g.swinging(t)], (j, t)


def test_each_leg_swings_once_a_period_for_a_sixth_of_it():
    g = gait()
    t = _grid(g)
    dt = t[1] - t[0]
    for k, leg in enumerate(g.order):
        air = np.array([g.phase(leg, float(x)).swing for x in t])
        starts = t[np.flatnonzero(np.diff(air.astype(int)) == 1) + 1]
        starts = np.r_[t[0], starts] if air[0] else starts
        runs = [len(list(grp)) for v, grp in itertools.groupby(air) if v]
        assert len(runs) == 3, (leg, runs)  # once per period over 3 periods
        for n in runs:
            assert abs(n * dt - g.period_s / 6) <= dt, (leg, n * dt)
        assert np.allclose(np.diff(starts), g.period_s, atol=dt), (leg, starts)
        # the slot: leg k of the order lifts k sixths into the cycle
        assert abs(starts[0] - k * g.period_s / 6) <= dt, (leg, starts[0])


def test_along_ends():
    g = gait()
    half = 0.5 * g.stride_m
    assert g.along(LegPhase(False, 0.0, 0)) == pytest.approx(half)  # touch-down: forward
    assert g.along(LegPhase(False, 1.0, 0)) == pytest.approx(-half)  # lift-off: back
    assert g.along(LegPhase(True, 0.0, 0)) == pytest.approx(-half)  # swing starts where stance ended
    assert g.along(LegPhase(True, 1.0, 0)) == pytest.approx(half)  # and lands at the touch-down
    # stance is the body's speed backwards: -stride over the stance's 5/6 of a period
    ph0, ph1 = g.phase("LF", 0.5 * g.period_s), g.phase("LF", 0.5 * g.period_s + 0.01)
    assert not ph0.swing and not ph1.swing
    assert (g.along(ph1) - g.along(ph0)) / 0.01 == pytest.approx(-g.speed_m_s, rel=1e-9)


@pytest.mark.parametrize("leg", WAVE_ORDER)
def test_along_is_continuous_at_lift_off_and_touch_down(leg):
    g = gait()
    k = g.order.index(leg)
    eps = 1e-9 * g.period_s
    for cycle in range(3):
        lift = (cycle + k / 6) * g.period_s
        for boundary, expect in ((lift, -0.5 * g.stride_m), (lift + g.swing_s, 0.5 * g.stride_m)):
            before, after = g.phase(leg, boundary - eps), g.phase(leg, boundary + eps)
            assert before.swing != after.swing  # it is a boundary
            assert g.along(before) == pytest.approx(expect, abs=1e-9)
            assert g.along(after) == pytest.approx(expect, abs=1e-9)


#: Fastest foot (m/s per m of stride and 1/s of period): the swing's smoothstep peaks at 1.5 over
#: the middle 1 - 2 SWING_LIFT of a swing of period/6.
SWING_SPEED_FACTOR = 1.5 / (1.0 - 2.0 * SWING_LIFT) * 6.0


@settings(max_examples=300, deadline=None)
@given(leg=st.sampled_from(WAVE_ORDER), t=st.floats(0.0, 3 * gait().period_s),
       dt=st.floats(1e-9, 1e-2))
def test_along_never_jumps(leg, t, dt):
    """The foot's place along the stride is Lipschitz in time everywhere (slot boundaries and
    cycle wraps included): at most the swing's peak speed."""
    g = gait()
    step = abs(g.along(g.phase(leg, t + dt)) - g.along(g.phase(leg, t)))
    assert step <= SWING_SPEED_FACTOR * g.stride_m / g.period_s * dt * (1 + 1e-9) + 1e-12


def test_swing_height_and_progress_profiles():
    assert swing_height(0.0) == 0.0 and swing_height(1.0) == 0.0 and swing_height(0.5) == 1.0
    assert swing_progress(0.0) == 0.0 and swing_progress(1.0) == 1.0 and swing_progress(0.5) == pytest.approx(0.5)
    s = np.linspace(0, 1, 1001)
    h = np.array([swing_height(x) for x in s])
    p = np.array([swing_progress(x) for x in s])
    assert np.all((h >= 0) & (h <= 1)) and np.all(np.diff(p) >= 0)
    assert np.all(h[(s >= SWING_LIFT) & (s <= 1 - SWING_LIFT)] == 1.0)  # held at the top
    assert np.all(p[s <= SWING_LIFT] == 0.0) and np.all(p[s >= 1 - SWING_LIFT] == 1.0)  # no slide near ground
    assert np.allclose(h, h[::-1])  # the lowering mirrors the lift


@pytest.mark.parametrize("make, field", [
    (lambda: WaveGait(0.0, 0.03), "period_s"),
    (lambda: WaveGait(-1.0, 0.03), "period_s"),
    (lambda: WaveGait(math.nan, 0.03), "period_s"),
    (lambda: WaveGait(math.inf, 0.03), "period_s"),
    (lambda: WaveGait(2.0, 0.0), "stride_m"),
    (lambda: WaveGait(2.0, math.nan), "stride_m"),
    (lambda: WaveGait(2.0, 0.03, ("LR", "LR", "LM")), "order"),
    (lambda: WaveGait(2.0, 0.03, ("LR",)), "order"),
    (lambda: WaveGait.for_speed(0.0, 0.03), "speed"),
    (lambda: WaveGait.for_speed(math.nan, 0.03), "speed"),
    (lambda: WaveGait.for_speed(0.02, -0.03), "stride_m"),
], ids=["period-0", "period-neg", "period-nan", "period-inf", "stride-0", "stride-nan",
        "order-repeat", "order-one", "speed-0", "speed-nan", "for-speed-stride-neg"])
def test_invalid_gait_arguments(make, field):
    with pytest.raises(ValueError, match=field):
        make()


# -- 2. each leg's closed form ----------------------------------------------------------------

HEADINGS_DEG = [0.0, 15.0, -15.0, 180.0, 165.0]
ALONG_M = [-0.018, -0.009, 0.0, 0.009, 0.018]


def _along_coordinate(model, name, knee, hip, heading) -> float:
    """Forward kinematics: the tip's coordinate along (cos h, sin h) from its hip, m."""
    tip = np.asarray(kin.foot_position(model, name, float(knee), float(hip)), float)
    return float((tip - np.asarray(model.leg(name).hip_position, float)) @ [math.cos(heading), math.sin(heading), 0])


@pytest.mark.parametrize("heading_deg", HEADINGS_DEG, ids=[f"heading{h:g}" for h in HEADINGS_DEG])
def test_hip_for_along_matches_forward_kinematics(hs645, heading_deg):
    """The asin formula is exact for the reach of the knee it is given."""
    h = math.radians(heading_deg)
    centre = wl.sweep_centre(hs645, h, AMPLITUDE)
    for leg in hs645.legs:
        for knee in (math.radians(45.0), math.radians(60.0), math.radians(80.0)):
            a0 = _along_coordinate(hs645, leg.name, knee, centre, h)
            for along in ALONG_M:
                hip = wl.hip_for_along(hs645, leg.name, knee, h, along)
                got = _along_coordinate(hs645, leg.name, knee, hip, h) - a0
                assert got == pytest.approx(along, abs=1e-12), (leg.name, knee, along)


@pytest.mark.parametrize("heading_deg", HEADINGS_DEG, ids=[f"heading{h:g}" for h in HEADINGS_DEG])
@pytest.mark.parametrize("inclination_deg", [0.0, 5.0], ids=["flat", "5deg"])
def test_leg_pose_puts_the_tip_on_the_plane_at_its_place_along(hs645, heading_deg, inclination_deg):
    h = math.radians(heading_deg)
    centre = wl.sweep_centre(hs645, h, AMPLITUDE)
    n = plane_normal(math.radians(inclination_deg), h)  # walking uphill
    lo, hi = wl.height_window(hs645, n, centre, AMPLITUDE, LIFT_M, KNEE_MARGIN_M)
    assert lo < hi
    plane = wl.Plane(n, 0.5 * (lo + hi))
    stance_knee = float(hs645.stance()[0][0])
    for leg in hs645.legs:
        for along in ALONG_M:
            knee, hip, ok = wl.leg_pose(hs645, leg.name, h, along, plane, stance_knee)
            assert ok
            tip = np.asarray(kin.foot_position(hs645, leg.name, knee, hip), float)
            assert abs(n @ tip - plane.offset) < 1e-9, (leg.name, along)
            # from the stance knee the hip uses a reach one pass old: off by a·Δρ/ρ (tens of µm)
            first = (_along_coordinate(hs645, leg.name, knee, hip, h)
                     - _along_coordinate(hs645, leg.name, knee, centre, h))
            assert first == pytest.approx(along, abs=5e-5), (leg.name, along)
            # from the last knee (as the walker calls it tick after tick) the passes converge
            knee, hip, ok = wl.leg_pose(hs645, leg.name, h, along, plane, knee)
            tip = np.asarray(kin.foot_position(hs645, leg.name, knee, hip), float)
            assert ok and abs(n @ tip - plane.offset) < 1e-9
            got = (_along_coordinate(hs645, leg.name, knee, hip, h)
                   - _along_coordinate(hs645, leg.name, knee, centre, h))
            assert got == pytest.approx(along, abs=1e-7), (leg.name, along)


@pytest.mark.parametrize("heading_deg, amplitude_deg", [(45.0, 20.0), (-45.0, 20.0), (60.0, 20.0), (0.0, 45.0)],
                         ids=["45", "-45", "60", "amplitude-45"])
def test_sweep_centre_refuses_a_sweep_beyond_the_hips(hs645, heading_deg, amplitude_deg):
    with pytest.raises(wl.WalkPlanError, match=r"(LF|LM|LR|RF|RM|RR)'s hip") as info:
        wl.sweep_centre(hs645, math.radians(heading_deg), math.radians(amplitude_deg))
    assert "-40..40 deg" in str(info.value)


@pytest.mark.parametrize("heading_deg, centre_deg", [(0.0, 0.0), (20.0, 20.0), (-20.0, -20.0), (180.0, 0.0),
                                                     (160.0, -20.0)],
                         ids=["0", "20", "-20", "180", "160"])
def test_sweep_centre_within_the_hips(hs645, heading_deg, centre_deg):
    assert math.degrees(wl.sweep_centre(hs645, math.radians(heading_deg), AMPLITUDE)) == pytest.approx(centre_deg)


@pytest.mark.parametrize("inclination_deg, window", [(0.0, True), (5.0, True), (20.0, False)],
                         ids=["flat", "5deg", "20deg"])
def test_height_window(hs645, inclination_deg, window):
    n = plane_normal(math.radians(inclination_deg), 0.0)
    lo, hi = wl.height_window(hs645, n, 0.0, AMPLITUDE, LIFT_M, KNEE_MARGIN_M)
    assert (lo < hi) is window, (lo, hi)
    if window:  # independent: at the middle height every leg reaches the plane over its sweep
        plane = wl.Plane(n, 0.5 * (lo + hi))
        for leg in hs645.legs:
            for phi in np.linspace(-AMPLITUDE, AMPLITUDE, 5):
                for c in (plane.offset, plane.offset + LIFT_M):
                    assert wl.knee_at_height(hs645, leg.name, float(phi), n, c)[1], (leg.name, phi, c)


# -- 3. the log's extra columns ---------------------------------------------------------------


def test_runlog_extra_columns(tmp_path, model):
    path = tmp_path / "walk.csv"
    log = RunLog(path, model.leg_names, columns=("gait_phase", "odometry_m", "body_x_m"))
    count = iter(range(100))
    log.set_source("gait_phase", lambda: "walk")
    log.set_source("odometry_m", lambda: 0.1 * next(count) + 1.0 / 3.0)
    log.set_source("no_such_column", lambda: pytest.fail("an unknown column's source is never called"))
    knees, hips = model.stance()
    for i in range(3):
        log.write(0.01 * i, 0.0, 0.0, 0, knees, hips, "sample")
    log.close()
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    assert header[-3:] == ["gait_phase", "odometry_m", "body_x_m"] and "no_such_column" not in header
    assert header[:len(log.header) - 3] == log.header[:-3] and header[-4] == "detail"
    assert all(len(r) == len(header) for r in rows)
    col = {name: [r[header.index(name)] for r in rows] for name in header[-3:]}
    assert col["gait_phase"] == ["walk"] * 3
    assert col["odometry_m"] == ["0.33333", "0.43333", "0.53333"]  # a float: 5 decimals, each row its own
    assert col["body_x_m"] == [""] * 3  # no source yet


# -- 4. the ramp terrain against MuJoCo -------------------------------------------------------

#: World points (x, y) beside the robot (|y| >= 0.25: a ray there hits only the ground), in the
#: flat start (s < 0.3 m), the transition (0.3..0.5 m; two at the middle of a grid cell, where
#: the triangles are furthest from the surface) and the full slope.
FLAT_XY = [(0.1, 0.4), (0.25, -0.4), (-0.3, 0.3)]
TRANSITION_XY = [(0.3525, 0.4025), (0.4, -0.3), (0.4725, 0.2525), (0.45, -0.45)]
SLOPE_XY = [(0.6, 0.4), (0.95, -0.45), (1.3, 0.25)]


def _ramp(yaw_deg):
    from hexopt.sim.terrain import Ramp

    return Ramp.for_walk(math.radians(5.0), math.radians(yaw_deg), 0.0, 1.0)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 30.0], ids=["up", "across", "yaw30"])
def test_ramp_normals_are_the_height_gradient(yaw_deg):
    ramp = _ramp(yaw_deg)
    pts = np.array([(*xy, 0.0) for xy in FLAT_XY + TRANSITION_XY + SLOPE_XY])
    e = 1e-6
    gx = (ramp.height(pts[:, 0] + e, pts[:, 1]) - ramp.height(pts[:, 0] - e, pts[:, 1])) / (2 * e)
    gy = (ramp.height(pts[:, 0], pts[:, 1] + e) - ramp.height(pts[:, 0], pts[:, 1] - e)) / (2 * e)
    fd = np.column_stack([-gx, -gy, np.ones(len(pts))])
    fd /= np.linalg.norm(fd, axis=1)[:, None]
    assert np.allclose(ramp.normals(pts), fd, atol=1e-8)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 30.0], ids=["up", "across", "yaw30"])
def test_ramp_is_flat_then_the_full_slope(yaw_deg):
    ramp = _ramp(yaw_deg)
    i = math.radians(5.0)
    uphill = np.array([math.cos(-math.radians(yaw_deg)), math.sin(-math.radians(yaw_deg))])
    s = np.array([-0.4, 0.0, 0.15, 0.299])
    for q in (-0.3, 0.0, 0.3):
        assert np.all(ramp.height(s, q) == 0.0)
        assert np.allclose(ramp.normals(np.column_stack([s, np.full(4, q), np.zeros(4)])), [0, 0, 1], atol=0)
    e = 1e-6
    for x, y in [(0.51, 0.2), (0.8, -0.3), (1.4, 0.0)]:
        grad = np.array([(ramp.height(x + e, y) - ramp.height(x - e, y)) / (2 * e),
                         (ramp.height(x, y + e) - ramp.height(x, y - e)) / (2 * e)])
        assert np.allclose(grad, math.tan(i) * uphill, atol=1e-9), (x, y, grad)
        n = ramp.normals([[x, y, 0.0]])[0]
        assert tilt.angle_between(n, tilt.Z) == pytest.approx(i, abs=1e-12)


@pytest.mark.parametrize("yaw_deg", [0.0, 45.0, 90.0, 150.0], ids=["yaw0", "yaw45", "yaw90", "yaw150"])
@pytest.mark.parametrize("lift_m", [LIFT_M, 0.005], ids=["lift12", "lift5"])
def test_steepest_walkable_is_the_edge_of_the_height_window(hs645, yaw_deg, lift_m):
    """At the slope steepest_walkable returns the window leaves the lift, 0.05 deg steeper it
    does not; the ground normal it uses is the slope's (independently: the plane_normal of a
    ground rising at body angle -yaw), and the envelope is symmetric about the fall line."""
    yaw = math.radians(yaw_deg)
    steepest = wl.steepest_walkable(hs645, yaw, lift_m, amplitude=AMPLITUDE, margin=KNEE_MARGIN_M)
    assert 0.0 < steepest < math.radians(30.0)
    for incl, fits in ((steepest, True), (steepest + math.radians(0.05), False)):
        n = plane_normal(incl, -yaw)
        assert np.allclose(n, wl.level_ground_normal(incl, yaw), atol=1e-12)
        lo, hi = wl.height_window(hs645, n, 0.0, AMPLITUDE, 0.0, KNEE_MARGIN_M)
        assert (hi - lo >= lift_m) == fits, (math.degrees(incl), hi - lo)
    mirrored = wl.steepest_walkable(hs645, -yaw, lift_m, amplitude=AMPLITUDE, margin=KNEE_MARGIN_M)
    assert mirrored == pytest.approx(steepest, abs=2e-4)


@pytest.mark.parametrize("a, b", [((0, 0, 1), (0.1, -0.05, 1.0)), ((1, 2, 3), (-3, 1, 0.5)),
                                  ((0, 0, 1), (0, 0, 2))], ids=["small", "large", "parallel"])
def test_rotation_vector_is_the_smallest_rotation_between(a, b):
    """tilt.rotation_vector / from_rotation_vector (the walk's trim and pre-turn) against
    tilt.rotation_between (Rodrigues): the same rotation, and it takes a onto b."""
    v = tilt.rotation_vector(a, b)
    R = tilt.from_rotation_vector(v)
    assert np.allclose(R, tilt.rotation_between(a, b), atol=1e-12)
    assert np.allclose(R @ tilt.unit(a), tilt.unit(b), atol=1e-12)
    assert float(np.linalg.norm(v)) == pytest.approx(tilt.angle_between(a, b), abs=1e-15)


WALK_FAULTS = [("i2c-flaky", "done"), ("i2c-dead", "fault"), ("imu-frozen", "fault"),
               ("imu-constant", "fault"), ("maestro-silent", "fault"), ("maestro-unplug", "fault"),
               ("maestro-garbage", "fault"), ("maestro-home", "done"), ("push", "done")]


# -- 6. the command line ----------------------------------------------------------------------


def hexopt_cli(*args) -> subprocess.CompletedProcess:
    """``hexopt ARGS`` in process from the repository root: exit code, stdout and stderr."""
    from hexopt.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(ROOT), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse: --help, a bad argument
            code = exc.code
    return subprocess.CompletedProcess(["hexopt", *args], code, out.getvalue(), err.getvalue())


#: The figures ``hexopt walk --summary`` must carry (issue 14).
SUMMARY_KEYS = {"distance_m", "speed_m_s", "roll_rms_deg", "pitch_rms_deg", "tilt_max_deg", "fell",
                "max_foot_slip_mm", "true_tilt_rms_deg", "true_tilt_max_deg"}


def test_cli_terrain_needs_sim():
    r = hexopt_cli("walk", "--port", "/dev/null", "--terrain", "ramp", "--distance", "0.05")
    one_error_line(r, "--terrain", "--sim")


def test_cli_walk_help():
    r = hexopt_cli("walk", "--help")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "usage: hexopt walk" in r.stdout and "--heading" in r.stdout


def test_robot_path_of_walking_loads_no_simulator_plotting_or_casadi():
    """``hexopt walk --port`` runs on the robot's numpy/pyserial/smbus2 install."""
    from blocked_imports import import_with_blocked as _import_with_blocked

    modules = ["hexopt.walking.gait", "hexopt.walking.legs", "hexopt.walking.walker", "hexopt.cli.walk"]
    r = _import_with_blocked(modules, ["casadi", "mujoco", "matplotlib", "hexopt.sim", "hexopt.plotting",
                                       "hexopt.emulators"],
                             then="from hexopt.cli import build_parser\nbuild_parser().parse_args(['walk', "
                                  "'--port', '/dev/null'])\n")
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
