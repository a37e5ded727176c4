"""``hexopt bench MODEL [MODEL ...] [--json out.json] [--cases N]``: solve-time benchmark, side by side.

On the same random reachable problems (:func:`hexopt.bench.cases.reachable_cases`), in one run
(C: timed in C by ``levelling_cli --bench``, the problem list cycled so that every call solves
another problem, the fastest of :data:`C_RUNS` interleaved runs; Python: wall clock of a Python
call):

=========================  ======  =================================================================
compiled_c_us              C       the NLP (``hexopt_level``: warm start, SQP, KKT check), from p
closed_form_c_us           C       the generated closed form alone (``hexopt_warm_start``, the warm start)
one_call_c_us              C       ``hexopt_solve``: set-up, NLP and result from (knees, hips, up)
compiled_py_us             Python  the NLP's C call through ctypes (:meth:`CompiledSolver.solve`)
solve_call_us              Python  the whole ``hexopt.solve_levelling(..., method="compiled")`` call
solve_call_sag_us          Python  the calibrated decision in one C call (``hexopt_solve_sag``: the
                                   rigid solve and the sag aim's passes), for :data:`BENCH_SAG`
sag_aim_py_us              Python  the same decision by the Python sag aim around the compiled solve
casadi_sqp_us              Python  CasADi sqpmethod + qrqp, the solver call (the algorithm the C runs)
casadi_ipopt_us            Python  CasADi IPOPT, the solver call
closed_form_us             Python  the closed-form reference (NumPy), the solver call
numpy_setup_result_us      Python  ``make_problem`` + ``finish`` (NumPy): what the one call replaced
qemu_arm_us                C       the armhf build's NLP under ``qemu-arm`` (emulated, not a board time)
=========================  ======  =================================================================

each the median over problems of the per-problem time (µs) with its spread (p10/p25/p75/p90),
plus the instruction counts per NLP solve and per one call under ``valgrind --tool=callgrind``
(null when valgrind, the armhf build or qemu-arm is missing). Problems beyond the slope
envelope (where the SQP iterates) and cold starts are timed for the compiled C as well; the
SQP iteration counts of the C are compared with CasADi's, and every answer with every other.
Needs the compiled solver (``make solver``) and CasADi. A ``serial-3dof`` model is measured by
:mod:`hexopt.bench.serial_bench` instead.

Several MODELs (either leg kind): each measured as above, one after the other in the same run
with the same options, its own table printed, then one table of every model side by side
(:mod:`hexopt.bench.solver_sides`: the compiled NLP beside the other kind's, each with its
closed-form reference in C). JSON: one model's document as it is; several
``{"models": {name: document}, "side_by_side": the table as data}``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from hexopt.bench import measure as bm

if TYPE_CHECKING:
    from hexopt.compiled.runtime import CompiledSolver
    from hexopt.robot.model import Model

#: The benchmark's targets (figures, not timed tests).
TARGET_C_US = 15.0
TARGET_IPOPT_RATIO = 200.0
TARGET_CLOSED_FORM_RATIO = 10.0
TARGET_CLOSED_FORM_C_RATIO = 3.0
TARGET_SOLVE_CALL_US = 150.0
TARGET_SOLVE_CALL_SAG_US = 100.0
#: The calibration the sag figures are timed with: the as-built twin's compliance (as
#: ``hexopt calibrate`` finds it) and a centre of mass off the body centre.
BENCH_SAG = (2.7, (0.004, -0.002))

#: Every timed figure: JSON key -> (spread key, where it is timed, what it includes).
FIGURES = {
    "compiled_c_us": ("compiled_c", "C", "hexopt_level: warm start, SQP, KKT check (the NLP from p)"),
    "closed_form_c_us": ("closed_form_c", "C", "hexopt_warm_start: the generated closed form alone"),
    "one_call_c_us": ("one_call_c", "C", "hexopt_solve: set-up, NLP and result from (knees, hips, up)"),
    "compiled_py_us": ("compiled_py", "Python", "hexopt_level called through ctypes (the C call's wall clock)"),
    "solve_call_us": ("solve_call", "Python", "the whole hexopt.solve_levelling(..., method='compiled') call"),
    "solve_call_sag_us": ("solve_call_sag", "Python", "the calibrated decision in one C call (hexopt_solve_sag)"),
    "sag_aim_py_us": ("sag_aim_py", "Python", "the Python sag aim (sag_aim.aim) around the compiled rigid solve"),
    "casadi_sqp_us": ("casadi_sqp", "Python", "CasADi sqpmethod + qrqp, the nlpsol call"),
    "casadi_ipopt_us": ("casadi_ipopt", "Python", "CasADi IPOPT, the nlpsol call"),
    "closed_form_us": ("closed_form", "Python", "the NumPy closed form, the per-leg geometry"),
    "numpy_setup_result_us": ("numpy_setup_result", "Python", "make_problem + finish (NumPy)"),
    "qemu_arm_us": ("qemu_arm", "C", "hexopt_level of the armhf build under qemu-arm (emulated)"),
}
_KEYS = ("median_us", "p10_us", "p25_us", "p75_us", "p90_us", "min_us")


def _machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"machine": platform.machine(), "cpu": cpu, "cores": os.cpu_count(),
            "system": f"{platform.system()} {platform.release()}", "python": platform.python_version()}


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def _spread(res: dict) -> dict:
    return {k: res[k] for k in _KEYS}


# -- the steps ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Problems:
    """The benchmark's problems: reachable and beyond the envelope, with their NumPy set-up."""

    seed: int
    cases: list
    beyond: list
    problems: list            # make_problem of each reachable case
    problems_beyond: list

    @property
    def params(self) -> list[np.ndarray]:
        return [pr.parameters() for pr in self.problems]

    @property
    def params_beyond(self) -> list[np.ndarray]:
        return [pr.parameters() for pr in self.problems_beyond]


def make_problems(model: "Model", n_cases: int, seed: int) -> Problems:
    """``n_cases`` reachable problems (seed ``seed``) and a quarter as many (at least 10)
    beyond the envelope (seed + 1)."""
    from hexopt.bench.cases import reachable_cases, unreachable_cases
    from hexopt.levelling.problem import make_problem

    cases = reachable_cases(model, n_cases, seed)
    beyond = unreachable_cases(model, max(10, n_cases // 4), seed + 1)
    return Problems(seed=seed, cases=cases, beyond=beyond, problems=[make_problem(model, *c) for c in cases],
                    problems_beyond=[make_problem(model, *c) for c in beyond])


def write_inputs(tmp: Path, pb: Problems) -> dict[str, Path]:
    """``levelling_cli`` input files: p vectors (NLP, closed form) and (knees, hips, up)
    (one call), reachable and beyond."""
    return {"p": bm.write_problems(tmp / "reachable_p.txt", pb.params),
            "p_beyond": bm.write_problems(tmp / "beyond_p.txt", pb.params_beyond),
            "in": bm.write_problems(tmp / "reachable_in.txt", [np.concatenate(c) for c in pb.cases]),
            "in_beyond": bm.write_problems(tmp / "beyond_in.txt", [np.concatenate(c) for c in pb.beyond])}


#: The reachable C loops run this many times, interleaved; each figure keeps its fastest run
#: (the one least disturbed by whatever else the machine was doing), so that the ratios
#: between them compare like with like.
C_RUNS = 3


def _fastest(runs: list[dict]) -> dict:
    return min(runs, key=lambda r: r["median_us"])


def c_figures(program: list[str], files: dict[str, Path], reps: int) -> dict:
    """The C-loop timings and the C answers (levelling_cli)."""
    few = max(1, reps // 10)
    loops = {"nlp": ("p", "nlp"), "closed_form": ("p", "closed_form"), "one_call": ("in", "solve")}
    runs: dict[str, list[dict]] = {k: [] for k in loops}
    for _ in range(C_RUNS):
        for key, (inputs, mode) in loops.items():
            runs[key].append(bm.c_loop(program, files[inputs], reps, mode=mode))
    return {
        **{key: _fastest(r) for key, r in runs.items()},
        "nlp_cold": bm.c_loop(program, files["p"], few, cold=True),
        "nlp_beyond": bm.c_loop(program, files["p_beyond"], few),
        "one_call_beyond": bm.c_loop(program, files["in_beyond"], few, mode="solve"),
        "nlp_rows": bm.c_solutions(program, files["p"]),
        "nlp_beyond_rows": bm.c_solutions(program, files["p_beyond"]),
        "closed_form_rows": bm.c_solutions(program, files["p"], mode="closed_form"),
        "one_call_rows": bm.c_solutions(program, files["in"], mode="solve"),
        "one_call_beyond_rows": bm.c_solutions(program, files["in_beyond"], mode="solve"),
    }


def python_figures(model: "Model", solver: "CompiledSolver", pb: Problems,
                   progress: Callable[[str], None]) -> dict:
    """The Python timings and answers: ctypes, the whole compiled call, CasADi, NumPy."""
    progress("compiled library from Python ...")
    out = {"compiled_py": bm.compiled_python(solver, pb.params),
           "solve_call": bm.python_method(model, pb.cases, "compiled", reps=5, build_dir=solver.build_dir)}
    progress("CasADi sqpmethod, IPOPT, closed form, NumPy set-up from Python ...")
    out["sqp"] = bm.python_method(model, pb.cases, "sqp", reps=3)
    out["ipopt"] = bm.python_method(model, pb.cases, "ipopt")
    out["closed_form"] = bm.python_method(model, pb.cases, "closed_form", reps=3)
    out["numpy_setup_result"] = bm.numpy_setup_result(model, pb.cases)
    out["sqp_beyond"] = bm.python_method(model, pb.beyond, "sqp")
    progress("the calibrated decision: sag aim in one C call and in Python ...")
    from hexopt.levelling.ground import Sag

    out["sag"] = bm.sag_aim_calls(model, pb.cases, Sag(*BENCH_SAG), build_dir=solver.build_dir)
    return out


def callgrind_figures(program: Path, files: dict[str, Path], pb: Problems) -> dict:
    """Instructions per NLP solve and per one call (callgrind)."""
    return {"nlp": bm.callgrind_instructions(program, files["p"], len(pb.cases)),
            "one_call": bm.callgrind_instructions(program, files["in"], len(pb.cases), mode="solve"),
            "closed_form": bm.callgrind_instructions(program, files["p"], len(pb.cases), mode="closed_form")}


def qemu_figures(solver: "CompiledSolver", files: dict[str, Path], enabled: bool, reps: int) -> dict:
    """The armhf build's NLP under qemu-arm, or why not."""
    arm = solver.manifest["targets"].get("armhf")
    if not enabled:
        return {"note": "not requested"}
    if arm is None:
        return {"note": f"no armhf build in {solver.build_dir} (python -m hexopt.codegen ... --target armhf)"}
    if arm.get("emulator") and shutil.which(arm["emulator"][0]) is None:
        return {"note": f"{arm['emulator'][0]} is not installed"}
    cmd = [*arm.get("emulator", []), str(solver.build_dir / arm["program"])]
    return {"note": None, "loop": bm.c_loop(cmd, files["p"], reps), "rows": bm.c_solutions(cmd, files["p"]),
            "one_call_rows": bm.c_solutions(cmd, files["in"], mode="solve")}


def _knees_of(model: "Model", x: np.ndarray, problems) -> np.ndarray:
    """The knees an NLP answer stands for (the downhill one at full extension), per problem."""
    from hexopt.levelling.problem import effective_knees

    from hexopt.levelling.layout import X_KNEES

    return np.array([effective_knees(row[X_KNEES], pr.downhill_onehot, pr.knee_ext)
                     for row, pr in zip(x, problems)])


def _one_call_vs(model: "Model", rows: np.ndarray, results) -> dict:
    """Largest differences between ``hexopt_solve`` rows and Python results."""
    from hexopt.compiled import abi

    res = rows[:, 1:1 + abi.N_RESULT]
    ref = {"knees": np.array([r.knees for r in results]),
           "target_normal": np.array([r.target_normal for r in results]),
           "achieved_normal": np.array([r.achieved_normal for r in results])}
    out = {f"{k}_rad" if k == "knees" else k: float(np.abs(res[:, abi.R[k]] - v).max()) for k, v in ref.items()}
    out["residual_tilt_rad"] = float(np.abs(res[:, abi.R["residual_tilt"].start]
                                           - [r.residual_tilt for r in results]).max())
    out["downhill_mismatches"] = int(sum(model.leg_names[int(d)] != r.downhill
                                         for d, r in zip(res[:, abi.R["downhill"].start], results)))
    out["reachable_mismatches"] = int(sum(bool(f) != r.reachable
                                          for f, r in zip(res[:, abi.R["reachable"].start], results)))
    out["iteration_mismatches"] = int(sum(int(i) != (0 if r.iterations == 0 else abi.ITERATIONS_UNKNOWN)
                                          for i, r in zip(rows[:, 1 + abi.N_RESULT + abi.INFO_FIELDS.index("iterations")],
                                                          results)))
    return out


def agreement(model: "Model", pb: Problems, c: dict, py: dict, qemu: dict) -> dict:
    """How far apart the answers are (rad unless said): same problems, same answers."""
    from hexopt.compiled import abi

    c_knees = _knees_of(model, c["nlp_rows"][:, 1:], pb.problems)
    out = {"compiled_c_vs_ipopt_rad": float(np.abs(c_knees - py["ipopt"]["knees"]).max()),
           "compiled_c_vs_sqp_rad": float(np.abs(c_knees - py["sqp"]["knees"]).max()),
           "compiled_c_vs_closed_form_rad": float(np.abs(c_knees - py["closed_form"]["knees"]).max()),
           "compiled_py_vs_compiled_c_rad": float(np.abs(_knees_of(model, py["compiled_py"]["knees"], pb.problems)
                                                         - c_knees).max()),
           "closed_form_c_vs_closed_form_rad": float(np.abs(_knees_of(model, c["closed_form_rows"][:, 1:], pb.problems)
                                                            - py["closed_form"]["knees"]).max()),
           "solve_call_vs_one_call_c_rad": float(np.abs(py["solve_call"]["knees"]
                                                        - c["one_call_rows"][:, 1:][:, abi.R["knees"]]).max()),
           "one_call_c_vs_python_sqp": _one_call_vs(model, c["one_call_rows"], py["sqp"]["results"]),
           "one_call_c_vs_python_sqp_beyond_envelope": _one_call_vs(model, c["one_call_beyond_rows"],
                                                                    py["sqp_beyond"]["results"])}
    if qemu.get("note") is None:
        out["qemu_arm_vs_native_rad"] = float(np.abs(_knees_of(model, qemu["rows"][:, 1:], pb.problems)
                                                     - c_knees).max())
        res = slice(1, 1 + abi.N_RESULT)  # the result (the info has NaN where not evaluated)
        out["qemu_arm_one_call_vs_native_rad"] = float(np.abs(qemu["one_call_rows"][:, res]
                                                              - c["one_call_rows"][:, res]).max())
    return out


def _iterations(c: dict, py: dict) -> dict:
    """SQP iterations: CasADi's counts, and what the C reports (0 when the SQP accepted its
    start, -1 when it iterated: the generated sqpmethod does not say how often)."""
    from hexopt.compiled import abi

    col = 1 + abi.N_X + abi.INFO_FIELDS.index("iterations")
    c_zero = np.concatenate([c["nlp_rows"][:, col], c["nlp_beyond_rows"][:, col]]) == 0
    casadi_zero = np.array([r.iterations == 0 for r in py["sqp"]["results"] + py["sqp_beyond"]["results"]])
    return {"casadi_sqp_median": py["sqp"]["iterations_median"],
            "casadi_ipopt_median": py["ipopt"]["iterations_median"],
            "casadi_sqp_beyond_envelope_median": py["sqp_beyond"]["iterations_median"],
            "casadi_sqp_beyond_envelope_max": py["sqp_beyond"]["iterations_max"],
            "compiled_c_zero": int(c_zero.sum()), "compiled_c_iterated": int((~c_zero).sum()),
            "compiled_c_zero_iff_casadi_zero": bool(np.array_equal(c_zero, casadi_zero))}


def assemble(model: "Model", pb: Problems, solver: "CompiledSolver", c: dict, py: dict,
             instructions: dict, qemu: dict, c_reps: int, qemu_reps: int) -> dict:
    """The JSON dict (every key of :data:`FIGURES`, spreads, iterations, agreement, build)."""
    from hexopt.compiled import abi

    native = solver.manifest["targets"][solver.target]
    spread = {"compiled_c": _spread(c["nlp"]), "closed_form_c": _spread(c["closed_form"]),
              "one_call_c": _spread(c["one_call"]), "compiled_py": py["compiled_py"]["solver"],
              "solve_call": py["solve_call"]["api"], "casadi_sqp": py["sqp"]["solver"],
              "casadi_ipopt": py["ipopt"]["solver"], "closed_form": py["closed_form"]["solver"],
              "numpy_setup_result": py["numpy_setup_result"]["python"],
              "solve_call_sag": py["sag"]["c"], "sag_aim_py": py["sag"]["python"]}
    if qemu.get("note") is None:
        spread["qemu_arm"] = _spread(qemu["loop"])
    out = {"model": model.name, "model_sha256": model.sha256, "cases": len(pb.cases), "seed": pb.seed}
    for key, (name, _where, _what) in FIGURES.items():
        out[key] = spread[name]["median_us"] if name in spread else None
    out.update({
        "instructions_per_solve": instructions.get("nlp"),
        "instructions_per_one_call": instructions.get("one_call"),
        "instructions_per_closed_form": instructions.get("closed_form"),
        "figures": {k: {"runs_in": where, "measures": what} for k, (_n, where, what) in FIGURES.items()},
        "spread": spread,
        "api_us": {"compiled": py["solve_call"]["api"]["median_us"], "sqp": py["sqp"]["api"]["median_us"],
                   "ipopt": py["ipopt"]["api"]["median_us"], "closed_form": py["closed_form"]["api"]["median_us"]},
        "iterations": _iterations(c, py),
        "beyond_envelope": {"cases": len(pb.beyond), "compiled_c": _spread(c["nlp_beyond"]),
                            "one_call_c": _spread(c["one_call_beyond"]), "casadi_sqp": py["sqp_beyond"]["solver"]},
        "cold_start": {"compiled_c": _spread(c["nlp_cold"])},
        "agreement": {**agreement(model, pb, c, py, qemu), "solve_call_sag_vs_sag_aim_py": py["sag"]["agreement"]},
        "sag": py["sag"]["sag"],
        "failures": {"compiled_c": c["nlp"]["failures"], "compiled_c_beyond_envelope": c["nlp_beyond"]["failures"],
                     "one_call_c": c["one_call"]["failures"],
                     "one_call_c_beyond_envelope": c["one_call_beyond"]["failures"]},
        "qemu_arm_note": qemu.get("note"),
        "machine": _machine(),
        "build": {"dir": str(solver.build_dir), "precision": solver.manifest["precision"], "target": solver.target,
                  "compiler": native["compiler_version"], "cflags": native["cflags"],
                  "casadi_version": solver.manifest["casadi_version"], "c_reps": c_reps, "c_runs": C_RUNS,
                  "c_clock_us": c["nlp"].get("clock_us"),
                  "qemu_reps": qemu_reps if qemu.get("note") is None else None,
                  "library": str(solver.library_path), "status_ok": abi.STATUS[abi.OK]},
    })
    return out


def ratios_and_targets(out: dict) -> None:
    """Add ``ratios`` and ``targets`` to the JSON dict."""
    c = out["compiled_c_us"]
    out["ratios"] = {
        "casadi_ipopt_over_compiled_c": _ratio(out["casadi_ipopt_us"], c),
        "casadi_sqp_over_compiled_c": _ratio(out["casadi_sqp_us"], c),
        "compiled_py_over_compiled_c": _ratio(out["compiled_py_us"], c),
        "compiled_c_over_closed_form": _ratio(c, out["closed_form_us"]),
        "compiled_c_over_closed_form_c": _ratio(c, out["closed_form_c_us"]),
        "one_call_c_over_compiled_c": _ratio(out["one_call_c_us"], c),
        "solve_call_over_one_call_c": _ratio(out["solve_call_us"], out["one_call_c_us"]),
        "numpy_setup_result_over_solve_call": _ratio(out["numpy_setup_result_us"], out["solve_call_us"]),
        "sag_aim_py_over_solve_call_sag": _ratio(out["sag_aim_py_us"], out["solve_call_sag_us"]),
        "qemu_arm_over_compiled_c": _ratio(out["qemu_arm_us"], c),
    }
    r = out["ratios"]
    out["targets"] = {
        f"compiled_c_le_{TARGET_C_US:g}us": c <= TARGET_C_US,
        f"ipopt_ge_{TARGET_IPOPT_RATIO:g}x_slower": r["casadi_ipopt_over_compiled_c"] >= TARGET_IPOPT_RATIO,
        f"within_{TARGET_CLOSED_FORM_RATIO:g}x_of_closed_form": r["compiled_c_over_closed_form"] <= TARGET_CLOSED_FORM_RATIO,
        f"within_{TARGET_CLOSED_FORM_C_RATIO:g}x_of_closed_form_c":
            r["compiled_c_over_closed_form_c"] <= TARGET_CLOSED_FORM_C_RATIO,
        f"solve_call_le_{TARGET_SOLVE_CALL_US:g}us": out["solve_call_us"] <= TARGET_SOLVE_CALL_US,
        f"solve_call_sag_le_{TARGET_SOLVE_CALL_SAG_US:g}us": out["solve_call_sag_us"] <= TARGET_SOLVE_CALL_SAG_US,
    }


def run_benchmark(model: "Model", *, n_cases: int = 200, seed: int = 2026, build_dir=None,
                  c_reps: int = 200, qemu_reps: int = 20, valgrind: bool = True, qemu: bool = True,
                  progress: Callable[[str], None] = lambda s: None) -> dict:
    """Measure every solver on the same ``n_cases`` reachable problems; returns the JSON dict.

    Raises
    ------
    RuntimeLibraryError
        The compiled solver is missing or does not match ``model``.
    """
    from hexopt.compiled import runtime

    solver = runtime.load(model, build_dir)  # checks the manifest and the library first
    program = solver.build_dir / solver.manifest["targets"][solver.target]["program"]
    progress(f"{n_cases} reachable problems (seed {seed}) ...")
    pb = make_problems(model, n_cases, seed)
    with tempfile.TemporaryDirectory() as tmp:
        files = write_inputs(Path(tmp), pb)
        progress("compiled C in a C loop (NLP, closed form, one call) ...")
        c = c_figures([str(program)], files, c_reps)
        py = python_figures(model, solver, pb, progress)
        instructions = {}
        if valgrind and shutil.which("valgrind"):
            progress("callgrind ...")
            instructions = callgrind_figures(program, files, pb)
        if qemu:
            progress("armhf build under qemu-arm ...")
        qemu_res = qemu_figures(solver, files, qemu, qemu_reps)
    out = assemble(model, pb, solver, c, py, instructions, qemu_res, c_reps, qemu_reps)
    ratios_and_targets(out)
    return out


# -- the report ---------------------------------------------------------------------------------


def _fmt(v, digits=1):
    if v is None:
        return "-"
    if v >= 100:
        return f"{v:,.0f}"
    return f"{v:.{digits}f}"


ROWS = (("compiled C, called from C in a loop", "compiled_c_us"),
        ("closed form alone (the warm start), C loop", "closed_form_c_us"),
        ("one call hexopt_solve, C loop", "one_call_c_us"),
        ("compiled library from Python (ctypes)", "compiled_py_us"),
        ("whole solve_levelling(..., 'compiled')", "solve_call_us"),
        ("calibrated decision, one C call (sag aim)", "solve_call_sag_us"),
        ("calibrated decision, Python sag aim", "sag_aim_py_us"),
        ("CasADi sqpmethod+qrqp, Python", "casadi_sqp_us"),
        ("CasADi IPOPT, Python", "casadi_ipopt_us"),
        ("closed form, Python (NumPy)", "closed_form_us"),
        ("make_problem + finish, Python (NumPy)", "numpy_setup_result_us"),
        ("armhf build under qemu-arm (emulated)", "qemu_arm_us"))


def format_table(res: dict) -> str:
    """The human-readable report of :func:`run_benchmark`'s result."""
    m = res["machine"]
    c = res["compiled_c_us"]
    lines = [f"hexopt bench {res['model']}: {res['cases']} reachable problems (seed {res['seed']}), "
             f"{m['cpu']} ({m['cores']} cores, {m['machine']}), {res['build']['precision']} precision, "
             f"{' '.join(res['build']['cflags'])}",
             "C: timed in C (levelling_cli --bench, a different problem on every call; the fastest of "
             f"{res['build'].get('c_runs', 1)} interleaved runs); Python: wall clock of a Python call",
             "",
             f"{'figure':<43}{'timed in':<9}{'JSON key':<24}{'median µs':>10}{'p10-p90 µs':>16}{'÷ compiled C':>14}"]
    for label, key in ROWS:
        if res.get(key) is None:
            continue
        s = res["spread"][FIGURES[key][0]]
        spread = f"{_fmt(s['p10_us'])}-{_fmt(s['p90_us'])}"
        lines.append(f"{label:<43}{FIGURES[key][1]:<9}{key:<24}{_fmt(s['median_us'], 2):>10}{spread:>16}"
                     f"{_fmt(s['median_us'] / c, 2):>14}")
    lines.append("")
    ins = lambda k: "-" if res.get(k) is None else f"{res[k]:,.0f}"  # noqa: E731
    lines.append(f"instructions per solve (callgrind): {ins('instructions_per_solve')} (NLP), "
                 f"{ins('instructions_per_one_call')} (one call), {ins('instructions_per_closed_form')} "
                 f"(closed form)")
    if res.get("qemu_arm_us") is None:
        lines.append(f"qemu-arm: {res.get('qemu_arm_note')}")
    it = res["iterations"]
    be = res["beyond_envelope"]
    lines.append(f"SQP iterations: CasADi sqpmethod median {it['casadi_sqp_median']:g} (warm start = closed "
                 f"form), IPOPT median {it['casadi_ipopt_median']:g}; the C reports 0 on {it['compiled_c_zero']} "
                 f"problems and 'iterated' on {it['compiled_c_iterated']} (0 exactly where CasADi's count is 0: "
                 f"{it['compiled_c_zero_iff_casadi_zero']})")
    lines.append(f"beyond the envelope ({be['cases']} problems): compiled C median "
                 f"{_fmt(be['compiled_c']['median_us'])} µs (p90 {_fmt(be['compiled_c']['p90_us'])}), one call "
                 f"{_fmt(be['one_call_c']['median_us'])} µs; CasADi sqpmethod iterations median "
                 f"{it['casadi_sqp_beyond_envelope_median']:g}, max {it['casadi_sqp_beyond_envelope_max']}")
    lines.append(f"cold start (current knees): compiled C median "
                 f"{_fmt(res['cold_start']['compiled_c']['median_us'])} µs")
    a = res["agreement"]
    flat = {k: v for k, v in a.items() if not isinstance(v, dict)}
    lines.append("knees agree: " + ", ".join(f"{k.removesuffix('_rad')} {v:.1e} rad" for k, v in flat.items()))
    for k in ("one_call_c_vs_python_sqp", "one_call_c_vs_python_sqp_beyond_envelope"):
        d = a[k]
        lines.append(f"{k}: " + ", ".join(f"{n} {v:.1e}" if isinstance(v, float) else f"{n} {v}"
                                          for n, v in d.items()))
    r = res["ratios"]
    t = list(res["targets"].values())
    ok = lambda b: "yes" if b else "NO"  # noqa: E731
    lines.append(f"targets: compiled C <= {TARGET_C_US:g} µs: {ok(t[0])} ({_fmt(c, 2)} µs); "
                 f">= {TARGET_IPOPT_RATIO:g}x faster than IPOPT: {ok(t[1])} "
                 f"({_fmt(r['casadi_ipopt_over_compiled_c'])}x); within {TARGET_CLOSED_FORM_RATIO:g}x of "
                 f"the NumPy closed form: {ok(t[2])} ({_fmt(r['compiled_c_over_closed_form'], 3)}x); within "
                 f"{TARGET_CLOSED_FORM_C_RATIO:g}x of the closed form in C: {ok(t[3])} "
                 f"({_fmt(r['compiled_c_over_closed_form_c'], 2)}x); whole compiled call <= "
                 f"{TARGET_SOLVE_CALL_US:g} µs: {ok(t[4])} ({_fmt(res['solve_call_us'])} µs); calibrated "
                 f"decision in one call <= {TARGET_SOLVE_CALL_SAG_US:g} µs: {ok(t[5])} "
                 f"({_fmt(res['solve_call_sag_us'])} µs, {_fmt(r['sag_aim_py_over_solve_call_sag'])}x faster "
                 f"than the Python sag aim)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``hexopt bench``; returns the exit code.

    Raises
    ------
    HexoptError
        No model (and no ``--bus``), the same model twice, or an option that takes one model
        given several.
    """
    from hexopt.errors import HexoptError

    paths = list(getattr(args, "models", None) or ([args.model] if args.model else []))
    if getattr(args, "bus", False):  # the I2C bus time (hexopt.bench.bus_time)
        if len(paths) > 1:
            raise HexoptError("hexopt bench --bus: one model (the bus time of one robot's boards)")
        from hexopt.bench import bus_time

        return bus_time.run(args)
    if not paths:
        raise HexoptError("hexopt bench: a model file is needed (or --bus)")
    if len(paths) > 1 and args.build_dir is not None:
        raise HexoptError("hexopt bench: --build-dir is one model's solver; with several models each "
                          "uses build/<model>")
    from hexopt.robot.model import load_model

    models = [load_model(p) for p in paths]  # every file read before anything is measured
    names = [m.name for m in models]
    if len(set(names)) < len(names):
        raise HexoptError(f"hexopt bench: model {next(n for n in names if names.count(n) > 1)!r} given twice")
    results = {m.name: _measure(m, args) for m in models}
    if len(results) == 1:
        res = next(iter(results.values()))
        return _report(_table_of(res), res, args.json)
    from hexopt.bench import solver_sides

    tables = [f"model {name}\n{_table_of(res)}" for name, res in results.items()]
    doc = {"models": results, "side_by_side": solver_sides.side_by_side(results)}
    return _report("\n\n".join(tables + [solver_sides.format_side_by_side(results)]), doc, args.json)


def _measure(model: "Model", args: argparse.Namespace) -> dict:
    """One model's benchmark document: its leg kind's benchmark, as ``args`` ask."""
    import sys

    progress = lambda s: print(f"{model.name}: {s}", file=sys.stderr, flush=True)  # noqa: E731
    if model.leg_kind == "serial-3dof":  # the 3-DOF level phase (hexopt.bench.serial_bench)
        from hexopt.bench import serial_bench

        return serial_bench.run_serial_benchmark(model, n_cases=args.cases, seed=args.seed,
                                                 build_dir=args.build_dir, c_reps=args.reps, progress=progress)
    return run_benchmark(model, n_cases=args.cases, seed=args.seed, build_dir=args.build_dir,
                         c_reps=args.reps, valgrind=not args.no_valgrind, qemu=not args.no_qemu,
                         progress=progress)


def _table_of(res: dict) -> str:
    """The one-model table of a benchmark document, by its leg kind."""
    if "level_c_us" in res:
        from hexopt.bench import serial_bench

        return serial_bench.format_table(res)
    return format_table(res)


def _report(table: str, res: dict, json_path: str | None) -> int:
    print(table)
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(res, indent=2) + "\n")
        print(f"wrote {json_path}")
    return 0


class _Models(argparse.Action):
    """The positional MODELs: ``models`` every one given, ``model`` the first (None: none), so
    that a caller of one model reads ``args.model`` as before."""

    def __call__(self, parser, namespace, values, option_string=None):
        values = list(values or [])
        namespace.models = values
        setattr(namespace, self.dest, values[0] if values else None)


def add_bench_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``hexopt bench`` on ``subparsers``; sets ``func``."""
    p = subparsers.add_parser("bench", help="solve-time benchmark of the levelling solvers",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("model", nargs="*", action=_Models, default=None, metavar="MODEL",
                   help="model file (models/*.toml); several: each measured in this run, one after "
                        "the other, and printed side by side; with --bus one, optional "
                        "(default models/paper_hexapod_pca9685.toml)")
    p.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    p.add_argument("--cases", type=int, default=200, help="random reachable problems (default: 200)")
    p.add_argument("--seed", type=int, default=2026, help="seed of the problems (default: 2026)")
    p.add_argument("--reps", type=int, default=200,
                   help="passes over the problem list in the C loop (default: 200)")
    p.add_argument("--build-dir", default=None, help="compiled solver directory (default: build/<model>)")
    p.add_argument("--no-valgrind", action="store_true", help="skip the callgrind instruction counts")
    p.add_argument("--no-qemu", action="store_true", help="skip the armhf build under qemu-arm")
    p.add_argument("--bus", action="store_true",
                   help="instead: the I2C bus time of a servo command and of the walking loop's tick "
                        "at 100 and 400 kHz, counted from the bytes on the bus (a PCA9685 model)")
    p.set_defaults(func=run)
    return p
