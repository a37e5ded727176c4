"""Layers run one way: the core imports no driver, simulator or plotting code, nor the
compiled runtime or anything above it (hexopt.solve chooses between them); the onboard path
imports no CasADi."""

from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys

import pytest

from conftest import ROOT

import hexopt.levelling
import hexopt.robot


def _modules(package) -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(package.__path__, package.__name__ + "."))


#: The core: every module of hexopt.robot and hexopt.levelling (found, not listed).
CORE = _modules(hexopt.robot) + _modules(hexopt.levelling) + ["hexopt.scenarios"]
#: What the core must not import: drivers, simulator, plotting, the runner, the compiled
#: runtime and its ABI, and the layers above the core (the dispatcher, codegen, the bench).
FORBIDDEN_IN_CORE = ["hexopt.imu", "hexopt.servo", "hexopt.sim", "hexopt.emulators", "hexopt.plotting",
                     "hexopt.runner", "hexopt.compiled", "hexopt.solve", "hexopt.codegen", "hexopt.bench",
                     "matplotlib", "mujoco", "serial", "smbus2"]
ONBOARD = ["hexopt.compiled.runtime", "hexopt.solve", "hexopt.imu", "hexopt.servo", "hexopt.runner",
           "hexopt.cli.level", "hexopt.cli.drivers",
           "hexopt.walking.gait", "hexopt.walking.legs", "hexopt.walking.walker", "hexopt.cli.walk"]


def _import_with_blocked(modules, blocked, then: str = ""):
    code = (
        "import sys\n"
        f"BLOCKED = {blocked!r}\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if any(name == b or name.startswith(b + '.') for b in BLOCKED):\n"
        "            raise ImportError(f'{name} is blocked')\n"
        "sys.meta_path.insert(0, Block())\n"
        f"import importlib\nfor m in {modules!r}:\n    importlib.import_module(m)\n"
        "import hexopt\n"
        "m = hexopt.load_model('models/paper_hexapod.toml')\n"
        "k, h = m.stance()\n"
        "hexopt.solve_levelling_closed_form(m, k, h, [0.05, 0.02, 1.0])\n"
        f"{then}"
        "print('ok')\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)


def imported_names(source: str) -> set[str]:
    """Every module an ``import``/``from ... import`` anywhere in ``source`` names (function
    bodies included: lazy imports count), with ``from a import b`` as both ``a`` and ``a.b``."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def _forbidden(names: set[str]) -> set[str]:
    return {n for n in names if any(n == b or n.startswith(b + ".") for b in FORBIDDEN_IN_CORE)}


def test_core_imports_no_driver_simulator_or_plotting():
    r = _import_with_blocked(CORE, FORBIDDEN_IN_CORE,
                             then="hexopt.levelling.nlp.solve_nlp(m, k, h, [0.05, 0.02, 1.0])\n")
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_core_source_names_nothing_above_it():
    """Not even a lazy import inside a function: the core knows nothing of hexopt.compiled."""
    assert {"hexopt.levelling.nlp", "hexopt.levelling.problem_expr", "hexopt.robot.kinematics"} <= set(CORE)
    bad = {}
    for module in CORE:
        path = ROOT / (module.replace(".", "/") + ".py")
        found = _forbidden(imported_names(path.read_text()))
        if found:
            bad[module] = sorted(found)
    assert not bad, f"core modules importing from above the core: {bad}"


def test_the_source_check_can_fail():
    lazy = "def f():\n    from hexopt.compiled import abi\n    import hexopt.solve\n"
    assert _forbidden(imported_names(lazy)) == {"hexopt.compiled", "hexopt.compiled.abi", "hexopt.solve"}
    assert _forbidden(imported_names("from hexopt import compiled\n")) == {"hexopt.compiled"}
    assert not _forbidden(imported_names("from hexopt.levelling import layout\nimport numpy\n"))


@pytest.mark.parametrize("module", ONBOARD)
def test_onboard_imports_no_casadi(module):
    r = _import_with_blocked([module], ["casadi"])
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_bring_up_tools_load_no_emulator():
    """`hexopt imu` / `hexopt servo` on the robot: the drivers and the real clock, no emulator."""
    r = _import_with_blocked(["hexopt.cli.drivers", "hexopt.clock"], ["hexopt.emulators", "hexopt.sim", "casadi"])
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_blocking_works():
    # The check itself can fail: importing a blocked module is refused.
    r = _import_with_blocked(["hexopt.levelling.nlp"], ["casadi"])
    assert r.returncode == 0  # levelling loads CasADi lazily ...
    r = _import_with_blocked(["hexopt.sim.mjcf"], ["mujoco", "hexopt.sim"])
    assert r.returncode != 0 and "blocked" in r.stderr
    r = _import_with_blocked(["hexopt.solve"], ["hexopt.compiled"],
                             then="hexopt.solve_levelling(m, k, h, [0, 0, 1], method='compiled')\n")
    assert r.returncode != 0 and "hexopt.compiled" in r.stderr and "blocked" in r.stderr
