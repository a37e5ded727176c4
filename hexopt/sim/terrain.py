r"""Ground that is not one plane: ``--terrain ramp``, flat ground that turns into the slope.

World frame (z up), the robot placed at the origin facing world +x (:mod:`hexopt.sim.mjcf`).
The robot walks along the world direction ``u`` (its heading at the start); ``s = p · u`` is
the distance along it, ``q = p · v`` (``v`` = z × u) the distance across it. The full slope
of inclination ``i`` rises along the world direction ``d`` (its uphill direction: the body
faces ``yaw`` counter-clockwise from it), at angle ``α`` from ``u``. The ground::

    z(s, q) = tan i · (cos α · G(s) + sin α · w(s) · q)

    w(s) = 0 for s < flat, 1 beyond flat + transition, linear in between (the slope's
           share, so the slope along u grows linearly over the transition: no kink)
    G(s) = ∫₀ˢ w        (= s − flat − transition/2 on the full slope)

Flat for the first ``flat_m`` (0.3 m), the full plane slope beyond ``flat_m +
transition_m`` (0.2 m more), and in between a smooth blend. Walking up or down (α = 0, π)
the transition is a cylinder bend of radius transition / i (2.3 m at 5°); walking across (α
= ±90°) it is a twist: the ground's tilt across the robot grows by i over 0.2 m, so the
robot's six feet never share one plane while it crosses (over its 0.27 m length the tilt
changes by up to 6.8° at 5°): a harder test than the bend.

The twin gets it as a MuJoCo height field (``hfield``): a grid of :data:`GRID_M` spacing,
triangulated by MuJoCo, over a square of ``2 half_size_m`` centred on the walk's middle.
Heights and normals for the ground truth (foot slip along the ground) come from the same
function, not from the grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Height-field grid spacing, m (the surface between grid points is MuJoCo's triangles: on
#: the 2.3 m bend the chord error is h²/(8R) ≈ 1.4 µm; on the twist ~1e-5 m).
GRID_M = 0.005


@dataclass(frozen=True)
class Ramp:
    """Flat ground, then the slope (module doc).

    Attributes
    ----------
    inclination : float
        The full slope, rad.
    uphill : tuple of 2 float
        Uphill direction of the full slope, world x-y, unit.
    along : tuple of 2 float
        The walking direction ``u``, world x-y, unit.
    flat_m, transition_m : float
    half_size_m : float
        Half the side of the square the height field covers, m.
    """

    inclination: float
    uphill: tuple
    along: tuple
    flat_m: float = 0.3
    transition_m: float = 0.2
    half_size_m: float = 1.0

    @classmethod
    def for_walk(cls, inclination: float, yaw: float, heading: float, distance_m: float, **kw) -> "Ramp":
        """The ramp for a robot facing world +x with its uphill ``yaw`` clockwise of it (the
        twin's placement: uphill at world angle −yaw) that walks ``distance_m`` at ``heading``
        (rad from its x)."""
        half = max(1.0, 0.5 * distance_m + 0.5)
        return cls(float(inclination), (math.cos(-yaw), math.sin(-yaw)),
                   (math.cos(heading), math.sin(heading)), half_size_m=half, **kw)

    def describe(self) -> str:
        return (f"ramp: {self.flat_m:g} m flat, then {self.transition_m:g} m to the full slope "
                f"{math.degrees(self.inclination):.2f} deg")

    @property
    def centre(self) -> np.ndarray:
        """Middle of the height field, world x-y: half-way along the walk."""
        return (self.half_size_m - 0.5) * np.asarray(self.along, float)

    def _sq(self, x, y):
        u = np.asarray(self.along, float)
        v = np.array([-u[1], u[0]])
        return x * u[0] + y * u[1], x * v[0] + y * v[1]

    def _parts(self, s):
        a, L = self.flat_m, self.transition_m
        w = np.clip((s - a) / L, 0.0, 1.0)
        G = np.where(s < a, 0.0, np.where(s < a + L, 0.5 * (s - a) ** 2 / L, s - a - 0.5 * L))
        dw = np.where((s > a) & (s < a + L), 1.0 / L, 0.0)
        return w, G, dw

    def _angles(self):
        u = np.asarray(self.along, float)
        d = np.asarray(self.uphill, float)
        return math.tan(self.inclination), float(u @ d), float(u[0] * d[1] - u[1] * d[0])

    def height(self, x, y):
        """Ground height z at world (x, y), m (arrays broadcast)."""
        s, q = self._sq(np.asarray(x, float), np.asarray(y, float))
        w, G, _ = self._parts(s)
        t, ca, sa = self._angles()
        return t * (ca * G + sa * w * q)

    def normals(self, points) -> np.ndarray:
        """Unit ground normals (N, 3), world, under ``points`` (N, 3) (their x-y)."""
        P = np.atleast_2d(np.asarray(points, float))
        s, q = self._sq(P[:, 0], P[:, 1])
        w, _, dw = self._parts(s)
        t, ca, sa = self._angles()
        dz_ds = t * (ca * w + sa * dw * q)
        dz_dq = t * sa * w
        u = np.asarray(self.along, float)
        v = np.array([-u[1], u[0]])
        grad = np.outer(dz_ds, u) + np.outer(dz_dq, v)
        n = np.column_stack([-grad, np.ones(len(P))])
        return n / np.linalg.norm(n, axis=1)[:, None]

    def grid(self):
        """``(xs, ys, z)``: the height field's world grid (rows along y, as MuJoCo reads
        ``hfield`` data: row 0 at −y) and heights, m."""
        n = int(round(2 * self.half_size_m / GRID_M)) + 1
        cx, cy = self.centre
        xs = cx + np.linspace(-self.half_size_m, self.half_size_m, n)
        ys = cy + np.linspace(-self.half_size_m, self.half_size_m, n)
        X, Y = np.meshgrid(xs, ys)
        return xs, ys, self.height(X, Y)

    def mjcf(self, geom_attrs: str) -> tuple[str, str, np.ndarray]:
        """``(asset, geom, data)``: the ``<hfield>`` asset, the ``<geom>`` (with
        ``geom_attrs``: contact settings) and the normalised elevation data to load into
        ``model.hfield_data`` (row-major, [0, 1]; MuJoCo scales it by the asset's size)."""
        _, _, z = self.grid()
        lo, hi = float(z.min()), float(z.max())
        span = max(hi - lo, 1e-6)
        n = z.shape[0]
        cx, cy = self.centre
        asset = (f'<hfield name="terrain" nrow="{n}" ncol="{n}" '
                 f'size="{self.half_size_m:.12g} {self.half_size_m:.12g} {span:.12g} 0.05"/>')
        geom = (f'<geom name="ground" type="hfield" hfield="terrain" pos="{cx:.12g} {cy:.12g} {lo:.12g}" '
                f'{geom_attrs}/>')
        return asset, geom, ((z - lo) / span).ravel()
