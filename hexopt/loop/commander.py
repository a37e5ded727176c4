"""The commander: one pose command with its settle spec, and the re-sync with the controller
(docs/design.md §10.1–10.2).

:meth:`Commander.command` is the only place the loop sends a pose: every pulse is checked
against the joint limits and each servo's pulse limits first (:meth:`ServoMap.targets`: a
:class:`~hexopt.servo.errors.ServoLimitError` sends nothing); with the dead-band handling on,
every servo approaches its target from the same side (a back-off first where needed); then the
move is waited for (the controller's moving flag), the controller re-synchronised and the body
waited for until still.

Where the controller lacks an optional part (:class:`hexopt.hardware.ServoCapabilities`) the
commander falls back: no speed limit — it sends a pose command's ramp itself, one step per IMU
poll at the configured speed (:func:`ramp`; a control loop's tick, :meth:`Commander.send_pose`,
is sent at once, its step bounded by the caller); no moving flag — a move ends with its ramp; no error register —
no errors are read; no position read-back — the ledger is believed as it is (a re-sync needs a
read-back) and a start pose must be given. A controller of boards that can reset (a PCA9685)
has each one that did started again at the re-sync, with the last pose sent, and the restart
taken as a pose changed behind the loop's back (:mod:`hexopt.loop.board_recovery`).
"""

from __future__ import annotations

import contextlib

import math

import numpy as np

from hexopt.errors import HexoptError
from hexopt.hardware import capabilities, describe, readback_source, readback_step_us
from hexopt.loop.board_recovery import restart_boards
from hexopt.robot.servo import QUARTERS_PER_US
from hexopt.servo.deadband import DeadbandApproach
from hexopt.servo.errors import MaestroError

#: Samples read between two polls of a moving controller (and per step of a host-side ramp).
POLL_SAMPLES = 2


def ramp(held_us: dict, targets: dict, speed: int, step_s: float) -> list:
    """The host-side ramp from ``held_us`` (µs per channel) to ``targets`` (quarter-µs per
    channel) at a controller-style ``speed`` ((0.25 µs)/(10 ms) per channel; 0: no limit),
    one step every ``step_s`` s: the list of target dicts (quarter-µs) to send in turn, the
    last one ``targets`` itself."""
    if speed <= 0:
        return [dict(targets)]
    per_step_q = speed * step_s / 0.01  # quarter-µs a channel may move per step
    start = {ch: held_us.get(ch, q / QUARTERS_PER_US) * QUARTERS_PER_US for ch, q in targets.items()}
    n = max(1, math.ceil(max(abs(q - start[ch]) for ch, q in targets.items()) / per_step_q - 1e-9))
    steps = [{ch: int(round(start[ch] + (q - start[ch]) * k / n)) for ch, q in targets.items()}
             for k in range(1, n)]
    return steps + [dict(targets)]


def wait_while_moving(servo, now, deadline: float, poll, stuck) -> None:
    """Call ``poll()`` while ``servo`` says its servos move (Get Moving State: only for a
    controller with the moving flag); once ``now()`` passes ``deadline`` raise ``stuck()``.
    The loop's wait (:meth:`Commander.wait_for_servos`) and the calibration's."""
    while servo.get_moving_state():
        if now() > deadline:
            raise stuck()
        poll()


class Commander:
    """Sends poses and keeps the ledger true to the controller.

    Parameters
    ----------
    servo : hexopt.hardware.ServoPort
    servo_map : ServoMap
    ledger : PoseLedger
    meter : Meter
        Reads the IMU while the servos move (the trace) and waits for the body.
    recorder : Recorder
    config : RunnerConfig
    settle_rate : float
        The settle wait's threshold, rad/s (:data:`hexopt.loop.meter.SETTLE_RATE_RAD_S`).
    approach_sign : dict
        The dead-band approach's side per channel (:func:`hexopt.servo.deadband.approach_signs`).
    """

    def __init__(self, servo, servo_map, ledger, meter, recorder, config, *, settle_rate: float,
                 approach_sign):
        self.servo, self.servo_map, self.ledger, self.meter, self.recorder = servo, servo_map, ledger, meter, recorder
        self.config, self.settle_rate, self._approach_sign = config, settle_rate, approach_sign
        self.can = capabilities(servo)
        self.compensator = None
        #: Restarts of each servo board that reset, this run (:mod:`hexopt.loop.board_recovery`).
        self.board_restarts: dict = {}
        # a controller that reads back in coarser steps than the quarter-µs sent (a PCA9685's
        # counts): the re-sync allows half a step more
        ledger.readback_slack_us = readback_step_us(servo) / 2

    def name(self) -> str:
        """The controller, for messages."""
        return describe(self.servo)

    # -- start-up ----------------------------------------------------------------------------

    def start(self, pose_given: bool) -> None:
        """Start from the pose the controller actually outputs (read back on every joint's
        channel, through the calibration), unless the caller gave one; clear (and report)
        errors left from before the run; set up the dead-band approach.

        The servos stopped up to half a dead band (2.5 µs, ~0.25° of knee) from the pulses the
        controller holds: the first solve starts from a pose that far off, which its
        measurement then corrects.

        Raises
        ------
        HexoptError
            No pose given and the controller cannot report one.
        """
        led = self.ledger
        if self.note_errors("before the run"):
            restart_boards(self.servo, self.recorder, self.board_restarts, "before the run")
        if not pose_given:
            if not self.can.positions:
                raise HexoptError(f"{self.name()} cannot report the servos' positions: give the pose "
                                  f"they hold at the start")
            pulses = self.positions_us()
            led.joints = led.joints_from(pulses)
            led.held_us = pulses
        else:
            led.held_us = dict(self.servo_map.pulses_us(joints=led.joints).items())
        if self.config.deadband_compensation:
            self.compensator = DeadbandApproach(self.servo_map, approach_sign=self._approach_sign,
                                                joints=led.joints)
            self.compensator.reset(led.held_us)
            led.listeners.append(self.compensator.reset)
        self.recorder.event("pose", f"read from {readback_source(self.servo)}" if not pose_given else "given")

    def configure(self) -> None:
        """The speed limit and acceleration on every channel (the controller's own ramps)."""
        if not self.can.speed:
            return
        for ch in self.servo_map.channels:
            self.servo.set_speed(ch, self.config.servo_speed)
            self.servo.set_acceleration(ch, self.config.servo_acceleration)

    # -- commands ----------------------------------------------------------------------------

    def command(self, knees, hips, *, base_rate=None, freeze_filter: bool = False, settle: bool = True) -> None:
        """Send a pose and wait until the move is over and the body is still, then re-sync.

        Parameters
        ----------
        knees, hips : (6,) arrays
            rad.
        base_rate : (3,) array, optional
            The settle wait's "still" (IMU frame, rad/s): a moving ground's drift; None: zero.
        freeze_filter : bool
            Hold the complementary filter's accelerometer gain at zero through the move and
            the settle (the moving body's accelerations would pull its attitude off).
        settle : bool
            Wait for the body to be still after the move (False: only for the move, for a
            caller that waits its own way: the probes).
        """
        with self._frozen(freeze_filter):
            self._command(np.array(knees, float), np.array(hips, float), base_rate, settle)

    @contextlib.contextmanager
    def _frozen(self, freeze: bool):
        """With ``freeze``, the complementary filter's accelerometer gain held at zero inside."""
        gain = self.meter.filter.gain
        if freeze:
            self.meter.filter.gain = 0.0
        try:
            yield
        finally:
            if freeze:
                self.meter.filter.gain = gain

    def _command(self, knees, hips, base_rate, settle: bool) -> None:
        if self.compensator is None:
            backoff, targets = None, self.servo_map.targets(knees, hips)
        else:
            backoff, targets = self.compensator.plan(knees, hips)
        it = self.recorder.iteration
        if backoff is not None:  # one "command" event per pose, the back-off in its detail
            self.send(backoff)
            self.recorder.event("command", f"iteration {it}: back-off of "
                                           f"{sum(1 for ch in backoff if backoff[ch] != targets[ch])} servo(s) "
                                           f"first, to approach their targets from the same side")
            self.wait_for_servos("the command")  # the back-off is part of the command
            if self.resync("after the back-off"):
                return  # the pose changed behind our back: measure and solve from it
            self.send(targets)
        else:
            self.send(targets)
            self.recorder.event("command", f"iteration {it}")
        self.ledger.set_pose(knees, hips)
        self.wait_for_servos("the command")
        self.resync("after the move")
        if settle:
            self.meter.settle(self.settle_rate, base_rate)
        self.recorder.event("servos_stopped")

    def command_path(self, poses, *, base_rate=None, note: str = "", freeze_filter: bool = False) -> None:
        """Send a path of poses in turn — a 3-DOF body's path with its feet where they stand
        (:func:`hexopt.levelling.serial_path.body_path`) — waiting for each step's move, then
        re-sync and wait for the body as :meth:`command` does.

        Every step's pulses are checked before the first is sent (a ServoLimitError sends
        nothing). No dead-band back-off: a back-off moves one joint alone, which on a serial leg
        drags its foot; the steps go out as they are (each at least one dead band, by the
        path's step) and the dead-band approach restarts from the last.

        Parameters
        ----------
        poses : sequence of (6, n) arrays
            rad, in :attr:`PoseLedger.q` layout; the last is where the move ends.
        base_rate : (3,) array, optional
            As :meth:`command`.
        note : str
            Appended to the ``command`` row (what the path does to the body).
        freeze_filter : bool
            As :meth:`command`.
        """
        with self._frozen(freeze_filter):
            self._command_path(poses, base_rate, note)

    def _command_path(self, poses, base_rate, note: str) -> None:
        names = self.ledger.model.joint_names
        steps = [{j: np.asarray(q, float)[:, k] for k, j in enumerate(names)} for q in poses]
        targets = [self.servo_map.targets(joints=step) for step in steps]  # all checked first
        counted = self._counted_end(poses[-1], steps[-1]) if poses else None
        if counted is not None:
            targets[-1], detail = counted
            note += detail
        for pose, target in zip(poses, targets):
            self.send(target)
            self.ledger.set_q(pose)
            self.wait_for_servos("the command")
        if self.compensator is not None:
            self.compensator.reset(self.ledger.held_us)
        self.recorder.event("command", f"iteration {self.recorder.iteration}: the body's path in "
                                       f"{len(poses)} step(s), the feet where they stand{note}")
        self.resync("after the move")
        self.meter.settle(self.settle_rate, base_rate)
        self.recorder.event("servos_stopped")

    def _counted_end(self, q, step: dict):
        """On a controller with coarse steps (``count_size_us``: PCA9685 boards) and
        :attr:`RunnerConfig.count_choice`: the path's last targets on the whole counts that
        stand the body nearest the plane asked for, and the ``command`` row's words for it;
        None elsewhere (a Maestro's quarter-µs)."""
        size = getattr(self.servo, "count_size_us", None)
        if size is None or not self.config.count_choice:
            return None
        from hexopt.levelling.count_choice import choose_pulses
        from hexopt.levelling.serial_path import feet_of

        model = self.ledger.model
        pulses, tilt, nearest = choose_pulses(model, q, lambda x: feet_of(model, x), size)
        detail = (f"; the end on the counts nearest the plane ({math.degrees(tilt):.4f} deg of tilt by "
                  f"the counts, {math.degrees(nearest):.4f} deg with each joint's nearest)")
        return self.servo_map.targets(joints=step, pulses_us=pulses), detail

    def send(self, targets: dict) -> None:
        """Set Target on every channel of ``targets`` (quarter-µs), and remember them; without
        the controller's own speed limit, as a ramp of steps (:func:`ramp`), the IMU read
        between them."""
        if self.can.speed:
            self.servo.set_targets(targets)
            self.ledger.sent(targets)
            return
        step_s = POLL_SAMPLES / self.meter.imu.sample_rate_hz
        steps = ramp(self.ledger.held_us or {}, targets, self.config.servo_speed, step_s)
        for k, step in enumerate(steps):
            if k:
                self.meter.read(POLL_SAMPLES, self.config.poll_period)
            self.servo.set_targets(step)
            self.ledger.sent(step)

    def send_pose(self, knees, hips) -> None:
        """Limits checked (ServoLimitError: nothing sent), then the targets at once, no wait (a
        control loop's tick): the dead-band approach restarts from them.

        At once on every controller: one Set Target of every channel (one transfer per board
        on PCA9685 boards), never the host-side ramp of :meth:`send` — a tick is one command
        and one period. So the caller bounds each tick's step: on a controller with a speed
        limit the controller ramps it; without, the servos take it at their own speed, and the
        walk's plan refuses steps beyond what a servo turns in a tick
        (:func:`hexopt.walking.poses.check_tick_steps`)."""
        targets = self.servo_map.targets(knees, hips)
        self.servo.set_targets(targets)
        self.ledger.sent(targets)
        self.ledger.set_pose(knees, hips)
        if self.compensator is not None:
            self.compensator.reset(self.ledger.held_us)

    def send_joints(self, q) -> None:
        """:meth:`send_pose` for legs of any kind: ``q`` (6, n) rad in :attr:`PoseLedger.q`
        layout (a 3-DOF walk's tick), its pulse limits checked (ServoLimitError: nothing sent),
        then every target at once, no wait."""
        q = np.asarray(q, float)
        targets = self.servo_map.targets(joints={j: q[:, k] for k, j in enumerate(self.ledger.model.joint_names)})
        self.servo.set_targets(targets)
        self.ledger.sent(targets)
        self.ledger.set_q(q)
        if self.compensator is not None:
            self.compensator.reset(self.ledger.held_us)

    def wait_for_servos(self, what: str) -> None:
        """Read the IMU (the trace) while the controller says the servos move.

        Raises
        ------
        MaestroError
            Still moving :attr:`RunnerConfig.move_timeout` after ``what``: the moving flag is
            stuck (a move at the configured speed limit takes well under a second).
        """
        deadline = self.recorder.now() + self.config.move_timeout
        self.meter.read(POLL_SAMPLES, self.config.poll_period)
        if not self.can.moving:
            return  # the ramp was ours: it is over
        wait_while_moving(self.servo, self.recorder.now, deadline,
                          lambda: self.meter.read(POLL_SAMPLES, self.config.poll_period),
                          lambda: MaestroError(f"{self.name()}: the servos are still moving "
                                               f"{self.config.move_timeout:g} s after {what} (Get Moving "
                                               f"State stays 1): a move that never ends",
                                               port=getattr(self.servo, "port_name", None)))

    def settle(self, base_rate=None) -> None:
        """Wait for the body after a move (:meth:`Meter.settle` at the run's threshold)."""
        self.meter.settle(self.settle_rate, base_rate)

    # -- the controller's word ---------------------------------------------------------------

    def positions_us(self) -> dict:
        """The pulse on every joint channel, µs."""
        return {cal.channel: self.servo.get_position_us(cal.channel) for _, _, cal, _ in self.servo_map.joints}

    def note_errors(self, where: str) -> list:
        """Read the controller's errors (which clears them); log and collect every one for the
        summary."""
        if not self.can.errors:
            return []
        names = self.servo.get_error_names()
        if names:
            seen = self.recorder.summary.maestro_errors
            seen.extend(n for n in names if n not in seen)
            self.recorder.event("maestro_errors", f"{where}: " + "; ".join(names))
        return names

    def resync(self, where: str) -> bool:
        """Read the errors and every joint channel's pulse; adopt a pose that changed behind
        the loop's back.

        A channel more than :data:`~hexopt.loop.ledger.RESYNC_TOLERANCE_US` from the pulse
        last sent (or read) means the controller moved the servo itself ("On error: Go to"
        after a serial error, a script, another program on the port). The commander then
        waits for that move to end, reads the pose twice (a still controller answers the same
        twice: garbage does not), believes it (:meth:`PoseLedger.adopt`), logs ``resync`` and
        counts it in the summary.

        Returns
        -------
        bool
            Whether the pose had changed.

        Raises
        ------
        MaestroError
            The replies are garbage or disagree, or the moving flag is stuck.
        HexoptError
            The pose it moved to is outside the joint limits or a channel is off; a servo board
            left the bus or reset too often (:class:`hexopt.loop.board_recovery.BoardFault`).
        """
        errors = self.note_errors(where)
        # a board that reset is started again with the last pose first; its servos had stopped
        restarted = bool(errors) and restart_boards(self.servo, self.recorder, self.board_restarts, where)
        if not self.can.positions:
            return False
        if not self.ledger.moved(self.positions_us()) and not restarted:
            return False
        self.wait_for_servos(f"the pose changed behind our back ({where})")
        pulses, again = self.positions_us(), self.positions_us()
        if pulses != again:
            differ = ", ".join(f"channel {ch}: {pulses[ch]:.2f} then {again[ch]:.2f} us"
                               for ch in pulses if pulses[ch] != again[ch])
            raise MaestroError(f"{self.name()}: Get Position gives different answers for "
                               f"servos that are not moving ({differ}): garbage on the line",
                               port=getattr(self.servo, "port_name", None))
        detail = self.ledger.adopt(pulses) or "the boards' outputs had stopped and run the last pose again"
        self.recorder.summary.resyncs += 1
        why = f" after Maestro errors: {'; '.join(errors)}" if errors else ""
        self.recorder.event("resync", f"the pose changed behind our back {where}{why}: {detail}; "
                                      f"continuing from the pose read back")
        return True
