"""Which levelling solver runs: chosen here, and only here (docs/design.md §5, §9).

- ``sqp``: CasADi sqpmethod + qrqp (:func:`hexopt.levelling.nlp.solve_nlp`), the algorithm the
  generated C runs;
- ``ipopt``: the same NLP through IPOPT;
- ``compiled``: the generated C library, one C call (:mod:`hexopt.compiled.runtime`; never
  imports CasADi, so it runs on the robot);
- ``closed_form``: the per-leg closed form (:func:`hexopt.solve_levelling_closed_form`).

This module sits above both the core (:mod:`hexopt.levelling`, which knows nothing of the
compiled runtime) and the runtime; both are imported on first use only.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from hexopt.levelling.problem import LevellingResult
    from hexopt.robot.model import Model

METHODS = ("sqp", "ipopt", "compiled", "closed_form")

#: ``solve(model, knees, hips, up) -> LevellingResult``
Solve = Callable[["Model", object, object, object], "LevellingResult"]


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")


def solve_levelling(model: "Model", knees, hips, up, method: str = "sqp", *,
                    warm_start: bool = True) -> "LevellingResult":
    """Knee angles that level the body, hips fixed.

    Parameters
    ----------
    model : Model
    knees, hips : (6,) array
        Current joint angles, rad, legs in ``model.leg_names`` order.
    up : (3,) array
        Gravity-up direction in the body frame (from the IMU); normalised here.
    method : {"sqp", "ipopt", "compiled", "closed_form"}
        See the module doc. ``compiled`` uses the build directory of
        :func:`hexopt.compiled.runtime.default_build_dir` (loaded once, then cached).
    warm_start : bool
        Start the SQP/IPOPT iterations (also the compiled SQP's) from the per-leg closed form
        (default) instead of the current knees.

    Returns
    -------
    LevellingResult

    Raises
    ------
    ValueError
        Unknown ``method``.
    hexopt.ProblemError
        Bad input (a ``ValueError``): wrong shapes, values outside limits, ``up`` not finite,
        zero, or more than 45° from body z. The message names the leg or argument.
    hexopt.SolverError
        The solver failed.
    hexopt.RuntimeLibraryError
        ``compiled``: the compiled solver is missing or does not match the model.
    """
    _check_method(method)
    if method == "compiled":
        from hexopt.compiled.runtime import solve_compiled

        return solve_compiled(model, knees, hips, up, warm_start=warm_start)
    if method == "closed_form":
        from hexopt.levelling.closed_form import solve_levelling_closed_form

        return solve_levelling_closed_form(model, knees, hips, up)
    from hexopt.levelling.nlp import solve_nlp

    return solve_nlp(model, knees, hips, up, method=method, warm_start=warm_start)


def solver_for(model: "Model", method: str, *, build_dir: str | Path | None = None) -> Solve:
    """``solve(model, knees, hips, up) -> LevellingResult`` for ``method``, ready to call.

    For ``compiled`` the library is loaded and checked now, once (``build_dir``: default
    :func:`hexopt.compiled.runtime.default_build_dir`), and ``solve`` refuses another model
    than ``model`` (it would level another robot); it also carries ``solve.sag_aim(model,
    knees, hips, up, sag) -> (LevellingResult, aimed up)``, the sag aim in one C call
    (:meth:`hexopt.compiled.runtime.CompiledSolver.solve_sag`), which
    :func:`hexopt.levelling.guard.aimed_solve` prefers to the Python fixed point. The other
    methods ignore ``build_dir``.

    Raises
    ------
    ValueError
        Unknown ``method``.
    hexopt.RuntimeLibraryError
        ``compiled``: see :func:`hexopt.compiled.runtime.load`.
    """
    _check_method(method)
    if method == "compiled":
        from hexopt.compiled.runtime import load

        library = load(model, build_dir)

        def check(model_: "Model") -> None:
            if model_ is not model and model_.sha256 != model.sha256:
                raise ValueError(f"this compiled solver levels model {model.name!r} ({model.path}), "
                                 f"not {model_.name!r} ({model_.path})")

        def solve(model_: "Model", knees, hips, up) -> "LevellingResult":
            check(model_)
            return library.solve_levelling(knees, hips, up)

        def sag_aim(model_: "Model", knees, hips, up, sag):
            check(model_)
            return library.solve_sag(knees, hips, up, sag)

        solve.sag_aim = sag_aim
        return solve
    if method == "closed_form":
        from hexopt.levelling.closed_form import solve_levelling_closed_form

        return solve_levelling_closed_form
    from functools import partial

    from hexopt.levelling.nlp import solve_nlp

    return partial(solve_nlp, method=method)


def serial_solver_for(model: "Model", method: str, *, build_dir: str | Path | None = None):
    """``solve(model, joints, up, target_up) -> SerialLevellingResult`` of a ``serial-3dof``
    model for ``method``, ready to call (:class:`hexopt.levelling.serial_leveller.SerialLeveller`'s
    solve):

    - ``compiled``: the generated level phase, one C call (loaded and checked now, once:
      :func:`hexopt.compiled.serial_runtime.load`; a missing or stale build is a
      RuntimeLibraryError before anything moves, as the 2-DOF path's). Where the C does not
      level it raises SolverError (no CasADi on the robot): the leveller then falls back on
      the NumPy search with the body moved (its level pose where it meets every row of the
      NLP, else its most level pose: :meth:`hexopt.levelling.serial_leveller.SerialLeveller._solve`);
    - ``ipopt``, ``sqp``: :func:`hexopt.levelling.serial_nlp.solve_serial` (CasADi);
    - ``closed_form``: :func:`hexopt.levelling.serial_closed_form.solve_serial_closed_form`
      (NumPy).

    Raises
    ------
    ValueError
        Unknown ``method``.
    hexopt.RuntimeLibraryError
        ``compiled``: see :func:`hexopt.compiled.serial_runtime.load`.
    """
    _check_method(method)
    if method == "compiled":
        from hexopt.compiled.serial_runtime import load, solve_serial_compiled

        library = load(model, build_dir)

        def solve(model_: "Model", joints, up, target_up=None):
            if model_ is not model and model_.sha256 != model.sha256:
                raise ValueError(f"this compiled solver levels model {model.name!r} ({model.path}), "
                                 f"not {model_.name!r} ({model_.path})")
            return solve_serial_compiled(model_, joints, up, target_up, fallback=None,
                                         build_dir=library.build_dir)

        return solve
    if method == "closed_form":
        from hexopt.levelling.serial_closed_form import solve_serial_closed_form

        return solve_serial_closed_form
    from functools import partial

    from hexopt.levelling.serial_nlp import solve_serial

    return partial(solve_serial, method=method)
