"""Shared fixtures (the reference model, the compiled solver, the repository paths) and the
layers: a test's directory under tests/ says which layer it belongs to and sets its markers.

- ``unit/<package>/``: one package's logic, fast, no simulator (marker ``unit``);
- ``emulators/``: the register-map and protocol emulators, pty servers, third-party clients
  (``emulators``);
- ``twin/``: anything that runs the MuJoCo twin (``twin`` and ``sim``);
- ``onboard/``: the robot's venv install (``onboard``); ``cross/``: the armhf toolchain and
  qemu-arm (``cross``); ``notebooks/``: the notebooks (``notebook``); ``docs/``: the
  repository's own checks, docs, links, shape and layers (``docs``).

``make test-fast`` runs ``-m "unit or docs"``; ``make test`` runs everything.
tests/docs/test_test_layout.py checks that every test file lives in one of these.
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
MODEL_PATH = ROOT / "models" / "paper_hexapod.toml"
DATA = TESTS / "data"

#: The layer directories under tests/ and the markers each sets on its tests.
LAYERS = {
    "unit": ("unit",),
    "emulators": ("emulators",),
    "twin": ("twin", "sim"),
    "onboard": ("onboard",),
    "cross": ("cross",),
    "notebooks": ("notebook",),
    "docs": ("docs",),
}

# Modules the tests import by name: tests/format_fingerprints.py, tests/unit/loop/scripted.py,
# tests/data/golden/cases.py.
for _helpers in (DATA / "golden", TESTS / "unit" / "loop", TESTS):
    if str(_helpers) not in sys.path:
        sys.path.insert(0, str(_helpers))


# The robot's bus and port locks (hexopt.cli.lock) in a directory of this test session's own —
# one per pytest-xdist worker — not the machine's /run/lock: two workers' robot-path tests on
# the same emulated bus number, or a process another run left behind, would otherwise hold each
# other's lock ("the robot is in use"). A test that checks the locks sets its own directory.
# Removed when the session ends: every test run would otherwise leave one behind in /tmp.
os.environ["HEXOPT_LOCK_DIR"] = tempfile.mkdtemp(prefix=f"hexopt-locks-{os.environ.get('PYTEST_XDIST_WORKER', 'main')}-")
atexit.register(shutil.rmtree, os.environ["HEXOPT_LOCK_DIR"], ignore_errors=True)


def layer_of(path) -> str | None:
    """The layer directory (a key of :data:`LAYERS`) a file under tests/ is in, else None."""
    try:
        parts = Path(path).resolve().relative_to(TESTS).parts
    except ValueError:
        return None
    return parts[0] if len(parts) > 1 and parts[0] in LAYERS else None


def pytest_collection_modifyitems(config, items):
    """Mark every test by its directory (:data:`LAYERS`)."""
    for item in items:
        for name in LAYERS.get(layer_of(item.path), ()):
            item.add_marker(name)


def current_build(model_path):
    """(model, its build directory in build/), the compiled solver current there: the fault
    matrix's :func:`~hexopt.bench.fault_matrix.ensure_solver`, which locks the check and the
    build against the session's other workers."""
    from hexopt.bench.fault_matrix import ensure_solver

    return ensure_solver(model_path)


@pytest.fixture(scope="session")
def model():
    """The paper's robot, loaded once."""
    import hexopt

    return hexopt.load_model(MODEL_PATH)


@pytest.fixture(scope="session")
def pca9685_model():
    """The paper's robot on a PCA9685 (models/paper_hexapod_pca9685.toml), with its compiled
    solver current in build/ (``make test`` builds only the default model's: built now if
    stale, for every test that levels it)."""
    return current_build(ROOT / "models" / "paper_hexapod_pca9685.toml")[0]


@pytest.fixture(scope="session")
def freenove_build():
    """The Freenove 3-DOF robot (models/freenove_big_hexapod.toml) and the directory of its
    compiled level phase, current in build/ (built now, native only, if stale)."""
    return current_build(ROOT / "models" / "freenove_big_hexapod.toml")


@pytest.fixture(scope="session")
def freenove_pca9685_build():
    """The Freenove 3-DOF robot on its two PCA9685 boards
    (models/freenove_big_hexapod_pca9685.toml), its compiled level phase current in build/
    (built now, native only, if stale)."""
    return current_build(ROOT / "models" / "freenove_big_hexapod_pca9685.toml")[0]


@pytest.fixture(scope="session")
def model_text() -> str:
    return MODEL_PATH.read_text()


@pytest.fixture(scope="session")
def build_dir(model, tmp_path_factory):
    """A compiled levelling solver of the reference model: ``build/paper_hexapod`` when it is
    current (``make test`` regenerates it first), else built now into a temporary directory
    (native, plus armhf when the cross compiler is installed)."""
    from hexopt.codegen.manifest import stale_reasons
    from hexopt.compiled.runtime import default_build_dir

    default = default_build_dir(model)
    if not stale_reasons(default, model):
        return default
    from hexopt.codegen.build import build

    out = tmp_path_factory.mktemp("build") / model.name
    build(model.path, out, target="auto")
    return out


@pytest.fixture(scope="session")
def single_build(model, tmp_path_factory):
    """The single-precision build (casadi_real = float): native, plus armhf when possible."""
    from hexopt.codegen.build import build

    out = tmp_path_factory.mktemp("single") / model.name
    build(model.path, out, target="auto", precision="single")
    return out


@pytest.fixture(scope="session")
def problem_files(model, tmp_path_factory):
    """1000 reachable problems and 100 beyond the envelope, as levelling_cli input files: p
    vectors (the NLP) and (knees, hips, up) (the one call)."""
    from hexopt.bench import measure as bm
    from hexopt.bench.cases import reachable_cases, unreachable_cases
    from hexopt.levelling.problem import make_problem

    tmp = tmp_path_factory.mktemp("cross")
    reach_cases = reachable_cases(model, 1000, seed=7101)
    beyond_cases = unreachable_cases(model, 100, seed=7102, max_tilt=math.radians(40.0))
    reach = [make_problem(model, *c) for c in reach_cases]
    beyond = [make_problem(model, *c) for c in beyond_cases]
    return {"reachable": (reach, bm.write_problems(tmp / "reachable.txt", [p.parameters() for p in reach])),
            "beyond": (beyond, bm.write_problems(tmp / "beyond.txt", [p.parameters() for p in beyond])),
            "reachable_in": (reach_cases, bm.write_problems(tmp / "reachable_in.txt",
                                                            [np.concatenate(c) for c in reach_cases])),
            "beyond_in": (beyond_cases, bm.write_problems(tmp / "beyond_in.txt",
                                                          [np.concatenate(c) for c in beyond_cases]))}


#: Bad levelling input: (id, argument changed, text the error must name), for every solver.
BAD_INPUT = [
    ("up-nan", dict(up=[np.nan, 0, 1]), "up"),
    ("up-inf", dict(up=[0, 0, np.inf]), "up"),
    ("up-zero", dict(up=[0, 0, 0]), "zero"),
    ("up-fallen", dict(up=[1, 0, 0.9]), "fallen"),
    ("up-shape", dict(up=[0, 1]), "up"),
    ("knees-shape", dict(knees=np.ones(5)), "knees"),
    ("hips-nan", dict(hips=[0, 0, np.nan, 0, 0, 0]), "LR"),
    ("knee-over-limit", dict(knees=[1.0, 1.0, 1.0, 1.0, 2.0, 1.0]), "RM"),
    ("hip-over-limit", dict(hips=[0, 0, 0, -1.2, 0, 0]), "RF"),
]


@pytest.fixture
def level_i2c_bus(monkeypatch):
    """``level_i2c_bus(**noise)``: ``smbus2.SMBus(n)`` opens an emulated MPU-6050 lying level
    (1 g on z, no rotation, real time), for the robot path run in process; keyword arguments
    go to :class:`hexopt.emulators.Mpu6050Emulator` (noise, ...)."""
    import smbus2

    from hexopt.clock import RealClock
    from hexopt.emulators import Mpu6050Emulator

    class Bus(Mpu6050Emulator):  # smbus2.SMBus is a context manager
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.close()

    def install(**kwargs):
        monkeypatch.setattr(smbus2, "SMBus", lambda n: Bus(lambda t: (np.array([0, 0, 9.81]), np.zeros(3)),
                                                           clock=RealClock(), seed=1, **kwargs))

    return install


def one_error_line(r, *fragments):
    """A finished command (``subprocess.CompletedProcess``) ended as an expected fault: exit 2,
    no traceback, exactly one ``error: ...`` line on stderr, containing every fragment."""
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def sent_targets(commands):
    """(channel, µs) of every Set Target (0x84) / Set Multiple Targets (0x9F) the Maestro
    emulator executed (its ``commands`` log)."""
    out = []
    for _, cmd, data in commands:
        if cmd == 0x84:
            out.append((data[0], (data[1] | data[2] << 7) / 4))
        elif cmd == 0x9F:
            out.extend((data[1] + i, (data[2 + 2 * i] | data[3 + 2 * i] << 7) / 4) for i in range(data[0]))
    return out
