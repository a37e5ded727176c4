"""The recorder: the run's log rows (CSV, and MCAP behind it), its events and its summary.

Every row carries the pose the servos should hold (:class:`~hexopt.loop.ledger.PoseLedger`:
the knee and hip columns, and a 3-DOF leg's joints and pulses where the log has their columns)
and the iteration; every event is also handed to ``on_event`` (the twin starts its ground
motion on ``"levelling"``).
"""

from __future__ import annotations

from typing import Callable

from hexopt.record import RunLog, RunLogError


class Recorder:
    """Writes a run's rows and keeps its summary.

    Parameters
    ----------
    log : RunLog
    summary : RunSummary
        The run's summary, filled by every part as the run goes.
    ledger : PoseLedger
        Where each row's joint angles come from.
    now : callable
        The clock, s.
    on_event : callable, optional
        ``on_event(event, t)`` after every logged event.
    """

    def __init__(self, log: RunLog, summary, ledger, now: Callable[[], float],
                 on_event: Callable[[str, float], None] | None = None):
        self.log, self.summary, self.ledger, self.now, self.on_event = log, summary, ledger, now, on_event
        #: Levelling commands issued so far (the log's ``iteration`` column).
        self.iteration = 0

    def event(self, event: str, detail: str = "", roll=float("nan"), pitch=float("nan")) -> None:
        """One event row (roll and pitch: the paper's, rad, or NaN)."""
        self.log.write(self.now(), roll, pitch, self.iteration, *self.ledger.logged(), event, detail,
                       **self._joints())
        if self.on_event is not None:
            self.on_event(event, self.now())

    def sample(self, sample, roll: float, pitch: float) -> None:
        """One sample row (the trace's roll and pitch, rad)."""
        self.log.write(sample.t_s, roll, pitch, self.iteration, *self.ledger.logged(), "sample",
                       sample=sample, **self._joints())

    def _joints(self) -> dict:
        """``joints=`` for a log with per-joint columns beyond the knees and hips (else nothing:
        the 2-DOF rows as they always were)."""
        return {"joints": self.ledger.logged_joints()} if getattr(self.log, "joint_names", ()) else {}

    def note(self, event: str, detail: str) -> None:
        """An event while the run ends: a log that fails now only adds to the message (and
        makes the run a fault, unless it was interrupted)."""
        try:
            self.event(event, detail)
        except RunLogError as exc:
            s = self.summary
            s.message = f"{s.message}; {exc}" if s.message else str(exc)
            if s.outcome != "interrupted":
                s.success, s.outcome = False, "fault"

    def stop(self, outcome: str, message: str) -> None:
        """The run ends unsuccessfully (``"fault"`` or ``"interrupted"``): summary and row."""
        s = self.summary
        s.success, s.outcome, s.message = False, outcome, message
        self.note(outcome if outcome == "fault" else "interrupted", message)
