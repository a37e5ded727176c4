"""The levelling iteration of a 3-DOF robot, pure and without I/O (docs/levelling.md, "3-DOF
legs: the decision and the path"): the 2-DOF :class:`~hexopt.levelling.leveller.Leveller`'s
rules with the feet fixed where they stand and the body's pose the unknown.

Feed :meth:`SerialLeveller.step` each still measurement — gravity-up in the leveller's frame
(:mod:`hexopt.levelling.frame`) and the joints held, (6, 3) — and do what the returned
:class:`SerialDecision` says: ``"command"`` (the body's path to ``result.body_rotation``,
``result.body_position``: :func:`hexopt.levelling.serial_path.body_path`), ``"done"`` or
``"give_up"`` (the iteration limit; or beyond reach, ``joints`` the most level attitude's pose
and ``reason`` its residual tilt). The band, the iteration limit, the edge-of-reach rule (a most
level pose predicted inside the band is a command) and the fallback of a failed solve are the
2-DOF leveller's: where the closed form about the feet's centroid cannot reach the target, the
NumPy search of :mod:`hexopt.levelling.serial_reach` (the body moved; else the most level
attitude along the geodesic); a failure where the closed form reaches the target is a fault.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from hexopt.errors import SolverError
from hexopt.levelling.band import Band
from hexopt.levelling.leveller import COMMAND, GIVE_UP, BandRules
from hexopt.levelling.serial_closed_form import closed_form_pose
from hexopt.levelling.serial_reach import broken_row, closed_form_moved
from hexopt.levelling import serial_problem as sp

if TYPE_CHECKING:
    from hexopt.robot.model import Model

#: ``solve(model, joints, up, target_up) -> SerialLevellingResult`` (up and target_up in the
#: body frame; target_up None: level).
SerialSolve = Callable[["Model", np.ndarray, np.ndarray, object], "sp.SerialLevellingResult"]


@dataclass(frozen=True)
class SerialDecision:
    """What to do after one measurement (a 3-DOF robot).

    Attributes
    ----------
    action : {"command", "done", "give_up"}
    joints : (6, 3) array or None
        The joints at the end of the move, rad (coxa, femur, tibia per leg): the solution for
        ``"command"``, the most level pose for a beyond-reach ``"give_up"``, None otherwise.
    roll, pitch : float
        The measurement's paper roll and pitch (eqs. 1–2) in the leveller's frame, rad.
    iteration : int
        Levelling commands issued so far, this one included.
    result : SerialLevellingResult or None
        The solve (body rotation and position, residual tilt, margins), when one was run.
    reason : str
        One line for the log.
    edge : bool
        An edge attempt (:class:`~hexopt.levelling.leveller.Decision`'s ``edge``).
    """

    action: str
    joints: np.ndarray | None
    roll: float
    pitch: float
    iteration: int
    result: "sp.SerialLevellingResult | None"
    reason: str
    edge: bool = False


def _default_solve(model, joints, up, target_up) -> "sp.SerialLevellingResult":
    from hexopt.levelling.serial_closed_form import solve_serial_closed_form

    return solve_serial_closed_form(model, joints, up, target_up)


class SerialLeveller(BandRules):
    """Decides, measurement by measurement, how to level a 3-DOF robot's body.

    Parameters
    ----------
    model : Model
        A ``serial-3dof`` model.
    band : Band, optional
        The tolerance band (default ±``tolerance``).
    tolerance : float
        rad, when no ``band`` is given.
    max_iterations : int
        Most levelling commands before giving up.
    solve : callable, optional
        :data:`SerialSolve`; default the closed form
        (:func:`~hexopt.levelling.serial_closed_form.solve_serial_closed_form`). The loop
        passes the run's (:func:`hexopt.solve.serial_solver_for`).
    frame : LevelFrame, optional
        The frame of the ``up`` the loop hands :meth:`step` (:mod:`hexopt.levelling.frame`);
        the solve gets gravity-up in the body frame and the frame's target attitude. Default:
        level.
    """

    def __init__(self, model: "Model", *, band: Band | None = None, tolerance: float = math.radians(0.3),
                 max_iterations: int = 5, solve: SerialSolve | None = None, frame=None):
        super().__init__(model, band=band, tolerance=tolerance, max_iterations=max_iterations,
                         solve=solve or _default_solve)
        self.frame = frame

    def _body(self, up):
        """(up, target_up) in the body frame for the solve (target None: level)."""
        if self.frame is None or self.frame.target is None:
            return np.asarray(up, float), None
        return self.frame.from_target(up), np.asarray(self.frame.up_body, float)

    def _solve(self, joints, up) -> tuple["sp.SerialLevellingResult", str]:
        """The run's solve and, for a level pose the fallback found, a note for the solve row
        ("" otherwise); a solver failure (the compiled level phase's KKT check, say, which
        the robot cannot answer with CasADi) falls back on :func:`closed_form_moved`, NumPy:
        its level pose when it meets every row of the NLP (:func:`broken_row`; a SolverError
        naming the row otherwise), its most level pose when the target is beyond the closed
        form's reach (the failure re-raised where the closed form about the centroid reaches
        the target but the search found no level pose)."""
        up_body, target = self._body(up)
        try:
            return self.solve(self.model, joints, up_body, target), ""
        except SolverError as exc:
            problem = sp.make_problem(self.model, joints, up_body, target)
            result = closed_form_moved(self.model, problem)
            if result.reachable:
                broken = broken_row(self.model, problem, result)
                if broken is not None:
                    raise SolverError(f"{exc}; the NumPy search's level pose {broken}") from exc
            elif closed_form_pose(self.model, problem).feasible:
                raise
            result = dataclasses.replace(result, solver_status=f"{result.solver_status} (the solver failed: {exc})")
            return result, f"; {result.solver_status}" if result.reachable else ""

    def step(self, up, joints) -> SerialDecision:
        """The next action for gravity-up ``up`` (the leveller's frame) and the joints held,
        (6, 3) rad.

        Raises
        ------
        ValueError
            Bad input (:class:`~hexopt.levelling.serial_problem.SerialInputError`, naming the
            leg and joint).
        SolverError
            The solver failed where the closed form reaches the target.
        """
        action, reason, roll, pitch, where = self.before_solve(up)
        if action is not None:
            return SerialDecision(action, None, roll, pitch, self.iterations, None, reason)
        band = self.band.describe()
        result, fallback = self._solve(np.asarray(joints, float), up)
        self.iterations += 1
        margin = f"smallest joint margin {100 * max(result.min_margin, 0.0):.1f} % of its range{fallback}"
        if not result.reachable and result.residual_tilt <= self.band.tolerance:
            return SerialDecision(COMMAND, result.joints, roll, pitch, self.iterations, result,
                                  f"iteration {self.iterations}: {where}; at the edge of reach: the most "
                                  f"level pose leaves {math.degrees(result.residual_tilt):.3f} deg, inside "
                                  f"the {band} band; {margin}")
        if not result.reachable and self.edge_attempt(joints, result.joints, result.residual_tilt):
            return SerialDecision(COMMAND, result.joints, roll, pitch, self.iterations, result,
                                  f"iteration {self.iterations}: {where}; "
                                  f"{self.edge_reason(result.residual_tilt)}; {margin}", edge=True)
        if not result.reachable:
            return SerialDecision(GIVE_UP, result.joints, roll, pitch, self.iterations, result,
                                  f"slope beyond reach: the most level pose leaves "
                                  f"{math.degrees(result.residual_tilt):.3f} deg of tilt ({margin}; "
                                  f"{result.solver_status})")
        return SerialDecision(COMMAND, result.joints, roll, pitch, self.iterations, result,
                              f"iteration {self.iterations}: {where}; {margin}")
