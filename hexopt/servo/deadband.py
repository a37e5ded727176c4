"""Dead-band handling for hobby servos: approach every target from the same side.

A hobby servo does not move for a command within half its dead band of where it stopped, and
an analog servo stops *anywhere* inside that band (it cuts its motor somewhere in the band and
coasts). Two consequences (measured on the as-built twin, docs/design.md §10.2):

- a correction smaller than half a dead band (2.5 µs ≈ 0.25° of knee on the paper's robot,
  ≈ 0.05° of body tilt: more than the ±0.035° band) never moves the servo at all, so a retry
  that only nudges the target changes nothing;
- aiming half a dead band *past* the target (what this module did before, right for a servo
  that always stops at the band's edge) lands anywhere from on target to a full band past it
  when the stop point is random: it hurts.

:class:`DeadbandApproach` instead makes sure every correction is a real move from outside
the band: a target at least :data:`DIRECT_BANDS` dead bands from the last command (either
way) is sent at once — the servo moves, and stops within half a band of it. A smaller
correction — one the servo might ignore — first *backs off* to :data:`BACKOFF_BANDS` dead
bands before the target on the servo's approach side (the runner uses the direction that
extends the leg, so the servo ends its move pushing against the body's weight and its gear
play is taken up on the loaded side) and is then sent to the target: small corrections, the
retries, always come from the same side. With a stop point ``S`` anywhere
within half a band of the last command ``P``, the back-off ``B = T - 2 db`` (for any
``T < P + db``) is more than half a band from ``S`` (``B < P - db <= S - db/2``) and the final
step ``T - B = 2 db`` is more than half a band from wherever the back-off stopped: both moves
happen, and the servo ends within half a dead band of the target, always coming from the same
side. No aim-past: the stop point's mean offset is unknown (it depends on the servo and its
load), and on a same-side approach it is a constant per servo, which the next measurement sees
and the calibration's knee offsets absorb.

Every pulse sent stays inside the calibrated pulse limits, and the pose it stands for is
checked against the joint limits (:meth:`ServoMap.targets`). A back-off that would leave
either is cut to the limit; when that leaves it too close to the servo to guarantee a move,
the target is sent directly (and the servo may not move: the measurement shows it).
"""

from __future__ import annotations

import math

#: A target within this of the last command is "no move" (the same quarter-µs), µs.
NO_MOVE_US = 0.125

#: A move in the approach direction at least this many dead bands long is sent directly: the
#: servo stopped within half a band of the last command, so the target is at least half a
#: band from its stop point and it moves (1 band = the worst case exactly; the quarter-µs
#: rounding is covered by :data:`MARGIN_US`).
DIRECT_BANDS = 1.0

#: Back-off distance before the target, dead bands (2: the smallest that guarantees both the
#: back-off and the final move, see the module doc; each costs ~1° of knee, a few ms of ramp).
BACKOFF_BANDS = 2.0

#: Slack on the "guaranteed move" comparisons for the Maestro's quarter-µs rounding, µs.
MARGIN_US = 0.25


class DeadbandApproach:
    """Plan each command as (optional back-off pulses, final pulses), same-side approach.

    Parameters
    ----------
    servo_map : ServoMap
    knees, hips : (6,) arrays
        The pose last commanded (where the servos stopped, within half a dead band), rad.
    joints : dict, optional
        ``{joint: (6,) array}``: that pose by joint name (any leg kind), instead.
    approach_sign : dict, optional
        ``{channel: +1 or -1}``: the pulse direction each servo approaches its targets from
        (+1: increasing pulse); default +1 everywhere.
    """

    def __init__(self, servo_map, knees=None, hips=None, approach_sign: dict | None = None, *,
                 joints: dict | None = None):
        self.servo_map = servo_map
        self.position_us = servo_map.pulses_us(knees, hips, joints=joints)
        self.approach_sign = dict(approach_sign or {})

    def reset(self, pulses_us: dict) -> None:
        """The servos now hold ``pulses_us`` (µs, e.g. read back from the Maestro)."""
        self.position_us.update(pulses_us)

    def plan(self, knees=None, hips=None) -> tuple[dict | None, dict]:
        """``(backoff, final)``: ``{channel: quarter-µs}`` targets, ``backoff`` None when no
        servo needs one (then only ``final`` is sent).

        Raises
        ------
        ServoLimitError
            The pose is outside its joint or pulse limits (nothing should be sent).
        """
        final = self.servo_map.targets(knees, hips)  # checks the pose; nothing aimed past
        exact = self.servo_map.pulses_us(knees, hips)
        backoff_us, need = {}, False
        for _, _, cal, (lo, hi) in self.servo_map.joints:
            ch = cal.channel
            if ch not in exact:
                continue
            target, held = exact[ch], self.position_us.get(ch, exact[ch])
            s = self.approach_sign.get(ch, 1.0)
            step = s * (target - held)  # > 0: along the approach direction
            db = cal.deadband_us
            if abs(target - held) < NO_MOVE_US or abs(step) >= DIRECT_BANDS * db + MARGIN_US:
                backoff_us[ch] = held if abs(target - held) < NO_MOVE_US else target
                continue
            b = target - s * BACKOFF_BANDS * db
            b = self._inside(cal, lo, hi, b)
            if s * (held - b) >= DIRECT_BANDS * db + MARGIN_US and s * (target - b) >= 0.5 * db + MARGIN_US:
                backoff_us[ch], need = b, True
            else:
                backoff_us[ch] = target  # cannot back off far enough: send the target directly
        self.position_us.update(exact)
        if not need:
            return None, final
        knees_b, hips_b = self.servo_map.pose_from_pulses({**self._all_held(), **backoff_us})
        back = self.servo_map.targets(None if knees is None else knees_b, None if hips is None else hips_b,
                                      pulses_us=backoff_us)
        return back, final

    def _all_held(self) -> dict:
        return dict(self.position_us)

    @staticmethod
    def _inside(cal, lo, hi, us: float) -> float:
        """``us`` cut to the servo's pulse limits and to the pulses of its joint limits."""
        ends = sorted(float(cal.pulse_us(a)) for a in (lo, hi))
        lo_us, hi_us = max(cal.min_us, ends[0]), min(cal.max_us, ends[1])
        return min(max(us, lo_us), hi_us)


def approach_signs(model, servo_map) -> dict:
    """``{channel: ±1}``: each knee approaches its targets in the pulse direction that lowers
    its foot (extends the leg: the servo ends its move pushing the body up, against the load,
    with its play taken up on the loaded side); each hip in the increasing-pulse direction."""
    from hexopt.robot.kinematics import tip_height

    signs = {}
    for kind, i, cal, (lo, hi) in servo_map.joints:
        if kind != "knee":
            signs[cal.channel] = 1.0
            continue
        name = model.leg_names[i]
        mid, d = 0.5 * (lo + hi), 1e-4
        dh = float(tip_height(model, name, mid + d)) - float(tip_height(model, name, mid - d))
        dus = float(cal.pulse_us(mid + d)) - float(cal.pulse_us(mid - d))
        # extend = tip lower (height decreases): pulse direction = sign(dus) * sign(-dh)
        signs[cal.channel] = math.copysign(1.0, -dh * dus)
    return signs
