"""The loop's rules, driven by a scripted hardware interface (``scripted.py``): the band, the
dead-band approach, the re-sync, the body-response check and damping, the probe, hold, and a
controller without the optional parts. No MuJoCo; each test runs in milliseconds to a second."""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np
import pytest

from hexopt.hardware import TARGETS_ONLY
from hexopt.loop.config import RunnerConfig
from hexopt.record import RunLog
from hexopt.runner import Runner

from scripted import rig, tilted_up

DEG = math.pi / 180


def _run(model, up, tmp_path=None, config=RunnerConfig(method="closed_form"), **plant):
    capabilities = plant.pop("capabilities", None)
    extra = {} if capabilities is None else {"capabilities": capabilities}
    servo, imu, servo_map, clock = rig(model, up, **extra, **plant)
    path = None if tmp_path is None else tmp_path / "run.csv"
    log = RunLog(path, model.leg_names)
    runner = Runner(model, imu, servo, servo_map, config=config, log=log, now=clock.now, sleep=clock.sleep)
    summary = runner.run()
    log.close()
    rows = [] if path is None else list(csv.DictReader(path.open(newline="")))
    return summary, servo, [r for r in rows if r["event"] != "sample"], runner


def test_level_already_inside_the_band_sends_nothing(model):
    s, servo, _, _ = _run(model, tilted_up(0.05))
    assert s.outcome == "done" and s.iterations == 0
    assert servo.sent == []


def test_a_perfect_plant_levels_in_one_iteration(model, tmp_path):
    s, servo, events, _ = _run(model, tilted_up(4.0), tmp_path)
    assert s.outcome == "done", s.message
    assert s.iterations == 1
    assert abs(s.final_roll_deg) <= 0.3 and abs(s.final_pitch_deg) <= 0.3
    kinds = [e["event"] for e in events]
    assert kinds[:4] == ["start", "pose", "gyro_bias", "levelling"] and kinds[-2:] == ["done", "end"]


def test_the_band_decides_a_tight_band_with_a_longer_window(model, tmp_path):
    """A ±0.035° band needs more samples than ±0.3° to tell the same small tilt (the band's
    precision alone: the landing scatter's rule is the next test's)."""
    windows = {}
    for tol in (0.3, 0.035):
        cfg = RunnerConfig(method="closed_form", tolerance=tol * DEG, landing_scatter=False)
        _, _, events, _ = _run(model, tilted_up(0.02), tmp_path, config=cfg)
        windows[tol] = int(next(e for e in events if e["event"] == "measure")["detail"].split()[0])
    assert windows[0.035] > windows[0.3]


def test_dead_band_approach_backs_off_first(model):
    """A knee moved by less than a dead band cannot be trusted to move: it backs off first (two
    sends, the back-off past the target on the far side from the approach), then goes to the
    target; without the compensation the target is sent alone."""
    from hexopt.loop.session import Session

    from hexopt.servo.deadband import approach_signs

    sends = {}
    for comp in (True, False):
        servo, imu, servo_map, clock = rig(model, tilted_up(0.0))
        ses = Session(model, imu, servo, servo_map, config=RunnerConfig(method="closed_form",
                      deadband_compensation=comp), now=clock.now, sleep=clock.sleep)
        ses.start_up()
        knees = ses.ledger.knees.copy()
        cal = next(c for kind, i, c, _ in servo_map.joints if kind == "knee" and i == 0)
        knees[0] += 0.5 * cal.deadband_us / abs(cal.us_per_rad)  # half a dead band
        ses.commander.command(knees, ses.ledger.hips)
        sends[comp] = servo.sent
    backoff, final = sends[True]
    ch = cal.channel
    assert backoff[ch] != final[ch]
    sign = approach_signs(model, servo_map)[ch]
    assert sign * (final[ch] - backoff[ch]) > 0  # the target is approached in the approach direction
    assert len(sends[False]) == 1 and sends[False][0][ch] == final[ch]


def test_a_pose_changed_behind_the_loops_back_is_read_back(model, tmp_path):
    """After the first send the controller moves channel 0 by itself: the loop logs ``resync``,
    counts it and solves from the pose read back."""
    servo, imu, servo_map, clock = rig(model, tilted_up(4.0))
    ch = servo_map.joints[0][2].channel
    servo.move_after_sends, servo.moved_behind_back = 1, {ch: servo.pulses_us[ch] + 40.0}
    log = RunLog(tmp_path / "r.csv", model.leg_names)
    s = Runner(model, imu, servo, servo_map, config=RunnerConfig(method="closed_form"), log=log,
               now=clock.now, sleep=clock.sleep).run()
    log.close()
    rows = [r for r in csv.DictReader((tmp_path / "r.csv").open()) if r["event"] == "resync"]
    assert s.resyncs == len(rows) >= 1
    assert f"channel {ch}" in rows[0]["detail"]


def test_an_overshooting_plant_is_damped(model, tmp_path):
    """A plant that turns 1.6 times the command: the next correction is scaled down, and the
    run still ends in the band."""
    s, _, events, _ = _run(model, tilted_up(4.0), tmp_path, gain=1.6)
    solves = [e["detail"] for e in events if e["event"] == "solve"]
    assert len(solves) >= 2 and "damped to" in solves[1]
    assert s.outcome == "done", s.message
    undamped = RunnerConfig(method="closed_form", damping=False)
    _, _, events2, _ = _run(model, tilted_up(4.0), tmp_path, config=undamped, gain=1.6)
    assert not any("damped" in e["detail"] for e in events2 if e["event"] == "solve")


def test_a_body_that_does_not_turn_is_a_fault(model):
    """A plant that turns 30 % of the command: "the body did not respond as commanded"."""
    s, _, _, _ = _run(model, tilted_up(4.0), gain=0.3)
    assert s.outcome == "fault" and "did not respond as commanded" in s.message


@pytest.mark.parametrize("on_fault,limp_error,expect", [
    ("hold", None, None),
    ("limp", None, "every servo output off"),
    ("limp", OSError(5, "Input/output error"), "could not be turned off: [Errno 5] Input/output error"),
], ids=["hold", "limp", "limp-fails"])
def test_after_a_fault_the_outputs_hold_unless_the_model_asks_for_limp(model, tmp_path, on_fault, limp_error,
                                                                       expect):
    limp_model = dataclasses.replace(model, controller=dataclasses.replace(model.controller, on_fault=on_fault))
    servo, imu, servo_map, clock = rig(limp_model, tilted_up(4.0), gain=0.3)
    servo.limp_error = limp_error
    log = RunLog(tmp_path / "run.csv", model.leg_names)
    s = Runner(limp_model, imu, servo, servo_map, config=RunnerConfig(method="closed_form"), log=log,
               now=clock.now, sleep=clock.sleep).run()
    log.close()
    assert s.outcome == "fault" and "did not respond as commanded" in s.message  # the fault's own message
    rows = [r for r in csv.DictReader((tmp_path / "run.csv").open(newline="")) if r["event"] == "limp"]
    if expect is None:
        assert servo.limped is None and rows == []
    else:
        assert len(rows) == 1 and expect in rows[0]["detail"]
        assert servo.limped == (None if limp_error else servo_map.channels)


@pytest.mark.parametrize("jammed", [(), (0,)], ids=["healthy", "LF-jammed"])
def test_probe_before_giving_up(model, tmp_path, jammed):
    """Beyond reach (12°): every knee is probed first; a healthy plant gives up with one probe
    row per knee, a jammed knee is a fault naming it."""
    s, _, events, _ = _run(model, tilted_up(12.0, 100.0), tmp_path, jammed=jammed)
    probes = [e for e in events if e["event"] == "probe"]
    if not jammed:
        assert s.outcome == "gave_up", s.message
        assert len(probes) == 6 and {p["detail"].split(".")[0] for p in probes} == set(model.leg_names)
        decided = float(next(e for e in events if e["event"] == "measure")["t_s"])
        assert float(events[-1]["t_s"]) - decided <= 5.0  # the give-up's budget
    else:
        assert s.outcome == "fault" and "LF.knee" in s.message, s.message


def test_the_probes_keep_to_the_give_ups_budget(model, tmp_path, monkeypatch):
    """Probes that take 1.5 s each: the give-up stops probing in time, says which knees it left,
    and ends within 5 s of the measurement that decided it; the knees its most level pose
    moves most are probed first."""
    import hexopt.loop.probe as probe

    real = probe._probe_knee

    def slow(session, *args):
        session.sleep(1.5)
        return real(session, *args)

    monkeypatch.setattr(probe, "_probe_knee", slow)
    s, _, events, _ = _run(model, tilted_up(12.0, 100.0), tmp_path)
    probes = [e for e in events if e["event"] == "probe"]
    assert s.outcome == "gave_up" and 1 <= len(probes) < 6
    give_up = next(e for e in events if e["event"] == "give_up")
    assert "not probed: the give-up's 5 s are spent" in give_up["detail"]
    decided = float(next(e for e in events if e["event"] == "measure")["t_s"])
    assert float(events[-1]["t_s"]) - decided <= 5.0


def test_hold_relevels_a_turning_ground(model, tmp_path):
    """Hold for 6 s while the ground turns at 0.3 deg/s: the loop re-levels (hysteresis: not on
    every look) and ends inside the band."""
    cfg = RunnerConfig(method="closed_form", hold_s=6.0)
    s, _, events, runner = _run(model, tilted_up(3.0), tmp_path, config=cfg,
                                ground_rate=np.array([0.0, 0.3 * DEG, 0.0]))
    relevels = [e for e in events if e["event"] == "relevel"]
    assert s.relevels == len(relevels) >= 1
    assert len(relevels) < 6.0 / 0.05 / 4  # far fewer than one per look
    assert s.hold_s == pytest.approx(6.0, abs=0.1)
    assert runner.hold_t0 is not None and runner.hold_trace()["t"]


def test_a_controller_with_targets_only(model, tmp_path):
    """No speed limit, no moving flag, no read-back, no errors: the loop sends its own ramp
    (no step larger than the speed limit allows), never asks for a position, and levels from
    the pose it was given."""
    servo, imu, servo_map, clock = rig(model, tilted_up(4.0), capabilities=TARGETS_ONLY)
    knees, hips = model.stance()
    cfg = RunnerConfig(method="closed_form")
    s = Runner(model, imu, servo, servo_map, knees=knees, hips=hips, config=cfg, now=clock.now,
               sleep=clock.sleep).run()
    assert s.outcome == "done", s.message
    assert servo.position_reads == 0
    per_step_q = cfg.servo_speed * (2 / imu.sample_rate_hz) / 0.01
    held = {ch: q for ch, q in servo_map.targets(knees, hips).items()}
    for step in servo.sent:
        assert max(abs(step[ch] - held[ch]) for ch in step) <= per_step_q + 1
        held.update(step)


def test_a_controller_without_read_back_needs_a_start_pose(model):
    servo, imu, servo_map, clock = rig(model, tilted_up(4.0), capabilities=TARGETS_ONLY)
    s = Runner(model, imu, servo, servo_map, config=RunnerConfig(method="closed_form"), now=clock.now,
               sleep=clock.sleep).run()
    assert s.outcome == "fault" and "cannot report the servos' positions" in s.message


def test_the_time_limit_gives_up_and_sends_nothing_more(model, tmp_path):
    """A plant that turns 80 % of each command needs several corrections to reach a tight
    band: with ``max_time_s`` the run gives up once that much robot time has passed, without
    the command it had just solved, and counts only the commands sent; with no limit the same
    run reaches the band."""
    slow = RunnerConfig(method="closed_form", tolerance=0.035 * DEG, max_iterations=30, damping=False)
    s_free, _, free_events, _ = _run(model, tilted_up(4.0), tmp_path, config=slow, gain=0.8)
    assert s_free.outcome == "done" and s_free.iterations >= 3, s_free.message
    t0 = float(next(e for e in free_events if e["event"] == "levelling")["t_s"])
    solves = [float(e["t_s"]) - t0 for e in free_events if e["event"] == "solve"]
    limit = 0.5 * (solves[-2] + solves[-1])  # the last command's solve comes after it
    timed = dataclasses.replace(slow, max_time_s=limit)
    s, _, events, _ = _run(model, tilted_up(4.0), tmp_path, config=timed, gain=0.8)
    assert s.outcome == "gave_up" and f"time limit {limit:g} s reached" in s.message
    assert s.iterations < s_free.iterations
    assert len([e for e in events if e["event"] == "solve"]) == s.iterations
    with pytest.raises(ValueError, match="max_time_s"):
        RunnerConfig(max_time_s=0.0)


def _edge_deg(model, azimuth_deg: float) -> float:
    """The steepest tilt toward ``azimuth_deg`` the closed form levels from the stance, deg."""
    from hexopt.levelling.closed_form import solve_levelling_closed_form

    knees, hips = model.stance()
    lo, hi = 1.0, 20.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        reach = solve_levelling_closed_form(model, knees, hips, tilted_up(mid, azimuth_deg)).reachable
        lo, hi = (mid, hi) if reach else (lo, mid)
    return lo


def test_just_beyond_reach_the_knees_are_probed_once_before_the_edge_attempt(model, tmp_path):
    """0.5 deg beyond the reach of a plant that moves as the model says: the knees are probed
    from the pose the slope was found beyond reach in, before the most level pose is commanded
    as an edge attempt; the attempt lands where predicted, the solve from there moves nothing,
    and the give-up probes nothing more."""
    s, _, events, _ = _run(model, tilted_up(_edge_deg(model, 100.0) + 0.5, 100.0), tmp_path)
    kinds = [e["event"] for e in events]
    first = next(i for i, e in enumerate(events) if e["event"] == "solve")
    assert "beyond reach by the model" in events[first]["detail"], events[first]["detail"]
    assert kinds.count("probe") == 6 and all(k != "probe" for k in kinds[first:])
    assert s.outcome == "gave_up" and s.message.startswith("slope beyond reach"), s.message
    assert s.iterations == 2 and kinds.count("solve") == 1


def test_at_the_edge_a_command_the_body_does_not_follow_is_beyond_reach_not_a_fault(model, tmp_path):
    """A plant that turns 40 % of every predicted turn (its probes pass: 30 % is enough) just
    beyond reach: the edge attempt and the commands after it fall short by more than the
    response check allows, which ends the attempts — no fault, the run gives up; on a slope
    within reach the same plant's first command is a fault."""
    s, _, events, _ = _run(model, tilted_up(_edge_deg(model, 100.0) + 0.5, 100.0), tmp_path, gain=0.4)
    assert s.outcome == "gave_up", s.message
    notes = [e["detail"] for e in events if e["event"] in ("solve", "give_up")
             and "the body did not follow the last command (the body turned 40 % of" in e["detail"]]
    assert notes and "): no more edge attempts" in notes[0]
    assert sum("beyond reach by the model" in e["detail"] for e in events if e["event"] == "solve") == 1
    s, _, _, _ = _run(model, tilted_up(4.0, 100.0), tmp_path, gain=0.4)
    assert s.outcome == "fault" and "did not respond as commanded" in s.message


def test_outside_a_tight_band_the_landing_scatter_ends_the_average_sooner(model, tmp_path):
    """Outside ±0.035° the measurement is precise enough once its standard error is down to the
    scatter the knees' dead bands give the correction (0.034° per axis on the paper's robot,
    above half the band): it stops averaging sooner than the band's precision alone would let
    it, and the run still ends inside the band."""
    from hexopt.levelling.landing import landing_scatter, stop_sigma, tilt_sensitivity

    windows, scatter = {}, {}
    for on in (True, False):
        cfg = RunnerConfig(method="closed_form", tolerance=0.035 * DEG, landing_scatter=on)
        s, _, events, runner = _run(model, tilted_up(0.12), tmp_path, config=cfg)
        assert s.outcome == "done", s.message
        measures = [e for e in events if e["event"] == "measure"]
        windows[on] = int(measures[0]["detail"].split()[0])
        scatter[on] = runner.session.band.scatter
    knees, hips = model.stance()
    J = tilt_sensitivity(model, knees, hips, np.array([0.0, 0.0, 1.0]))
    sigma = [stop_sigma(leg.servo("knee").deadband_us, leg.servo("knee").us_per_rad) for leg in model.legs]
    assert scatter[True] == pytest.approx(landing_scatter(J, sigma)) and scatter[False] == 0.0
    assert scatter[True] > 0.5 * 0.035 * DEG
    assert windows[True] < windows[False], windows
