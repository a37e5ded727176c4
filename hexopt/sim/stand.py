"""A stand under the twin's body: the first step of ``hexopt calibrate`` (docs/design.md §15).

The builder rests the robot's body plate on a box narrower than the legs' reach and taller
than they hang, so that no foot touches anything and the body's own plate, not its feet,
sets how it sits; then turns it by 180° on the stand. The stand's top need not be level (the
reversal cancels its slope) but must be flat.

On the twin the stand is a box geom "stand" standing on the ground plane, centred under the
body's centre as placed (the world's origin), its top parallel to the ground (so its slope is
the twin's ``inclination`` at ``yaw``). The body is placed with its plate's underside — the
body box's bottom face, turned by the build's :attr:`~hexopt.sim.as_built.AsBuilt.plate_tilt`
— on the stand's top and drops onto it; the legs hold the pose they are given, in the air.

Idealisations (written down): the stand is rigid and its top exactly flat; the plate's
unevenness is one tilt (:attr:`~hexopt.sim.as_built.AsBuiltSpec.plate_tilt_deg`), the same
at both headings in the standard family. In the validation family the plate seats anew at
each placing (:attr:`~hexopt.sim.as_built.AsBuiltSpec.plate_reseat_deg`, :func:`reseated`):
an extra tilt about a horizontal axis, a real plate rocking onto other high spots when
turned. The stand rests on the floor's plane, not on its bumps (an uneven floor,
:class:`hexopt.sim.terrain.UnevenFloor`, tilts a real stand once; it is not moved between
the reversal's two headings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hexopt.robot import tilt
from hexopt.robot.kinematics import feet
from hexopt.sim.mjcf import quat_from_matrix


@dataclass(frozen=True)
class Stand:
    """A box under the body.

    Attributes
    ----------
    height_m : float
        From the ground to the stand's top, m.
    top_m : float
        Side of the square top, m (the README asks for about 100 mm: narrower than the feet's
        circle, wide enough that the body cannot tip off).
    """

    height_m: float
    top_m: float = 0.10

    def __post_init__(self):
        if not (self.height_m > 0 and self.top_m > 0):
            raise ValueError(f"Stand: height_m and top_m must be > 0, got {self}")

    @classmethod
    def for_model(cls, model, knees, hips, clearance_m: float = 0.03) -> "Stand":
        """A stand tall enough that, with the body on it and the legs at ``knees``, ``hips``
        (rad), the lowest foot hangs ``clearance_m`` above the ground."""
        return cls.for_feet(model, feet(model, knees, hips), clearance_m)

    @classmethod
    def for_feet(cls, model, tips, clearance_m: float = 0.03) -> "Stand":
        """A stand tall enough that, with the body on it, the lowest of ``tips`` ((6, 3), body
        frame, m: any leg kind's feet in the pose the legs hold) hangs ``clearance_m`` above
        the ground."""
        bottom = -model.body_size[2] / 2
        lowest = float(np.min(np.asarray(tips, float)[:, 2]))
        return cls(height_m=bottom - lowest + clearance_m)

    def mjcf(self, R_g, contact: str) -> str:
        """The stand's geom, world frame (``R_g``: the ground's frame, z its normal)."""
        R_g = np.asarray(R_g, float)
        half = self.height_m / 2
        pos = " ".join(f"{v:.12g}" for v in half * R_g[:, 2])
        quat = " ".join(f"{v:.12g}" for v in quat_from_matrix(R_g))
        return (f'    <geom name="stand" type="box" size="{self.top_m / 2:.12g} {self.top_m / 2:.12g} '
                f'{half:.12g}" pos="{pos}" quat="{quat}"\n          {contact}/>\n')


def reseat_tilt(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """The extra tilt (3, 3) of one placing of the plate on the stand, body frame: by an angle
    uniform in [0, ``max_deg``] (°) about a horizontal axis (body x-y) of direction uniform
    in [−π, π), two draws from ``rng`` in that order (the identity for ``max_deg`` 0)."""
    axis = rng.uniform(-math.pi, math.pi)
    angle = rng.uniform(0.0, math.radians(max_deg))
    return tilt.axis_angle([math.cos(axis), math.sin(axis), 0.0], angle)


def reseated(build, extra):
    """``build`` with its plate seated by the extra tilt ``extra`` (3, 3) on top of its own
    :attr:`~hexopt.sim.as_built.AsBuilt.plate_tilt` (``extra @ plate_tilt``: plate underside
    → body frame), for one placing on the stand; everything else the build's own. The twin
    builds its plate from ``plate_tilt`` (:mod:`hexopt.sim.mjcf`); the calibration's truth
    stays the build's (the level reference is the body frame's, not the plate's)."""
    return replace(build, plate_tilt=np.asarray(extra, float) @ build.plate_tilt)
