"""``hexopt emulate maestro``: a real-time Maestro on a pty for anyone's software, and
``--device-number`` on the commands that talk to a Maestro.

The tests that run the twin are in tests/twin/test_emulate_cli_twin.py."""

import re
import signal
import subprocess
import sys

import numpy as np
import pytest

from conftest import MODEL_PATH, ROOT
from emulate_script import FREENOVE, freenove_stance_pulses


def hexopt(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "hexopt", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


class Emulator:
    """``hexopt emulate maestro ARGS`` as a subprocess; ``port`` is its first line of output."""

    def __init__(self, *args):
        self.proc = subprocess.Popen([sys.executable, "-m", "hexopt", "emulate", "maestro", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     cwd=ROOT)
        self.port = self.proc.stdout.readline().strip()

    def stop(self, sig=signal.SIGINT):
        self.proc.send_signal(sig)
        out, err = self.proc.communicate(timeout=20)
        return self.proc.returncode, out, err

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def status_positions(text):
    return {int(m[1]): float(m[2]) for m in re.finditer(r"^\s+(\d+)\s+([\d.]+)$", text, re.M)}


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_hexopt_servo_drives_the_emulated_maestro_and_it_stops_quietly(model, sig):
    emu = Emulator("--model", str(MODEL_PATH))
    try:
        assert re.fullmatch(r"/dev/(pts/\d+|ttys\d+)", emu.port), emu.port
        r = hexopt("servo", "--port", emu.port, "--status")
        assert r.returncode == 0, r.stderr
        knees, hips = model.stance()
        stance = {cal.channel: round(cal.pulse_us(a) * 4) / 4
                  for leg, k, h in zip(model.legs, knees, hips)
                  for cal, a in ((leg.knee_servo, k), (leg.hip_servo, h))}
        assert status_positions(r.stdout) == pytest.approx(stance)  # "Go to" the stance at start-up
        r = hexopt("servo", "--port", emu.port, "--device-number", "12", "--channel", "1",
                   "--us", "1600")
        assert r.returncode == 0 and r.stderr == "", r.stderr
        r = hexopt("servo", "--port", emu.port, "--channel", "1", "--us", "1900")  # > Max 1792
        assert r.returncode == 0, r.stderr
        r = hexopt("servo", "--port", emu.port, "--status")
        assert status_positions(r.stdout)[1] == 1792.0  # the Maestro clamps to Min/Max
        r = hexopt("servo", "--port", emu.port, "--device-number", "11", "--status",
                   "--timeout", "0.2")
        assert r.returncode == 2 and r.stderr.count("\n") == 1
        assert "is 11 not the Maestro's device number" in r.stderr
        code, out, err = emu.stop(sig)
    finally:
        emu.kill()
    assert code == 0 and out == "" and "Traceback" not in err
    assert "# emulated Mini Maestro 12 on " + emu.port in err
    assert "Go to 1350.00 us" in err


@pytest.mark.slow
def test_factory_settings_without_a_model_and_the_channel_count():
    emu = Emulator("--channels", "18", "--device-number", "3")
    try:
        r = hexopt("servo", "--port", emu.port, "--status", "--channels", "18",
                   "--device-number", "3")
        assert r.returncode == 0, r.stderr
        assert status_positions(r.stdout) == {c: 0.0 for c in range(18)}  # "Off" at start-up
        r = hexopt("servo", "--port", emu.port, "--device-number", "3", "--channel", "17",
                   "--us", "1500")
        assert r.returncode == 0, r.stderr
        code, _, err = emu.stop()
    finally:
        emu.kill()
    assert code == 0 and "factory settings" in err and "#      17     992    2000  Off" in err


@pytest.mark.slow
def test_the_3dof_robot_gets_the_mini_maestro_24_its_model_names_homed_to_its_stance():
    """``--model`` of the Freenove robot: its ``[controller] channels = 24``, every coxa, femur
    and tibia at its stance pulse from start-up (the file's own numbers), the Min/Max clamps,
    the six spare channels off."""
    emu = Emulator("--model", str(FREENOVE))
    try:
        r = hexopt("servo", "--port", emu.port, "--status", "--channels", "24")
        assert r.returncode == 0, r.stderr
        want = freenove_stance_pulses()
        assert status_positions(r.stdout) == {c: want[c][0] if c in want else 0.0 for c in range(24)}
        r = hexopt("servo", "--port", emu.port, "--channel", "10", "--us", "2700", "--limits", "1000", "3000")
        # (RF femur: beyond its Max 2608, which the Maestro clamps to)
        assert r.returncode == 0, r.stderr
        r = hexopt("servo", "--port", emu.port, "--status", "--channels", "24")
        assert status_positions(r.stdout)[10] == want[10][1][1] == 2608.0
        code, out, err = emu.stop()
    finally:
        emu.kill()
    assert code == 0 and out == "" and "Traceback" not in err
    assert "# emulated Mini Maestro 24 on " + emu.port in err
    assert "#      17    1088    2400  Go to 1850.00 us" in err and "#      23     992    2000  Off" in err


@pytest.mark.parametrize("args,message", [
    (["emulate", "maestro", "--channels", "7"], "invalid choice: 7"),
    (["emulate", "maestro", "--device-number", "128"], "must be an integer in 0..127"),
    (["emulate", "maestro", "--model", "no/such.toml"], "no/such.toml"),
    (["emulate"], "DEVICE"),
    (["servo", "--device-number", "-1", "--status"], "must be an integer in 0..127"),
    (["level", "--port", "/dev/null", "--device-number", "200"], "must be an integer in 0..127"),
    (["calibrate", "--port", "/dev/null", "--device-number", "x"], "not an integer: 'x'"),
    (["emulate", "maestro", "--model", "models/freenove_big_hexapod.toml", "--channels", "12"],
     "uses channel 17: a 12-channel Maestro has none (use 18 channels)"),
], ids=["channels", "emulated-device-number", "model", "no-device", "servo", "level", "calibrate",
        "3dof-on-12-channels"])
def test_bad_arguments_are_one_error_line(args, message):
    r = hexopt(*args)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1 and message in r.stderr


from emulate_script import BLOCKED_RUN  # noqa: E402 - tests/emulate_script.py


def test_runs_without_casadi_matplotlib_or_mujoco():
    r = subprocess.run([sys.executable, "-c", BLOCKED_RUN], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("/dev/") and lines[-1] == "exit 0"
    serial = BLOCKED_RUN.replace("models/paper_hexapod.toml", "models/freenove_big_hexapod.toml")
    assert serial != BLOCKED_RUN
    r = subprocess.run([sys.executable, "-c", serial], capture_output=True, text=True, cwd=ROOT,
                       timeout=60)
    assert r.returncode == 0 and r.stdout.splitlines()[-1] == "exit 0", r.stderr
    assert "# emulated Mini Maestro 24" in r.stderr
    help_run = BLOCKED_RUN.replace('["emulate", "maestro", "--model", "models/paper_hexapod.toml"]',
                                   '["emulate", "maestro", "--help"]')
    assert help_run != BLOCKED_RUN
    r = subprocess.run([sys.executable, "-c", help_run], capture_output=True, text=True, cwd=ROOT,
                       timeout=60)
    assert r.returncode == 0 and "usage: hexopt emulate maestro" in r.stdout, r.stderr


class Recording:
    """Between the pty server and the emulator: keeps every byte the host sent."""

    def __init__(self, emulator):
        self.emulator, self.raw = emulator, bytearray()

    def feed(self, data):
        self.raw += data
        return self.emulator.feed(data)


def emulated_settings(*args):
    """The settings ``hexopt emulate maestro ARGS`` serves (its own parser and set-up)."""
    from hexopt.cli import build_parser
    from hexopt.cli.emulate import _settings

    return _settings(build_parser().parse_args(["emulate", "maestro", *args]))


@pytest.mark.parametrize("robot", ["rod-linkage", "3-dof"])
@pytest.mark.parametrize("device,code", [(12, 0), (13, 2)], ids=["its-number", "another-number"])
def test_level_on_the_robot_path_speaks_the_pololu_protocol(request, model, tmp_path, capsys, level_i2c_bus,
                                                            robot, device, code):
    """``hexopt level --port PTY --device-number N``, in process, against a Maestro set up as
    the README says (device number 12) and a level emulated MPU-6050 in place of the I2C bus:
    with 12 every packet is a Pololu packet to device 12 and the run is done; with 13 the
    Maestro ignores everything and the run is one error line naming the device number. The
    rod-linkage robot's Maestro as a builder sets it up; the Freenove robot's as ``hexopt
    emulate maestro --model`` does (24 channels, Go to the stance)."""
    import json

    from hexopt.cli import main
    from hexopt.clock import RealClock
    from hexopt.emulators import MaestroEmulator, PtyMaestroServer
    from hexopt.emulators.maestro_settings import builder_settings

    if robot == "3-dof":
        request.getfixturevalue("freenove_build")  # its compiled solver
        path, settings = FREENOVE, emulated_settings("--model", str(FREENOVE))
    else:
        path, settings = MODEL_PATH, builder_settings(model)
    level_i2c_bus(accel_noise_std_m_s2=0.03, gyro_noise_std_rad_s=0.001)
    emu = MaestroEmulator(clock=RealClock(), settings=settings)
    wire = Recording(emu)
    summary = tmp_path / "run.json"
    with PtyMaestroServer(wire) as server:
        got = main(["level", "--port", server.port_path, "--device-number", str(device),
                    "--i2c-bus", "3", "--model", str(path), "--summary", str(summary),
                    "--log", str(tmp_path / "run.csv")])
    err = capsys.readouterr().err
    assert got == code
    assert wire.raw.count(0xAA) == wire.raw.count(bytes([0xAA, device])) > 0
    if device == 12:
        assert json.loads(summary.read_text())["outcome"] == "done"
        assert len(emu.commands) == wire.raw.count(0xAA) and emu.errors == 0
    else:
        assert err.count("\n") == 1 and "is 13 not the Maestro's device number" in err
        assert len(emu.commands) == 0


def test_a_tilted_3dof_robot_moves_its_eighteen_servos_along_the_body_path(freenove_build, capsys,
                                                                            monkeypatch):
    """An MPU-6050 that reads 2 deg of roll and never changes, on the robot path against the
    emulated Maestro 24: the loop drives all eighteen channels, inside each one's Min/Max, to a
    pose whose feet (by the file's servo maps, through the kinematics) are the stance's feet
    moved rigidly (their distances kept) and the ground 2 deg off the body's level; then, the body having not moved, the response
    check's one error line."""
    import smbus2

    from hexopt.cli import main
    from hexopt.clock import RealClock
    from hexopt.emulators import MaestroEmulator, Mpu6050Emulator, PtyMaestroServer
    from conftest import sent_targets
    from hexopt.robot import serial_leg as sl
    from hexopt.robot.model import load_model

    tilt = np.radians(2.0)

    class Bus(Mpu6050Emulator):
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.close()

    up = 9.81 * np.array([0.0, np.sin(tilt), np.cos(tilt)])
    monkeypatch.setattr(smbus2, "SMBus", lambda n: Bus(lambda t: (up, np.zeros(3)), clock=RealClock(),
                                                       seed=1, accel_noise_std_m_s2=0.03,
                                                       gyro_noise_std_rad_s=0.001))
    serial = load_model(FREENOVE)
    emu = MaestroEmulator(clock=RealClock(), settings=emulated_settings("--model", str(FREENOVE)))
    with PtyMaestroServer(emu) as server:
        got = main(["level", "--port", server.port_path, "--i2c-bus", "3", "--model", str(FREENOVE)])
    err = capsys.readouterr().err
    assert got == 2 and [line for line in err.splitlines() if line.startswith("error:")] == [
        line for line in err.splitlines() if "the body did not respond as commanded" in line]
    sent = sent_targets(emu.commands)
    assert {c for c, _ in sent} == set(range(18)) and emu.errors == 0
    limits = {c: lim for c, (_, lim) in freenove_stance_pulses().items()}
    assert all(limits[c][0] <= us <= limits[c][1] for c, us in sent)
    last = dict(sent)
    feet = np.array([sl.foot_position(leg, [leg.servo(j).angle_rad(last[leg.servo(j).channel])
                                            for j in leg.joint_names]) for leg in serial.legs])
    stance = np.array([sl.foot_position(leg, leg.stance) for leg in serial.legs])
    pairs = np.triu_indices(6, 1)
    distances = lambda f: np.linalg.norm(f[:, None] - f[None], axis=-1)[pairs]  # noqa: E731
    assert np.max(np.abs(distances(feet) - distances(stance))) < 0.2e-3  # m: the feet stood still
    normal = np.linalg.svd(feet - feet.mean(axis=0))[2][-1]
    normal *= np.sign(normal[2])  # the ground's up, body frame: the body rolled 2 deg off it
    assert normal == pytest.approx([0.0, -np.sin(tilt), np.cos(tilt)], abs=5e-4)
