"""Hold mode (``RunnerConfig.hold_s``, docs/design.md §17): keep the body within the band as the
tilt drifts, deciding by :class:`~hexopt.levelling.hold.HoldPolicy` after every
:data:`HOLD_CHUNK` samples of the gyro-propagated attitude, and re-level with the same solver
aiming at the gravity-up predicted for the end of the move."""

from __future__ import annotations

import math

import numpy as np

from hexopt.levelling.band import Band
from hexopt.levelling.hold import predict_up, rms_and_max
from hexopt.levelling.leveller import DONE, GIVE_UP
from hexopt.robot.tilt import tilt_angle

#: Samples per look at the attitude in hold mode (50 ms at 100 Hz): how often
#: :meth:`HoldPolicy.relevel` is asked.
HOLD_CHUNK = 5
#: In hold mode the loop re-synchronises with the controller at least this often, s, so a pose
#: changed behind its back between re-levels is read back before anything is solved from it.
HOLD_RESYNC_S = 1.0
#: A correction predicted to turn the body by at least this much (rad; after a step of the
#: ground) is sent in full, not scaled by the damping the small re-levels' apparent overshoots
#: (dead band and noise at 0.15 deg) would give it.
LARGE_TURN_RAD = math.radians(1.0)


class _Drift:
    """The ground's turn rate seen by a body held still: the mean of the quiet gyro samples
    over the policy's window, and the wait out of a transient (a step, a bump)."""

    def __init__(self, policy):
        self.policy = policy
        self.quiet, self.rate, self.wait_since = [], np.zeros(3), None

    def update(self, now: float, chunk, rates) -> bool:
        """Take a chunk (samples, bias-corrected rates); False while a transient is waited out."""
        p = self.policy
        if float(np.linalg.norm(np.mean(rates, axis=0))) > p.fast_rate_rad_s:
            self.quiet, self.rate = [], np.zeros(3)  # a transient: wait for it to end
            self.wait_since = now if self.wait_since is None else self.wait_since
            if now - self.wait_since < p.max_wait_s:
                return False
        else:
            self.wait_since = None
        self.quiet = [q for q in self.quiet + [(c.t_s, r) for c, r in zip(chunk, rates)]
                      if q[0] >= now - p.drift_window_s]
        if self.quiet and self.quiet[-1][0] - self.quiet[0][0] >= p.min_drift_s:
            self.rate = np.mean([r for _, r in self.quiet], axis=0)
        return True


class HoldJob:
    """Hold the band after the first entry into it.

    Attributes
    ----------
    t0, t1 : float or None
        When the hold began and ended (the session's clock, s); None before.
    trace : list or None
        ``(t, up)`` of the gyro-propagated attitude (target frame) at every sample of the hold.
    """

    def __init__(self):
        self.t0 = self.t1 = None
        self.trace = None

    def run(self, session, m, leveller, tracker) -> None:
        """Hold from the still measurement ``m`` that found the body inside the band (the filter
        starts from it: the one-shot loop's moves shook its accelerometer correction off by up
        to 0.4 deg on the twin; the still average is precise to its standard error)."""
        cfg, policy, s, meter = session.config, session.config.hold_policy, session.summary, session.meter
        if meter.carry is not None:
            meter.carry.clear()  # the hold propagates its own attitude: nothing to carry on every sample
        meter.filter.reset(session.model.imu_rotation.T @ session.frame.from_target(m.est.up_body))
        inner = policy.inner_fraction * cfg.tolerance
        hold_leveller = session.leveller(Band(inner, confidence=cfg.confidence, precision=cfg.precision,
                                                 scatter=session.scatter), 1)
        self.t0, self.trace, s.hold_s = session.now(), meter.start_trace(session.frame), 0.0
        until = f"for {cfg.hold_s:g} s" if cfg.hold_s else "until Ctrl-C or SIGTERM"
        session.recorder.event("hold", f"holding the {session.band.describe()} band {until}; re-level beyond "
                                       f"+-{math.degrees(inner):.3f} deg")
        state = {"latency": policy.latency_s, "cooldown_until": -math.inf}
        drift = _Drift(policy)
        next_resync = session.now() + HOLD_RESYNC_S
        while cfg.hold_s == 0 or session.now() - self.t0 < cfg.hold_s:
            chunk = meter.read(HOLD_CHUNK, cfg.poll_period)
            s.hold_s = session.now() - self.t0
            if session.now() >= next_resync:
                next_resync = session.now() + HOLD_RESYNC_S
                if session.commander.resync("during the hold"):
                    drift.quiet = []  # the body moved with the pose: no drift estimate from that
            rates = [np.asarray(c.gyro, float) - meter.gyro_bias for c in chunk]
            stderr = meter.filter_stderr(m.sample_stderr)
            if tracker.expect is not None:  # the last re-level's body response
                tracker.check(meter.filter_up(session.frame), stderr)
            if drift.update(session.now(), chunk, rates):
                self._look(session, hold_leveller, leveller, tracker, drift, stderr, state)
        self.end(session, leveller, f"held for {s.hold_s:.1f} s")

    def _look(self, session, hold_leveller, leveller, tracker, drift, stderr: float, state: dict) -> None:
        """One look at the attitude: re-level when the policy says so."""
        cfg, frame, s = session.config, session.frame, session.summary
        R = session.model.imu_rotation
        up_body = R @ session.meter.filter.up_imu()
        latency = state["latency"]
        up, ahead = frame.to_target(up_body), frame.to_target(predict_up(up_body, R @ drift.rate, latency))
        if session.now() < state["cooldown_until"]:
            return
        reason = cfg.hold_policy.relevel(cfg.tolerance, hold_leveller.in_band(up)[1:],
                                         hold_leveller.in_band(ahead)[1:], stderr)
        if reason is None:
            return
        hold_leveller.reset()
        decision = session.moves.decide(hold_leveller, ahead)
        if decision.action == DONE:  # predicted back inside the inner band: nothing to do
            return
        t0 = session.now()
        session.recorder.iteration = leveller.iterations + s.relevels + 1
        # the small re-levels' damping (an overshoot of 0.15 deg is mostly dead band) does not
        # scale a large correction (a step of the ground): that one goes in full
        large = tilt_angle(ahead) - decision.result.residual_tilt >= LARGE_TURN_RAD
        k = 1.0 if large else tracker.response.damping
        residual = k * decision.result.residual_tilt + (1 - k) * tilt_angle(ahead)
        roll, pitch = frame.absolute(*hold_leveller.in_band(up)[1:])
        session.recorder.event("relevel", f"{reason}: aiming at the up predicted {latency:.2f} s ahead "
                                          f"(drift {math.degrees(float(np.linalg.norm(drift.rate))):.3f} deg/s)"
                                          + decision.result.note + ("" if large else tracker.response.note),
                               roll, pitch)
        if decision.action == GIVE_UP:
            session.recorder.event("beyond_reach", decision.reason)
            state["cooldown_until"] = session.now() + cfg.hold_policy.max_wait_s
            s.residual_tilt_deg = math.degrees(decision.result.residual_tilt)
        tracker.expect_turn(ahead, residual, stderr)
        # Through the move and the settle the attitude is the gyro's alone: the moving body's
        # accelerations would pull the accelerometer's correction off (up to ~0.3 deg on the
        # twin); it resumes once the body is still.
        session.moves.correct(decision, k, drift.rate, freeze_filter=True)
        s.relevels += 1
        state["latency"], drift.quiet = session.now() - t0, []

    def end(self, session, leveller, why: str) -> None:
        """The hold's verdict: the band's rule on the gyro-propagated attitude now."""
        s = session.summary
        self.t1 = session.now()
        s.hold_s = self.t1 - self.t0
        inside, er, ep = leveller.in_band(session.meter.filter_up(session.frame))
        roll, pitch = session.frame.absolute(er, ep)
        s.final_roll_deg, s.final_pitch_deg = math.degrees(roll), math.degrees(pitch)
        where = (f"roll {math.degrees(roll):+.3f} deg, pitch {math.degrees(pitch):+.3f} deg, "
                 f"{s.relevels} re-level(s)")
        band = session.band.describe()
        if inside:
            s.success, s.outcome = True, "done"
            s.message = f"{why}, inside the {band} band: {where}"
        else:
            s.success = False
            s.outcome = "interrupted" if "Ctrl-C" in why else "gave_up"
            s.message = f"{why}, outside the {band} band: {where}"
        session.recorder.note("hold_end", s.message)

    def figures(self, s) -> None:
        """``hold_tilt_rms_deg`` / ``hold_tilt_max_deg`` from the hold's trace."""
        if self.trace:
            rms, most = rms_and_max([tilt_angle(up) for _, up in self.trace])
            s.hold_tilt_rms_deg, s.hold_tilt_max_deg = math.degrees(rms), math.degrees(most)

    def trace_dict(self, leveller) -> dict:
        """The IMU's view of the hold, one entry per sample since the first entry into the
        band: ``t`` (s), ``roll_deg`` and ``pitch_deg`` (the band's angles: the error from the
        target), ``tilt_deg`` (angle from the target), of the gyro-propagated attitude. Empty
        lists without a hold."""
        out = {"t": [], "roll_deg": [], "pitch_deg": [], "tilt_deg": []}
        for t, up in self.trace or ():
            _, er, ep = leveller.in_band(up)
            out["t"].append(t)
            out["roll_deg"].append(math.degrees(er))
            out["pitch_deg"].append(math.degrees(ep))
            out["tilt_deg"].append(math.degrees(tilt_angle(up)))
        return out
