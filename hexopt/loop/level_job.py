"""The levelling job (docs/design.md §10.1): measure, judge the last command's effect, decide,
command; until the band, the iteration limit or the envelope's edge — then, with
``RunnerConfig.hold_s``, hold (:mod:`hexopt.loop.hold_job`)."""

from __future__ import annotations

import math

import numpy as np

from hexopt.levelling.leveller import COMMAND, DONE, GIVE_UP
from hexopt.levelling.response import (UNCALIBRATED_BOUND, BodyResponseError, Expectation, Response, judge,
                                       response_bound)
from hexopt.loop.hold_job import HoldJob
from hexopt.robot.tilt import tilt_angle


class ResponseTracker:
    """The command whose effect the next measurement judges, and the last verdict (the scale of
    the next correction: :func:`hexopt.levelling.response.judge`).

    Parameters
    ----------
    ledger : PoseLedger
        A pose it adopts (a re-sync) voids the pending prediction.
    damping : bool
        :attr:`RunnerConfig.damping`.
    bound : hexopt.levelling.response.ResponseBound
        When a response is a fault (:func:`hexopt.levelling.response.response_bound`).
    """

    def __init__(self, ledger, damping: bool, bound=UNCALIBRATED_BOUND):
        self.ledger, self.damping, self.bound = ledger, damping, bound
        self.expect: Expectation | None = None
        self.response = Response()
        self.edge = False  # the pending command is at the edge of reach (:meth:`check`)

    def expect_turn(self, up_before, residual: float, stderr_before: float, edge: bool = False,
                    rigid_after=None) -> None:
        """A command predicted to leave ``residual`` rad of tilt from ``up_before`` is sent
        (``edge``: at the edge of reach, once the run made an edge attempt,
        :attr:`hexopt.levelling.leveller.Decision.edge`; ``rigid_after``: the rigid legs'
        prediction of a command aimed for the sag, :attr:`Expectation.rigid_after`)."""
        self.expect = Expectation(np.asarray(up_before, float), float(residual), stderr_before,
                                  self.ledger.version,
                                  None if rigid_after is None else np.asarray(rigid_after, float))
        self.edge = edge

    def check(self, up_after, stderr_after: float) -> str | None:
        """Judge the pending command on this measurement (the leveller's frame). A command at
        the edge of reach (sent once the run made an edge attempt) the body did not follow is no
        fault — the joints were probed just before the first attempt, and at the edge a foot
        can leave the ground or land again — but the slope beyond reach.

        Returns
        -------
        str or None
            For such a command, how far the body followed it (words for the log); else None.

        Raises
        ------
        BodyResponseError
        """
        expect, self.expect = self.expect, None
        if expect is None or expect.pose_version != self.ledger.version:
            return None
        try:
            verdict = judge(expect, up_after, stderr_after, damping=self.damping, bound=self.bound)
        except BodyResponseError as exc:
            if not self.edge:
                raise
            return (f"the body turned {100 * exc.fraction:.0f} % of the "
                    f"{math.degrees(exc.predicted):.2f} deg predicted")
        if verdict is not None:
            self.response = verdict
        return None


class LevelJob:
    """Level the body once (and hold it, with ``hold_s``): the session's main job.

    Parameters
    ----------
    session : hexopt.loop.session.Session
    """

    def __init__(self, session):
        cfg = session.config
        #: What depends on the legs' kind (:mod:`hexopt.loop.leg_moves`): the session's.
        self.moves = session.moves
        self.leveller = session.leveller(session.band, cfg.max_iterations)
        self.tracker = ResponseTracker(session.ledger, cfg.damping, response_bound(
            session.model.leg_kind, session.calibration is not None))
        self.hold = HoldJob() if cfg.hold_s is not None else None
        #: Each knee's missing turn over the run's commands, rad (:func:`missing_turns`): the
        #: give-up probes the likeliest jammed knees first.
        self.suspicion = np.zeros(len(session.model.leg_names))
        #: (the joints left unprobed, a note) once the joints were probed this run: before the
        #: first edge attempt or the give-up beyond reach, whichever comes first.
        self.probed: tuple[list, str] | None = None
        self.edge_note = ""  # for the next solve or give-up row: :meth:`_edge_verdict`
        self._move = None  # (pose held, up before: body frame, ledger version) of the last command

    def iterations(self) -> int:
        return self.leveller.iterations

    def measure(self, session):
        """One still measurement (:meth:`Meter.measure_up`), remembered as the last up."""
        m = session.meter.measure_up(session.band, session.frame, self.leveller, session.commander.resync)
        session.last_up = m.up_body
        if session.first_up is None:
            session.first_up = (m.up_body, self.moves.snapshot())
        return m

    def run(self, session) -> None:
        """The loop: measure, check the last command's effect, decide, command."""
        s, frame = session.summary, session.frame
        while True:
            m = self.measure(session)
            est = m.est
            self._weigh(session, m)
            self._edge_verdict(self.tracker.check(est.up_body, est.stderr_rad))
            decision = self._within_time(session, self.moves.decide(self.leveller, est.up_body))
            roll, pitch = frame.absolute(decision.roll, decision.pitch)  # the band's: from the target
            s.final_roll_deg, s.final_pitch_deg = math.degrees(roll), math.degrees(pitch)
            if decision.result is not None:
                s.residual_tilt_deg = math.degrees(decision.result.residual_tilt)
            if decision.action == DONE:
                s.time_to_band_s = session.now() - session.t_start
                reason = decision.reason + frame.note()
                session.recorder.event("done", reason, roll, pitch)
                s.success, s.outcome, s.message = True, "done", reason
                if self.hold is not None:
                    self.hold.run(session, m, self.leveller, self.tracker)
                return
            if decision.action == GIVE_UP:
                self._give_up(session, decision, m, roll, pitch)
                return
            assert decision.action == COMMAND
            if decision.edge:
                self._probe(session, decision, m)
            self._correct(session, decision, m, roll, pitch)

    def _within_time(self, session, decision):
        """``decision``, or — once the run has spent :attr:`RunnerConfig.max_time_s` of robot
        time (from its start) outside the band — a give-up in its place that sends nothing
        more: the last pose is held, as at the iteration limit."""
        limit = session.config.max_time_s
        if decision.action != COMMAND or limit is None or session.now() - session.t_start < limit:
            return decision
        self.leveller.iterations = decision.iteration - 1  # the solve's command is not sent
        where = f"roll {math.degrees(decision.roll):+.3f} deg, pitch {math.degrees(decision.pitch):+.3f} deg"
        return self.moves.without_pose(
            decision, action=GIVE_UP, result=None,
            iteration=decision.iteration - 1,
            reason=(f"time limit {limit:g} s reached after {decision.iteration - 1} commands, still outside "
                    f"the {self.leveller.band.describe()} band: {where}"))

    def _correct(self, session, decision, m, roll: float, pitch: float) -> None:
        """Command a solution, scaled by the last verdict's damping."""
        est, led = m.est, session.ledger
        session.recorder.iteration = decision.iteration
        k = self.tracker.response.damping
        residual = k * decision.result.residual_tilt + (1 - k) * tilt_angle(est.up_body)
        edge_note, self.edge_note = self.edge_note, ""
        session.recorder.event("solve", decision.reason + decision.result.note + self.tracker.response.note
                               + edge_note, roll, pitch)
        self.tracker.expect_turn(est.up_body, residual, est.stderr_rad, edge=self.leveller.edge_attempts > 0,
                                 rigid_after=self.moves.rigid_prediction(decision, k, est.up_body))
        self._move = (self.moves.snapshot(), m.up_body, led.version)
        # a ground turning under a still body is "still"
        self.moves.correct(decision, k, m.window_rate)

    def _weigh(self, session, m) -> None:
        """Add the last command's evidence of a knee that did not move (:attr:`suspicion`)."""
        move, self._move = self._move, None
        if move is None or move[2] != session.ledger.version:
            return  # no command since the last measurement, or a re-sync: the pose changed
        self.suspicion += self.moves.missing(move[0], move[1], m.up_body)

    def _edge_verdict(self, short: str | None) -> None:
        """A command the body did not follow after an edge attempt (``short``: how far it did,
        :meth:`ResponseTracker.check`) ends the attempts: the slope is beyond reach unless the
        next solve reaches it; its row (solve or give-up) says so."""
        if short is not None:
            self.leveller.end_attempts()
            self.edge_note = (f"; at the edge of reach the body did not follow the last command ({short}): "
                              f"no more edge attempts")

    def _probe(self, session, decision, m) -> None:
        """Is every joint still moving the body? Asked once a run, from the pose where the
        slope was first found beyond reach (:meth:`moves.probe`); a knee that does not move
        is a fault (BodyResponseError)."""
        if self.probed is not None or not session.config.probe_on_give_up or decision.result is None:
            return
        self.tracker.expect = None
        self.probed = self.moves.probe(self.suspicion, decision, session.frame.from_target(m.est.up_body))

    def _give_up(self, session, decision, m, roll: float, pitch: float) -> None:
        """Beyond reach (every joint probed first, unless before an edge attempt) or the
        iteration limit: say so and hold the most level reachable pose."""
        s, est, frame = session.summary, m.est, session.frame
        self._probe(session, decision, m)
        unprobed, probe_note = (self.probed if decision.result is not None else None) or ([], "")
        s.outcome, s.message = "gave_up", decision.reason + frame.note()
        note = "" if decision.result is None else decision.result.note + probe_note
        note, self.edge_note = note + self.edge_note, ""
        if unprobed:
            note += (f"; {self.moves.PROBED} {', '.join(unprobed)} not probed: the give-up's "
                     f"{self.moves.BUDGET_S:g} s are spent")
        session.recorder.event("give_up", s.message + note, roll, pitch)
        if not self.moves.has_pose(decision):
            return
        session.recorder.iteration = decision.iteration
        self.tracker.expect_turn(est.up_body, decision.result.residual_tilt, est.stderr_rad,
                                 edge=self.leveller.edge_attempts > 0)
        self.moves.move_to(decision)
        est = self.measure(session).est
        self.tracker.check(est.up_body, est.stderr_rad)  # the run has given up: a short move ends nothing
        roll, pitch = frame.absolute(*self.leveller.in_band(est.up_body)[1:])
        s.final_roll_deg, s.final_pitch_deg = math.degrees(roll), math.degrees(pitch)

    def interrupted(self, session) -> bool:
        """A stop signal: hold mode ends normally (True); anything else is an interruption."""
        if self.hold is not None and self.hold.t0 is not None:
            self.hold.end(session, self.leveller, "stopped by Ctrl-C or SIGTERM")
            return True
        return False

    def finish(self, session, summary) -> None:
        """The hold's figures, when it held."""
        if self.hold is not None and self.hold.t0 is not None:
            self.hold.figures(summary)


class AroundLevel:
    """The job protocol of a job that does its own work before or after levelling and levels
    with the :class:`LevelJob` in ``self.level`` (the feet stepped first, probes after): the
    runner's questions — the hold, the leveller, the iterations, an interruption, the summary's
    finish — answered by that job."""

    level: LevelJob

    @property
    def hold(self):
        return self.level.hold

    @property
    def leveller(self):
        return self.level.leveller

    def iterations(self) -> int:
        return self.level.iterations()

    def interrupted(self, session) -> bool:
        return self.level.interrupted(session)

    def finish(self, session, summary) -> None:
        self.level.finish(session, summary)
