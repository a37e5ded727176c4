"""The joint probes of a 3-DOF robot before "beyond reach": the pure part (the runner's shell is
:func:`hexopt.loop.probe.probe_legs`).

A probe turns one leg's femur by a small step down and then up from where it stands, the
other seventeen joints where they are, and compares the body's turn between the two with the
turn predicted between them. The femur because it carries the foot's height (on the Freenove
robot's stance 2° of femur is 3.6 mm of foot height; the tibia's turn moves the foot mostly
outward, the coxa's sideways: turns of the body too small to judge, or none; a tibia turned
far enough to lift the corner pushes its foot along the ground, and the verdict is noise:
``python -m hexopt.bench.joint_probe``, docs/faults.md). Down and up,
judged on the pair, because six feet on stiff servos stand statically indeterminate: a foot
pushed down and back does not leave the body where it was (on the as-drawn twin at 38° the
previous leg's return left up to 0.25° of turn, the size of a probe's own), so each leg is
judged on its own two poses, measured one after the other, not against a reference taken
before the probes.

The prediction: the body turns with the plane of the six feet (body frame): gravity-up turns by
the smallest rotation taking the feet's plane normal before the probe onto the one after (the
turn :func:`hexopt.levelling.guard.guard` gives a pose), which is what six equally stiff feet do.
A femur whose pair turns the body by less than a fraction of that did not move (or its foot
is off the ground, or the leg slipped).
"""

from __future__ import annotations

import numpy as np

from hexopt.levelling.response import tilt_vector
from hexopt.levelling.serial_path import feet_of
from hexopt.robot import tilt


def probe_pose(model, joints, leg: int, step: float, joint: str = "femur") -> tuple[np.ndarray, np.ndarray]:
    """The joints (6, 3), rad, with leg ``leg``'s ``joint`` (a name of ``model.joint_names``)
    turned by ``step`` rad (the rest as in ``joints``), and how far that moves its foot (3,), m,
    body frame."""
    q = np.array(joints, float)
    before = feet_of(model, q)[leg]
    q[leg, model.joint_names.index(joint)] += step
    return q, feet_of(model, q)[leg] - before


def down_step(model, joints, leg: int, step: float, joint: str = "femur") -> float:
    """``step`` (> 0, rad) signed so that ``joint``'s turn moves leg ``leg``'s foot down
    (body z)."""
    _, moved = probe_pose(model, joints, leg, step, joint)
    return float(step if moved[2] < 0 else -step)


def predicted_up(model, joints_before, joints_after, up_before) -> np.ndarray:
    """Gravity-up (body frame) after the pose moves from ``joints_before`` to ``joints_after``,
    from ``up_before``: turned as the feet's plane (module doc)."""
    n0 = tilt.fit_plane(feet_of(model, joints_before))[0]
    n1 = tilt.fit_plane(feet_of(model, joints_after))[0]
    return tilt.rotation_between(n0, n1) @ tilt.unit(up_before)


def turn_along(up_a, up_b, predicted_a, predicted_b) -> tuple[float, float, float]:
    """(the measured turn from ``up_a`` to ``up_b`` along the predicted one from
    ``predicted_a`` to ``predicted_b``, rad; the predicted turn's size, rad; the fraction made):
    the tilt 2-vectors' changes (:func:`tilt_vector`); a prediction of zero counts as made."""
    want = tilt_vector(predicted_b) - tilt_vector(predicted_a)
    size = float(np.linalg.norm(want))
    if size == 0.0:
        return 0.0, 0.0, 1.0
    along = float((tilt_vector(up_b) - tilt_vector(up_a)) @ want) / size
    return along, size, along / size
