"""The runner's fault handling, through the real drivers on the twin (the robot as drawn) and
the emulators: faults are made at the bus, the port or the physics, never inside the runner.

Each test checks the outcome and its message, that nothing was commanded after the fault,
and that the log is complete (every sample read, a ``fault`` row, an ``end`` row).
"""

from __future__ import annotations

import csv
import errno
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from hexopt.imu import MPU6050  # noqa: E402
from hexopt.imu import registers as reg  # noqa: E402
from hexopt.runner import (RESPONSE_FRACTION, RESPONSE_SHORTFALL_RAD, Runner, RunnerConfig,  # noqa: E402
                           RunLog)
from hexopt.servo import Maestro, ServoMap  # noqa: E402
from hexopt.sim import Twin  # noqa: E402

SLOPE = math.radians(7.6)
YAW = math.radians(-57.6)  # the Fig. 7 placement


def sent_targets(commands):
    """(time, channel, µs) of every target the Maestro emulator executed."""
    out = []
    for t, cmd, data in commands:
        if cmd == 0x84:
            out.append((t, data[0], (data[1] | data[2] << 7) / 4))
        elif cmd == 0x9F:
            for i in range(data[0]):
                out.append((t, data[1] + i, (data[2 + 2 * i] | data[3 + 2 * i] << 7) / 4))
    return out


def read_log(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class HookedMaestro(Maestro):
    """The real driver; ``after_command(n)`` runs once the n-th pose (1, 2, ...) has reached
    the emulated Maestro (the test's handle on *when* a port or physics fault strikes)."""

    def __init__(self, port, twin, after_command=None):
        super().__init__(port)
        self.twin, self.after_command, self.poses = twin, after_command, 0

    def set_targets(self, targets_q):
        super().set_targets(targets_q)
        self.poses += 1
        if self.after_command is not None:
            self.twin.sync_port()  # the pose is in the emulator before the fault strikes
            self.after_command(self.poses)


def level(model, tmp_path, *, setup=None, after_command=None, solve=None, config=None, seed=0,
          log=None):
    """One run on the twin (robot as drawn); returns (summary, log rows, twin facts)."""
    log_path = tmp_path / "run.csv"
    log = log or RunLog(str(log_path), model.leg_names)
    with Twin(model, inclination=SLOPE, yaw=YAW, seed=seed) as twin:
        twin.settle()
        if setup is not None:
            setup(twin)
        imu = MPU6050(twin.i2c_bus, bus_id="twin", time_source=twin.clock.now, sleep=twin.clock.sleep)
        with HookedMaestro(twin.maestro_port, twin, after_command) as maestro:
            runner = Runner(model, imu, maestro, ServoMap.from_model(model), log=log,
                            config=config or RunnerConfig(), solve=solve,
                            now=twin.clock.now, sleep=twin.clock.sleep)
            summary = runner.run()
        facts = {"sent": sent_targets(twin.maestro.commands), "tilt_deg": math.degrees(twin.body_tilt()),
                 "bursts": twin.i2c_bus.burst_reads}
    log.close()
    return summary, read_log(log.path) if log.path else [], facts


def events(rows):
    """The event rows' names (every one a documented event: hexopt.record.EVENTS)."""
    from hexopt.record import EVENTS

    out = [r["event"] for r in rows if r["event"] != "sample"]
    assert set(out) <= set(EVENTS), set(out) - set(EVENTS)
    return out


def assert_fault_record(summary, rows, facts, *fragments):
    """Outcome fault naming the part; the log ends fault, end; no target after the fault."""
    assert summary.outcome == "fault" and not summary.success, summary.message
    for fragment in fragments:
        assert fragment in summary.message, (fragment, summary.message)
    ev = events(rows)
    assert ev[-2:] == ["fault", "end"], ev
    t_fault = float(next(r for r in rows if r["event"] == "fault")["t_s"])
    assert all(t <= t_fault for t, _, _ in facts["sent"]), "a target was sent after the fault"
    return t_fault


@pytest.fixture(scope="module")
def compiled(model):
    from hexopt.compiled.runtime import load

    return load(model)


# -- commands: joint limits ----------------------------------------------------------------------

def test_a_knee_past_its_joint_limit_is_never_sent(model, compiled, tmp_path):
    """A solver (a stale library) answers a knee 2 deg past its joint limit but inside its
    pulse limits: the runner sends nothing and faults, naming the joint."""
    from hexopt.levelling.problem import LevellingResult

    leg, i = "LR", model.leg_names.index("LR")
    lo, hi = model.knee_limits(leg)
    cal = model.leg(leg).knee_servo
    bad = lo - math.radians(2.0)
    assert cal.in_pulse_limits(cal.pulse_us(bad)), "precondition: only the joint limit is crossed"

    def stale_solver(model_, knees, hips, up):
        k = np.array(knees, float)
        k[i] = bad
        return LevellingResult(knees=k, hips=np.array(hips), downhill="RR",
                               target_normal=np.array([0, 0, 1.0]), achieved_normal=np.array([0, 0, 1.0]),
                               residual_tilt=0.0, reachable=True, status="x")

    s, rows, facts = level(model, tmp_path, solve=stale_solver)
    assert_fault_record(s, rows, facts, "LR.knee", "joint limits", "nothing sent")
    assert facts["sent"] == [], "no pose may reach the Maestro"
    assert "command" not in events(rows)


# -- the Maestro: re-sync, garbage, a move that never ends -------------------------------------

def test_servos_sent_home_behind_our_back_are_read_back_and_levelled(model, compiled, tmp_path):
    """'On error: Go to' the stance: a serial error just after the first move sends every servo
    home. The runner reads the true pose back, solves from it and levels; the error is in the
    summary."""
    def home_on_error(twin):
        targets = twin.maestro.targets_us()
        twin.maestro.home_us = {int(c): targets[c] for c in twin.servos.channels}

    def serial_error(n):
        if n == 1:
            twin_ref[0].maestro.feed(b"\x00")  # a data byte where a command was expected

    twin_ref = []
    s, rows, facts = level(model, tmp_path, setup=lambda tw: (twin_ref.append(tw), home_on_error(tw)),
                           after_command=serial_error)
    assert s.outcome == "done", s.message
    assert facts["tilt_deg"] <= 0.45
    assert s.maestro_errors == ["Serial protocol error"] and s.resyncs == 1
    ev = events(rows)
    assert "resync" in ev and ev.count("command") == 2
    resync = next(r for r in rows if r["event"] == "resync")
    assert "changed behind our back" in resync["detail"] and "Serial protocol error" in resync["detail"]
    # After the resync the runner believes the home pose: the knees it logs are the stance's.
    stance_knees = np.degrees(model.stance()[0])
    logged = np.array([float(resync[f"knee_{n}_deg"]) for n in model.leg_names])
    np.testing.assert_allclose(logged, stance_knees, atol=0.1)


def _garbage_after_first_move(emulator_feed, rng):
    def feed(data):
        reply = emulator_feed(data)
        return bytes(rng.integers(2, 256, len(reply), dtype=np.uint8)) if reply else reply
    return feed


def test_garbage_replies_are_a_maestro_fault_not_still_moving(model, compiled, tmp_path):
    rng = np.random.default_rng(3)
    twin_ref = []

    def garbage(n):
        if n == 1:
            emu = twin_ref[0].maestro
            emu.feed = _garbage_after_first_move(emu.feed, rng)  # replies become random bytes

    s, rows, facts = level(model, tmp_path, setup=twin_ref.append, after_command=garbage)
    t_fault = assert_fault_record(s, rows, facts, "Maestro port", "garbage on the line")
    t_cmd = float(next(r for r in rows if r["event"] == "command")["t_s"])
    assert t_fault - t_cmd < 0.5, "garbage must not be read as 'still moving' until a timeout"


def test_a_move_that_never_ends_names_the_maestro(model, compiled, tmp_path):
    twin_ref = []

    def stuck(n):
        if n == 1:
            emu = twin_ref[0].maestro
            feed = emu.feed
            emu.feed = lambda data: b"\x01" if bytes(data) == b"\x93" else feed(data)

    cfg = RunnerConfig(move_timeout=2.0)
    s, rows, facts = level(model, tmp_path, setup=twin_ref.append, after_command=stuck, config=cfg)
    t_fault = assert_fault_record(s, rows, facts, "Maestro on", "still moving 2 s after the command")
    t_cmd = float(next(r for r in rows if r["event"] == "command")["t_s"])
    assert 2.0 <= t_fault - t_cmd < 2.2


# -- the body did not respond ----------------------------------------------------------------

def _servo_power_lost_halfway(twin):
    """Physics: on the first move every servo stops halfway and stays there (the servo supply
    browns out; the Maestro, without feedback, reports the move done)."""
    bank = twin.servos
    set_pulses = bank.set_pulses
    plan = {}

    def stalled(pulses_us):
        set_pulses(pulses_us)
        targets = twin.maestro.targets_us()
        goal = np.array([c.angle_rad(targets[ch]) if targets[ch] else a
                         for c, ch, a in zip(bank.calibrations, bank.channels, bank.angle)])
        if not plan and np.max(np.abs(goal - bank.angle)) > 1e-6:
            plan["half"], plan["sign"] = 0.5 * (bank.angle + goal), np.sign(goal - bank.angle)
        if plan:
            past = (bank.command - plan["half"]) * plan["sign"] > 0
            bank.command = np.where(past, plan["half"], bank.command)

    bank.set_pulses = stalled


def test_a_body_that_does_not_respond_is_a_fault_with_both_tilt_changes(model, compiled, tmp_path):
    s, rows, facts = level(model, tmp_path, setup=_servo_power_lost_halfway)
    assert_fault_record(s, rows, facts, "the body did not respond as commanded", "predicted a tilt change of",
                        "the IMU measured")
    assert facts["tilt_deg"] > 2.0  # the truth: the body stayed well tilted
    assert events(rows).count("command") == 1  # faulted at the first check, nothing more sent
    # The numbers in the message are the measurement's: predicted ~ the start tilt, measured
    # less than RESPONSE_FRACTION of it.
    predicted = float(s.message.split("predicted a tilt change of ")[1].split(" deg")[0])
    measured = float(s.message.split("the IMU measured ")[1].split(" deg")[0])
    assert predicted == pytest.approx(7.6, abs=0.3)
    assert measured < RESPONSE_FRACTION * predicted
    assert predicted - measured > math.degrees(RESPONSE_SHORTFALL_RAD)


# -- the IMU: stale, constant, dead, implausible ---------------------------------------------

def test_imu_frozen_after_the_first_command_is_never_acted_on(model, compiled, tmp_path):
    """After the first command the data registers stop updating (the chip's clock died): no
    DATA_RDY. The driver refuses the stale registers; nothing is commanded after."""
    twin_ref = []

    def freeze(n):
        if n == 1:
            emu = twin_ref[0].i2c_bus
            held = emu.regs[reg.ACCEL_XOUT_H:reg.GYRO_ZOUT_L + 1]
            emu.write_byte_data(0x68, reg.INT_ENABLE, 0)  # no data-ready event any more ...
            emu.signal = lambda t, held=bytes(held): _decode_force(held)  # ... nor new data

    s, rows, facts = level(model, tmp_path, setup=twin_ref.append, after_command=freeze)
    assert_fault_record(s, rows, facts, "IMU data not updating", "DATA_RDY", "bus twin")
    assert events(rows).count("command") == 1


def _decode_force(raw14):
    words = np.frombuffer(raw14, dtype=">i2").astype(float)
    g = reg.STANDARD_GRAVITY
    return words[0:3] * g / 16384.0, np.radians(words[4:7] / 131.0)


@pytest.mark.parametrize("signal,fragment", [
    (lambda t: (np.array([0.0, 0.0, reg.STANDARD_GRAVITY]), np.zeros(3)), "repeat the previous sample"),
    (lambda t: (np.zeros(3), np.zeros(3)), "not updating"),
], ids=["constant-1g", "all-zero"])
def test_constant_or_dead_imu_from_the_start_commands_nothing(model, compiled, tmp_path, signal, fragment):
    """A noise-free 1 g on z (the old twin 'levelled' at 7.6 deg of true tilt on it) and a chip
    reading all zeros: faults before any command."""
    def setup(twin):
        twin.i2c_bus.signal = signal

    s, rows, facts = level(model, tmp_path, setup=setup)
    assert_fault_record(s, rows, facts, fragment)
    assert facts["sent"] == [] and facts["tilt_deg"] > 7.0
    # the one sample the driver returned (the first; its repeats were refused) is in the log
    assert sum(r["event"] == "sample" for r in rows) == 1


def test_a_gyro_offset_beyond_the_datasheet_is_refused(model, compiled, tmp_path):
    def setup(twin):
        twin.i2c_bus.gyro_bias_rad_s = np.radians([0.0, 152.0, 0.0])  # the 152 deg/s

    s, rows, facts = level(model, tmp_path, setup=setup)
    assert_fault_record(s, rows, facts, "gyro offset on IMU axis y", "+152", "+-20 deg/s")
    assert facts["sent"] == [] and "gyro_bias" not in events(rows)


def test_i2c_errors_that_persist_are_a_fault_naming_the_bus(model, compiled, tmp_path):
    twin_ref = []

    def bus_dies(n):
        if n == 1:
            twin_ref[0].i2c_bus.inject_io_error(None, errno.EIO)

    s, rows, facts = level(model, tmp_path, setup=twin_ref.append, after_command=bus_dies)
    assert_fault_record(s, rows, facts, "I2C bus twin", "errno 5")


# -- the log ------------------------------------------------------------------------------------

class FillingFile:
    """A log file on a disk that fills after ``budget`` bytes: flush raises ENOSPC."""

    def __init__(self, f, budget):
        self.f, self.budget, self.written = f, budget, 0

    def write(self, text):
        self.written += len(text)
        return self.f.write(text)

    def flush(self):
        if self.written > self.budget:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.f.flush()

    def close(self):
        self.f.close()


def test_a_log_that_fills_mid_run_is_a_fault_and_stops_commanding(model, compiled, tmp_path):
    import csv as csv_mod

    log = RunLog(str(tmp_path / "full.csv"), model.leg_names)
    log._f = FillingFile(log._f, budget=18_000)  # the disk fills during the first move (row ~140)
    log._w = csv_mod.writer(log._f)
    s, _, facts = level(model, tmp_path, log=log)
    assert s.outcome == "fault" and "No space left on device" in s.message and "full.csv" in s.message
    assert log.error is not None and log.dropped >= 2  # the fault and end rows could not be written
    t_fail = max(float(r["t_s"]) for r in read_log(log.path))
    assert len(read_log(log.path)) > 100  # it failed mid-run, not at the start
    assert all(t <= t_fail + 1e-9 for t, _, _ in facts["sent"]), "commands went on after the log failed"


@pytest.mark.parametrize("build_seed,band_deg,yaw_index", [(1, 0.3, 5), (1, 0.035, 18), (0, 0.035, 17),
                                                            (3, 0.3, 15), (2, 0.3, 11)],
                         ids=["b1-0.3-y5", "b1-0.035-y18", "b0-0.035-y17", "b3-0.3-y15", "b2-0.3-y11"])
def test_a_healthy_as_built_robot_never_trips_the_response_check(model, compiled, build_seed, band_deg,
                                                                 yaw_index):
    """The twin benchmark's placements where healthy as-built robots (uncalibrated) missed the
    predicted turn the most: the run may give up (beyond reach) but never reports a body that
    did not respond."""
    from hexopt.bench.twin_bench import SEED
    from hexopt.sim.level_run import run_on_twin

    yaw = float(np.random.default_rng(SEED).uniform(-math.pi, math.pi, 20)[yaw_index])
    run = run_on_twin(model, inclination=SLOPE, yaw=yaw, seed=yaw_index, build_seed=build_seed,
                      config=RunnerConfig(tolerance=math.radians(band_deg)))
    assert run.summary.outcome in ("done", "gave_up"), run.summary.message
    assert "did not respond" not in run.summary.message


# -- probing the knees before "beyond reach" ---------------------------------------------------

def _probe_rows(path):
    with open(path) as f:
        return [r for r in csv.DictReader(f) if r["event"] == "probe"]


def test_a_jammed_knee_found_by_probing_is_a_fault_naming_it(model, compiled, tmp_path):
    """The robot as drawn, a knee jammed halfway on the first move at a placement where the body
    still turned most of the way (the response check passes) and the loop would end "beyond
    reach": before giving up, the runner moves each knee and back, and a knee whose move does
    not turn the body as the model predicts (either way) makes the run a fault. The knee it
    names is the one it probed, not necessarily the jammed one: with one leg jammed the robot
    stands on other feet than the model says, and another knee's move turns it the wrong way
    (here LF's, with RR jammed)."""
    from hexopt.sim.level_run import run_on_twin

    yaw = math.radians(115.64223061779587)  # a placement of the twin benchmark where this happens
    log = tmp_path / "stall.csv"
    run = run_on_twin(model, inclination=SLOPE, yaw=yaw, seed=int(abs(yaw) * 1000) % 97, ideal=True,
                      faults=("servo-stall",), log_path=str(log))
    stalled = run.faults[0]["detail"].split()[0]  # "LF.knee (channel 1) stalled at ..."
    assert stalled.endswith(".knee")
    assert run.summary.outcome == "fault", run.summary.message
    assert "did not respond as commanded: probing the knees" in run.summary.message
    probes = _probe_rows(log)
    named = run.summary.message.split("up, ")[1].split()[0]
    assert probes and probes[-1]["detail"].startswith(named)
    rows = read_log(str(log))
    assert events(rows)[-2:] == ["fault", "end"]


def test_beyond_reach_on_a_healthy_robot_probes_every_knee_and_gives_up(model, compiled, tmp_path):
    """9.5 deg at yaw 45 is beyond the robot as drawn: every knee's probe moves the body, the
    pose is back where it was, and the run gives up as beyond reach (exit 1), not a fault."""
    from hexopt.sim.level_run import run_on_twin

    log = tmp_path / "beyond.csv"
    run = run_on_twin(model, inclination=math.radians(9.5), yaw=math.radians(45.0), seed=0, ideal=True,
                      log_path=str(log))
    assert run.summary.outcome == "gave_up" and "beyond reach" in run.summary.message
    probes = _probe_rows(log)
    assert sorted({p["detail"].split()[0] for p in probes}) == sorted(f"{n}.knee" for n in model.leg_names)
    fractions = [float(p["detail"].split("(")[-1].split("%")[0]) for p in probes]
    assert min(fractions) >= 30.0, fractions
