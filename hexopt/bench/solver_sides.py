"""``hexopt bench MODEL MODEL ...``: every model's solve-time figures in one table, side by side.

Each model is measured by its own leg kind's benchmark (:func:`hexopt.bench.solver.run_benchmark`
for rod-linkage legs, :func:`hexopt.bench.serial_bench.run_serial_benchmark` for 3-DOF legs),
one after the other in the same run, with the same ``--cases``, ``--seed`` and ``--reps``. The
problems are each model's own (random reachable stances and tilts for a rod-linkage robot,
random slopes within and beyond the envelope for a 3-DOF one): a row compares the same kind
of call on each robot's own problems, never the same numbers.

The rows (:data:`ROWS`) pair like with like: the compiled NLP from its parameter vector in a
C loop beside the other kind's, each beside its own closed-form reference in the same C loop,
and so on; where a leg kind has no such call the cell is ``-``. Every cell is the median over
problems of the per-problem time, µs, with its p10-p90 spread, and the row's
:data:`INCLUDES` says what the call does on each leg kind. Pure: these functions read the
benchmarks' JSON documents and print nothing.
"""

from __future__ import annotations

from hexopt.robot.leg_kinds import ROD_LINKAGE_2DOF, SERIAL_3DOF

#: (row, timed in, {leg kind: (JSON key of the figure, key of its spread) or None}): the
#: spread is ``doc["spread"][name]``, or a path into the document for the nested ones.
ROWS = (
    ("compiled NLP from p", "C",
     {ROD_LINKAGE_2DOF: ("compiled_c_us", ("spread", "compiled_c")),
      SERIAL_3DOF: ("level_c_us", ("spread", "level_c"))}),
    ("its closed-form reference", "C",
     {ROD_LINKAGE_2DOF: ("closed_form_c_us", ("spread", "closed_form_c")),
      SERIAL_3DOF: ("closed_form_c_us", ("spread", "closed_form_c"))}),
    ("compiled NLP beyond the envelope", "C",
     {ROD_LINKAGE_2DOF: ("beyond_envelope.compiled_c", ("beyond_envelope", "compiled_c")),
      SERIAL_3DOF: ("level_beyond_c_us", ("spread", "level_beyond_c"))}),
    ("set-up, NLP and result in one call", "C",
     {ROD_LINKAGE_2DOF: ("one_call_c_us", ("spread", "one_call_c")), SERIAL_3DOF: None}),
    ("compiled NLP through ctypes", "Python",
     {ROD_LINKAGE_2DOF: ("compiled_py_us", ("spread", "compiled_py")),
      SERIAL_3DOF: ("level_py_us", ("spread", "level_py"))}),
    ("IPOPT, the solver calls", "Python",
     {ROD_LINKAGE_2DOF: ("casadi_ipopt_us", ("spread", "casadi_ipopt")),
      SERIAL_3DOF: ("ipopt_us", ("spread", "ipopt"))}),
)
#: What each row's call does, per leg kind (the legend under the table).
INCLUDES = {
    ("compiled NLP from p", ROD_LINKAGE_2DOF):
        "hexopt_level: the per-leg closed form as warm start, the SQP, its KKT check (9 unknowns)",
    ("compiled NLP from p", SERIAL_3DOF):
        "hexopt_serial_level: the six legs' closed form, the level phase's SQP (4 unknowns, DAQP), "
        "its KKT check, the 18 joints",
    ("its closed-form reference", ROD_LINKAGE_2DOF): "hexopt_warm_start: the per-leg closed form alone",
    ("its closed-form reference", SERIAL_3DOF): "hexopt_serial_closed_form: the six legs' closed-form IK alone",
    ("compiled NLP beyond the envelope", ROD_LINKAGE_2DOF):
        "hexopt_level on slopes beyond reach: the SQP iterates",
    ("compiled NLP beyond the envelope", SERIAL_3DOF):
        "hexopt_serial_level on slopes beyond reach: the closed form leaves the limits, no SQP",
    ("set-up, NLP and result in one call", ROD_LINKAGE_2DOF):
        "hexopt_solve: feet, plane fit, downhill leg, the NLP, the result, from (knees, hips, up)",
    ("set-up, NLP and result in one call", SERIAL_3DOF): "no such call in the 3-DOF library",
    ("compiled NLP through ctypes", ROD_LINKAGE_2DOF): "hexopt_level's wall clock from Python",
    ("compiled NLP through ctypes", SERIAL_3DOF): "hexopt_serial_level's wall clock from Python",
    ("IPOPT, the solver calls", ROD_LINKAGE_2DOF): "CasADi IPOPT, the one nlpsol call",
    ("IPOPT, the solver calls", SERIAL_3DOF): "solve_serial(method='ipopt'): both phases' nlpsol calls",
}
_WIDTH = 26


def leg_kind_of(doc: dict) -> str:
    """The leg kind a benchmark document is of: only the 3-DOF one has ``level_c_us``."""
    return SERIAL_3DOF if "level_c_us" in doc else ROD_LINKAGE_2DOF


def _cell(doc: dict, spec) -> dict | None:
    """``{"key", "median_us", "p10_us", "p90_us"}`` of one figure, None where there is none."""
    if spec is None:
        return None
    key, path = spec
    s = doc
    for part in path:
        s = s.get(part) if isinstance(s, dict) else None
    if not s or s.get("median_us") is None:
        return None
    return {"key": key, "median_us": s["median_us"], "p10_us": s["p10_us"], "p90_us": s["p90_us"]}


def side_by_side(results: dict) -> dict:
    """The table as data: ``{"models": {name: leg kind}, "rows": [...]}``, each row ``{"figure",
    "timed_in", "cells": {name: cell or None}, "includes": {name: text}}`` and one row
    ``"NLP over its closed form"`` whose cells are ``{"ratio"}`` (C over C).

    ``results``: ``{model name: its benchmark's JSON document}``, in column order."""
    kinds = {name: leg_kind_of(doc) for name, doc in results.items()}
    rows = []
    for label, where, specs in ROWS:
        rows.append({"figure": label, "timed_in": where,
                     "cells": {n: _cell(doc, specs[kinds[n]]) for n, doc in results.items()},
                     "includes": {n: INCLUDES[label, kinds[n]] for n in results}})
    nlp, cf = rows[0]["cells"], rows[1]["cells"]
    ratio = {n: None if not (nlp[n] and cf[n]) else {"ratio": nlp[n]["median_us"] / cf[n]["median_us"]}
             for n in results}
    rows.insert(2, {"figure": "NLP over its closed form", "timed_in": "C", "cells": ratio,
                    "includes": {n: "the two medians above, divided" for n in results}})
    return {"models": kinds, "rows": rows}


def _num(v: float) -> str:
    return f"{v:,.0f}" if v >= 100 else f"{v:.1f}" if v >= 10 else f"{v:.2f}"


def _text(cell) -> str:
    if cell is None:
        return "-"
    if "ratio" in cell:
        return f"{cell['ratio']:.1f}x"
    return f"{_num(cell['median_us'])} ({_num(cell['p10_us'])}-{_num(cell['p90_us'])})"


def format_side_by_side(results: dict) -> str:
    """The side-by-side table of ``results`` (``{model name: JSON document}``): one row per
    figure, one column per model, each cell the median µs (p10-p90), then what each row
    includes per leg kind."""
    table = side_by_side(results)
    names = list(results)
    first = results[names[0]]
    m = first["machine"]
    width = max(_WIDTH, *(len(n) for n in names))
    lines = [f"side by side, one model after the other in this run ({m['cpu']}, {m['cores']} cores): "
             f"{first['cases']} problems each (seed {first['seed']}), each model's own; median µs "
             f"(p10-p90) over problems",
             "C: timed in C (levelling_cli / serial_cli --bench: a different problem on every call, the "
             "fastest of 3 interleaved runs); Python: wall clock of a Python call",
             f"{'figure':<36}{'timed in':<9}" + "".join(f" | {n:>{width}}" for n in names),
             f"{'':<36}{'':<9}" + "".join(f" | {table['models'][n]:>{width}}" for n in names)]
    for row in table["rows"]:
        lines.append(f"{row['figure']:<36}{row['timed_in']:<9}"
                     + "".join(f" | {_text(row['cells'][n]):>{width}}" for n in names))
    lines += ["", "what each figure includes:"]
    for row in table["rows"][:2] + table["rows"][3:]:
        for kind in dict.fromkeys(table["models"].values()):
            lines.append(f"  {row['figure']}, {kind}: {INCLUDES[row['figure'], kind]}")
    return "\n".join(lines)
