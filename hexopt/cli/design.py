"""``hexopt design MODEL --vary KEY=LO:HI ...``: which variations of a model level the steepest
slopes (docs/design-exploration.md)."""

from __future__ import annotations

import argparse
import json
import math
import re
from collections import Counter
from dataclasses import replace
from pathlib import Path

from hexopt.cli.args import finite_float, int_in
from hexopt.robot.leg_kinds import ROD_LINKAGE_2DOF, SERIAL_3DOF

#: Row keys of the CSV of rod-linkage candidates, in order (the per-heading lists are in the
#: JSON only; a 3-DOF model's are :data:`hexopt.design.serial_score.FIGURES`).
CSV_FIGURES = ("valid", "envelope_min_deg", "envelope_mean_deg", "envelope_min_yaw_deg", "binding",
               "torque_margin", "stance_load_fraction", "lift_load_fraction", "slope_load_fraction", "stability_margin_mm",
               "stance_stability_margin_mm", "transmission_margin_deg", "assembly_reach_deg", "crank_margin_deg", "ground_clearance_mm", "leg_gap_mm",
               "reposition_min_deg")
_LIMIT_FLAGS = (("min_transmission_deg", "least distance of the transmission angle from a dead point, deg (default 40)"),
                ("min_assembly_reach_deg", "how far beyond each knee limit the linkage must assemble, deg (default 8)"),
                ("min_crank_deg", "least angle of the crank to the line A-C there, where the linkage would change "
                                  "branch, deg (default 5)"),
                ("max_stance_fraction", "largest share of stall a knee may carry standing (default: the model's max_knee_load_fraction)"),
                ("max_lift_fraction", "... with one leg lifted (default: the larger of that and the base design's own)"),
                ("max_slope_fraction", "... levelled on the rated slope, the envelope minimum, at every heading "
                                       "(default 0.8: torque left to move the body)"),
                ("min_stability_margin_mm", "least stability margin at the envelope, mm (default: the model's)"),
                ("min_ground_clearance_mm", "least body clearance over the lowest foot, mm (default 20)"),
                ("min_leg_gap_mm", "least distance between neighbouring legs, mm (default 10)"),
                ("min_joint_margin_deg", "serial-3dof legs: least distance of a stance joint from its limits, deg "
                                         "(default 5)"))
#: The limit flags of one leg kind only.
_KIND_FLAGS = {"min_transmission_deg": ROD_LINKAGE_2DOF, "min_assembly_reach_deg": ROD_LINKAGE_2DOF,
               "min_crank_deg": ROD_LINKAGE_2DOF, "min_joint_margin_deg": SERIAL_3DOF}
#: Headings of each envelope by leg kind: a 3-DOF heading is a bisection with the levelling NLP
#: (about 0.4 s of a core), a rod-linkage one part of a closed form over every heading at once.
DEFAULT_HEADINGS = {ROD_LINKAGE_2DOF: 72, SERIAL_3DOF: 24}


def add_design_parser(sub) -> None:
    p = sub.add_parser("design", help="design exploration: vary model keys, score every candidate's envelope, "
                                      "torque and stability margins, the Pareto front")
    p.add_argument("model", help="the base model file (models/*.toml)")
    p.add_argument("--vary", action="append", required=True, metavar="KEY=LO:HI",
                   help="a model-file key as its TOML path and the range to draw it from, e.g. "
                        "linkage.EG_mm=42:62 or legs.knee_limits_deg[0]=32:42 (repeat for more keys)")
    p.add_argument("--samples", type=int_in(1, 10**7), default=256, metavar="N", help="candidates (default 256)")
    p.add_argument("--seed", type=int_in(0), default=0, metavar="S", help="seed of the Latin hypercube (default 0)")
    p.add_argument("--headings", type=int_in(4, 720), default=None, metavar="N",
                   help="headings of each envelope over 360 deg (default 72; 24 for serial-3dof legs)")
    for name, text in _LIMIT_FLAGS:
        p.add_argument("--" + name.replace("_", "-"), type=finite_float, metavar="X", help=text)
    p.add_argument("--reposition-top", type=int_in(0), default=0, metavar="N",
                   help="also score the envelope with the hips repositioned for the N best (seconds each)")
    p.add_argument("--optimise", type=int_in(0), default=0, metavar="K", nargs="?", const=3,
                   help="refine the K best valid candidates (default 3) by a gradient-based NLP in CasADi")
    p.add_argument("--json", metavar="FILE", help="write every candidate, the front and the best as JSON")
    p.add_argument("--csv", metavar="FILE", help="write every candidate as one CSV row")
    p.add_argument("--write-model", metavar="FILE", help="write the best valid design as a model file")
    p.add_argument("--plot", metavar="FILE", help="plot the front and the best envelopes beside the base's (PNG)")
    p.add_argument("--chunk", type=int_in(1), default=None, metavar="N",
                   help="candidates per sweep task (default 25; 1 for serial-3dof legs)")
    from hexopt.sweep import add_sweep_arguments

    add_sweep_arguments(p, what="candidate chunks")
    p.set_defaults(func=run)


def _check_leg_kind(args, kind: str) -> None:
    """Refuse a flag of the other leg kind (one error line naming it)."""
    from hexopt.design.space import DesignSpaceError

    for name, owner in _KIND_FLAGS.items():
        if getattr(args, name) is not None and owner != kind:
            raise DesignSpaceError(f"--{name.replace('_', '-')}: a limit of {owner} legs; {args.model} has {kind} legs")


def build_problem(args):
    """The sweep's :class:`~hexopt.design.evaluate.Problem` from the command line."""
    import tomllib

    from hexopt.design import score, serial_score, space
    from hexopt.design.evaluate import Problem
    from hexopt.robot.model import load_model

    base = load_model(args.model)
    _check_leg_kind(args, base.leg_kind)
    text = Path(args.model).read_text()
    doc = tomllib.loads(text)
    varies = tuple(space.parse_vary(t) for t in args.vary)
    keys = [v.key for v in varies]
    if len(set(keys)) != len(keys):
        raise space.DesignSpaceError(f"--vary: a key is given twice ({', '.join(k for k in keys if keys.count(k) > 1)})")
    for v in varies:
        space.check(doc, v)
    serial = base.leg_kind == SERIAL_3DOF
    limits = serial_score.default_limits(base) if serial else score.default_limits(base)
    given = {k: getattr(args, k) for k, _ in _LIMIT_FLAGS if getattr(args, k) is not None}
    return Problem(text, args.model, varies, replace(limits, **given),
                   headings=args.headings or DEFAULT_HEADINGS[base.leg_kind], leg_kind=base.leg_kind)


def csv_figures(problem) -> tuple[str, ...]:
    """The CSV's figure columns for the problem's leg kind."""
    from hexopt.design.serial_score import FIGURES

    return FIGURES if problem.leg_kind == SERIAL_3DOF else CSV_FIGURES


def reason_kind(reason: str) -> str:
    """A rejection reason without its figures, to count alike ones together."""
    head = reason.split(": ", 2)
    text = head[0] if reason.startswith("does not load") else reason
    return re.sub(r"\(at least [^)]*\)|\(at most [^)]*\)", "", re.sub(r"[-+]?\d+(\.\d+)?", "#", text)).strip()


def summary(problem, result) -> list[str]:
    """The lines ``hexopt design`` prints."""
    b = result.base
    lines = [f"base {problem.base_path}: envelope min {b['envelope_min_deg']:.2f} deg, torque margin "
             f"{100 * b['torque_margin']:.0f} %, a leg lifted {100 * b['lift_load_fraction']:.0f} % of stall, "
             f"stability margin {b['stability_margin_mm']:.1f} mm" + ("" if b["valid"] else
                                                                     f" (violates: {'; '.join(b['reasons'])})")]
    n_valid = sum(r["valid"] for r in result.rows)
    rejected = Counter(reason_kind(why) for r in result.rows for why in r["reasons"])
    lines.append(f"candidates: {len(result.rows)} ({len(problem.varies)} keys, Latin hypercube): {n_valid} valid")
    lines += [f"  {n:6d} x {why}" for why, n in rejected.most_common(6)]
    if result.best is None:
        lines.append("no valid candidate: widen the ranges or relax a limit")
        return lines
    r = result.rows[result.best]
    lines.append(f"best #{r['index']}: envelope min {r['envelope_min_deg']:.2f} deg "
                 f"({r['envelope_min_deg'] - b['envelope_min_deg']:+.2f}), torque margin "
                 f"{100 * r['torque_margin']:.0f} %, a leg lifted {100 * r['lift_load_fraction']:.0f} %, stability "
                 f"margin {r['stability_margin_mm']:.1f} mm, binding {r['binding']}")
    lines.append("  " + ", ".join(f"{k} = {v:.2f}" for k, v in r["params"].items()))
    lines.append(f"front: {len(result.front)} designs (envelope min, torque margin, stability margin)")
    return lines


def write_csv(path: str, problem, rows) -> None:
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        figures = csv_figures(problem)
        w.writerow(["index", *[v.key for v in problem.varies], *figures, "reasons"])
        for r in rows:
            w.writerow([r["index"], *[r["params"][v.key] for v in problem.varies],
                        *[r.get(k, "") for k in figures], "; ".join(r["reasons"])])


def as_json(problem, args, result, refined) -> dict:
    """What ``--json`` writes."""
    return {"model": problem.base_path, "samples": args.samples, "seed": args.seed,
            "headings": problem.headings, "sampling": "latin-hypercube",
            "vary": [{"key": v.key, "lo": v.lo, "hi": v.hi} for v in problem.varies],
            "limits": problem.limits.as_json(), "base": result.base, "candidates": result.rows,
            "front": [result.rows[i]["index"] for i in result.front],
            "best": None if result.best is None else result.rows[result.best]["index"],
            "optimised": refined}


def optimised_line(r: dict) -> str:
    """One refined design in words (the rod linkage's envelope also by the NLP path)."""
    by_nlp = f"by the NLP path {r['envelope_nlp_min_deg']:.2f}; " if "envelope_nlp_min_deg" in r else ""
    verdict = "valid" if r["valid"] else "violates: " + "; ".join(r["reasons"])
    return (f"optimised from #{r['start']}: envelope min {r.get('envelope_min_deg', math.nan):.2f} deg "
            f"({by_nlp}{verdict}), the refinement NLP predicted {r['predicted_min_deg']:.2f}")


def best_row(result, refined):
    """The design ``--write-model`` writes: the best refined one when it beats the sweep's."""
    sweep_best = None if result.best is None else result.rows[result.best]
    ok = [r for r in refined if r.get("valid")]
    top = max(ok, key=lambda r: r["envelope_min_deg"], default=None)
    if top is not None and (sweep_best is None or top["envelope_min_deg"] > sweep_best["envelope_min_deg"]):
        return top
    return sweep_best


def write_outputs(args, problem, result, refined) -> None:
    if args.json:
        Path(args.json).write_text(json.dumps(as_json(problem, args, result, refined), indent=1) + "\n")
        print(f"wrote {args.json}")
    if args.csv:
        write_csv(args.csv, problem, result.rows)
        print(f"wrote {args.csv}")
    chosen = best_row(result, refined)
    if args.write_model and chosen is not None:
        name = re.sub(r"[^A-Za-z0-9_]", "_", Path(args.write_model).stem)
        Path(args.write_model).write_text(problem.candidate_text([chosen["params"][v.key] for v in problem.varies], name))
        print(f"wrote {args.write_model} (envelope min {chosen['envelope_min_deg']:.2f} deg)")
    if args.plot:
        from hexopt.plotting.design import plot_design

        plot_design(problem, result, args.plot, refined=refined)
        print(f"wrote {args.plot}")


def run(args: argparse.Namespace) -> int:
    from hexopt.design.run import CHUNK, SERIAL_CHUNK, run_design, score_repositioning
    from hexopt.sweep import sweep_options

    problem = build_problem(args)
    opts = sweep_options(args)
    with opts.executor() as ex:
        # the candidates' sweep is the one streamed (and resumed); repositioning the few best is another
        result = run_design(problem, args.samples, args.seed,
                            lambda fn, tasks, what: ex.map(fn, tasks, what=what, **opts.stream_args()),
                            chunk=args.chunk or (SERIAL_CHUNK if problem.leg_kind == SERIAL_3DOF else CHUNK))
        if args.reposition_top:
            score_repositioning(problem, result, args.reposition_top, lambda fn, tasks, what: ex.map(fn, tasks, what=what))
    refined = []
    if args.optimise:
        from hexopt.design import optimise, serial_optimise

        refine_best = (serial_optimise if problem.leg_kind == SERIAL_3DOF else optimise).refine_best
        refined = refine_best(problem, result, args.optimise)
    for line in summary(problem, result):
        print(line)
    for r in refined:
        print(optimised_line(r))
    if args.write_model and best_row(result, refined) is None:
        print(f"no valid design: {args.write_model} not written")
    write_outputs(args, problem, result, refined)
    return 0 if result.best is not None else 1
