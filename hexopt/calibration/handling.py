"""What the builder's hands add to the calibration's uncertainty: the turns between the
reversal's headings and the plate's seat on the stand.

The fit (:func:`hexopt.calibration.estimate.estimate`) takes every placement's heading as
exactly the plan's (0° or 180°) and the plate as seated the same way on every placing. A
person turns the robot by eye, and a plate set down on a stand seats a little differently each
time. Neither is a parameter the data could pin: with two headings, a turn that is not quite
180° reads like a floor that sloped another way, and a re-seat like noise on one placing. Both
move the estimate, though — a turn error ε on a stand whose top slopes by s leaves the level
reference about s·ε/2 off, across the slope (0.04° for the calibration floor's 0.5° and a 10°
turn) — so the stated σ carries them: each is a nuisance with a known spread, propagated
through the fit at its solution (first order, as the fit's own covariance is):

    δθ = −C Jᵀ δr,   C = (Jᵀ J)⁻¹,   Cov_handling = C Jᵀ D Dᵀ J C

where J is the fit's whitened Jacobian (measurement rows), and D's columns the whitened
residuals' change for a 1σ nuisance: one per placement for its heading, two per stand placing
for its plate's seat (about body x and y). A turn common to every placement only rotates the
floor's and the stand's slopes, and the propagation leaves it there.

Pure NumPy: the heading's effect on each reading comes in as numbers (``heading_columns``).
"""

from __future__ import annotations

import math

import numpy as np

#: How far a builder's turn of the robot between placements is from the plan's heading, ± rad,
#: uniform. [assumed] 10°: turned by eye, against a mark on the floor.
HAND_TURN_TOLERANCE_RAD = math.radians(10.0)
#: How differently the body plate seats on the stand at each placing, at most, rad: an angle
#: uniform in [0, it] about a horizontal axis of any direction. [assumed] 0.03°: a plate that
#: rocks on a burr or a grain of dust.
PLATE_RESEAT_TOLERANCE_RAD = math.radians(0.03)


def turn_sigma(tolerance: float = HAND_TURN_TOLERANCE_RAD) -> float:
    """1σ of one placement's heading error, rad (uniform in ± ``tolerance``)."""
    return tolerance / math.sqrt(3.0)


def reseat_sigma(tolerance: float = PLATE_RESEAT_TOLERANCE_RAD) -> float:
    """1σ of one placing's plate seat about each horizontal axis, rad: an angle uniform in
    [0, ``tolerance``] (mean square tolerance² / 3) about an axis of uniform direction (half
    of it on each axis)."""
    return tolerance / math.sqrt(6.0)


def placements(measurements) -> list[tuple[int, ...]]:
    """The measurements' placements, as index tuples: runs of consecutive measurements at one
    heading, all on the stand or all on the feet (each change is the builder setting the robot
    down again)."""
    out, key = [], None
    for i, m in enumerate(measurements):
        k = (bool(m.on_stand), float(m.heading))
        if k != key:
            out.append([])
            key = k
        out[-1].append(i)
    return [tuple(p) for p in out]


def nuisance_columns(measurements, J_meas, plate: slice, heading_columns,
                     turn: float | None = None, reseat: float | None = None) -> np.ndarray:
    """D (2 n, k): the whitened residuals' change for a 1σ of each nuisance.

    Parameters
    ----------
    measurements : sequence
        The fit's measurements (``on_stand``, ``heading``), n of them.
    J_meas : numpy.ndarray, shape (2 n, p)
        The fit's whitened Jacobian, its measurement rows (two per measurement).
    plate : slice
        Where the parameters keep the plate's tilt (its two columns of ``J_meas`` are what a
        re-seat does to a stand reading).
    heading_columns : numpy.ndarray, shape (2 n,)
        Each residual's change per rad of its own measurement's heading (whitened).
    turn, reseat : float, optional
        1σ of a placement's heading error and of a placing's seat per axis, rad (default
        :func:`turn_sigma`, :func:`reseat_sigma`).
    """
    turn = turn_sigma() if turn is None else turn
    reseat = reseat_sigma() if reseat is None else reseat
    rows = 2 * len(measurements)
    h = np.asarray(heading_columns, float)
    cols = []
    for p in placements(measurements):
        idx = np.ravel([[2 * i, 2 * i + 1] for i in p])
        col = np.zeros(rows)
        col[idx] = turn * h[idx]
        cols.append(col)
        if measurements[p[0]].on_stand:
            for a in range(2):
                col = np.zeros(rows)
                col[idx] = reseat * J_meas[idx, plate.start + a]
                cols.append(col)
    return np.array(cols).T if cols else np.zeros((rows, 0))


def propagated(cov, J_meas, D) -> np.ndarray:
    """The parameters' covariance from the nuisances ``D`` (:func:`nuisance_columns`) through
    a fit of covariance ``cov`` and measurement Jacobian ``J_meas``: ``C Jᵀ D Dᵀ J C``."""
    G = np.asarray(cov) @ np.asarray(J_meas).T @ np.asarray(D)
    return G @ G.T


def level_line(est, level: slice, stand: slice) -> str:
    """One line for ``hexopt calibrate``: the hands' part of the level reference's stated 1σ
    (deg, roll / pitch, in quadrature within it) and the slope of the stand's top the fit found
    (``est`` an :class:`~hexopt.calibration.estimate.Estimate`; ``level``, ``stand`` the
    layout's slices): what a stand set level would take away."""
    hand = np.degrees(np.sqrt(np.maximum(np.diag(est.handling)[level], 0.0)))
    slope = math.degrees(math.hypot(*(float(v) for v in est.theta[stand])))
    return (f"of that 1 sigma, a person's turns and the plate's seat: {hand[0]:.4f} / {hand[1]:.4f} deg "
            f"(the stand's top slopes {slope:.2f} deg: on a stand set level the turns matter less)")
