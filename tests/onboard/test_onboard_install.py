"""The robot's install, as the README gives it: a fresh venv with only numpy, pyserial and
smbus2, and a non-editable ``pip install --no-deps .``. The onboard commands run there
against the pty Maestro emulator; the commands that need CasADi, matplotlib or MuJoCo say so
in one ``error:`` line.

Builds the venv once per session (pip reaches the package index; about 30 s with a warm pip
cache). The working directory holds ``models/`` and ``build/paper_hexapod`` (the manifest
and the native library, as copied from the build machine), like the robot's.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import MODEL_PATH, ROOT, one_error_line

#: What the onboard venv gets from the package index, exactly (README "Onboard install").
ONBOARD_PACKAGES = ("numpy", "pyserial", "smbus2")
#: Sources a non-editable install needs (pyproject's packages and package data, readme, licence).
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "hexopt", "codegen")
PIP_TIMEOUT_S = 600


def _run(cmd, *, cwd, env=None, timeout=120):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=timeout)


def _clean_env(venv: Path) -> dict:
    """The robot's environment: the venv first on PATH, nothing of this checkout's."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "HEXOPT_BUILD_DIR", "PYTHONHOME")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(venv)
    return env


@pytest.fixture(scope="session")
def onboard(tmp_path_factory, build_dir):
    """(venv, robot working directory, env): the onboard install, built once."""
    root = tmp_path_factory.mktemp("onboard")
    venv = root / "venv"
    # No pip inside (ensurepip is most of a venv's set-up time): this interpreter's pip
    # installs into it (--python), so the venv holds exactly the packages below and hexopt.
    r = _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=root)
    assert r.returncode == 0, r.stderr
    env = _clean_env(venv)
    pip = [sys.executable, "-m", "pip", "--python", venv / "bin" / "python",
           "--disable-pip-version-check", "-q"]
    r = _run([*pip, "install", *ONBOARD_PACKAGES], cwd=root, env=env, timeout=PIP_TIMEOUT_S)
    assert r.returncode == 0, r.stdout + r.stderr
    # A copy of the sources, so pip's in-tree build writes nothing into this checkout.
    src = root / "src"
    src.mkdir()
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(path, src / name)
    r = _run([*pip, "install", "--no-deps", src], cwd=root, env=env, timeout=PIP_TIMEOUT_S)
    assert r.returncode == 0, r.stdout + r.stderr
    robot = root / "robot"
    (robot / "models").mkdir(parents=True)
    for model in MODEL_PATH.parent.glob("*.toml"):  # hexopt level's and hexopt walk's defaults
        shutil.copy2(model, robot / "models" / model.name)
    shutil.copytree(build_dir, robot / "build" / build_dir.name,
                    ignore=shutil.ignore_patterns("obj", "armhf", "*.c", "*.h"))
    return venv, robot, env


def hexopt(onboard, *args, cwd=None, timeout=120):
    venv, robot, env = onboard
    return _run([venv / "bin" / "hexopt", *args], cwd=cwd or robot, env=env, timeout=timeout)


def test_the_venv_is_the_onboard_install(onboard):
    """Only the three packages: no CasADi, matplotlib or MuJoCo; hexopt is installed into
    site-packages, not linked to this checkout."""
    venv, robot, env = onboard
    code = ("import importlib.util, json, hexopt\n"
            "print(json.dumps({'file': hexopt.__file__, 'missing': [m for m in "
            "('casadi', 'matplotlib', 'mujoco', 'pytest') if importlib.util.find_spec(m) is None]}))")
    r = _run([venv / "bin" / "python", "-c", code], cwd=robot, env=env)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["missing"] == ["casadi", "matplotlib", "mujoco", "pytest"]
    assert "site-packages" in info["file"] and not info["file"].startswith(str(ROOT))


@pytest.mark.parametrize("args", [["--help"], ["level", "--help"], ["walk", "--help"], ["imu", "--help"],
                                  ["servo", "--help"], ["emulate", "maestro", "--help"]],
                         ids=["hexopt", "level", "walk", "imu", "servo", "emulate-maestro"])
def test_help(onboard, args):
    r = hexopt(onboard, *args)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "usage: hexopt" in r.stdout


@pytest.fixture
def maestro_port():
    """A Maestro emulator on a pty, in real time, holding a stance on channels 0..11."""
    from hexopt.clock import RealClock
    from hexopt.emulators import MaestroEmulator, PtyMaestroServer

    emu = MaestroEmulator(12, clock=RealClock(), initial_us={ch: 1400.0 + 10 * ch for ch in range(12)})
    with PtyMaestroServer(emu) as server:
        yield server.port_path


def test_servo_status_over_the_pty(onboard, maestro_port):
    r = hexopt(onboard, "servo", "--port", maestro_port, "--status")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].split() == ["channel", "position_us"]
    positions = {int(c): float(us) for c, us in (line.split() for line in lines[1:13])}
    assert positions == {ch: 1400.0 + 10 * ch for ch in range(12)}
    assert "moving   no" in r.stdout and "errors   0x0000 none" in r.stdout


@pytest.mark.parametrize("command,summary_key,log_column", [("level", "success", "event"),
                                                            ("walk", "distance_m", "gait_phase")],
                         ids=["level", "walk"])
def test_a_missing_i2c_bus_is_one_line_with_a_record(onboard, maestro_port, command, summary_key,
                                                     log_column):
    """The robot's commands in the onboard install (``hexopt level``, ``hexopt walk``): the
    default model from the working directory, the compiled solver and the walking modules
    without CasADi, matplotlib or MuJoCo (checked before anything moves), then the missing I2C
    bus is a fault: one line naming it, exit 2, and still a summary (with the command's own
    keys) and a log (with its own columns)."""
    if Path("/dev/i2c-99").exists():
        pytest.skip("this machine has an I2C bus 99")
    venv, robot, env = onboard
    r = hexopt(onboard, command, "--port", maestro_port, "--i2c-bus", "99",
               "--summary", "run.json", "--log", "run.csv")
    one_error_line(r, "I2C bus 99", "/dev/i2c-99")
    doc = json.loads((robot / "run.json").read_text())
    assert doc["outcome"] == "fault" and "I2C bus 99" in doc["message"] and doc["success"] is False
    assert summary_key in doc
    with open(robot / "run.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [row["event"] for row in rows] == ["start", "fault", "end"]
    assert "I2C bus 99" in rows[1]["detail"]
    assert log_column in rows[0]


def test_every_package_of_the_source_tree_is_installed(onboard):
    """pyproject's package list against the source tree: a subpackage left out of it imports in
    the editable install and fails on the robot (hexopt.calibration, hexopt.stepping and
    hexopt.walking once were)."""
    venv, robot, env = onboard
    r = _run([venv / "bin" / "python", "-c", "import hexopt, os; print(os.path.dirname(hexopt.__file__))"],
             cwd=robot, env=env)
    assert r.returncode == 0, r.stderr
    installed = Path(r.stdout.strip())
    source = {p.name for p in (ROOT / "hexopt").iterdir() if (p / "__init__.py").is_file()}
    assert source and all((installed / name / "__init__.py").is_file() for name in source), \
        sorted(name for name in source if not (installed / name / "__init__.py").is_file())


def test_default_model_needs_the_models_directory(onboard, tmp_path):
    r = hexopt(onboard, "level", "--port", "/dev/null", cwd=tmp_path)
    one_error_line(r, "no default model", "--model")


def test_imu_on_a_missing_bus_is_one_line(onboard):
    if Path("/dev/i2c-98").exists():
        pytest.skip("this machine has an I2C bus 98")
    r = hexopt(onboard, "imu", "--bus", "98", "--count", "1")
    one_error_line(r, "I2C bus 98")


@pytest.mark.parametrize("args,package", [
    (["codegen", "models/paper_hexapod.toml", "-o", "out"], "CasADi"),
    (["bench", "models/paper_hexapod.toml"], "CasADi"),
    (["envelope", "models/paper_hexapod.toml"], "CasADi"),
    (["plot-leg", "models/paper_hexapod.toml"], "matplotlib"),
    (["plot", "run.csv"], "matplotlib"),
    (["level", "--sim"], "MuJoCo"),
    (["level", "--port", "/dev/null", "--method", "sqp"], "CasADi"),
    (["level", "--port", "/dev/null", "--plot", "run.png"], "matplotlib"),
    (["twin-bench", "--yaws", "1"], "MuJoCo"),
    (["walk", "--sim"], "MuJoCo"),
    (["walk", "--port", "/dev/null", "--plot", "walk.png"], "matplotlib"),
    (["walk-bench"], "MuJoCo"),
], ids=["codegen", "bench", "envelope", "plot-leg", "plot", "level-sim", "level-sqp", "level-plot",
        "twin-bench", "walk-sim", "walk-plot", "walk-bench"])
def test_commands_that_need_a_missing_package_say_so(onboard, args, package):
    r = hexopt(onboard, *args)
    one_error_line(r, f"needs {package}", "pip install")


def test_a_raspberry_pi_compiles_its_solver_on_the_robot(onboard, pca9685_model):
    """docs/raspberry-pi.md's route for a 64-bit Pi (no armhf library fits it): the build
    directory copied with its generated C but no library, ``python -m hexopt.codegen.compile``
    run in the onboard venv (gcc only, no CasADi), and ``hexopt level`` on the PCA9685 model then
    loads that library and stops at the missing bus; before the compile it stops at the missing
    library instead (so the second run shows the compiled one loaded)."""
    if Path("/dev/i2c-99").exists():
        pytest.skip("this machine has an I2C bus 99")
    from hexopt.compiled.runtime import default_build_dir

    venv, robot, env = onboard
    src = default_build_dir(pca9685_model)
    dst = robot / "build" / src.name
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("obj", "armhf", "liblevelling.so", "levelling_cli"))
    assert (dst / "levelling_gen.c").is_file() and not (dst / "liblevelling.so").exists()
    level = ("level", "--model", "models/paper_hexapod_pca9685.toml", "--i2c-bus", "99")
    one_error_line(hexopt(onboard, *level), "liblevelling.so")
    r = _run([venv / "bin" / "python", "-m", "hexopt.codegen.compile", dst, "--target", "native"], cwd=robot,
             env=env, timeout=PIP_TIMEOUT_S)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (dst / "liblevelling.so").is_file()
    one_error_line(hexopt(onboard, *level), "cannot open I2C bus 99 (/dev/i2c-99)")


def test_the_3dof_robot_levels_on_its_pca9685_boards_in_the_onboard_install(onboard, freenove_pca9685_build):
    """``hexopt level`` of the Freenove robot on its two PCA9685 boards, in the onboard venv,
    through the real drivers against emulators on one emulated Pi bus (tests/pi_robot.py: both
    boards, each board's clock off, and an MPU-6050 following the pose they emit): no --port,
    the bus from the model, the compiled 3-DOF solver copied from the build machine, and the
    body levelled."""
    from hexopt.compiled.runtime import default_build_dir

    venv, robot, env = onboard
    src = default_build_dir(freenove_pca9685_build)
    shutil.copytree(src, robot / "build" / src.name, dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("obj", "armhf", "*.c", "*.h"))
    r = _run([venv / "bin" / "python", ROOT / "tests" / "pi_robot.py", "--tilt", "4", "--clock-error", "0.03",
              "-0.02", "--", "level", "--model", "models/freenove_big_hexapod_pca9685.toml", "--summary",
              "pi.json"], cwd=robot, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "buses opened: [1]" in r.stdout and "PCA9685 0x40, 0x41, MPU-6050 on I2C bus 1" in r.stdout
    doc = json.loads((robot / "pi.json").read_text())
    assert doc["outcome"] == "done" and doc["success"] is True


def test_the_boards_clocks_are_timed_in_the_onboard_install(onboard, freenove_pca9685_build):
    """``hexopt servo --clock`` of the Freenove robot in the onboard venv: both boards' clocks
    timed on their probes' GPIO lines (emulated: tests/pi_robot.py --gpio) through the real
    PCA9685 driver and the standard library's GPIO code, no CasADi or MuJoCo."""
    venv, robot, env = onboard
    r = _run([venv / "bin" / "python", ROOT / "tests" / "pi_robot.py", "--clock-error", "0.03", "-0.02", "--gpio",
              "--", "servo", "--model", "models/freenove_big_hexapod_pca9685.toml", "--clock"], cwd=robot, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("PCA9685 board")]
    assert len(lines) == 2 and "clock factor 1.0300" in lines[0] and "clock factor 0.9800" in lines[1]
