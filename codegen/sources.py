"""The hand-written C in ``codegen/c/`` and how it is fingerprinted (package data of
``hexopt.codegen``). The compile step records these hashes per target; the manifest's
staleness check compares them with the files as they are now.

Two sets, one per kind of build: :data:`LEVELLING` (the 2-DOF levelling NLP, ``levelling_gen.c``)
and :data:`SERIAL` (the 3-DOF one's level phase, ``serial_gen.c``); a manifest names its own
(:func:`for_manifest`)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from hexopt.compiled import abi, serial_abi

C_DIR = Path(__file__).resolve().parent / "c"
WRAPPER_C = C_DIR / "hexopt_level.c"
WRAPPER_H = C_DIR / "hexopt_level.h"
PROGRAM_C = C_DIR / "levelling_cli.c"
#: Headers both kinds of build include: calling generated functions by name, timing calls.
COMMON_H = (C_DIR / "hexopt_gen.h", C_DIR / "cli_bench.h")
#: DAQP, the QP solver the 3-DOF build's generated SQP calls (third_party/daqp/README.md).
DAQP_DIR = C_DIR / "third_party" / "daqp"
DAQP_INCLUDE = (DAQP_DIR / "include", DAQP_DIR / "include" / "daqp")
DAQP_C = tuple(sorted((DAQP_DIR / "src").glob("*.c")))


@dataclass(frozen=True)
class CSources:
    """What one kind of build compiles: the generated file's base name, the hand-written
    wrapper and program, and the artefacts' names."""

    generated_basename: str
    wrapper_c: Path
    wrapper_h: Path
    program_c: Path
    library_name: str
    program_name: str
    #: Third-party C compiled into the library and program (not linted: -w), and its headers.
    library_c: tuple[Path, ...] = ()
    include_dirs: tuple[Path, ...] = ()

    @property
    def files(self) -> tuple[Path, ...]:
        return (self.wrapper_c, self.wrapper_h, self.program_c, *COMMON_H, *self.library_c)


LEVELLING = CSources(abi.GENERATED_BASENAME, WRAPPER_C, WRAPPER_H, PROGRAM_C, abi.LIBRARY_NAME, abi.PROGRAM_NAME)
SERIAL = CSources(serial_abi.GENERATED_BASENAME, C_DIR / "hexopt_serial.c", C_DIR / "hexopt_serial.h",
                  C_DIR / "serial_cli.c", serial_abi.LIBRARY_NAME, serial_abi.PROGRAM_NAME,
                  library_c=DAQP_C, include_dirs=DAQP_INCLUDE)


def for_manifest(manifest: dict) -> CSources:
    """The sources of the build a manifest describes (its ``problem`` key)."""
    return SERIAL if manifest.get("problem") == serial_abi.PROBLEM else LEVELLING


def sha256_file(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def source_hashes(sources: CSources = LEVELLING) -> dict[str, str]:
    """SHA-256 of each hand-written C file of ``sources``, by file name."""
    return {f.name: sha256_file(f) for f in sources.files}
