"""Shared by the emulator tests and their twin half: the robot-path script of ``hexopt emulate
maestro`` with CasADi, matplotlib and MuJoCo blocked, and the 3-DOF robot's servo settings
from its model file's numbers."""

import math
import textwrap
import tomllib
from pathlib import Path

#: The 3-DOF reference robot's model file.
FREENOVE = Path(__file__).resolve().parent.parent / "models" / "freenove_big_hexapod.toml"

#: Runs ``hexopt emulate maestro`` for 0.5 s with those imports refused; prints its exit code.
BLOCKED_RUN = textwrap.dedent("""
    import sys, threading
    BLOCKED = ["casadi", "matplotlib", "mujoco"]
    class Block:
        def find_spec(self, name, path=None, target=None):
            if any(name == b or name.startswith(b + ".") for b in BLOCKED):
                raise ImportError(name + " is blocked")
    sys.meta_path.insert(0, Block())
    from hexopt.cli import build_parser
    from hexopt.cli.emulate import emulate_maestro_main
    args = build_parser().parse_args(["emulate", "maestro", "--model", "models/paper_hexapod.toml"])
    stop = threading.Event()
    threading.Timer(0.5, stop.set).start()
    code = emulate_maestro_main(args, stop=stop)
    assert not [m for m in sys.modules if m.split(".")[0] in BLOCKED]
    print("exit", code)
""")


def freenove_stance_pulses():
    """Channel -> the stance's pulse (µs, quarter-µs) and (Min, Max) of each servo of the 3-DOF
    robot, from its model file read as plain TOML: neutral_us + direction * us_per_rad * (stance
    - neutral), the limits rounded outward to 16 µs."""
    doc = tomllib.loads(FREENOVE.read_text())
    out = {}
    for leg, table in doc["legs"].items():
        if not isinstance(table, dict):
            continue
        for joint in ("coxa", "femur", "tibia"):
            s = table[f"{joint}_servo"]
            turn = math.radians(doc["stance"][f"{joint}_deg"][leg] - s["neutral_deg"])
            pulse = round((s["neutral_us"] + s["direction"] * s["us_per_rad"] * turn) * 4) / 4
            limits = (16 * math.floor(s["min_us"] / 16), 16 * math.ceil(s["max_us"] / 16))
            out[s["channel"]] = (pulse, limits)
    return out
