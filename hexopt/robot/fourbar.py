r"""The leg's four-bar D-F-G-E closed as built, when |FD| ≠ |EG| (floats only).

The model file draws D-F-G-E as a parallelogram (|FD| = |EG|, |FG| = |DE|): the rocker's arm
D->F and the bar E->G turn together by β and the foot bar F-G-H keeps its direction
(:mod:`hexopt.robot.linkage`, eqs. 6–8). A robot as built may have |FD| = |EG| + m (holes
drilled by hand); the four-bar then no longer is a parallelogram. The knee servo still
drives the rocker D-I-C through A-B-C (eqs. 3–5 are unchanged: β is the rocker's angle,
the direction of D->F), but the bar E->G follows at its own angle β_G, and the foot bar turns
by ζ from its drawn direction as the thigh moves. Same (v, w) frame as
:mod:`hexopt.robot.linkage` (m, rad, positive angles turn v towards w)::

    F = D + |FD| (cos β, sin β)                          the rocker (actuated)
    G on |G - E| = |EG| and |G - F| = |DE|               two circles: the assembly branch
                                                         nearest the parallelogram's
                                                         G = F + (E - D)
    β_G = atan2(G - E)                                   the bar E->G
    ζ   = angle from (D - E) to (F - G)                  the foot bar's turn
    H   = G + R(ζ) |GH| (-sin 5°, -cos 5°)               the tip

The foot bar is one rigid part: its coupler length |FG| is the as-built |DE| and its tip's
offset from G, in the bar's own frame, is that of the drawing (``foot_angle`` is the lean of
G->H from the vertical when the bar is parallel to D-E, ζ = 0). With |FD| = |EG| every
function here returns :mod:`hexopt.robot.linkage`'s own figures bit for bit (β_G = β, ζ = 0,
H = :func:`~hexopt.robot.linkage.tip_from_arm`); :func:`loop` is the general construction,
which the parallelogram also satisfies (to rounding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hexopt.robot import linkage as lk


@dataclass(frozen=True)
class FourBarPose:
    """The closed four-bar at one rocker angle, (v, w) frame of the leg, m and rad.

    Attributes
    ----------
    rocker : float
        β, direction of D->F (the rocker's arm, the angle eqs. 3–5 give), rad.
    bar : float
        β_G, direction of E->G, rad (within π of ``rocker``).
    foot_turn : float
        ζ, the foot bar's turn from its drawn direction (F - G parallel to D - E), rad,
        positive turning v towards w.
    F, G, H : tuple of float
        The pins F and G and the tip H, (v, w) m.
    """

    rocker: float
    bar: float
    foot_turn: float
    F: tuple[float, float]
    G: tuple[float, float]
    H: tuple[float, float]


def is_parallelogram(link: lk.Linkage) -> bool:
    """True when |FD| = |EG| exactly: the model's four-bar, whose foot bar never turns."""
    return link.FD == link.EG


def coupler_length(link: lk.Linkage) -> float:
    """|FG| of the foot bar, m: the pivots' distance |DE| (the bar is cut to it)."""
    return math.hypot(link.D[0] - link.E[0], link.D[1] - link.E[1])


def pose(link: lk.Linkage, rocker: float) -> FourBarPose:
    """The four-bar at rocker angle β (rad): :func:`loop`, or, for a parallelogram, the
    model's own formulas (eqs. 6–8) bit for bit."""
    if not is_parallelogram(link):
        return loop(link, rocker)
    c, s = math.cos(rocker), math.sin(rocker)
    F = (link.D[0] + link.FD * c, link.D[1] + link.FD * s)
    G = (link.E[0] + link.EG * c, link.E[1] + link.EG * s)
    H = lk.tip_from_arm(link, rocker)
    return FourBarPose(rocker, rocker, 0.0, F, G, (float(H[0]), float(H[1])))


def loop(link: lk.Linkage, rocker: float) -> FourBarPose:
    """The four-bar at rocker angle β (rad) by the intersection of two circles, any |FD|.

    G is where the circle of radius |EG| about E meets the circle of radius |DE| about F, on
    the side of the line E-F where the parallelogram's G = F + (E - D) lies (the assembly
    branch the drawing's parallelogram is on; the other one crosses the bars).

    Raises
    ------
    ValueError
        The two circles do not meet: the four-bar does not assemble at this angle.
    """
    (dv, dw), (ev, ew) = link.D, link.E
    L = coupler_length(link)
    F = (dv + link.FD * math.cos(rocker), dw + link.FD * math.sin(rocker))
    qv, qw = F[0] - ev, F[1] - ew
    d = math.hypot(qv, qw)
    a = (link.EG * link.EG - L * L + d * d) / (2.0 * d)
    h2 = link.EG * link.EG - a * a
    if h2 < 0.0:
        raise ValueError(f"the four-bar does not assemble at rocker angle {rocker!r} rad")
    h = math.sqrt(h2)
    ux, uy = qv / d, qw / d
    # side of the line E->F of the parallelogram's G: E->G_par = F - D, its cross with E->F
    pv, pw = F[0] - dv, F[1] - dw
    side = 1.0 if ux * pw - uy * pv >= 0.0 else -1.0
    G = (ev + a * ux - side * h * uy, ew + a * uy + side * h * ux)
    bar = lk.wrap_near(math.atan2(G[1] - ew, G[0] - ev), rocker)
    fv, fw = F[0] - G[0], F[1] - G[1]
    rv, rw = dv - ev, dw - ew
    turn = math.atan2(rv * fw - rw * fv, rv * fv + rw * fw)
    return FourBarPose(rocker, bar, turn, F, G, _tip(link, G, turn))


def _tip(link: lk.Linkage, G, turn: float) -> tuple[float, float]:
    """H = G + R(ζ) |GH| (-sin 5°, -cos 5°), (v, w) m."""
    ov = -link.GH * math.sin(link.foot_angle)
    ow = -link.GH * math.cos(link.foot_angle)
    c, s = math.cos(turn), math.sin(turn)
    return (G[0] + c * ov - s * ow, G[1] + s * ov + c * ow)


def tip(link: lk.Linkage, knee: float) -> tuple[float, float]:
    """Tip H (v, w) in m for knee angle θ (rad): eqs. 3–5, then :func:`pose`."""
    return pose(link, float(lk.arm_angle(link, knee))).H
