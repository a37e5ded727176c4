"""``hexopt level --reposition`` on a 3-DOF robot needs no CasADi on the robot path: the feet
come from the table the codegen step wrote (``build/<model>/serial_reposition.npz``); a missing
table, another model's, one of another format or one for rod-linkage legs is one ``error:``
line naming the file and saying to rebuild, exit 2, before anything opens."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, one_error_line

NO_CASADI = "import sys\nsys.modules['casadi'] = None  # as if not installed\n"
FREENOVE = str(ROOT / "models" / "freenove_big_hexapod.toml")


def _level(argv, env=None):
    code = NO_CASADI + f"from hexopt.cli import main\nsys.exit(main({argv!r}))\n"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, **(env or {})})


def test_reposition_without_casadi_gets_to_the_robot(tmp_path, freenove_build):
    _, out = freenove_build
    port = str(tmp_path / "no-such-port")
    r = _level(["level", "--model", FREENOVE, "--port", port, "--reposition"], {"HEXOPT_BUILD_DIR": str(out)})
    one_error_line(r, "I2C bus")  # past the table and the packages: opening the hardware
    assert "CasADi" not in r.stderr and "serial_reposition.npz" not in r.stderr


def test_planning_runs_without_casadi(freenove_build):
    """The table read, checked and searched, the placement put on the ground and checked to
    level 33.5 deg facing uphill (which the stance does not), with CasADi absent."""
    _, out = freenove_build
    code = NO_CASADI + (
        "import math\nimport numpy as np\nfrom hexopt.robot.model import load_model\nfrom hexopt.robot import tilt\n"
        "from hexopt.levelling import serial_plan_table as spt\n"
        "from hexopt.levelling.serial_placement import levels\n"
        "from hexopt.levelling.serial_path import feet_of\n"
        f"m = load_model({FREENOVE!r})\n"
        f"t = spt.read_table({str(out / 'serial_reposition.npz')!r}, m)\n"
        "q = np.array([leg.stance for leg in m.legs])\n"
        "up = tilt.up_on_slope(math.radians(33.5), 0.0, tilt.fit_plane(feet_of(m, q))[0])\n"
        "c = spt.choose_feet(m, t, q, up, math.radians(33.5), 0.0)\n"
        "assert c.placement is not None and levels(m, c.placement.joints, up)[0], c\n"
        "assert not levels(m, q, up)[0]\n"
        "assert 'casadi' not in [n for n, v in sys.modules.items() if v is not None]\n"
        "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


@pytest.mark.parametrize("damage", ["missing", "another model", "another format", "rod-linkage legs"])
def test_a_bad_table_is_one_error_line(tmp_path, freenove_build, damage):
    _, build = freenove_build
    out = tmp_path / "build"
    shutil.copytree(build, out, ignore=shutil.ignore_patterns("obj", "armhf", "*.c", "*.h", "calibration*"))
    table = out / "serial_reposition.npz"
    if damage == "missing":
        table.unlink()
    else:
        with np.load(table) as z:
            data = {k: z[k] for k in z.files}
        key, value = {"another model": ("model_sha256", "0" * 64), "another format": ("format", 99),
                      "rod-linkage legs": ("problem", "rod-linkage")}[damage]
        data[key] = np.array(value)
        with open(table, "wb") as fh:
            np.savez(fh, **data)
    r = _level(["level", "--model", FREENOVE, "--sim", "--ideal", "--reposition"], {"HEXOPT_BUILD_DIR": str(out)})
    one_error_line(r, str(table), "rebuild", {"missing": "missing", "another model": "another model file",
                                             "another format": "format 99",
                                             "rod-linkage legs": "'rod-linkage' legs"}[damage])


def test_the_manifest_lists_the_table_and_a_changed_one_is_stale(tmp_path, freenove_build):
    import json

    from hexopt.codegen.manifest import stale_reasons
    from hexopt.codegen.sources import sha256_file

    model, build = freenove_build
    entry = json.loads((build / "manifest.json").read_text())["reposition_table"]
    assert entry["file"] == "serial_reposition.npz" and entry["problem"] == "serial-3dof"
    assert entry["sha256"] == sha256_file(build / entry["file"]) and stale_reasons(build, model) == []
    out = tmp_path / "build"
    shutil.copytree(build, out, ignore=shutil.ignore_patterns("obj", "armhf", "calibration*"))
    (out / entry["file"]).unlink()
    assert any("3-DOF repositioning table" in r and "missing" in r for r in stale_reasons(out, model))
