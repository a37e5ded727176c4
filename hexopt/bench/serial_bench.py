"""``hexopt bench MODEL`` on a ``serial-3dof`` model: the compiled 3-DOF level phase beside
the six legs' closed-form IK, both timed in C (``serial_cli --bench``: the problem list cycled,
a different problem on every call, each problem's mean kept, the median over problems; the
fastest of three interleaved runs, as the rod-linkage benchmark's), on
random slopes within the envelope and beyond it (:mod:`hexopt.bench.serial_cases`); with
the ctypes call and IPOPT (``solve_serial``) from Python for context, and how often the C's
joints are IPOPT's.

=========================  ======  ============================================================
level_c_us                 C       ``hexopt_serial_level``: closed form, SQP, KKT check (within)
level_beyond_c_us          C       the same beyond the envelope (the closed form refuses: no SQP)
closed_form_c_us           C       ``hexopt_serial_closed_form``: the six legs' closed-form IK
level_py_us                Python  ``hexopt_serial_level`` through ctypes (the C call's wall clock)
ipopt_us                   Python  ``solve_serial(method="ipopt")``, its solver calls (both phases)
=========================  ======  ============================================================
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from hexopt.bench import measure as bm
from hexopt.bench import serial_cases as sc

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: The target of the compiled level phase, µs per solve in C.
TARGET_LEVEL_C_US = 200.0
FIGURES = {
    "level_c_us": ("C", "hexopt_serial_level: closed form, SQP, KKT check (within the envelope)"),
    "level_beyond_c_us": ("C", "hexopt_serial_level beyond the envelope"),
    "closed_form_c_us": ("C", "hexopt_serial_closed_form: the six legs' closed-form IK"),
    "level_py_us": ("Python", "hexopt_serial_level through ctypes"),
    "ipopt_us": ("Python", "solve_serial(method='ipopt'), the solver calls"),
}


def _python_figures(model: "Model", solver, cases, params) -> dict:
    """ctypes and IPOPT timings, and the C's answers against IPOPT's."""
    from hexopt.levelling.serial_nlp import solve_serial

    ctypes_us, ipopt_us, status = [], [], []
    same = other_max = 0
    worst = 0.0
    for (joints, up), p in zip(cases, params):
        out = min((solver.solve(p) for _ in range(3)), key=lambda o: o.elapsed)
        ref = solve_serial(model, joints, up)
        ctypes_us.append(out.elapsed * 1e6)
        ipopt_us.append(ref.solve_time * 1e6)
        status.append(out.status_name)
        if out.levelled:
            d = float(np.abs(out.x[:18] - ref.joints.ravel()).max())
            same, other_max = (same + 1, other_max) if d <= 1e-6 else (same, other_max + 1)
            worst = max(worst, d) if d <= 1e-6 else worst
    return {"level_py": bm.summary(ctypes_us), "ipopt": bm.summary(ipopt_us),
            "agreement": {"levelled_c": int(sum(s == "Levelled" for s in status)), "same_joints_as_ipopt": same,
                          "same_joints_worst_rad": worst, "another_local_maximum": other_max,
                          "not_levelled_c": {s: status.count(s) for s in sorted(set(status)) if s != "Levelled"}}}


def run_serial_benchmark(model: "Model", *, n_cases: int = 200, seed: int = 2026, build_dir=None,
                         c_reps: int = 200, progress: Callable[[str], None] = lambda s: None) -> dict:
    """Measure the compiled 3-DOF level phase and the closed form; returns the JSON dict.

    ``c_reps`` passes over the list for the closed form; the level phase, some thousand
    times slower, makes ``max(1, c_reps // 100)``.
    """
    from hexopt.bench.solver import C_RUNS, _machine
    from hexopt.compiled import serial_runtime

    solver = serial_runtime.load(model, build_dir)
    native = solver.manifest["targets"][solver.target]
    program = [str(solver.build_dir / native["program"])]
    cases = sc.slope_cases(model, n_cases, seed)
    beyond = sc.slope_cases(model, max(10, n_cases // 4), seed + 1, sc.BEYOND)
    params, params_beyond = sc.level_parameters(model, cases), sc.level_parameters(model, beyond)
    with tempfile.TemporaryDirectory() as tmp:
        f_in = bm.write_problems(Path(tmp) / "within.txt", params)
        f_out = bm.write_problems(Path(tmp) / "beyond.txt", params_beyond)
        progress(f"compiled C in a C loop ({n_cases} problems within the envelope, {len(beyond)} beyond) ...")
        c = _c_figures(program, f_in, f_out, c_reps)
    progress("ctypes and IPOPT from Python ...")
    py = _python_figures(model, solver, cases, params)
    spread = {"level_c": c["level"], "level_beyond_c": c["level_beyond"], "closed_form_c": c["closed_form"],
              "level_py": py["level_py"], "ipopt": py["ipopt"]}
    out = {"model": model.name, "model_sha256": model.sha256, "cases": n_cases, "cases_beyond": len(beyond),
           "seed": seed, **{k: spread[k.removesuffix("_us")]["median_us"] for k in FIGURES},
           "spread": spread, "failures": {k: v["failures"] for k, v in c.items()},
           "agreement": py["agreement"], "machine": _machine(),
           "build": {"dir": str(solver.build_dir), "compiler": native["compiler_version"],
                     "cflags": native["cflags"], "casadi_version": solver.manifest["casadi_version"],
                     "qpsol_options": solver.manifest["solver"]["options"]["qpsol_options"],
                     "c_reps": c_reps, "c_runs": C_RUNS}}
    out["targets"] = {f"level_c_le_{TARGET_LEVEL_C_US:g}us": out["level_c_us"] <= TARGET_LEVEL_C_US}
    return out


def _c_figures(program: list[str], within: Path, beyond: Path, c_reps: int) -> dict:
    """The three C loops, each the fastest of :data:`hexopt.bench.solver.C_RUNS` interleaved
    runs (as the rod-linkage benchmark's C loops: the run least disturbed by the machine's
    other work, so that the figures of both leg kinds compare like with like)."""
    from hexopt.bench.solver import C_RUNS

    loops = {"level": (within, max(1, c_reps // 100), []), "level_beyond": (beyond, c_reps, []),
             "closed_form": (within, c_reps, ["--closed-form"])}
    runs: dict[str, list[dict]] = {k: [] for k in loops}
    for _ in range(C_RUNS):
        for key, (problems, reps, extra) in loops.items():
            runs[key].append(_c_loop(program, problems, reps, extra))
    return {key: min(r, key=lambda x: x["median_us"]) for key, r in runs.items()}


def _c_loop(program: list[str], problems: Path, reps: int, extra: list[str] = ()) -> dict:
    import json
    import subprocess

    cmd = [*program, *extra, "--bench", str(reps), str(problems)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, check=False)
    if proc.returncode not in (0, 1) or not proc.stdout.strip():
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {proc.returncode}): {proc.stderr.strip()}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def format_table(res: dict) -> str:
    """The human-readable report of :func:`run_serial_benchmark`'s result."""
    m, a = res["machine"], res["agreement"]
    lines = [f"hexopt bench {res['model']}: {res['cases']} slopes within the envelope, {res['cases_beyond']} "
             f"beyond (seed {res['seed']}), {m['cpu']} ({m['cores']} cores, {m['machine']}), "
             f"{' '.join(res['build']['cflags'])}", "",
             f"{'figure':<24}{'timed in':<9}{'median µs':>11}{'p10-p90 µs':>20}  what"]
    for key, (where, what) in FIGURES.items():
        s = res["spread"][key.removesuffix("_us")]
        lines.append(f"{key:<24}{where:<9}{s['median_us']:>11.1f}{s['p10_us']:>10.1f}-{s['p90_us']:<9.1f}  {what}")
    ok = res["targets"][f"level_c_le_{TARGET_LEVEL_C_US:g}us"]
    lines += ["", f"within the envelope the C levelled {a['levelled_c']} of {res['cases']}: {a['same_joints_as_ipopt']} "
              f"with IPOPT's joints (to {a['same_joints_worst_rad']:.1e} rad), {a['another_local_maximum']} at another "
              f"local maximum of the smallest margin; not levelled (IPOPT runs): {a['not_levelled_c']}",
              f"target: level phase in C <= {TARGET_LEVEL_C_US:g} µs: {'yes' if ok else 'NO'} "
              f"({res['level_c_us']:.0f} µs; {res['level_c_us'] / res['closed_form_c_us']:.0f}x the closed form in C)"]
    return "\n".join(lines)
