"""``hexopt walk-bench --model A --model B`` on the twin: both leg kinds' walks in one sweep, and
the side-by-side table and JSON carry each model's own walk (a short walk each, as drawn)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import ROOT


@pytest.mark.slow
def test_both_leg_kinds_walk_in_one_run_side_by_side(tmp_path):
    out = tmp_path / "walks.json"
    r = subprocess.run([sys.executable, "-m", "hexopt", "walk-bench", "--model", "models/paper_hexapod_hs645mg.toml",
                        "--model", "models/freenove_big_hexapod.toml", "--cases", "up", "--robots", "drawn",
                        "--distance", "0.05", "--jobs", "1", "--json", str(out)],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads(out.read_text())
    names = ["paper_hexapod_hs645mg", "freenove_big_hexapod"]
    assert list(doc["models"]) == names
    assert doc["side_by_side"]["models"] == dict(zip(names, ("rod-linkage-2dof", "serial-3dof")))
    [row] = doc["side_by_side"]["rows"]
    for name in names:
        [walk] = doc["models"][name]["rows"]
        assert (walk["model"], walk["case"], walk["outcome"], walk["fell"]) == (name, "up", "done", False)
        cell = row["cells"][name]
        assert cell["speed_m_s"] == walk["speed_m_s"] > 0.01
        assert cell["true_tilt_max_deg"] == walk["true_tilt_max_deg"] < 1.5
        assert doc["models"][name]["ticks"]["ticks"] > 0
    assert doc["models"]["freenove_big_hexapod"]["walking_envelope_deg"] is None
    assert doc["models"]["paper_hexapod_hs645mg"]["walking_envelope_deg"]
    table = r.stdout[r.stdout.index("side by side"):]
    assert "serial-3dof" in table and f"{100 * row['cells'][names[1]]['speed_m_s']:5.2f}" in table
