"""The levelling iteration, pure and without I/O (docs/design.md §8).

Feed :meth:`Leveller.step` each new measurement — the gravity-up vector measured while still,
and the joint angles the servos hold — and do what the returned :class:`Decision` says:
``"command"`` (send ``knees``/``hips``, wait until the servos stop and the IMU is still, measure
again), ``"done"`` (roll and pitch inside the band) or ``"give_up"`` (iteration limit reached,
or the slope is beyond what the robot can level: ``knees``/``hips`` then hold the most level
reachable pose and ``reason`` reports the residual tilt).

Roll and pitch are the paper's (eqs. 1–2, in the IMU's axes, through the model's IMU
mounting): the band is checked on the numbers the paper's robot would have shown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Callable

import numpy as np

from hexopt.robot import tilt
from hexopt.levelling.band import Band
from hexopt.levelling.closed_form import solve_levelling_closed_form
from hexopt.errors import SolverError
from hexopt.levelling.problem import LevellingResult

if TYPE_CHECKING:
    from hexopt.robot.model import Model

Solve = Callable[["Model", np.ndarray, np.ndarray, np.ndarray], LevellingResult]

COMMAND, DONE, GIVE_UP = "command", "done", "give_up"
#: Most level poses a run commands when its solve finds the slope beyond reach by more than the
#: band, before it gives up (:meth:`BandRules.edge_attempt`). The model's reach is only as good
#: as its calibration: near the envelope's edge a knee offset fitted 2° off moves the most level
#: pose's predicted residual by tenths of a degree, and from the pose it commands the next
#: measurement and solve often level the robot (docs/levelling.md, "At the edge of reach").
EDGE_ATTEMPTS = 2
#: Only a most level pose predicted to leave at most this much tilt is an attempt, rad. On the
#: twin as built the calibrated model's first verdict was off by up to 1.24° (80 robots: a most
#: level pose predicted to leave 1.24° on a slope the attempts then levelled into ±0.035°); 2°
#: keeps a margin over that, and further beyond reach an attempt cannot reach a band.
EDGE_MAX_RESIDUAL = math.radians(2.0)
#: A most level pose that turns no joint further than this from the pose held is not commanded
#: as an attempt: the robot stands there already, rad.
EDGE_MIN_MOVE = math.radians(0.1)


@dataclass(frozen=True)
class Decision:
    """What to do after one measurement.

    Attributes
    ----------
    action : {"command", "done", "give_up"}
    knees, hips : (6,) arrays or None
        Joint angles to command (rad): the solution for ``"command"``, the most level
        reachable pose for an unreachable ``"give_up"``, None otherwise.
    roll, pitch : float
        The measurement's roll and pitch (paper eqs. 1–2), rad.
    iteration : int
        Levelling commands issued so far, this one included.
    result : LevellingResult or None
        The solver's result, when a solve was run.
    reason : str
        One line for the log.
    edge : bool
        A ``"command"`` of a most level pose the solve found beyond reach, for the measurement
        to judge (:meth:`BandRules.edge_attempt`): the loop probes the joints before the first
        one, and a poor response to one is the slope beyond reach, not a fault.
    """

    action: str
    knees: np.ndarray | None
    hips: np.ndarray | None
    roll: float
    pitch: float
    iteration: int
    result: LevellingResult | None
    reason: str
    edge: bool = False


def _default_solve(model, knees, hips, up) -> LevellingResult:
    from hexopt.levelling.nlp import solve_nlp

    return solve_nlp(model, knees, hips, up, method="sqp")


class BandRules:
    """The rules every leveller keeps, whatever its legs: the band, the iteration limit and the
    count of commands; :meth:`before_solve` is the verdict a measurement gets before any solve.

    Parameters
    ----------
    model : Model
    band : Band or None
        None: ``Band(tolerance)``.
    tolerance : float
        rad, for a band not given.
    max_iterations : int
        Most levelling commands before giving up (≥ 1).
    solve : callable
        The leveller's solve.
    """

    def __init__(self, model: "Model", *, band: Band | None, tolerance: float, max_iterations: int, solve):
        if max_iterations < 1:
            raise ValueError(f"max_iterations: must be at least 1, got {max_iterations}")
        self.model = model
        self.band = band or Band(tolerance)
        self.tolerance = self.band.tolerance
        self.max_iterations = max_iterations
        self.solve = solve
        self.iterations = 0
        #: Most level poses commanded so far although the solve found them beyond reach.
        self.edge_attempts = 0

    def reset(self) -> None:
        """Start a new levelling run."""
        self.iterations = 0
        self.edge_attempts = 0

    def edge_attempt(self, held, pose, residual: float) -> bool:
        """Whether to command the most level pose ``pose`` of a solve that found the slope
        beyond reach, leaving ``residual`` (rad), rather than give up (counted when so): while
        fewer than :data:`EDGE_ATTEMPTS` were, an iteration is left for the solve after it, the
        residual is at most :data:`EDGE_MAX_RESIDUAL`, and the pose turns some joint more than
        :data:`EDGE_MIN_MOVE` from ``held`` (rad, any shape)."""
        move = float(np.max(np.abs(np.asarray(pose, float) - np.asarray(held, float))))
        if (self.edge_attempts >= EDGE_ATTEMPTS or self.iterations >= self.max_iterations
                or residual > EDGE_MAX_RESIDUAL or move < EDGE_MIN_MOVE):
            return False
        self.edge_attempts += 1
        return True

    def end_attempts(self) -> None:
        """No more edge attempts this run (the body did not follow one)."""
        self.edge_attempts = EDGE_ATTEMPTS

    def edge_reason(self, residual: float) -> str:
        """The log's words for an edge attempt whose most level pose leaves ``residual`` (rad)."""
        return (f"beyond reach by the model: the most level pose leaves {math.degrees(residual):.3f} deg, "
                f"commanded for the measurement to judge (attempt {self.edge_attempts} of {EDGE_ATTEMPTS})")

    def in_band(self, up) -> tuple[bool, float, float]:
        """Whether ``up`` (body frame) is inside the band, and its paper (roll, pitch) in rad."""
        roll, pitch = tilt.paper_roll_pitch(self.model.imu_rotation.T @ np.asarray(up, float))
        return self.band.contains(roll, pitch), roll, pitch

    def before_solve(self, up) -> tuple[str | None, str, float, float, str]:
        """(action, reason, roll, pitch, where) for ``up``: DONE inside the band, GIVE_UP at the
        iteration limit, else action None (solve); ``where`` is roll and pitch in words."""
        inside, roll, pitch = self.in_band(up)
        band = self.band.describe()
        where = f"roll {math.degrees(roll):+.3f} deg, pitch {math.degrees(pitch):+.3f} deg"
        if inside:
            return DONE, f"inside the {band} band: {where}", roll, pitch, where
        if self.iterations >= self.max_iterations:
            return (GIVE_UP, f"iteration limit {self.max_iterations} reached, still outside the "
                             f"{band} band: {where}", roll, pitch, where)
        return None, "", roll, pitch, where


class Leveller(BandRules):
    """Decides, measurement by measurement, how to level the body.

    Parameters
    ----------
    model : Model
    tolerance : float
        Half-width of the band on roll and on pitch, rad (the paper: 0.3° and 0.035°).
    max_iterations : int
        Most levelling commands before giving up.
    solve : callable, optional
        ``solve(model, knees, hips, up) -> LevellingResult``; default CasADi SQP. The runner
        passes the compiled solver.
    """

    def __init__(self, model: "Model", *, tolerance: float = math.radians(0.3),
                 max_iterations: int = 5, solve: Solve | None = None, band: Band | None = None):
        super().__init__(model, band=band, tolerance=tolerance, max_iterations=max_iterations,
                         solve=solve or _default_solve)
        #: The NLP failed and the closed form's most level pose was commanded to solve again
        #: from there (:meth:`step`): a second such failure gives up.
        self.retried_after_failure = False

    def reset(self) -> None:
        super().reset()
        self.retried_after_failure = False

    def step(self, up, knees, hips) -> Decision:
        """The next action for gravity-up ``up`` (body frame) and the current joint angles.

        Raises
        ------
        ValueError
            Bad input (see :func:`hexopt.solve_levelling`).
        """
        action, reason, roll, pitch, where = self.before_solve(up)
        if action is not None:
            return Decision(action, None, None, roll, pitch, self.iterations, None, reason)
        band = self.band.describe()
        knees, hips = np.asarray(knees, float), np.asarray(hips, float)
        failed = None
        try:
            result = self.solve(self.model, knees, hips, up)
        except SolverError as exc:
            # The NLP can stall far beyond the envelope on exactly symmetric poses, and near its
            # edge with several knees at their limits; the closed form's best pose along the
            # geodesic is feasible and (NumPy only) always there, but only as level as its path.
            result = solve_levelling_closed_form(self.model, knees, hips, up)
            if result.reachable:
                raise  # a solver failure on a reachable target is a real fault
            failed = exc
            result = replace(result, status=f"{result.status} (the NLP failed: {exc})")
        self.iterations += 1
        if failed is not None and not self.retried_after_failure and self.iterations < self.max_iterations:
            # Its verdict is the closed form's, not the NLP's: go to its pose and solve again
            # from there before calling the slope beyond reach.
            self.retried_after_failure = True
            return Decision(COMMAND, result.knees, result.hips, roll, pitch, self.iterations, result,
                            f"iteration {self.iterations}: {where}; the NLP failed ({failed}): the closed "
                            f"form's most level pose (it leaves {math.degrees(result.residual_tilt):.3f} deg), "
                            f"to solve again from there")
        if not result.reachable and result.residual_tilt <= self.band.tolerance:
            # at the envelope's edge: the most level pose is predicted inside the band, so it is
            # a command like any other, and the next measurement judges it
            return Decision(COMMAND, result.knees, result.hips, roll, pitch, self.iterations, result,
                            f"iteration {self.iterations}: {where}, downhill {result.downhill}; at the "
                            f"edge of reach: the most level pose leaves "
                            f"{math.degrees(result.residual_tilt):.3f} deg, inside the {band} band")
        if not result.reachable and self.edge_attempt(np.concatenate([knees, hips]),
                                                      np.concatenate([result.knees, result.hips]),
                                                      result.residual_tilt):
            return Decision(COMMAND, result.knees, result.hips, roll, pitch, self.iterations, result,
                            f"iteration {self.iterations}: {where}, downhill {result.downhill}; "
                            + self.edge_reason(result.residual_tilt), edge=True)
        if not result.reachable:
            return Decision(GIVE_UP, result.knees, result.hips, roll, pitch, self.iterations, result,
                            f"slope beyond reach: the most level pose leaves "
                            f"{math.degrees(result.residual_tilt):.3f} deg of tilt "
                            f"(downhill leg {result.downhill} at full extension)")
        return Decision(COMMAND, result.knees, result.hips, roll, pitch, self.iterations, result,
                        f"iteration {self.iterations}: {where}, downhill {result.downhill}")
