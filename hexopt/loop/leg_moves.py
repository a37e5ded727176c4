"""What the levelling job does that depends on the legs' kind, behind one interface chosen once
per session (:func:`leg_moves`): so :class:`~hexopt.loop.level_job.LevelJob` and
:class:`~hexopt.loop.session.Session` run rod-linkage and 3-DOF robots without a branch on
the kind.

- :class:`RodLinkageMoves` (``rod-linkage-2dof``): the :class:`~hexopt.levelling.leveller.Leveller`
  on (knees, hips), a command of the knees interpolated for damping, the knees' missing turns
  and probes before "beyond reach" (:mod:`hexopt.loop.probe`), the stance figures at the end.
- :class:`SerialMoves` (``serial-3dof``): the
  :class:`~hexopt.levelling.serial_leveller.SerialLeveller` on the (6, 3) joints with the
  feet fixed where they stand, every command the body's path
  (:func:`hexopt.levelling.serial_path.body_path`, a damped one a fraction of it), its
  solution refused below the stability margin, the ground and stability figures from its
  feet. A calibration file corrects its femurs' and tibias' servo tables and the IMU's level
  reference as the rod-linkage robot's knees' (the session's :meth:`Calibration.apply`); no
  sag aim (the file has no ``[load]`` for these legs). Before "beyond reach" each leg's foot is
  probed straight along body z, its femur by the knees' probe step
  (:func:`hexopt.loop.probe.probe_legs`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hexopt.loop.probe import GIVE_UP_BUDGET_S, SERIAL_GIVE_UP_BUDGET_S
from hexopt.robot import serial_leg as sl
from hexopt.robot.leg_kinds import SERIAL_3DOF


class RodLinkageMoves:
    """The rod-linkage robot's moves (the module doc).

    Parameters
    ----------
    session : Session
    """

    #: What the give-up row calls the probed joints it left unprobed.
    PROBED = "knees"
    #: The give-up's time budget, s (:data:`hexopt.loop.probe.GIVE_UP_BUDGET_S`).
    BUDGET_S = GIVE_UP_BUDGET_S

    def __init__(self, session):
        self.session = session

    @staticmethod
    def solver(model, method: str):
        """The run's solver for ``method`` (:func:`hexopt.solve.solver_for`)."""
        from hexopt.solve import solver_for  # "compiled" loads the library once, no CasADi

        return solver_for(model, method)

    @staticmethod
    def stance(model) -> dict:
        """The ledger's start pose: ``{"knees": …, "hips": …}`` (:class:`PoseLedger` keywords)."""
        knees, hips = model.stance()
        return {"knees": knees, "hips": hips}

    def leveller(self, band, max_iterations: int):
        """A leveller of ``band`` in the run's frame, solving with :meth:`Session.solve`."""
        ses = self.session
        return ses.frame.leveller(ses.model, band, max_iterations, ses.solve)

    def decide(self, leveller, up):
        """The leveller's decision for ``up`` (its frame) and the pose held."""
        led = self.session.ledger
        return leveller.step(up, led.knees, led.hips)

    @staticmethod
    def has_pose(decision) -> bool:
        """Whether the decision carries a pose to command (a give-up beyond reach does)."""
        return decision.knees is not None

    @staticmethod
    def without_pose(decision, **changes):
        """``decision`` with no pose to command (and ``changes``): a give-up that holds the last pose."""
        return dataclasses.replace(decision, knees=None, hips=None, **changes)

    def snapshot(self):
        """The pose held, for :meth:`missing` and :meth:`standing`: (knees, hips)."""
        led = self.session.ledger
        return led.knees.copy(), led.hips.copy()

    def correct(self, decision, k: float, base_rate, freeze_filter: bool = False) -> None:
        """Command a correction, the knees ``k`` of the way to the decision's (damping);
        ``freeze_filter``: :meth:`hexopt.loop.commander.Commander.command`'s."""
        self.session.commander.command(self._damped(decision, k), decision.hips, base_rate=base_rate,
                                       freeze_filter=freeze_filter)

    def _damped(self, decision, k: float) -> np.ndarray:
        """The knees ``k`` of the way from the pose held to the decision's, rad (damping)."""
        led = self.session.ledger
        return led.knees + k * (np.asarray(decision.knees, float) - led.knees)

    def move_to(self, decision) -> None:
        """Command the decision's pose as it is (the give-up's most level pose)."""
        self.session.commander.command(decision.knees, decision.hips)

    def landing_scatter(self) -> float:
        """Per axis, rad: how far a correction from the pose held lands from its aim, from the
        knees' stop points inside the dead bands the run commands them with
        (:func:`hexopt.levelling.landing.landing_scatter`; level, the feet loaded as the run
        aims for)."""
        from hexopt.levelling import landing
        from hexopt.robot.tilt import Z

        ses, led = self.session, self.session.ledger
        knees = {i: cal for kind, i, cal, _ in ses.servo_map.joints if kind == "knee"}
        sigma = [landing.stop_sigma(knees[i].deadband_us, knees[i].us_per_rad) for i in range(len(knees))]
        J = landing.tilt_sensitivity(ses.model, led.knees, led.hips, Z, ses.sag)
        return landing.landing_scatter(J, sigma)

    def rigid_prediction(self, decision, k: float, up):
        """Gravity-up (``up``'s frame) after commanding ``decision`` ``k`` of the way, as rigid
        legs predict it, when the run aims for the knees' sag (the response's least turn,
        :attr:`hexopt.levelling.response.Expectation.rigid_after`); None when it does not."""
        from hexopt.levelling.sag_aim import predicted_up

        ses, led = self.session, self.session.ledger
        if ses.sag is None:
            return None
        return predicted_up(ses.model, led.knees, led.hips, self._damped(decision, k), decision.hips, up, None)

    def missing(self, before, up_before, up_after) -> np.ndarray:
        """Each knee's missing turn of the command from ``before`` (:meth:`snapshot`), rad
        (:func:`hexopt.levelling.response.missing_turns`)."""
        from hexopt.calibration.estimate import nominal_sag
        from hexopt.levelling.response import missing_turns

        ses, led = self.session, self.session.ledger
        sag = ses.sag if ses.sag is not None else nominal_sag(ses.model)
        return missing_turns(ses.model, before[0], before[1], led.knees, led.hips, up_before, up_after, sag)

    def probe(self, suspicion, decision, up_body) -> tuple[list, str]:
        """Probe the knees before "beyond reach" (:func:`hexopt.loop.probe.probe_knees`):
        (the knees left unprobed, a note for the give-up row)."""
        from hexopt.loop.probe import probe_knees, probe_order

        ses = self.session
        order = probe_order(suspicion, np.asarray(decision.knees, float) - ses.ledger.knees)
        return probe_knees(ses, up_body, ses.now(), order), ""

    def standing(self, up, pose=None):
        """(inclination deg, yaw deg, stability margin mm) standing at ``pose`` (:meth:`snapshot`;
        None: the pose held) under ``up`` (:func:`hexopt.levelling.stability.standing_figures`)."""
        from hexopt.levelling.stability import standing_figures

        ses = self.session
        knees, hips = (ses.ledger.knees, ses.ledger.hips) if pose is None else pose
        return standing_figures(ses.model, knees, hips, up,
                                sag=None if ses.calibration is None else ses.calibration.sag())


class SerialMoves(RodLinkageMoves):
    """The 3-DOF robot's moves (the module doc)."""

    PROBED = "joints"
    BUDGET_S = SERIAL_GIVE_UP_BUDGET_S

    @staticmethod
    def solver(model, method: str):
        """The run's 3-DOF solver for ``method`` (:func:`hexopt.solve.serial_solver_for`)."""
        from hexopt.solve import serial_solver_for

        return serial_solver_for(model, method)

    @staticmethod
    def stance(model) -> dict:
        """The ledger's start pose: ``{"joints": (6, 3)}``."""
        return {"joints": sl.stance_joints(model)}

    def solve(self, model, joints, up, target_up=None):
        """The run's solve, refused below the stability margin before anything moves (the NLP
        bounds it; the closed form's fallback does not)."""
        from hexopt.levelling.stability import StabilityError

        result = self.session._solve(model, joints, up, target_up)
        if result.stability_margin < model.min_stability_margin - 1e-9:
            raise StabilityError(f"levelling pose refused before anything moves: stability margin "
                                 f"{result.stability_margin * 1e3:.1f} mm is below the minimum "
                                 f"{model.min_stability_margin * 1e3:g} mm (model {model.path}: "
                                 f"[body] min_stability_margin_mm)")
        return result

    def leveller(self, band, max_iterations: int):
        """A :class:`SerialLeveller` of ``band`` in the run's frame."""
        from hexopt.levelling.serial_leveller import SerialLeveller

        ses = self.session
        return SerialLeveller(ses.model, band=band, max_iterations=max_iterations, solve=self.solve,
                              frame=ses.frame)

    def decide(self, leveller, up):
        """The decision; a solve's wall time (its fallback included) in the summary's ``solve_ms``."""
        import time

        t0 = time.perf_counter()
        decision = leveller.step(up, self.session.ledger.q)
        if decision.result is not None:
            self.session.summary.solve_ms.append((time.perf_counter() - t0) * 1e3)
        return decision

    @staticmethod
    def has_pose(decision) -> bool:
        return decision.joints is not None

    @staticmethod
    def without_pose(decision, **changes):
        return dataclasses.replace(decision, joints=None, **changes)

    def snapshot(self):
        return self.session.ledger.q.copy()

    def correct(self, decision, k: float, base_rate, freeze_filter: bool = False) -> None:
        """Command the body's path to the decision's pose, ``k`` of the way (damping: the body
        turned and moved that fraction, the feet still where they stand)."""
        self._path(decision, k, base_rate, freeze_filter)

    def move_to(self, decision) -> None:
        """Command the body's whole path to the decision's pose."""
        self._path(decision, 1.0, None)

    def _path(self, decision, k: float, base_rate, freeze_filter: bool = False) -> None:
        from hexopt.levelling.serial_path import body_path
        from hexopt.robot.tilt import rotation_vector_of

        ses, res = self.session, decision.result
        poses = body_path(ses.model, ses.ledger.q, res.body_rotation, res.body_position, upto=k,
                          joints_end=decision.joints if k == 1.0 else None, check=self._check)
        turn = float(np.linalg.norm(rotation_vector_of(res.body_rotation))) * k
        shift = float(np.linalg.norm(res.body_position)) * k
        ses.commander.command_path(poses, base_rate=base_rate, freeze_filter=freeze_filter,
                                   note=f"; the body turned {np.degrees(turn):.3f} deg and moved {shift * 1e3:.1f} mm")

    def rigid_prediction(self, decision, k: float, up):
        """None: no sag aim on these legs, the prediction is the kinematics' alone."""
        return None

    def landing_scatter(self) -> float:
        """Per axis, rad: how far a correction from the joints held lands from its aim, from
        every joint's stop point inside its servo's dead band
        (:func:`hexopt.levelling.landing.landing_scatter` of
        :func:`~hexopt.levelling.landing.feet_sensitivity`: the feet's plane, level ground)."""
        from hexopt.levelling import landing
        from hexopt.levelling.serial_path import feet_of

        ses = self.session
        names = ses.model.joint_names
        sigma = np.zeros((len(ses.model.leg_names), len(names)))
        for kind, i, cal, _ in ses.servo_map.joints:
            sigma[i, names.index(kind)] = landing.stop_sigma(cal.deadband_us, cal.us_per_rad)
        J = landing.feet_sensitivity(lambda q: feet_of(ses.model, q), ses.ledger.q)
        return landing.landing_scatter(J, sigma.ravel())

    def _check(self, q) -> None:
        """The servo map's joint and pulse limits of one pose (ServoLimitError)."""
        names = self.session.model.joint_names
        self.session.servo_map.check(joints={j: q[:, k] for k, j in enumerate(names)})

    def missing(self, before, up_before, up_after) -> np.ndarray:
        """No per-joint evidence (a foot held by a jammed joint drags the body's turn through
        the other legs too): zeros, so the probes go by the most level pose's femur moves."""
        return np.zeros(len(self.session.model.leg_names))

    def probe(self, suspicion, decision, up_body) -> tuple[list, str]:
        """Probe each leg before "beyond reach" (:func:`hexopt.loop.probe.probe_legs`), those
        whose femur the most level pose moves most first: (the femurs left unprobed, "")."""
        from hexopt.loop.probe import probe_legs, probe_order

        ses = self.session
        k = ses.model.joint_names.index("femur")
        order = probe_order(suspicion, np.asarray(decision.joints, float)[:, k] - ses.ledger.q[:, k])
        return probe_legs(ses, up_body, ses.now(), order, self.BUDGET_S), ""

    def standing(self, up, pose=None):
        """(inclination deg, yaw deg, stability margin mm) standing at ``pose`` (:meth:`snapshot`;
        None: the joints held), from its feet (:func:`hexopt.levelling.ground.ground_from_normal`
        of their plane, :func:`hexopt.levelling.stability.support_margin`); None where ``up`` or
        the pose is unusable (the summary is finished after faults too):
        :func:`hexopt.levelling.stability.serial_standing_figures`."""
        from hexopt.levelling.stability import serial_standing_figures

        return serial_standing_figures(self.session.model, self.session.ledger.q if pose is None else pose, up)


def leg_moves(session):
    """The session's leg-kind moves: :class:`SerialMoves` for ``serial-3dof`` legs, else
    :class:`RodLinkageMoves`."""
    kind = getattr(session.model, "leg_kind", None)
    return SerialMoves(session) if kind == SERIAL_3DOF else RodLinkageMoves(session)

