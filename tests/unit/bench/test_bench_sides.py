"""``hexopt bench MODEL MODEL ...``: the parser, the side-by-side table of both leg kinds and its
JSON (no timing assertions: the figures are the benchmarks' own, checked to land in the right
cell)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from conftest import ROOT, one_error_line
from hexopt.bench import solver as bench
from hexopt.bench import solver_sides as sides

ROD, SERIAL = "models/paper_hexapod.toml", "models/freenove_big_hexapod.toml"


def _parse(*argv):
    parser = argparse.ArgumentParser(prog="hexopt")
    bench.add_bench_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(["bench", *argv])


def test_one_model_parses_as_before_and_several_as_a_list():
    one = _parse("m.toml", "--cases", "5")
    assert (one.model, one.models, one.cases) == ("m.toml", ["m.toml"], 5)
    two = _parse("a.toml", "b.toml", "--json", "x.json", "--reps", "3")
    assert (two.model, two.models, two.json, two.reps) == ("a.toml", ["a.toml", "b.toml"], "x.json", 3)
    none = _parse("--bus")
    assert (none.model, none.models, none.bus) == (None, [], True)


def _spread(median):
    return {"median_us": median, "p10_us": median * 0.9, "p25_us": median, "p75_us": median,
            "p90_us": median * 1.2, "min_us": median * 0.8}


def _docs():
    """A rod-linkage and a 3-DOF benchmark document, each figure a different number."""
    machine = {"cpu": "test CPU", "cores": 2, "machine": "x86_64"}
    rod = {"model": "rod", "cases": 8, "seed": 1, "machine": machine, "compiled_c_us": 4.0,
           "spread": {"compiled_c": _spread(4.0), "closed_form_c": _spread(2.0), "one_call_c": _spread(9.0),
                      "compiled_py": _spread(11.0), "casadi_ipopt": _spread(8000.0)},
           "beyond_envelope": {"compiled_c": _spread(150.0)}}
    serial = {"model": "serial", "cases": 8, "seed": 1, "machine": machine, "level_c_us": 93.0,
              "spread": {"level_c": _spread(93.0), "closed_form_c": _spread(3.1), "level_beyond_c": _spread(1.8),
                         "level_py": _spread(99.0), "ipopt": _spread(11500.0)}}
    return {"rod": rod, "serial": serial}


def test_each_cell_is_its_own_models_figure():
    table = sides.side_by_side(_docs())
    assert table["models"] == {"rod": "rod-linkage-2dof", "serial": "serial-3dof"}
    rows = {r["figure"]: r["cells"] for r in table["rows"]}
    med = {f: {n: None if c is None else c.get("median_us", c.get("ratio")) for n, c in cells.items()}
           for f, cells in rows.items()}
    assert med["compiled NLP from p"] == {"rod": 4.0, "serial": 93.0}
    assert med["its closed-form reference"] == {"rod": 2.0, "serial": 3.1}
    assert med["NLP over its closed form"] == {"rod": pytest.approx(2.0), "serial": pytest.approx(30.0)}
    assert med["compiled NLP beyond the envelope"] == {"rod": 150.0, "serial": 1.8}
    assert med["set-up, NLP and result in one call"] == {"rod": 9.0, "serial": None}
    assert med["compiled NLP through ctypes"] == {"rod": 11.0, "serial": 99.0}
    assert med["IPOPT, the solver calls"] == {"rod": 8000.0, "serial": 11500.0}
    assert rows["compiled NLP from p"]["serial"]["key"] == "level_c_us"
    assert rows["compiled NLP from p"]["rod"]["p90_us"] == pytest.approx(4.8)


def test_the_table_puts_each_figure_in_its_models_column():
    text = sides.format_side_by_side(_docs())
    lines = text.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("figure"))
    assert lines[head].index("rod") < lines[head].index("serial")
    assert "rod-linkage-2dof" in lines[head + 1] and "serial-3dof" in lines[head + 1]
    nlp = next(line for line in lines if line.startswith("compiled NLP from p"))
    left, right = nlp.split(" | ")[1:]
    assert left.strip() == "4.00 (3.60-4.80)" and right.strip() == "93.0 (83.7-112)"
    ratio = next(line for line in lines if line.startswith("NLP over its closed form"))
    assert ratio.split(" | ")[1].strip() == "2.0x" and ratio.split(" | ")[2].strip() == "30.0x"
    one_call = next(line for line in lines if line.startswith("set-up, NLP and result"))
    assert one_call.split(" | ")[2].strip() == "-"
    assert "hexopt_serial_level: the six legs' closed form" in text and "hexopt_warm_start" in text
    assert "8 problems each (seed 1)" in text


def test_several_models_print_each_table_then_side_by_side(monkeypatch, tmp_path, capsys):
    docs = _docs()
    monkeypatch.setattr(bench, "_measure", lambda model, args: docs["serial" if "freenove" in model.name else "rod"])
    monkeypatch.setattr(bench, "_table_of", lambda res: f"table of {res['model']}")
    out = tmp_path / "b.json"
    assert bench.run(_parse(str(ROOT / ROD), str(ROOT / SERIAL), "--json", str(out))) == 0
    text = capsys.readouterr().out
    assert text.index("table of rod") < text.index("table of serial") < text.index("side by side")
    doc = json.loads(out.read_text())
    assert list(doc["models"]) == ["paper_hexapod", "freenove_big_hexapod"]
    assert doc["models"]["freenove_big_hexapod"]["level_c_us"] == 93.0
    assert doc["side_by_side"]["rows"][0]["cells"]["paper_hexapod"]["median_us"] == 4.0


def test_one_model_writes_its_document_as_before(monkeypatch, tmp_path):
    docs = _docs()
    monkeypatch.setattr(bench, "_measure", lambda model, args: docs["rod"])
    monkeypatch.setattr(bench, "_table_of", lambda res: "one table")
    out = tmp_path / "b.json"
    assert bench.run(_parse(str(ROOT / ROD), "--json", str(out))) == 0
    assert json.loads(out.read_text()) == docs["rod"]


@pytest.mark.parametrize("argv,fragment", [
    ([ROD, ROD], "given twice"),
    (["--bus", ROD, SERIAL], "--bus: one model"),
    ([ROD, SERIAL, "--build-dir", "build/x"], "--build-dir is one model's solver"),
    ([], "a model file is needed"),
], ids=["twice", "bus", "build-dir", "none"])
def test_bad_model_lists_are_one_line(argv, fragment):
    r = subprocess.run([sys.executable, "-m", "hexopt", "bench", *argv], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    one_error_line(r, fragment)


@pytest.mark.slow
def test_a_real_run_of_both_kinds_lands_each_figure_in_its_cell(model, build_dir, freenove_build):
    from hexopt.bench import serial_bench

    rod = bench.run_benchmark(model, n_cases=4, build_dir=build_dir, c_reps=2, valgrind=False, qemu=False)
    serial = serial_bench.run_serial_benchmark(freenove_build[0], n_cases=4, build_dir=freenove_build[1], c_reps=2)
    assert serial["build"]["c_runs"] == bench.C_RUNS
    rows = {r["figure"]: r["cells"] for r in sides.side_by_side({"rod": rod, "serial": serial})["rows"]}
    assert rows["compiled NLP from p"]["rod"]["median_us"] == rod["compiled_c_us"]
    assert rows["compiled NLP from p"]["serial"]["median_us"] == serial["level_c_us"]
    assert rows["its closed-form reference"]["serial"]["median_us"] == serial["closed_form_c_us"]
    assert rows["compiled NLP beyond the envelope"]["rod"]["median_us"] == rod["beyond_envelope"]["compiled_c"]["median_us"]
    assert rows["IPOPT, the solver calls"]["serial"]["median_us"] == serial["ipopt_us"]
    json.dumps(sides.side_by_side({"rod": rod, "serial": serial}))
