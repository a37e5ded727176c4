"""Step 4 of codegen: ``manifest.json``, the stamp on a build directory.

It records what the generated C was made from (model file hash and name, CasADi version),
every generated function's argument names, sizes and sparsity and work sizes, the solver
options and tolerances, the precision, and, per compiled target, the compiler, the flags and
the SHA-256 of each artefact. :mod:`hexopt.compiled.runtime` refuses a build whose manifest does not
match the model it is given or whose library does not match its recorded hash.

The compile step updates the ``targets`` table; that needs no CasADi.
"""

from __future__ import annotations

import datetime as _dt
import json
import re
from pathlib import Path
from typing import TYPE_CHECKING

from hexopt.codegen.sources import for_manifest, sha256_file, source_hashes
from hexopt.compiled import abi as abi
from hexopt.compiled import serial_abi

if TYPE_CHECKING:
    import casadi as ca

    from hexopt.codegen.generate import Generated
    from hexopt.robot.model import Model


def _sparsity(sp) -> dict:
    return {"nrow": sp.size1(), "ncol": sp.size2(), "nnz": sp.nnz(), "dense": sp.is_dense(),
            "colind": list(sp.colind()), "row": list(sp.row())}


def generated_work_sizes(h_file: Path) -> dict[str, dict[str, int]]:
    """Work sizes per function as the generated code declares them (``#define f_SZ_W 697``
    in the header): those of the C, which differ from the Python Function's (generated code
    keeps scalars in locals)."""
    sizes: dict[str, dict[str, int]] = {}
    for m in re.finditer(r"^#define (\w+)_SZ_(ARG|RES|IW|W) (\d+)$", Path(h_file).read_text(), re.M):
        sizes.setdefault(m.group(1), {})[f"sz_{m.group(2).lower()}"] = int(m.group(3))
    return sizes


def describe_function(f: "ca.Function", work: dict[str, int]) -> dict:
    """Names and sparsity of every input and output of a CasADi function, and the work sizes
    of its generated C."""
    return {
        "n_in": f.n_in(), "n_out": f.n_out(),
        "inputs": [{"name": f.name_in(i), **_sparsity(f.sparsity_in(i))} for i in range(f.n_in())],
        "outputs": [{"name": f.name_out(i), **_sparsity(f.sparsity_out(i))} for i in range(f.n_out())],
        "work": {k: work[k] for k in ("sz_arg", "sz_res", "sz_iw", "sz_w")},
    }


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    return str(v)


def _sizes(functions: dict, problem: str | None) -> dict:
    """The manifest's ``sizes``: the solver's vector lengths and the entry points' arrays."""
    if problem == serial_abi.PROBLEM:
        size = {io["name"]: io["nnz"] for io in functions[serial_abi.SOLVER]["inputs"]}
        full = {io["name"]: io["nnz"] for io in functions[serial_abi.EXPAND]["outputs"]}
        return {"n_x": full["x_full"], "n_xr": size["x0"], "n_p": size["p"], "n_g": size["lbg"],
                "n_info": serial_abi.N_INFO}
    size = {io["name"]: io["nnz"] for io in functions[abi.SOLVER]["inputs"]}
    return {"n_x": size["x0"], "n_p": size["p"], "n_g": size["lbg"], "n_in": abi.N_IN,
            "n_result": abi.N_RESULT, "n_info": abi.N_INFO}


def new_manifest(model: "Model", generated: "Generated", c_file: Path, h_file: Path,
                 problem: str | None = None) -> dict:
    """The manifest of freshly generated C (no targets yet); ``problem`` is
    :data:`hexopt.compiled.serial_abi.PROBLEM` for a 3-DOF build (recorded as the ``problem``
    key), None for the 2-DOF levelling solver."""
    import casadi as ca  # noqa: PLC0415 - the compile step reads manifests without CasADi

    import hexopt

    work = generated_work_sizes(h_file)
    missing = [f.name() for f in generated.functions if f.name() not in work]
    if missing:
        raise ValueError(f"{h_file} declares no work sizes for {missing}")
    functions = {f.name(): describe_function(f, work[f.name()]) for f in generated.functions}
    return {
        "schema": abi.MANIFEST_SCHEMA,
        **({"problem": problem} if problem else {}),
        "model": {"name": model.name, "sha256": model.sha256, "file": str(Path(model.path).name)},
        "hexopt_version": hexopt.__version__,
        "casadi_version": ca.__version__,
        "generated_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "precision": generated.precision,
        "casadi_real": {"double": "double", "single": "float"}[generated.precision],
        "casadi_int": "long long int",
        "generated_files": {"c": c_file.name, "h": h_file.name,
                            "sha256": {c_file.name: sha256_file(c_file), h_file.name: sha256_file(h_file)}},
        "sizes": _sizes(functions, problem),
        "functions": functions,
        "solver": {"plugin": "sqpmethod", "qpsol": generated.solver_options["qpsol"],
                   "options": _jsonable(generated.solver_options)},
        "tolerances": generated.tolerances,
        "reachable_tol": generated.reachable_tol,
        "targets": {},
    }


def path(build_dir: Path) -> Path:
    """Where the manifest of ``build_dir`` lives."""
    return Path(build_dir) / abi.MANIFEST_NAME


def write(build_dir: Path, manifest: dict) -> Path:
    """Write ``manifest`` (indented JSON) into ``build_dir``; returns its path."""
    p = path(build_dir)
    tmp = p.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=False) + "\n")
    tmp.replace(p)
    return p


def read(build_dir: Path) -> dict:
    """Read the manifest of ``build_dir`` (``FileNotFoundError``/``ValueError`` as json does)."""
    return json.loads(path(build_dir).read_text())


def record_target(build_dir: Path, name: str, entry: dict) -> dict:
    """Add or replace target ``name`` in ``build_dir``'s manifest; returns the manifest."""
    manifest = read(build_dir)
    manifest.setdefault("targets", {})[name] = entry
    write(build_dir, manifest)
    return manifest


def stale_reasons(build_dir: Path, model: "Model") -> list[str]:
    """Why ``build_dir`` does not hold what ``python -m hexopt.codegen`` would build for ``model``
    now (empty if it is current): another model file, CasADi version, solver options or
    tolerances, edited generated files, or a target compiled from other hand-written C."""
    import casadi as ca  # noqa: PLC0415

    try:
        m = read(build_dir)
    except (OSError, ValueError) as exc:
        return [f"no readable manifest ({exc})"]
    reasons = []
    if (m.get("problem") == serial_abi.PROBLEM) != (model.leg_kind == serial_abi.PROBLEM):
        reasons.append(f"a build of the {m.get('problem') or 'rod-linkage'} solver, the model has "
                       f"{model.leg_kind} legs")
    if m.get("schema") != abi.MANIFEST_SCHEMA:
        reasons.append(f"schema {m.get('schema')} != {abi.MANIFEST_SCHEMA}")
    if m.get("model", {}).get("sha256") != model.sha256:
        reasons.append("generated from another model file")
    if m.get("casadi_version") != ca.__version__:
        reasons.append(f"CasADi {m.get('casadi_version')} != {ca.__version__}")
    reasons.extend(_option_reasons(m))
    for name, digest in m.get("generated_files", {}).get("sha256", {}).items():
        f = Path(build_dir) / name
        if not f.is_file() or sha256_file(f) != digest:
            reasons.append(f"{name} missing or edited")
    if model.leg_kind != serial_abi.PROBLEM:
        from hexopt.codegen.reposition_table import stale_reason  # noqa: PLC0415
    else:
        from hexopt.codegen.serial_reposition_table import stale_reason  # noqa: PLC0415
    reasons.extend(r for r in [stale_reason(build_dir, model)] if r)
    current = source_hashes(for_manifest(m))
    for name, entry in m.get("targets", {}).items():
        if entry.get("sources_sha256") != current:
            reasons.append(f"target {name} compiled from other codegen/c sources")
        for key in ("library", "program"):
            f = Path(build_dir) / entry.get(key, "")
            if not f.is_file() or sha256_file(f) != entry.get(f"{key}_sha256"):
                reasons.append(f"target {name}: {entry.get(key)} missing or changed")
    return reasons


def _option_reasons(m: dict) -> list[str]:
    """Whether the solver options and tolerances in manifest ``m`` are those codegen uses now."""
    if m.get("problem") == serial_abi.PROBLEM:
        from hexopt.codegen import serial_generate as gen  # noqa: PLC0415
        from hexopt.levelling.serial_problem import REACHABLE_TOL  # noqa: PLC0415

        want = ("double", gen.solver_options("double"), gen.TOLERANCES, REACHABLE_TOL)
    else:
        from hexopt.codegen.generate import REACHABLE_TOL, TOLERANCES, solver_options  # noqa: PLC0415

        precision = m.get("precision", "double")
        if precision not in TOLERANCES:
            return []
        want = (precision, solver_options(precision), TOLERANCES[precision], REACHABLE_TOL[precision])
    _precision, options, tolerances, reachable = want
    reasons = []
    if m.get("solver", {}).get("options") != _jsonable(options):
        reasons.append("solver options changed")
    if m.get("tolerances") != tolerances or m.get("reachable_tol") != reachable:
        reasons.append("tolerances changed")
    return reasons
