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

The validation family's uneven floor (:attr:`hexopt.sim.as_built.AsBuiltSpec.floor_unevenness_mm`,
:class:`UnevenFloor`, :func:`floor_for_run`) is another such ground: the twin's plane
(:class:`Plane`) or the ramp plus :class:`Bumps`, a smooth random field within ±the figure
drawn per run, the bumps' own height under each foot. The true slope stays the plane's (the
body's tilt is against gravity); the normals under the feet are the bumpy ground's. On the
5 mm grid MuJoCo's triangles stand off the smooth field by up to ~0.08 mm (its curvature, at
most 6·4 mm/(30 mm)² over a cell, times h²/8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexopt.sim.mjcf import ground_normal

#: Height-field grid spacing, m (the surface between grid points is MuJoCo's triangles: on
#: the 2.3 m bend the chord error is h²/(8R) ≈ 1.4 µm; on the twist ~1e-5 m).
GRID_M = 0.005


class _HeightField:
    """A ground given as ``height(x, y)`` over a square of ``2 half_size_m`` centred on
    ``centre``, turned into MuJoCo's height field (the grid and the ``<hfield>``)."""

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


@dataclass(frozen=True)
class Ramp(_HeightField):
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


# -- the uneven floor (the validation family's, hexopt.sim.as_built.AsBuiltSpec.floor_unevenness_mm)

#: Tag of the uneven floor's stream, ``SeedSequence([seed, FLOOR_STREAM])`` (its own, so every
#: other draw of a run stays as it was; ASCII "floor").
FLOOR_STREAM = 0x666C6F6F72
#: Spacing of the bumps' random heights, m: a foot moved by a few cm stands on another height.
BUMP_CELL_M = 0.03
#: Half the side of the square the bumps' heights are drawn over, floor frame, m (it covers a
#: height field of ``half_size_m`` 1 m turned by any yaw and shifted by a hand's spot).
BUMP_HALF_M = 1.5
#: Half the side of the uneven floor's height field on the twin's plane, about the robot, m:
#: a walk of the command line's default 1 m in any direction stays on it.
PLANE_FLOOR_HALF_M = 1.5


@dataclass(frozen=True)
class Plane(_HeightField):
    """The twin's plane slope as a height field: through the world's origin, its normal
    :func:`hexopt.sim.mjcf.ground_normal` ``(inclination, yaw)``.

    Attributes
    ----------
    inclination, yaw : float
        As :class:`hexopt.sim.Twin`'s, rad.
    half_size_m : float
        Half the side of the square the height field covers, m.
    centre_xy : tuple of 2 float
        Its middle, world x-y, m.

    Given to the twin as its ``terrain``, it is the plane geom itself unless the floor is
    uneven (:func:`floor_for_run`): a walk can always pass :meth:`for_walk`.
    """

    inclination: float
    yaw: float
    half_size_m: float = 1.0
    centre_xy: tuple = (0.0, 0.0)

    @classmethod
    def for_walk(cls, inclination: float, yaw: float, heading: float, distance_m: float) -> "Plane":
        """The plane under a walk of ``distance_m`` at ``heading`` (rad from the robot's x),
        covered as :meth:`Ramp.for_walk` covers its ramp."""
        half = max(1.0, 0.5 * distance_m + 0.5)
        return cls(float(inclination), float(yaw), half,
                   ((half - 0.5) * math.cos(heading), (half - 0.5) * math.sin(heading)))

    @property
    def normal(self) -> np.ndarray:
        """The plane's unit normal, world."""
        return ground_normal(self.inclination, self.yaw)

    @property
    def centre(self) -> np.ndarray:
        return np.asarray(self.centre_xy, float)

    def describe(self) -> str:
        return f"plane: {math.degrees(self.inclination):.2f} deg"

    def height(self, x, y):
        """Height z of the plane at world (x, y), m (arrays broadcast)."""
        n = self.normal
        return -(n[0] * np.asarray(x, float) + n[1] * np.asarray(y, float)) / n[2]

    def normals(self, points) -> np.ndarray:
        """The plane's normal (N, 3) under each of ``points`` (N, 3)."""
        return np.tile(self.normal, (len(np.atleast_2d(points)), 1))


@dataclass(frozen=True, eq=False)
class Bumps:
    """A smooth random height field bounded by the largest of its drawn heights, floor frame.

    Heights drawn uniformly on a square grid of ``cell_m`` spacing, blended between the four
    nodes around a point with smooth-step weights ``s(t) = 3t² − 2t³`` (a convex blend, so
    never beyond the nodes' bounds; continuous slope, no kinks for a foot to catch on).
    Beyond the grid the edge's heights hold.

    Attributes
    ----------
    heights : numpy.ndarray, shape (2n + 1, 2n + 1)
        The nodes' heights, m: ``heights[j, i]`` at floor point ``((i − n) cell_m, (j − n) cell_m)``.
    cell_m : float
    """

    heights: np.ndarray
    cell_m: float = BUMP_CELL_M

    @classmethod
    def draw(cls, rng: np.random.Generator, amplitude_m: float, half_m: float = BUMP_HALF_M,
             cell_m: float = BUMP_CELL_M) -> "Bumps":
        """Heights uniform in ±``amplitude_m`` (m) on the nodes covering ±``half_m`` (m)."""
        n = int(math.ceil(half_m / cell_m))
        h = rng.uniform(-amplitude_m, amplitude_m, (2 * n + 1, 2 * n + 1))
        h.setflags(write=False)
        return cls(h, float(cell_m))

    def _weights(self, f):
        """(node index, smooth-step weight, its derivative per m, inside) along one axis."""
        last = self.heights.shape[0] - 1
        u = np.asarray(f, float) / self.cell_m + last // 2
        inside = (u >= 0) & (u <= last)
        u = np.clip(u, 0, last)
        i = np.minimum(np.floor(u), last - 1).astype(int)
        t = u - i
        return i, t * t * (3 - 2 * t), np.where(inside, 6 * t * (1 - t) / self.cell_m, 0.0)

    def at(self, fx, fy, gradient: bool = False):
        """The bumps' height at floor (fx, fy), m; with ``gradient``: (height, d/dfx, d/dfy)."""
        i, sx, dx = self._weights(fx)
        j, sy, dy = self._weights(fy)
        H = self.heights
        h00, h10, h01, h11 = H[j, i], H[j, i + 1], H[j + 1, i], H[j + 1, i + 1]
        lo = h00 + sx * (h10 - h00)
        hi = h01 + sx * (h11 - h01)
        z = lo + sy * (hi - lo)
        if not gradient:
            return z
        gx = dx * ((h10 - h00) + sy * ((h11 - h01) - (h10 - h00)))
        return z, gx, dy * (hi - lo)


@dataclass(frozen=True, eq=False)
class UnevenFloor(_HeightField):
    """A ground ``base`` (:class:`Plane` or :class:`Ramp`) plus :class:`Bumps` on it.

    The bumps are the floor's own, in its frame: a world point ``p`` (x-y) lies over floor point
    ``f = spot + Rz(yaw) p``, so the robot, placed at the world's origin facing +x, stands
    over floor point ``spot`` with the floor's x axis ``yaw`` counter-clockwise of its own
    heading. For the twin's plane (uphill at world angle −yaw) the floor's x is its uphill:
    turning the robot on the same floor is the same bumps at another ``yaw``, setting it down
    elsewhere another ``spot`` (:meth:`placed`). The bumps are vertical: the height over the
    base is ``bumps.at(f)``.

    Attributes
    ----------
    base : Plane or Ramp
    bumps : Bumps
    yaw : float
        rad.
    spot : tuple of 2 float
        Floor point under the world's origin, m.
    """

    base: object
    bumps: Bumps
    yaw: float
    spot: tuple = (0.0, 0.0)

    def placed(self, base, yaw: float, spot=(0.0, 0.0)) -> "UnevenFloor":
        """The same bumps under a robot placed anew: on ``base``, at ``yaw`` (rad), over ``spot`` (m)."""
        return UnevenFloor(base, self.bumps, float(yaw), (float(spot[0]), float(spot[1])))

    @property
    def half_size_m(self) -> float:
        return self.base.half_size_m

    @property
    def centre(self) -> np.ndarray:
        return self.base.centre

    def describe(self) -> str:
        a = 1e3 * float(np.abs(self.bumps.heights).max())
        return f"{self.base.describe()}, uneven by up to {a:.2g} mm"

    def _floor_xy(self, x, y):
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        x, y = np.asarray(x, float), np.asarray(y, float)
        return self.spot[0] + c * x - s * y, self.spot[1] + s * x + c * y

    def bump(self, x, y):
        """The bumps' height over the base at world (x, y), m (arrays broadcast)."""
        return self.bumps.at(*self._floor_xy(x, y))

    def height(self, x, y):
        """Ground height z at world (x, y), m: the base's plus the bumps'."""
        return self.base.height(x, y) + self.bump(x, y)

    def normals(self, points) -> np.ndarray:
        """Unit ground normals (N, 3), world, under ``points`` (N, 3) (their x-y): the base's
        slope plus the bumps'."""
        P = np.atleast_2d(np.asarray(points, float))
        nb = self.base.normals(P)
        _, gfx, gfy = self.bumps.at(*self._floor_xy(P[:, 0], P[:, 1]), gradient=True)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        gx = -nb[:, 0] / nb[:, 2] + c * gfx + s * gfy  # d/dx = (df/dx)ᵀ ∇_f
        gy = -nb[:, 1] / nb[:, 2] - s * gfx + c * gfy
        n = np.column_stack([-gx, -gy, np.ones(len(P))])
        return n / np.linalg.norm(n, axis=1)[:, None]


def floor_for_run(terrain, build, seed, inclination: float, yaw: float, ground_motion=None):
    """The ground a twin run stands on: ``terrain`` as given (a :class:`Plane`: None, the
    twin's plane geom), unless the robot's family has an uneven floor
    (``build.spec.floor_unevenness_mm`` > 0) and ``terrain`` is not one already: then
    :class:`UnevenFloor` on ``terrain`` (a :class:`Ramp` or :class:`Plane`) or on the twin's
    plane (:data:`PLANE_FLOOR_HALF_M` about the origin), its bumps from
    ``SeedSequence([seed, build_seed, FLOOR_STREAM])`` (``seed`` the run seed: each robot its
    own floor, :func:`hexopt.sim.as_built.seed_key`).

    Raises
    ------
    ValueError
        An uneven floor with a ``ground_motion`` (the turning ground is a rigid slab).
    """
    amplitude = 0.0 if build is None else 1e-3 * build.spec.floor_unevenness_mm
    if amplitude <= 0 or isinstance(terrain, UnevenFloor):
        return None if isinstance(terrain, Plane) else terrain
    if ground_motion is not None:
        raise ValueError("a moving ground is a flat slab: it cannot be the uneven floor of "
                         f"floor_unevenness_mm = {build.spec.floor_unevenness_mm:g}")
    base = Plane(float(inclination), float(yaw), PLANE_FLOOR_HALF_M) if terrain is None else terrain
    half = float(np.linalg.norm(base.centre)) + math.sqrt(2.0) * base.half_size_m + BUMP_CELL_M
    from hexopt.sim.as_built import seed_key

    rng = np.random.default_rng(np.random.SeedSequence(
        None if seed is None else [*seed_key(seed, build.build_seed), FLOOR_STREAM]))
    return UnevenFloor(base, Bumps.draw(rng, amplitude, max(half, BUMP_HALF_M)), float(yaw))
