"""The codegen steps for one model: ``build(MODEL, OUT_DIR)``.

The steps, each in its own module::

    1. load and validate the model                   hexopt.load_model
    2. build the functions (solver, starts, bounds,  hexopt.codegen.generate.build_functions
       KKT check, tolerances, set-up, result)       (serial-3dof: hexopt.codegen.serial_generate)
    3. write them as one self-contained C file       hexopt.codegen.generate.write_c
    4. stamp the build directory: manifest.json      hexopt.codegen.manifest
    4b. the repositioning plans: reposition.npz      hexopt.codegen.reposition_table
       (rod-linkage models; serial-3dof: where the   (hexopt.codegen.serial_reposition_table)
       feet stand, serial_reposition.npz; listed in the manifest)
    5. compile each target: liblevelling.so and      hexopt.codegen.compile (hexopt.codegen.targets)
       levelling_cli (skipped with --no-compile)

Generating (steps 2-4) and compiling (step 5) are separate: ``python -m hexopt.codegen.compile``
runs step 5 alone on a copied build directory, without CasADi.
"""

from __future__ import annotations


from pathlib import Path

from hexopt.codegen import compile as cc
from hexopt.codegen import generate, manifest, targets
from hexopt.codegen.errors import CodegenError


def build(model_path: str | Path, out_dir: str | Path, *, target: str = "auto",
          precision: str = "double", compile_: bool = True,
          extra_cflags: tuple[str, ...] = ()) -> tuple[dict, list[str]]:
    """Run the steps; returns the final manifest and notes (targets skipped).

    Raises
    ------
    hexopt.ModelError
        The model file is invalid.
    hexopt.codegen.errors.CodegenError
        A compiler is missing or a compilation failed.
    """
    from hexopt.robot.leg_kinds import SERIAL_3DOF, require_rod_linkage
    from hexopt.robot.model import load_model

    out_dir = Path(out_dir)
    model = load_model(model_path)                                   # 1
    if model.leg_kind == SERIAL_3DOF:  # the 3-DOF NLP's level phase (hexopt.codegen.serial_generate)
        from hexopt.codegen import serial_generate as gen
        from hexopt.compiled.serial_abi import PROBLEM

        if precision != "double":
            raise CodegenError(f"--precision {precision}: the 3-DOF solver is generated in double precision only")
        problem = PROBLEM
    else:
        require_rod_linkage(model, "the solver's code generation (python -m hexopt.codegen)")
        gen, problem = generate, None
    generated = gen.build_functions(model, precision)                # 2
    c_file, h_file = gen.write_c(generated, out_dir)                 # 3
    stamp = manifest.new_manifest(model, generated, c_file, h_file, problem)  # 4
    if problem is None:                                              # 4b
        from hexopt.codegen import reposition_table

        stamp["reposition_table"] = reposition_table.write(model, out_dir)
    else:
        from hexopt.codegen import serial_reposition_table

        stamp["reposition_table"] = serial_reposition_table.write(model, out_dir)
    manifest.write(out_dir, stamp)
    notes: list[str] = []
    if compile_:                                                     # 5
        chosen, notes = targets.select(target)
        stamp = cc.compile_build(out_dir, chosen, extra_cflags)
    return stamp, notes
