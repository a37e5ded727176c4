"""Import modules in a fresh interpreter with some packages blocked: what the robot's install
(numpy, pyserial, smbus2) can run. Shared by the layer table's tests and the leg kinds' own."""

from __future__ import annotations

import subprocess
import sys

from conftest import ROOT


def import_with_blocked(modules, blocked, then: str = ""):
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
