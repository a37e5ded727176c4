"""Step 5 of codegen: compile a generated build directory, per target. No CasADi needed.

For each target (:mod:`hexopt.codegen.targets`), from ``levelling_gen.c`` (generated) and
``codegen/c/hexopt_level.c`` + ``levelling_cli.c`` (hand-written):

    <build>/<sub>/liblevelling.so    shared library for hexopt.compiled.runtime (ctypes)
    <build>/<sub>/levelling_cli      standalone program (benchmark, cross-target tests)

where ``<sub>`` is empty for native and ``armhf`` for the BeagleBone. Each target's compiler,
flags and artefact hashes go into the manifest. Also a command of its own, for a build
directory copied to a machine without CasADi (e.g. the robot)::

    python -m hexopt.codegen.compile build/paper_hexapod [--target native]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from hexopt.codegen import manifest as mf
from hexopt.codegen import targets as tg
from hexopt.codegen.errors import CodegenError
from hexopt.codegen.sources import C_DIR, LEVELLING, CSources, for_manifest, sha256_file, source_hashes
from hexopt.compiled import abi as abi

WARNINGS = ("-Wall", "-Wextra")


def _run(cmd: list[str], what: str) -> str:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise CodegenError(f"{what}: cannot run {cmd[0]!r}: {exc.strerror}") from None
    if proc.returncode != 0:
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-15:])
        raise CodegenError(f"{what} failed (exit {proc.returncode}): {' '.join(cmd)}\n{tail}")
    return proc.stdout


def compiler_version(cc: str) -> str:
    """First line of ``cc --version``."""
    return _run([cc, "--version"], f"{cc} --version").splitlines()[0].strip()


def target_dir(build_dir: Path, target_name: str) -> Path:
    """Where a target's artefacts go inside ``build_dir``."""
    sub = abi.TARGET_SUBDIRS[target_name]
    return build_dir / sub if sub else build_dir


def compile_target(build_dir: Path, target: tg.Target, precision: str,
                   extra_cflags: tuple[str, ...] = (), sources: CSources = LEVELLING) -> dict:
    """Compile ``build_dir``'s generated C for ``target``; returns its manifest entry.

    Parameters
    ----------
    build_dir : Path
        A directory written by ``python -m hexopt.codegen`` (``levelling_gen.c``, manifest).
    target : Target
        Compiler and flags (:mod:`hexopt.codegen.targets`).
    precision : {"double", "single"}
        The generated code's; single adds :data:`hexopt.codegen.targets.SINGLE_CFLAGS` to it.
    extra_cflags : tuple of str
        Appended to every compilation (recorded in the manifest).
    sources : CSources
        The build's kind: the 2-DOF levelling solver (default) or the 3-DOF one
        (:data:`hexopt.codegen.sources.SERIAL`).

    Raises
    ------
    CodegenError
        The compiler is missing or a compilation failed (the message has the command and
        the compiler's last lines of output).
    """
    why = target.missing()
    if why:
        raise CodegenError(f"cannot build target {target.name}: {why}")
    gen_c = build_dir / f"{sources.generated_basename}.c"
    if not gen_c.is_file():
        raise CodegenError(f"{gen_c} is missing: run `python -m hexopt.codegen MODEL -o {build_dir}` first")
    out = target_dir(build_dir, target.name)
    obj = out / "obj"
    obj.mkdir(parents=True, exist_ok=True)
    cflags = list(target.cflags) + list(extra_cflags)
    gen_flags = list(tg.SINGLE_CFLAGS) if precision == "single" else []
    inc = ["-I", str(build_dir), "-I", str(C_DIR)] + [a for d in sources.include_dirs for a in ("-I", str(d))]
    cc = target.cc
    gen_o, wrap_o = obj / f"{sources.generated_basename}.o", obj / f"{sources.wrapper_c.stem}.o"
    lib, prog = out / sources.library_name, out / sources.program_name
    where = f"compiling {target.name}"
    # The generated file is not ours to lint: its warnings are silenced (-w).
    _run([cc, *cflags, *gen_flags, "-w", *inc, "-c", str(gen_c), "-o", str(gen_o)], where)
    _run([cc, *cflags, *WARNINGS, "-Werror", *inc, "-c", str(sources.wrapper_c), "-o", str(wrap_o)], where)
    third = []
    for src in sources.library_c:  # vendored (third_party/): compiled as they are, not linted
        third.append(obj / f"{src.stem}.o")
        _run([cc, *cflags, "-w", *inc, "-c", str(src), "-o", str(third[-1])], where)
    objects = [str(wrap_o), str(gen_o), *map(str, third)]
    _run([cc, *cflags, "-shared", "-o", str(lib), *objects, "-lm"], f"linking {lib.name} ({target.name})")
    _run([cc, *cflags, *WARNINGS, "-Werror", *inc, "-o", str(prog), str(sources.program_c), *objects,
          *target.program_ldflags, "-lm"], f"linking {prog.name} ({target.name})")
    return {
        "library": str(lib.relative_to(build_dir)), "program": str(prog.relative_to(build_dir)),
        "machine": target.machine,
        "compiler": cc, "compiler_version": compiler_version(cc),
        "cflags": cflags, "generated_cflags": gen_flags, "program_ldflags": list(target.program_ldflags),
        "emulator": list(target.emulator),
        "library_sha256": sha256_file(lib), "program_sha256": sha256_file(prog),
        "sources_sha256": source_hashes(sources),
    }


def compile_build(build_dir: Path, targets: list[tg.Target], extra_cflags: tuple[str, ...] = ()) -> dict:
    """Compile every target and record it in the manifest; returns the manifest."""
    build_dir = Path(build_dir)
    try:
        manifest = mf.read(build_dir)
    except FileNotFoundError:
        raise CodegenError(f"{mf.path(build_dir)} is missing: run `python -m hexopt.codegen MODEL -o {build_dir}` "
                           "first") from None
    for target in targets:
        entry = compile_target(build_dir, target, manifest["precision"], extra_cflags, for_manifest(manifest))
        manifest = mf.record_target(build_dir, target.name, entry)
    return manifest


def main(argv: list[str] | None = None) -> int:
    """``python -m hexopt.codegen.compile BUILD_DIR [--target ...]``."""
    ap = argparse.ArgumentParser(prog="python -m hexopt.codegen.compile", description=__doc__.split("\n\n")[0])
    ap.add_argument("build_dir", type=Path, help="a directory written by `python -m hexopt.codegen`")
    ap.add_argument("--target", choices=tg.TARGET_CHOICES, default="native")
    ap.add_argument("--cflags", default="", help="extra compiler flags, space-separated")
    args = ap.parse_args(argv)
    chosen, notes = tg.select(args.target)
    try:
        compile_build(args.build_dir, chosen, tuple(args.cflags.split()))
    except CodegenError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for note in notes:
        print(note)
    library = for_manifest(mf.read(args.build_dir)).library_name
    for t in chosen:
        print(f"{t.name}: {target_dir(args.build_dir, t.name) / library}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
