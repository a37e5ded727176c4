"""Layers run one way. :data:`LAYERS` places every module of ``hexopt`` (and of
``hexopt.codegen``, the ``codegen/`` directory) in one ordered table, bottom first, and no
``import`` anywhere in a module's source — a lazy one inside a function, or one under
``TYPE_CHECKING``, included — names a module of a higher layer. Modules of one layer may
import each other. On top of the table: the core imports no driver, simulator or plotting
library, and the onboard path imports no CasADi (both checked by importing with the
forbidden modules blocked)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from blocked_imports import import_with_blocked as _import_with_blocked
from conftest import ROOT

#: The layers, bottom first: (layer, entries). An entry names a module or a package; a
#: package covers every module under it, and a module is placed by its longest entry (so
#: ``hexopt.calibration.procedure`` sits with the loop while the rest of
#: ``hexopt.calibration`` is core). The root ``hexopt`` entry covers only the package's own
#: ``__init__`` (the top-level API), never the modules under it.
LAYERS = (
    ("errors", ("hexopt.errors",)),
    # the core: the robot as data and geometry, the levelling problem, the calibration's model
    ("robot", ("hexopt.robot",)),
    ("levelling", ("hexopt.levelling",)),
    ("calibration", ("hexopt.calibration",)),
    # the solvers: the generated C's runtime, and the dispatcher over every method
    ("compiled", ("hexopt.compiled",)),
    ("solve", ("hexopt.solve",)),
    # the ports the loop runs behind, as protocols the drivers implement
    ("hardware interface", ("hexopt.hardware",)),
    ("drivers", ("hexopt.imu", "hexopt.servo")),
    ("api", ("hexopt",)),
    # the build tool: generates the solver's C from the core and compiles it
    ("codegen", ("hexopt.codegen",)),
    ("clock", ("hexopt.clock", "hexopt.stop_signals")),
    ("records", ("hexopt.record", "hexopt.record_mcap")),
    # the sweep executor every benchmark and design sweep runs through (Dask lazily)
    ("sweep", ("hexopt.sweep",)),
    # the loop and its parts, and the calibration's run of the robot through its plan
    ("loop", ("hexopt.loop", "hexopt.runner", "hexopt.calibration.procedure")),
    ("stepping", ("hexopt.stepping",)),
    ("walking", ("hexopt.walking",)),
    ("emulators", ("hexopt.emulators",)),
    ("twin", ("hexopt.sim",)),
    ("scenarios", ("hexopt.scenarios",)),
    ("bench", ("hexopt.bench",)),
    # design exploration: candidates of a model scored in a sweep
    ("design", ("hexopt.design",)),
    ("plotting", ("hexopt.plotting",)),
    ("cli", ("hexopt.cli",)),
    ("entry points", ("hexopt.__main__",)),
)
#: The packages' directories on disk (``hexopt.codegen`` is mapped onto ``codegen/``).
SOURCES = {"hexopt": ROOT / "hexopt", "hexopt.codegen": ROOT / "codegen"}


def modules_on_disk(sources: dict = SOURCES) -> dict:
    """Every Python module under ``sources``: {dotted name: path}."""
    found = {}
    for package, root in sources.items():
        for path in sorted(Path(root).rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found.setdefault(".".join([package, *parts]), path)
    return found


def layer_of(module: str, layers=LAYERS) -> int | None:
    """Index of the layer ``module`` is placed in (its longest entry), None: not placed."""
    best, rank = -1, None
    for i, (_, entries) in enumerate(layers):
        for entry in entries:
            covers = module == entry or (entry != "hexopt" and module.startswith(entry + "."))
            if covers and len(entry) > best:
                best, rank = len(entry), i
    return rank


def imported_modules(source: str, module: str, is_package: bool, known) -> set:
    """The hexopt modules every ``import`` / ``from … import`` anywhere in ``source`` names
    (function bodies and ``TYPE_CHECKING`` blocks included). ``from a import b`` names
    ``a.b`` when that is a module in ``known``, else ``a``; relative imports are resolved
    against ``module`` (a package's ``__init__`` when ``is_package``)."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                here = module.split(".") if is_package else module.split(".")[:-1]
                here = here[:len(here) - (node.level - 1)]
                base = ".".join(here + ([node.module] if node.module else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                names.add(sub if sub in known else base)
    return {n for n in names if n == "hexopt" or n.startswith("hexopt.")}


def upward_imports(modules: dict, layers=LAYERS) -> dict:
    """{module: [(imported, its layer)]} for every import that runs up the table, and for
    every unplaced module or imported module: {module: [(module, None)]}."""
    known = set(modules)
    bad = {}
    for module, source in modules.items():
        rank = layer_of(module, layers)
        if rank is None:
            bad.setdefault(module, []).append((module, None))
            continue
        is_package = str(source).endswith("__init__.py") if isinstance(source, Path) else False
        text = source.read_text() if isinstance(source, Path) else source
        for name in sorted(imported_modules(text, module, is_package, known)):
            theirs = layer_of(name, layers)
            if theirs is None or theirs > rank:
                bad.setdefault(module, []).append((name, None if theirs is None else layers[theirs][0]))
    return bad


def test_every_module_is_placed():
    on_disk = modules_on_disk()
    assert {"hexopt", "hexopt.robot.kinematics", "hexopt.codegen.manifest", "hexopt.cli"} <= set(on_disk)
    unplaced = sorted(m for m in on_disk if layer_of(m) is None)
    assert not unplaced, f"modules the layer table does not place: {unplaced}"


def test_no_import_runs_up_the_table():
    bad = upward_imports(modules_on_disk())
    assert not bad, "imports up the layer table (module: [(imported, its layer)]): " + "; ".join(
        f"{m} ({LAYERS[layer_of(m)][0] if layer_of(m) is not None else 'unplaced'}): {v}"
        for m, v in sorted(bad.items()))


def test_the_table_check_can_fail():
    """A lazy import up the table, an import of an unplaced module, and an unplaced module
    are each reported; imports down and sideways are not."""
    modules = {
        "hexopt.levelling.x": "def f():\n    from hexopt.sim import twin\n    import hexopt.robot.tilt\n",
        "hexopt.robot.y": "from hexopt.robot import tilt\nfrom hexopt import errors\n",
        "hexopt.robot.tilt": "",
        "hexopt.errors": "",
        "hexopt.sim.twin": "from hexopt.nowhere import thing\n",
        "hexopt.nowhere": "",
        "hexopt.robot.z": "if False:\n    from hexopt.cli import main\n",
    }
    bad = upward_imports(modules)
    assert bad == {"hexopt.levelling.x": [("hexopt.sim.twin", "twin")],
                   "hexopt.sim.twin": [("hexopt.nowhere", None)],
                   "hexopt.nowhere": [("hexopt.nowhere", None)],
                   "hexopt.robot.z": [("hexopt.cli", "cli")]}
    # the root package covers only its own __init__; the longest entry wins
    assert layer_of("hexopt.nowhere") is None and layer_of("hexopt") is not None
    assert LAYERS[layer_of("hexopt.calibration.procedure")][0] == "loop"
    assert LAYERS[layer_of("hexopt.calibration.estimate")][0] == "calibration"
    assert LAYERS[layer_of("hexopt.loop.anything")][0] == "loop"


def test_relative_imports_are_resolved():
    known = {"hexopt.codegen", "hexopt.codegen.sources", "hexopt.codegen.build"}
    src = "from . import sources\nfrom .build import x\n"
    assert imported_modules(src, "hexopt.codegen.manifest", False, known) == {
        "hexopt.codegen.sources", "hexopt.codegen.build"}


# -- what the core and the onboard path may load at all -------------------------------------

def _layer_modules(*names) -> list:
    return sorted(m for m in modules_on_disk() if layer_of(m) is not None and LAYERS[layer_of(m)][0] in names)


#: The core: every module of the robot and levelling layers (found, not listed).
CORE = _layer_modules("robot", "levelling")
#: What the core must not load, not even through a dynamic import: the layers above it and
#: the libraries of plotting, the twin's physics and the drivers' buses.
FORBIDDEN_IN_CORE = ["hexopt.imu", "hexopt.servo", "hexopt.sim", "hexopt.emulators", "hexopt.plotting",
                     "hexopt.runner", "hexopt.loop", "hexopt.compiled", "hexopt.solve", "hexopt.codegen",
                     "hexopt.bench", "matplotlib", "mujoco", "serial", "smbus2"]
ONBOARD = ["hexopt.compiled.runtime", "hexopt.solve", "hexopt.imu", "hexopt.servo", "hexopt.runner",
           "hexopt.cli.level", "hexopt.cli.drivers", "hexopt.cli.robot", "hexopt.cli.pca9685_servo",
           "hexopt.servo.pca9685", "hexopt.loop.rest_pose", "hexopt.levelling.plan_table",
           "hexopt.stepping.reposition_run", "hexopt.stepping.serial_reposition_run",
           "hexopt.levelling.serial_plan_table",
           "hexopt.walking.gait", "hexopt.walking.legs", "hexopt.walking.walker", "hexopt.cli.walk",
           "hexopt.walking.walk_shell", "hexopt.walking.serial_walker"]


def test_core_imports_no_driver_simulator_or_plotting():
    assert {"hexopt.levelling.nlp", "hexopt.levelling.problem_expr", "hexopt.robot.kinematics"} <= set(CORE)
    r = _import_with_blocked(CORE, FORBIDDEN_IN_CORE,
                             then="hexopt.levelling.nlp.solve_nlp(m, k, h, [0.05, 0.02, 1.0])\n")
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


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
