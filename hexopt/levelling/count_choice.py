r"""The pulses of a pose on a controller with coarse steps (a PCA9685: 4.88 µs a count at 50 Hz),
chosen so that the body stands nearest level — not each joint rounded on its own.

Each joint's pulse must be a whole number of counts; rounding each to its nearest leaves every
joint up to half a count off (0.24° at the Freenove robot's MG996Rs), and their effects on the
body's tilt add up to 0.05° median, 0.13° at most over its poses: more than the ±0.035° band.
Of the two counts around each joint's exact pulse one may instead take the pair that, together
with every other joint's, puts the feet's heights nearest a plane parallel to the one asked
for. With the feet held on the ground, a foot ``i`` a little off the feet's plane (along its
normal n: δz_i = Σ_k n·∂p_i/∂θ_k · δθ_k over its joints; along the ground it stays where it
stands and the body follows) tilts the body over its feet by the least-squares plane's slope
through the δz (to first order); the two counts of each of a leg's joints give 2ⁿ choices of its
δz, and of the 2^(6n) poses the one with the smallest slope is found exactly, the left three
legs' choices against the right three's (8³ × 8³ sums for 3-DOF legs).

What it cannot do, measured (``python -m hexopt.bench.count_bench``; docs/pca9685.md, "Counts
chosen for the plane"): a servo does not move for a change smaller than its dead band, and
stops anywhere within half of it. With the MG996R's 5 µs band against a 4.88 µs count, a joint
the choice sends one count off its last pulse does not move at all, and the rest stop ±2.5 µs
from where they are sent: the pose the servos take is not the one chosen, and on the Freenove
twin the tight band is reached less often than with each joint's nearest count. So the loop
uses it only when asked (:attr:`hexopt.loop.config.RunnerConfig.count_choice`), for servos
whose dead band is well under a count.
Pure NumPy, floats; frames: body, m, rad.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from hexopt.robot.tilt import fit_plane

#: Step of the central difference for each joint's lever on its foot's height, rad.
LEVER_STEP_RAD = 1e-6


def height_levers(feet_of, q, normal) -> np.ndarray:
    """n · ∂p_i/∂θ_ik (6, n), m/rad: each joint's lever on its own foot along the feet's plane's
    unit ``normal`` (body frame; the ground's, where the feet stand), by central differences of
    ``feet_of(q) -> (6, 3)`` at ``q`` (6, n) rad (either leg kind's forward kinematics). Along
    the ground a foot's error moves nothing: it stays where it stands and the body follows."""
    q = np.asarray(q, float)
    normal = np.asarray(normal, float)
    out = np.empty(q.shape)
    for i, k in itertools.product(range(q.shape[0]), range(q.shape[1])):
        qp, qm = q.copy(), q.copy()
        qp[i, k] += LEVER_STEP_RAD
        qm[i, k] -= LEVER_STEP_RAD
        out[i, k] = float(normal @ (feet_of(qp)[i] - feet_of(qm)[i])) / (2 * LEVER_STEP_RAD)
    return out


def tilt_of_heights(feet, normal) -> np.ndarray:
    """(2, 6): the least-squares plane's slopes, in the plane's own axes, per unit height of
    each foot along ``normal`` — how much the body tilts over its ``feet`` (6, 3), body frame,
    rad per m of a foot's error off the plane."""
    normal = np.asarray(normal, float)
    e1 = np.cross(normal, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    P = np.asarray(feet, float)
    A = np.c_[P @ e1, P @ e2, np.ones(len(P))]
    return np.linalg.pinv(A)[:2]


def leg_options(levers, low, high) -> tuple[np.ndarray, np.ndarray]:
    """Per leg every choice of its joints' two counts: (choices (6, 2ⁿ, n) of 0 = ``low``,
    1 = ``high``, and δz (6, 2ⁿ) m). ``low``, ``high`` (6, n): each joint's angle error at its
    count below and above the exact pulse, rad (equal where only one count is allowed)."""
    levers, low, high = (np.asarray(a, float) for a in (levers, low, high))
    n = levers.shape[1]
    picks = np.array(list(itertools.product((0, 1), repeat=n)))           # (2^n, n)
    err = np.where(picks[None] == 1, high[:, None, :], low[:, None, :])   # (6, 2^n, n)
    return np.broadcast_to(picks, (levers.shape[0],) + picks.shape), (err * levers[:, None, :]).sum(axis=2)


def best_choice(slopes, dz) -> tuple[np.ndarray, float]:
    """The choice per leg (6,) whose δz ``dz`` (6, m) give the smallest tilt through ``slopes``
    (2, 6), and that tilt, rad: exact, the first three legs' m³ sums against the last three's."""
    dz = np.asarray(dz, float)
    m = dz.shape[1]
    half = [list(itertools.product(range(m), repeat=3))] * 2
    sums = []
    for legs in ((0, 1, 2), (3, 4, 5)):
        combos = np.array(half[0])
        sums.append(sum(slopes[:, leg][None, :] * dz[leg, combos[:, j]][:, None] for j, leg in enumerate(legs)))
    total = sums[0][:, None, :] + sums[1][None, :, :]                      # (m³, m³, 2)
    cost = (total ** 2).sum(axis=2)
    a, b = np.unravel_index(int(np.argmin(cost)), cost.shape)
    choice = np.array(list(half[0][a]) + list(half[1][b]))
    return choice, math.sqrt(float(cost[a, b]))


def nearest_tilt(slopes, dz_nearest) -> float:
    """The tilt, rad, of every joint rounded to its nearest count (``dz_nearest`` (6,))."""
    return float(np.linalg.norm(np.asarray(slopes, float) @ np.asarray(dz_nearest, float)))


def choose_pulses(model, q, feet_of, count_us) -> tuple[dict, float, float]:
    """The pulses ``{channel: µs}``, whole counts, for the pose ``q`` (6, n) rad of ``model``'s
    legs (joints in ``leg.joint_names`` order) that stand the body nearest the plane asked
    for; and the tilt, rad, the chosen and the nearest counts leave (first order).

    ``feet_of(q) -> (6, 3)``: the legs' forward kinematics, body frame, m; ``count_us(channel)``:
    the length of one count on that channel's board, µs. Only counts inside each servo's pulse
    limits are chosen from (where one of the two is outside, the other is taken).
    """
    q = np.asarray(q, float)
    low, high, pulses = np.empty(q.shape), np.empty(q.shape), {}
    for i, leg in enumerate(model.legs):
        for k, joint in enumerate(leg.joint_names):
            servo = leg.servo(joint)
            c = count_us(servo.channel)
            exact = float(servo.pulse_us(q[i, k]))
            below, above = math.floor(exact / c) * c, math.floor(exact / c) * c + c
            below = below if servo.in_pulse_limits(below) else above
            above = above if servo.in_pulse_limits(above) else below
            pulses[servo.channel] = (below, above)
            low[i, k] = float(servo.angle_rad(below)) - q[i, k]
            high[i, k] = float(servo.angle_rad(above)) - q[i, k]
    feet = feet_of(q)
    normal, _ = fit_plane(feet)
    levers = height_levers(feet_of, q, normal)
    slopes = tilt_of_heights(feet, normal)
    picks, dz = leg_options(levers, low, high)
    choice, tilt = best_choice(slopes, dz)
    nearest = np.where(np.abs(high) < np.abs(low), high, low)
    out = {}
    for i, leg in enumerate(model.legs):
        for k, joint in enumerate(leg.joint_names):
            out[leg.servo(joint).channel] = pulses[leg.servo(joint).channel][int(picks[i, choice[i], k])]
    return out, tilt, nearest_tilt(slopes, (nearest * levers).sum(axis=1))
