"""``hexopt envelope MODEL [--json out.json] [--plot out.png] [--method fast|nlp] [--bench]
[--reposition]``: the reachable slope envelope."""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from hexopt.scenarios import PAPER_PLACEMENTS


def progress_bar(stream=None, width: int = 30):
    """A ``progress(done, total)`` callback: a redrawn bar on a terminal, a line per quarter
    otherwise (logs stay readable); ``stream`` default: ``sys.stderr`` as it is when called."""
    stream = sys.stderr if stream is None else stream
    tty = stream.isatty()
    shown = set()

    def update(done: int, total: int) -> None:
        if tty:
            filled = int(width * done / total)
            stream.write(f"\r  sweeping yaw [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
            if done == total:
                stream.write("\n")
        else:
            quarter = 4 * done // total
            if quarter not in shown:
                shown.add(quarter)
                stream.write(f"  sweeping yaw: {done}/{total}\n")
        stream.flush()

    return update


def add_envelope_parser(sub) -> None:
    p = sub.add_parser("envelope", help="the reachable slope envelope (max levelable inclination vs yaw)")
    p.add_argument("model", help="model file (models/*.toml)")
    p.add_argument("--json", metavar="FILE", help="write the envelope as JSON")
    p.add_argument("--plot", metavar="FILE", help="write a polar plot (PNG)")
    p.add_argument("--step", type=float, default=5.0, metavar="DEG", help="yaw step (default: 5)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--reposition", action="store_true",
                   help="also the envelope with the feet repositioned by stepping (rod-linkage legs: "
                        "the hips free; serial-3dof legs: each foot placed on the slope): drawn beside "
                        "the other one, and under \"reposition\" in the JSON")
    p.add_argument("--method", choices=("fast", "nlp"), default=None,
                   help="fast: the closed-form envelope, every heading at once (the default for "
                        "rod-linkage legs; checked against the NLP path to 0.01 deg); nlp: bisection "
                        "with the levelling NLP (the only one, and the default, for serial-3dof legs)")
    p.add_argument("--bench", type=int, nargs="?", const=3, default=None, metavar="RUNS",
                   help="also time both methods side by side: RUNS sweeps of the NLP path (default "
                        "3), 20 fast runs after each, medians (under \"bench\" in the JSON)")
    p.set_defaults(func=run)


def run(args) -> int:
    from hexopt.levelling.envelope import envelope
    from hexopt.levelling.fast_envelope import fast_envelope
    from hexopt.robot.leg_kinds import SERIAL_3DOF
    from hexopt.robot.model import load_model

    if not 0 < args.step <= 90:
        print("error: --step must be in (0, 90] degrees", file=sys.stderr)
        return 2
    if args.bench is not None and args.bench < 1:
        print("error: --bench takes at least 1 run", file=sys.stderr)
        return 2
    model = load_model(args.model)
    yaws = np.radians(np.arange(0.0, 360.0, args.step))
    if model.leg_kind == SERIAL_3DOF:
        return _serial(model, yaws, args)
    if args.method is None:
        args.method = "fast"
    if args.method == "fast":
        env = fast_envelope(model, yaws)
    else:
        env = envelope(model, yaws, progress=None if args.no_progress else progress_bar())
    marks = _summary(model, env)
    moved = _reposition(model, yaws, args) if args.reposition else None
    bench = _bench(args) if args.bench is not None else None
    doc = env.as_json()
    doc["method"] = args.method
    if moved is not None:
        doc["reposition"] = moved.as_json(model.leg_names)
    if bench is not None:
        doc["bench"] = bench
    _write(model, env, doc, marks, args, beside=[] if moved is None else [(moved.envelope, "hips free")])
    return 0


def _write(model, env, doc: dict, marks, args, beside=(), label=None) -> None:
    """``--json`` and ``--plot``, for either leg kind (``label``: ``env``'s in the plot)."""
    if args.json:
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=1)
        print(f"wrote {args.json}")
    if args.plot:
        from hexopt.plotting.envelope import plot_envelope

        plot_envelope(env, args.plot, title=f"{model.name}: max levelable inclination (deg) vs yaw",
                      marks=marks, beside=beside, label=label)
        print(f"wrote {args.plot}")


def _serial(model, yaws, args) -> int:
    """The envelope of a serial-3dof model: per heading, the steepest slope the levelling NLP
    levels with the feet where they stand (the compiled level phase where a current build is
    there, IPOPT where it does not level or there is none); with ``--reposition`` also with the
    feet repositioned (:mod:`hexopt.levelling.serial_reposition`), printed beside it."""
    from hexopt.levelling.serial_envelope import as_envelope, print_serial_envelope, serial_envelope

    for flag, given in (("--method fast", args.method == "fast"), ("--bench", args.bench is not None)):
        if given:
            what = ("is the rod-linkage leg's closed form; a serial-3dof model's envelope is the NLP's "
                    "(--method nlp, its default)") if flag == "--method fast" else "is not yet built for serial-3dof legs"
            print(f"error: {flag} {what} ({model.path})", file=sys.stderr)
            return 2
    args.method = "nlp"
    rows = serial_envelope(model, yaws, _serial_solver(model),
                           progress=None if args.no_progress else progress_bar())
    moved = _serial_reposition(model, yaws, rows, args) if args.reposition else None
    if moved is None:
        print_serial_envelope(model, rows=rows)
    env = as_envelope(rows)
    marks = _summary(model, env)
    doc = {**env.as_json(), "method": "nlp", "leg_kind": model.leg_kind,
           "binding": [r.binding for r in rows]}
    beside = []
    if moved is not None:
        from hexopt.levelling import serial_reposition as sr

        doc["reposition"] = sr.as_json(model, moved)
        beside = [(sr.as_envelope(model, moved), "feet repositioned")]
        _print_moved(moved)
    _write(model, env, doc, marks, args, beside=beside,
           label="feet where they stand" if beside else None)
    return 0


def _serial_reposition(model, yaws, rows, args):
    """The 3-DOF envelope with the feet repositioned, printed beside the fixed-feet ``rows`` (each
    heading's search starts at the fixed-feet edge: the same answer, in half the solves)."""
    from hexopt.levelling import serial_reposition as sr

    moved = sr.reposition_envelope(model, yaws, below=[r.max_inclination for r in rows],
                                   progress=None if args.no_progress else progress_bar())
    sr.print_beside(model, rows, moved)
    return moved


def _print_moved(moved) -> None:
    """The repositioned envelope's one-line summary (after the fixed-feet one's)."""
    m = np.array([r.max_inclination for r in moved])
    margins = [r.stance.stability_margin for r in moved if r.stance is not None]
    worst = int(np.argmin(m))
    print(f"  feet repositioned (stepping first): min {math.degrees(m[worst]):.2f} deg (yaw "
          f"{math.degrees(moved[worst].yaw):.0f} deg, {moved[worst].binding}), max "
          f"{math.degrees(m.max()):.2f} deg; stability margin at the edge >= "
          f"{1000 * min(margins, default=math.nan):.0f} mm")


def _serial_solver(model):
    """The compiled 3-DOF level phase with IPOPT behind it, or IPOPT alone (one note line)."""
    from functools import partial

    from hexopt.compiled.serial_runtime import load, solve_serial_compiled
    from hexopt.errors import RuntimeLibraryError

    try:
        load(model)
    except RuntimeLibraryError as exc:
        print(f"note: IPOPT alone ({exc})", file=sys.stderr)
        return None
    return partial(solve_serial_compiled, fallback="ipopt")


def _summary(model, env) -> list:
    """Print the envelope's extremes, its weakest stability margin and the paper's placements
    against it; the placements as plot marks."""
    best = int(np.argmax(env.max_inclination))
    worst = int(np.argmin(env.max_inclination))
    print(f"{model.name}: max levelable inclination {math.degrees(env.max_inclination[best]):.2f} deg "
          f"(yaw {math.degrees(env.yaw[best]):.0f} deg), min {math.degrees(env.max_inclination[worst]):.2f} deg "
          f"(yaw {math.degrees(env.yaw[worst]):.0f} deg, {(env.binding_leg[worst] + ' ' + env.binding_limit[worst]).strip()})")
    weakest = int(np.argmin(env.stability_margin))
    print(f"  stability margin levelled at the steepest levelable slope: min "
          f"{1e3 * env.stability_margin[weakest]:.1f} mm (yaw {math.degrees(env.yaw[weakest]):.0f} deg; "
          f"the model's minimum {1e3 * model.min_stability_margin:g} mm)")
    marks = []
    for name, placement in PAPER_PLACEMENTS.items():
        reach = env.at(placement.yaw)
        verdict = "levelable" if placement.inclination < reach else "NOT levelable"
        print(f"  {name}: {math.degrees(placement.inclination):.1f} deg at yaw "
              f"{math.degrees(placement.yaw):.1f} deg -> envelope {math.degrees(reach):.2f} deg: {verdict}")
        marks.append((name, placement.yaw, placement.inclination))
    return marks


def _bench(args) -> dict:
    """Both methods timed side by side (:mod:`hexopt.bench.envelope_bench`), printed."""
    from hexopt.bench.envelope_bench import format_bench, run_envelope_bench

    res = run_envelope_bench(args.model, step_deg=args.step, nlp_runs=args.bench, fast_runs=20 * args.bench,
                             progress=(lambda s: None) if args.no_progress else
                             (lambda s: print(f"  bench: {s}", file=sys.stderr, flush=True)))
    print(format_bench(res))
    return res


def _reposition(model, yaws, args):
    """The envelope with the hips free, and its one-line summary."""
    from hexopt.levelling.reposition import reposition_envelope

    moved = reposition_envelope(model, yaws, progress=None if args.no_progress else progress_bar())
    m = moved.envelope.max_inclination
    worst = int(np.argmin(m))
    print(f"  hips free (repositioned by stepping): min {math.degrees(m[worst]):.2f} deg (yaw "
          f"{math.degrees(yaws[worst]):.0f} deg), max {math.degrees(m.max()):.2f} deg; "
          f"stability margin >= {1000 * moved.margin.min():.0f} mm")
    return moved
