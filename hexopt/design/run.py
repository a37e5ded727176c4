"""A design sweep from start to end: draw the candidates, score them in chunks through the
sweep executor, rank them, and score the best with the hips repositioned too.

The executor is passed in (``sweep(fn, tasks, what)`` → results in task order), so the same
code runs inline in a test, on a local Dask cluster and on a remote scheduler
(:mod:`hexopt.sweep`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from hexopt.design import space
from hexopt.design.evaluate import Problem, evaluate, evaluate_chunk
from hexopt.design.front import OBJECTIVES, best, pareto_front
from hexopt.robot.leg_kinds import SERIAL_3DOF

#: Candidates scored per sweep task: enough to hide a task's overhead (a Dask task costs about
#: a millisecond, a candidate about 60 ms), few enough that an interrupted sweep loses little.
CHUNK = 25
#: The same for 3-DOF legs: one a task, since a candidate's envelope (bisection with the
#: levelling NLP at every heading) takes seconds, so every candidate shows and is streamed.
SERIAL_CHUNK = 1

Sweep = Callable[..., list]


@dataclass
class DesignResult:
    """Every candidate's row, the base design's, the front (indices into ``rows``), the best."""

    rows: list[dict]
    base: dict
    front: list[int]
    best: int | None


def base_values(problem: Problem) -> list[float]:
    """The base file's own value of each varied key."""
    import tomllib

    doc = tomllib.loads(problem.base_text)
    return [space.base_value(doc, v) for v in problem.varies]


def chunk_tasks(problem: Problem, values: np.ndarray, chunk: int = CHUNK) -> list[tuple]:
    """The sweep's tasks: ``(problem, first index, values[first:first + chunk])``."""
    return [(problem, i, values[i:i + chunk]) for i in range(0, len(values), chunk)]


def run_design(problem: Problem, n: int, seed: int, sweep: Sweep, *, chunk: int = CHUNK) -> DesignResult:
    """Score ``n`` candidates drawn by :func:`hexopt.design.space.samples` (seeded)."""
    values = space.samples(problem.varies, n, seed)
    chunks = sweep(evaluate_chunk, chunk_tasks(problem, values, chunk), what="candidates" if chunk == 1 else "chunks")
    rows = sorted((r for c in chunks for r in c), key=lambda r: r["index"])
    base = evaluate(problem, -1, base_values(problem))
    return DesignResult(rows=rows, base=base, front=pareto_front(rows), best=best(rows))


def reposition_task(task) -> dict:
    """A sweep task: ``(problem, index, values, fixed)`` → the candidate's envelope with the
    hips repositioned (:func:`hexopt.levelling.reposition.reposition_envelope`), or for 3-DOF
    legs the feet (:func:`hexopt.levelling.serial_reposition.reposition_envelope`, each heading's
    search from ``fixed``: the envelope with the feet where they stand, deg), its minimum in deg."""
    problem, index, values, fixed = task
    model = problem.candidate_model(values)
    if problem.leg_kind == SERIAL_3DOF:
        from hexopt.levelling import serial_reposition as sr

        moved = sr.reposition_envelope(model, problem.yaws(), below=np.radians(fixed))
        edge = np.array([r.max_inclination for r in moved])
    else:
        from hexopt.levelling.reposition import reposition_envelope

        edge = reposition_envelope(model, problem.yaws()).envelope.max_inclination
    return {"index": index, "reposition_min_deg": math.degrees(float(np.min(edge))),
            "reposition_deg": [round(math.degrees(float(x)), 4) for x in edge]}


def score_repositioning(problem: Problem, result: DesignResult, top: int, sweep: Sweep) -> list[int]:
    """Add ``reposition_min_deg`` to the ``top`` valid rows with the best fixed-hip envelope
    (repositioning costs seconds a design, so it is not run on every candidate); returns their
    indices."""
    ranked = sorted((i for i, r in enumerate(result.rows) if r["valid"]),
                    key=lambda i: -result.rows[i][OBJECTIVES[0]])[:top]
    tasks = [(problem, result.rows[i]["index"], [result.rows[i]["params"][v.key] for v in problem.varies],
              result.rows[i]["envelope_deg"]) for i in ranked]
    for i, extra in zip(ranked, sweep(reposition_task, tasks, what="repositioned envelopes")):
        result.rows[i].update({k: v for k, v in extra.items() if k != "index"})
    return ranked
