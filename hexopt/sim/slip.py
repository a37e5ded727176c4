"""Foot slip of the stance feet on the twin, while legs step (ground truth, for reporting).

:meth:`hexopt.sim.Twin.max_foot_slip` measures all six feet from one reference, which a swing
foot leaves by design. :class:`StanceSlip` measures each foot only while it stands: a foot's
reference is where it stood when the meter started, or where it landed after a step; from a
lift to its landing it is not counted. Slip is the displacement along the ground plane (the
normal component removed), sampled after every clock advance (the drivers advance in ~10 ms
steps, the physics in 1 ms: a slip that comes and goes within one advance is missed, a lasting
one is not).

Slip is measured per stretch: from the meter's start to the first step, then from the start of
each step (:meth:`StanceSlip.begin_step` re-references every stance foot) — what the stance
feet slid during that step (or during the levelling after the last one); the meter's overall
figure is the largest over the stretches, not their sum.

Per stance (walking): each foot's largest slip from its landing (or the meter's start) to its
next lift is kept in :attr:`StanceSlip.stances` when it lifts, one entry per stance: the
per-stride figure ``hexopt walk`` reports (median and max).

The slip is measured along the ground under each foot: on a plane its normal, on a terrain
(:mod:`hexopt.sim.terrain`) the normal at the foot (``twin.ground_normals_at``).
"""

from __future__ import annotations

import numpy as np


class StanceSlip:
    """Slip of the feet in stance, m, on ``twin`` (subscribes to its clock until :meth:`close`).

    Parameters
    ----------
    twin : hexopt.sim.Twin
    """

    def __init__(self, twin):
        self.twin = twin
        self.stance = np.ones(len(twin.model.legs), dtype=bool)
        self._ref = self._on_ground()
        self.max_slip = 0.0
        self._step_max = 0.0
        self._leg_max = np.zeros(len(twin.model.legs))
        #: (leg index, largest slip m) of every finished stance, in the order the feet lifted.
        self.stances: list[tuple[int, float]] = []
        twin.clock.subscribe(self._on_advance)

    def _on_ground(self) -> np.ndarray:
        return self.twin.foot_positions_world()

    def _slips(self) -> np.ndarray:
        now = self._on_ground()
        d = now - self._ref
        normals = getattr(self.twin, "ground_normals_at", None)
        if normals is None:
            n = self.twin.ground_normal()
            d = d - np.outer(d @ n, n)
        else:
            n = normals(now)
            d = d - (d * n).sum(axis=1)[:, None] * n
        return np.sqrt((d * d).sum(axis=1))

    def _on_advance(self, _t_old, _t_new):
        all_ = self._slips()
        self._leg_max = np.where(self.stance, np.maximum(self._leg_max, all_), 0.0)
        s = all_[self.stance]
        if s.size:
            m = float(s.max())
            self.max_slip = max(self.max_slip, m)
            self._step_max = max(self._step_max, m)

    def begin_step(self) -> None:
        """Start a step: every stance foot measured from where it is now, and the step's own
        maximum (:meth:`step_slip`) from zero (:meth:`__call__` keeps the largest of all)."""
        self._ref = self._on_ground()
        self._step_max = 0.0
        self._leg_max[:] = 0.0

    def restart(self) -> None:
        """Start afresh (a walk's first tick): every stance foot measured from where it is
        now, :attr:`stances` emptied."""
        self.begin_step()
        self.stances.clear()

    def lift(self, i: int) -> None:
        """Foot ``i`` leaves the ground: not counted until it lands; its stance's slip goes to
        :attr:`stances`."""
        if self.stance[i]:
            self.stances.append((int(i), float(self._leg_max[i])))
        self.stance[i] = False

    def land(self, i: int) -> None:
        """Foot ``i`` stands again: measured from where it is now."""
        self._ref[i] = self._on_ground()[i]
        self.stance[i] = True
        self._leg_max[i] = 0.0

    def step_slip(self) -> float:
        """Largest stance-foot slip since :meth:`begin_step`, m."""
        return self._step_max

    def __call__(self) -> float:
        """Largest stance-foot slip since the meter started, m."""
        return self.max_slip

    def close(self) -> None:
        try:
            self.twin.clock.unsubscribe(self._on_advance)
        except ValueError:
            pass
