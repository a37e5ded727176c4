"""``hexopt walk-bench --model``: which walks a run makes, the side-by-side table of both leg
kinds and the one-line refusals (no walk here: the twin runs in tests/twin/)."""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys

import pytest

from conftest import ROOT, one_error_line
from hexopt.bench import walk_bench as wb
from hexopt.bench import walk_sides
from hexopt.errors import HexoptError

ROD = str(ROOT / "models" / "paper_hexapod_hs645mg.toml")
SERIAL = str(ROOT / "models" / "freenove_big_hexapod.toml")


def _parse(*argv):
    parser = argparse.ArgumentParser(prog="hexopt")
    wb.add_walk_bench_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(["walk-bench", *argv])


def test_model_is_repeatable_and_the_default_is_none():
    assert (_parse().model, _parse().cases) == (None, None)
    assert _parse("--model", "a.toml", "--model", "b.toml").model == ["a.toml", "b.toml"]


def test_without_model_every_case_walks_its_own_model():
    plan = wb.plan_walks("calibrated,drawn", None, None)
    assert [c[0] for c, _ in plan.walks] == [c[0] for c in wb.CASES]
    assert {path for c, path in plan.walks if c[0].startswith("S3111")} == {wb.S3111_MODEL}
    assert {path for c, path in plan.walks if not c[0].startswith("S3111")} == {wb.WALK_MODEL}
    assert plan.models == {} and plan.not_run == {}


def test_with_two_models_each_walks_the_shared_cases_and_3dof_legs_no_ramp():
    plan = wb.plan_walks("drawn", None, [ROD, SERIAL])
    shared = [c[0] for c in wb.CASES if c[1] == wb.WALK_MODEL]
    assert len(shared) == 9
    assert plan.models == {ROD: ("paper_hexapod_hs645mg", "rod-linkage-2dof"),
                           SERIAL: ("freenove_big_hexapod", "serial-3dof")}
    on = {p: [c[0] for c, path in plan.walks if path == p] for p in (ROD, SERIAL)}
    assert on[ROD] == shared
    assert on[SERIAL] == [c for c in shared if not c.startswith("ramp")]
    # case by case, the models in turn (two workers: each case's walks beside each other)
    assert [(c[0], path) for c, path in plan.walks[:3]] == [("up", ROD), ("up", SERIAL), ("across", ROD)]
    assert set(plan.not_run) == {"freenove_big_hexapod"}
    assert set(plan.not_run["freenove_big_hexapod"]) == {"ramp", "ramp across"}


@pytest.mark.parametrize("robots,cases,models,fragment", [
    ("drawn", "S3111 flat", [ROD], "walk their own model"),
    ("drawn", None, [ROD, ROD], "given twice"),
    ("built", None, None, "--robots"),
    ("drawn", "uphill", [ROD], "--cases: known cases"),
], ids=["own-model-case", "twice", "robots", "case"])
def test_bad_plans_raise(robots, cases, models, fragment):
    with pytest.raises(HexoptError, match=fragment):
        wb.plan_walks(robots, cases, models)


def test_a_bad_plan_is_one_line_before_anything_walks():
    r = subprocess.run([sys.executable, "-m", "hexopt", "walk-bench", "--model", ROD, "--model", ROD],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    one_error_line(r, "given twice")


def _row(model, case, speed, rms, tmax, slip, ticks, outcome="done"):
    return {"model": model, "case": case, "robot": "as drawn", "outcome": outcome, "message": "m", "fell": False,
            "speed_m_s": speed, "true_tilt_rms_deg": rms, "true_tilt_max_deg": tmax, "foot_slip_median_mm": slip,
            "tick_ms": ticks}


def test_each_cell_is_its_own_models_walk():
    rows_of = {"rod": [_row("rod", "up", 0.0187, 0.19, 0.81, 3.03, [1.0, 2.0, 6.0]),
                       _row("rod", "ramp", 0.0191, 0.24, 0.69, 3.18, [1.5, 2.5]),
                       _row("rod", "7.6 yaw 45", 0.0, None, None, None, [], outcome="fault")],
               "serial": [_row("serial", "up", 0.0198, 0.07, 0.13, 0.56, [4.0, 5.0, 9.0, 9.5]),
                          _row("serial", "7.6 yaw 45", 0.0199, 0.08, 0.2, 0.6, [4.0])]}
    kinds = {"rod": "rod-linkage-2dof", "serial": "serial-3dof"}
    table = walk_sides.side_by_side(rows_of, kinds, {"serial": {"ramp": "one plane"}})
    cells = {r["case"]: r["cells"] for r in table["rows"]}
    assert list(cells) == ["up", "ramp", "7.6 yaw 45"]
    assert cells["up"]["serial"]["speed_m_s"] == 0.0198 and cells["up"]["rod"]["true_tilt_max_deg"] == 0.81
    assert cells["up"]["serial"]["tick_ms_median"] == statistics.median([4.0, 5.0, 9.0, 9.5])
    assert cells["up"]["rod"]["passes"] is True
    assert cells["ramp"]["serial"] == {"not_run": True}
    assert table["ticks"]["rod"]["ticks"] == 5 and table["ticks"]["serial"]["median_ms"] == 5.0
    text = walk_sides.format_side_by_side(table)
    up = next(line for line in text.splitlines() if line.startswith("up "))
    rod, serial = (cell.split() for cell in up.split(" | ")[1:])
    assert rod == ["1.87", "0.19/0.81", "3.03", "2.00", "yes"]
    assert serial == ["1.98", "0.07/0.13", "0.56", "7.00", "yes"]
    ramp = next(line for line in text.splitlines() if line.startswith("ramp "))
    assert ramp.split(" | ")[2].strip() == "not walked by these legs"
    refused = next(line for line in text.splitlines() if line.startswith("7.6 yaw 45"))
    assert refused.split(" | ")[1].strip() == "fault (see its table)"
    assert "not walked: ramp on serial: one plane" in text
