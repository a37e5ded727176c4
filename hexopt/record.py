"""The record of a levelling run: the CSV log (:class:`RunLog`) and the summary
(:class:`RunSummary`, written as JSON by :func:`write_summary`).

The log holds one row per IMU sample and per event, flushed as it goes (a crash loses
nothing). A log that cannot be written (disk full, file gone) raises :class:`RunLogError`
once, which the runner treats as a fault (nothing more is commanded: a run that cannot be
recorded stops); rows after that are counted as dropped. A run that ends before the runner
could start (an IMU or Maestro that cannot be opened, a refused solver library, Ctrl-C
during start-up) still gets its ``start``, ``fault``/``interrupted`` and ``end`` rows and its
summary: :func:`record_early_end`.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field

from hexopt.errors import HexoptError
from hexopt.stop_signals import deferred

#: The ``event`` column's values, in the order a run writes them (``sample`` rows aside).
EVENTS = ("start", "pose", "gyro_bias", "levelling", "measure", "solve", "command",
          "servos_stopped", "maestro_errors", "reinit", "resync", "probe", "done", "give_up",
          "hold", "relevel", "beyond_reach", "hold_end",  # hold mode (hexopt.levelling.hold)
          "reposition", "step", "lift", "swing", "lower", "contact", "step_end",  # hexopt.stepping
          "walk", "place",  # hexopt.walking
          "fault", "interrupted", "end")


#: The joints the leading ``knee_<LEG>_deg``, ``hip_<LEG>_deg`` columns carry (the rod-linkage
#: leg's); a log's other joints get their own columns (:func:`joint_columns`).
KNEE_HIP = ("hip", "knee")


class RunLogError(HexoptError):
    """The run's log cannot be written (the message names the file and the OS error)."""


@dataclass(frozen=True)
class JointRow:
    """A row's pose beyond the knee and hip columns: every joint of the legs as commanded.

    Attributes
    ----------
    angles : dict
        ``{joint: (6,) array}``, rad, legs in the log's ``leg_names`` order.
    pulses : dict
        ``{joint: (6,) array}``, µs: the pulse the controller was last sent (or read back) on
        each joint's channel; NaN where none has been.
    """

    angles: dict
    pulses: dict


def joint_columns(leg_names, joint_names) -> list:
    """The CSV columns of the joints beyond :data:`KNEE_HIP` (a 3-DOF leg's coxa, femur, tibia):
    ``<joint>_<LEG>_deg`` for each joint, then ``<joint>_<LEG>_us`` for each, legs in order."""
    extra = [j for j in joint_names if j not in KNEE_HIP]
    return ([f"{j}_{n}_deg" for j in extra for n in leg_names]
            + [f"{j}_{n}_us" for j in extra for n in leg_names])


@dataclass
class RunSummary:
    """What ``hexopt level`` reports and writes as the summary JSON.

    Attributes
    ----------
    outcome : {"done", "gave_up", "fault", "interrupted"}
    message : str
        One line: why the run ended.
    maestro_errors : list of str
        Every Maestro error seen during the run, as the driver names them
        (:func:`hexopt.servo.protocol.decode_errors`), each once, in the order first seen.
    resyncs : int
        How often the Maestro's pose had changed behind the runner's back and was read back.
    reinits : int
        How often a servo board that had reset was started again (a PCA9685:
        :mod:`hexopt.loop.board_recovery`).
    i2c_retries : dict
        Extra attempts of I²C transfers that had failed, per device that needed any
        (``{"MPU-6050 on I2C bus 1 address 0x68": 3}``): a bus that works with retries.
    """

    success: bool = False
    iterations: int = 0
    time_to_band_s: float | None = None
    final_roll_deg: float | None = None
    final_pitch_deg: float | None = None
    max_foot_slip_mm: float | None = None
    solve_ms_median: float | None = None
    residual_tilt_deg: float | None = None
    outcome: str = ""
    message: str = ""
    maestro_errors: list = field(default_factory=list)
    resyncs: int = 0
    reinits: int = 0
    i2c_retries: dict = field(default_factory=dict)
    solve_ms: list = field(default_factory=list)

    def as_json(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "solve_ms"}
        return d


class RunLog:
    """CSV log of a run: one row per sample or event, flushed as it goes.

    Columns: ``t_s, roll_deg, pitch_deg, iteration, knee_<LEG>_deg..., hip_<LEG>_deg...,
    event, detail`` (every log: NaN knees and hips for legs without them), then for legs with
    other joints (``joint_names`` of a 3-DOF model) :func:`joint_columns`
    (``coxa_<LEG>_deg..., femur_..., tibia_..., coxa_<LEG>_us..., ...``: the commanded angles,
    deg, and pulses, µs), then the ``columns`` given (``hexopt walk``: the gait phase, the
    swinging leg and, on the twin, the body's position), each filled on every row by the
    callable :meth:`set_source` gave it (empty until then). Roll and pitch are the paper's
    (eqs. 1–2, IMU axes).

    Attributes
    ----------
    rows : int
        Rows written (the header not counted).
    dropped : int
        Rows that could not be written after the log failed.
    error : str or None
        Why the log failed, once it has.
    last_t : float or None
        ``t_s`` of the last row.
    last_event : str or None
        ``event`` of the last row.
    sinks : list
        More writers of the same rows (:class:`hexopt.record_mcap.McapSink`): each gets
        ``write(t, roll, pitch, iteration, knees, hips, event, detail, sample)`` for every row
        (``sample``: the IMU sample of a ``sample`` row, else None), plus ``joints=`` (the
        row's :class:`JointRow`) in a log with :func:`joint_columns`, before the CSV, and
        ``close()`` with the log; a sink that fails raises :class:`RunLogError` once itself.

    Raises
    ------
    RunLogError
        The file cannot be opened or its header written.
    """

    def __init__(self, path, leg_names, sinks=(), columns=(), joint_names=KNEE_HIP):
        self.path = str(path) if path else None
        self.leg_names = tuple(leg_names)
        self.sinks = list(sinks)
        self.columns = tuple(columns)
        #: The joints of :func:`joint_columns` (none for rod-linkage legs), in column order.
        self.joint_names = tuple(j for j in joint_names if j not in KNEE_HIP)
        self._sources = {}
        self.header = (["t_s", "roll_deg", "pitch_deg", "iteration"]
                       + [f"knee_{n}_deg" for n in self.leg_names]
                       + [f"hip_{n}_deg" for n in self.leg_names] + ["event", "detail"]
                       + joint_columns(self.leg_names, self.joint_names) + list(self.columns))
        self.rows = 0
        self.dropped = 0
        self.error = None
        self.last_t = None
        self.last_event = None
        self._f = self._w = None
        if not self.path:
            return
        try:
            self._f = open(self.path, "w", newline="")
            self._w = csv.writer(self._f)
            self._w.writerow(self.header)
            self._f.flush()
        except OSError as exc:
            self._abandon()
            raise RunLogError(f"cannot write the log {self.path}: {exc.strerror or exc}") from None

    def set_source(self, column: str, source) -> None:
        """Fill ``column`` (one of the ``columns`` given) with ``source()`` on every row from
        now on (a float is written with 5 decimals); a column the log does not have is
        ignored."""
        if column in self.columns:
            self._sources[column] = source

    def _extra(self) -> list:
        out = []
        for c in self.columns:
            f = self._sources.get(c)
            v = "" if f is None else f()
            out.append(f"{v:.5f}" if isinstance(v, float) else v)
        return out

    def _abandon(self) -> None:
        if self._f is not None:
            try:
                self._f.close()
            except OSError:  # the buffered rows cannot be written either
                pass
        self._f = self._w = None

    def write(self, t, roll, pitch, iteration, knees, hips, event, detail="", sample=None,
              joints: JointRow | None = None) -> None:
        """Write one row and flush it (and hand it to every sink; ``sample``: the IMU sample
        of a ``sample`` row, for the sinks; ``joints``: the pose for :func:`joint_columns`,
        None: NaN there).

        A row goes to every writer or to none: a stop signal (:class:`hexopt.stop_signals.
        StopSignals`) arriving while it is written is raised once the CSV has it too
        (:func:`hexopt.stop_signals.deferred`), and a KeyboardInterrupt a sink raises itself
        (a Ctrl-C outside that block) is raised after the other writers have the row.

        Raises
        ------
        RunLogError
            The row could not be written (once; later rows are dropped and counted), here or
            by a sink (once per sink; the CSV still gets the row).
        KeyboardInterrupt
            A stop signal arrived while the row was written (the row is complete).
        """
        more = {"joints": joints} if self.joint_names else {}
        with deferred():
            sink_error = interrupted = None
            for sink in self.sinks:
                try:
                    sink.write(t, roll, pitch, iteration, knees, hips, event, detail, sample, **more)
                except RunLogError as exc:
                    sink_error = sink_error or exc
                except KeyboardInterrupt as exc:
                    interrupted = interrupted or exc
            try:
                self._write_csv(t, roll, pitch, iteration, knees, hips, event, detail, joints)
            finally:
                if interrupted is not None:
                    raise interrupted
            if sink_error is not None:
                raise sink_error

    def _joint_cells(self, joints: JointRow | None) -> list:
        """The :func:`joint_columns` cells: angles with 4 decimals (deg), pulses with 2 (µs)."""
        n = len(self.leg_names)
        nan = [math.nan] * n
        angles = [f"{math.degrees(q):.4f}" for j in self.joint_names
                  for q in (nan if joints is None else joints.angles[j])]
        return angles + [f"{us:.2f}" for j in self.joint_names
                         for us in (nan if joints is None else joints.pulses[j])]

    def _write_csv(self, t, roll, pitch, iteration, knees, hips, event, detail, joints=None) -> None:
        self.last_t, self.last_event = t, event
        if self.error is not None:
            self.dropped += 1
            return
        row = ([f"{t:.4f}", f"{math.degrees(roll):.5f}", f"{math.degrees(pitch):.5f}", iteration]
               + [f"{math.degrees(q):.4f}" for q in knees] + [f"{math.degrees(q):.4f}" for q in hips]
               + [event, detail] + (self._joint_cells(joints) if self.joint_names else [])
               + (self._extra() if self.columns else []))
        if self._w is not None:
            try:
                self._w.writerow(row)
                self._f.flush()
            except OSError as exc:
                self.error = (f"cannot write the log {self.path}: {exc.strerror or exc} after "
                              f"{self.rows} rows")
                self.dropped += 1
                self._abandon()
                raise RunLogError(self.error) from None
        self.rows += 1

    def close(self) -> None:
        """Close the file (idempotent; a failure to write the last buffered bytes is
        recorded in :attr:`error`; every sink is closed too)."""
        for sink in self.sinks:
            sink.close()
        if self._f is not None:
            try:
                self._f.close()
            except OSError as exc:
                self.error = self.error or f"cannot write the log {self.path}: {exc.strerror or exc}"
            self._f = self._w = None

    @property
    def ended(self) -> bool:
        """Whether the last row written is the ``end`` event."""
        return self.last_event == "end"


def write_summary(summary: RunSummary, path) -> None:
    """Write the summary JSON.

    Raises
    ------
    HexoptError
        The file cannot be written (the message names it).
    """
    try:
        with open(path, "w") as f:
            json.dump(summary.as_json(), f, indent=1)
            f.write("\n")
    except OSError as exc:
        raise HexoptError(f"cannot write the summary {path}: {exc.strerror or exc}") from None


def record_early_end(log: RunLog | None, summary: RunSummary, outcome: str, message: str) -> RunSummary:
    """Finish the record of a run that ended before (or outside) the runner's loop.

    Sets ``summary.outcome`` and ``message``; unless the log already ends with an ``end`` row,
    writes ``start`` (if it has no rows yet), ``fault`` or ``interrupted``, and ``end`` rows
    (pose unknown: NaN). A log that fails now only adds its error to the message.
    """
    summary.outcome, summary.message, summary.success = outcome, message, False
    if log is None or log.ended:
        return summary
    nan = float("nan")
    pose = [nan] * len(log.leg_names)
    t = log.last_t if log.last_t is not None else 0.0
    rows = ([] if log.rows else [("start", "the run ended before the levelling loop started")]) + \
        [("fault" if outcome == "fault" else "interrupted", message), ("end", outcome)]
    for event, detail in rows:
        try:
            log.write(t, nan, nan, 0, pose, pose, event, detail)
        except RunLogError as exc:
            summary.message = f"{message}; {exc}"
    return summary
