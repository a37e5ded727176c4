"""``hexopt walk-bench --model A --model B``: every model's walks in one table, side by side.

The walks are :mod:`hexopt.bench.walk_bench`'s rows, one per case, robot and model, from one
sweep; each row here is one case on one robot, each column group one model: the body's true
speed (cm/s), its true tilt rms / max over the walk (deg), the median over every stance of
that stance's largest foot slip (mm), the walk's median tick cost (ms, the Python runner's:
:data:`hexopt.bench.walk_bench.PERIOD_MS` is the budget) and whether every walking target is
met. A walk that did not end done shows its outcome; a case a leg kind does not walk shows
why. Pure: these functions read rows and print nothing.
"""

from __future__ import annotations

import statistics

from hexopt.bench.walk_bench import passes, tick_figures

_CELL = 36


def _cell(row: dict | None) -> dict:
    """One model's figures of one walk (``row`` None: not run)."""
    if row is None:
        return {"not_run": True}
    ticks = row.get("tick_ms") or []
    out = {k: row.get(k) for k in ("outcome", "speed_m_s", "true_tilt_rms_deg", "true_tilt_max_deg",
                                   "foot_slip_median_mm")}
    out["tick_ms_median"] = statistics.median(ticks) if ticks else None
    out["passes"] = passes(row)
    return out


def side_by_side(rows_of: dict, kinds: dict, not_run: dict) -> dict:
    """The table as data.

    Parameters
    ----------
    rows_of : dict
        ``{model name: [walk rows]}`` (:func:`hexopt.bench.walk_bench.walk_run`'s), in column order.
    kinds : dict
        ``{model name: leg kind}``.
    not_run : dict
        ``{model name: {case: why}}``: the cases a model's legs do not walk.

    Returns
    -------
    dict
        ``{"models": kinds, "rows": [{"case", "robot", "cells": {name: cell}}], "ticks":
        {name: tick figures}, "not_run": not_run}``; a cell is ``{"outcome", "speed_m_s",
        "true_tilt_rms_deg", "true_tilt_max_deg", "foot_slip_median_mm", "tick_ms_median",
        "passes"}``, or ``{"not_run": true}``.
    """
    keys = list(dict.fromkeys((r["case"], r["robot"]) for rows in rows_of.values() for r in rows))
    index = {name: {(r["case"], r["robot"]): r for r in rows} for name, rows in rows_of.items()}
    table = [{"case": case, "robot": robot,
              "cells": {name: _cell(index[name].get((case, robot))) for name in rows_of}}
             for case, robot in keys]
    return {"models": dict(kinds), "rows": table, "ticks": {n: tick_figures(rows) for n, rows in rows_of.items()},
            "not_run": not_run}


def _text(cell: dict) -> str:
    if cell.get("not_run"):
        return "not walked by these legs"
    if cell["outcome"] != "done":
        return f"{cell['outcome']} (see its table)"
    f = (lambda v, fmt: "-" if v is None else fmt.format(v))  # noqa: E731
    return (f"{100 * cell['speed_m_s']:5.2f} {f(cell['true_tilt_rms_deg'], '{:.2f}')}/"
            f"{f(cell['true_tilt_max_deg'], '{:.2f}')} {f(cell['foot_slip_median_mm'], '{:5.2f}')} "
            f"{f(cell['tick_ms_median'], '{:5.2f}')} {'yes' if cell['passes'] else 'no'}")


def format_side_by_side(table: dict) -> str:
    """The side-by-side table of :func:`side_by_side`'s ``table``: one line per case and robot,
    one column group per model, then each model's tick cost over all its ticks and the cases a
    leg kind does not walk."""
    names = list(table["models"])
    width = max(_CELL, *(len(n) for n in names))
    lines = ["side by side, one sweep: cm/s, true tilt rms/max deg, slip median mm, tick median ms, "
             "targets met",
             f"{'case':<12} {'robot':<20}" + "".join(f" | {n:>{width}}" for n in names),
             f"{'':<12} {'':<20}" + "".join(f" | {table['models'][n]:>{width}}" for n in names)]
    for row in table["rows"]:
        lines.append(f"{row['case']:<12} {row['robot']:<20}"
                     + "".join(f" | {_text(row['cells'][n]):>{width}}" for n in names))
    ticks = []
    for n in names:
        t = table["ticks"][n]
        ticks.append("-" if not t else f"median {t['median_ms']:.2f}, p99 {t['p99_ms']:.2f}, max {t['max_ms']:.1f} ms")
    lines.append(f"{'tick cost':<12} {'all walks':<20}" + "".join(f" | {t:>{width}}" for t in ticks))
    for n, why in table["not_run"].items():
        for case, reason in why.items():
            lines.append(f"not walked: {case} on {n}: {reason}")
    return "\n".join(lines)
