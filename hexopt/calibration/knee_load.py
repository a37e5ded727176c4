r"""The knee torque a planned calibration pose asks of each stance knee servo, from the model.

The fit models each knee servo as a linear torsion spring (:mod:`hexopt.calibration.observation`:
the compliance κ). A real analog servo is one only below its stall torque: beyond it the
amplifier is at full drive and holds no more. Where the knee's lever on the foot (the tip's
height per knee angle, dh/dθ) grows as the knee gives way — towards full extension — a knee
pushed to stall keeps sagging, its load growing with the sag, until the other feet take it
up: the pose is then far from anything the fit's linear compliance predicts. And there the
feet's friction shares the weight out unequally: as the knees extend, the tips travel along
the floor (tens of mm per radian of knee), the feet stick, and the floor holds each with up
to μ times its load, which the knee carries through the tip's horizontal lever — more on some
knees, less on others. Measured on the as-built twin of a builder's 56 mm thigh (knees at
74 % of stall at the stance), in the fully extended pose: four knees at stall (the rear two
at 0.4), sagged by 10–15° instead of ~5°, that pose's pitch 26σ off the fit; the same pose at
5 % of the stroke still had them at stall (rms 2.5σ); at 19 % none collapsed (1.1σ); with
the floor's friction at 0.3 instead of 1, the fully extended pose held (0.8σ). The plan
(:func:`hexopt.calibration.plan.plan`) keeps every pose's knees where this cannot happen
(:func:`within_limits`).

Per stance knee ``i`` of a pose (knee θ_i; its foot's share N_i of the weight along up, N,
:func:`hexopt.robot.statics.support_loads`: equal vertical compliance)::

    τ_i = N_i · |∂(tip·up)/∂θ|                          at θ_i + s_i,   s_i = τ_i / k
    τ̂_i = N_i · (|∂(tip·up)/∂θ| + μ |∂tip_h/∂θ|)       at θ_i + s_i    (the worst share)
    G_i = lever(θ_i + s_i + b) / lever(θ_i + s_i) − 1                    (the lever's growth)

k the servo's closed-loop stiffness, stall torque / b, b =
:data:`hexopt.calibration.estimate.PROPORTIONAL_BAND_RAD` (the sag at stall); ``tip_h`` the
tip's motion along the floor; μ :data:`FOOT_FRICTION`; G_i how much the lever grows while the
knee gives way by one more band, as it does once at stall. A pose is within the limits when
every τ_i stays within :data:`MAX_KNEE_LOAD_FRACTION` of stall and, where G_i exceeds
:data:`COLLAPSE_GROWTH`, every τ̂_i within :data:`COLLAPSE_LOAD_FRACTION`.

Frames and units: body frame, m, rad, N, N·m at the servo shaft. NumPy floats only.
"""

from __future__ import annotations

import math

import numpy as np

from hexopt.robot import kinematics as kin
from hexopt.robot import statics

#: The largest equal-share knee torque a planned pose may ask of a stance knee, a fraction of
#: the model's stall torque. [assumed] 0.8: the stance of a robot whose knees carry more has no
#: room for the tilted poses' load shifts.
MAX_KNEE_LOAD_FRACTION = 0.8
#: Where the knee's lever grows by more than this over one proportional band of sag (a knee at
#: stall gives way and loads itself further), the pose's worst-share torque must stay within
#: :data:`COLLAPSE_LOAD_FRACTION`. [assumed] 5 %: the growth on the reference linkage is 28 % at
#: full extension, 10 % at 13 % of the stroke, 4 % at 20 %; measured on the as-built twin, the
#: 56 mm thigh's level pose at 13 % of the stroke still had knees at stall on builds 1 and 3
#: (that pose 4–8σ off the fit), at 19 % it fitted on builds 0–5 and 21 (0.9–1.3σ).
COLLAPSE_GROWTH = 0.05
#: The worst-share torque allowed where the lever grows, a fraction of stall. [assumed] 0.75: a
#: quarter kept for what the prediction leaves out — the legs' own weight (the twin's add 15 % to
#: the model's ``mass_kg``), the centre of mass's offset and the feet's heights as built.
#: Measured on the as-built twin: the reference linkage's fully extended pose (0.70 predicted)
#: held with every knee at or below 0.68 of stall (builds 0–4); the 56 mm thigh's (0.80) and its pose at 5 %
#: of the stroke (0.85) had knees at stall.
COLLAPSE_LOAD_FRACTION = 0.75
#: Foot/floor friction coefficient μ. [assumed] 1.0: rubber feet on a workshop floor (the
#: twin's, :class:`hexopt.sim.config.TwinConfig` ``friction``).
FOOT_FRICTION = 1.0
#: Fixed-point iterations of the sag (each changes the lever by well under 1 % after three).
SAG_ITERATIONS = 6
_STEP = 1e-6  # rad, central difference of the tip


def _lever(model, name: str, knee: float, hip: float, up: np.ndarray) -> tuple[float, float]:
    """(∂(tip·up)/∂θ, |∂tip/∂θ along the floor|) of leg ``name`` at (knee, hip), m/rad (the
    first signed: > 0 when the tip rises towards the body as θ grows)."""
    d = (np.asarray(kin.foot_position(model, name, knee + _STEP, hip))
         - np.asarray(kin.foot_position(model, name, knee - _STEP, hip))) / (2 * _STEP)
    vertical = float(d @ up)
    return vertical, float(np.linalg.norm(d - vertical * up))


def _band() -> float:
    from hexopt.calibration.estimate import PROPORTIONAL_BAND_RAD

    return PROPORTIONAL_BAND_RAD


def knee_loads(model, knees, hips, up=(0.0, 0.0, 1.0), support=None):
    """(τ, τ̂, G), each (6,): every stance knee's equal-share and worst-share holding torque at
    its sagged angle, N·m at the shaft, and its lever's growth over one more band of sag (module
    doc); 0 for a lifted leg.

    Parameters
    ----------
    knees, hips : array_like, shape (6,)
        The commanded pose, rad (``model.leg_names`` order).
    up : array_like, shape (3,)
        Gravity-up in the body frame (the pose's foot plane's normal, :func:`plane_up`).
    support : sequence of 6 bool, optional
        The feet on the ground (default all).
    """
    u = np.asarray(up, float) / np.linalg.norm(up)
    knees, hips = np.asarray(knees, float), np.asarray(hips, float)
    support = np.ones(len(knees), bool) if support is None else np.asarray(support, bool)
    band = _band()
    stiffness = model.stall_torque / band
    loads = statics.support_loads(model, knees, hips, u, support)
    tau, worst, growth = (np.zeros(len(knees)) for _ in range(3))
    for i, name in enumerate(model.leg_names):
        if not support[i]:
            continue
        lo, hi = model.knee_limits(name)
        sign = 1.0 if _lever(model, name, knees[i], hips[i], u)[0] > 0 else -1.0
        knee = knees[i]
        for _ in range(SAG_ITERATIONS):
            vertical, along = _lever(model, name, knee, hips[i], u)
            tau[i] = loads[i] * abs(vertical)
            knee = min(max(knees[i] + sign * tau[i] / stiffness, lo), hi)
        worst[i] = loads[i] * (abs(vertical) + FOOT_FRICTION * along)
        further = min(max(knee + sign * band, lo), hi)
        growth[i] = abs(_lever(model, name, further, hips[i], u)[0]) / abs(vertical) - 1.0
    return tau, worst, growth


def within_limits(model, knees, hips, up=(0.0, 0.0, 1.0), support=None) -> tuple[bool, float]:
    """(whether the pose keeps every stance knee within the limits of the module doc, the most
    loaded knee's equal-share torque over the model's stall torque)."""
    tau, worst, growth = knee_loads(model, knees, hips, up, support)
    frac, worst_frac = tau / model.stall_torque, worst / model.stall_torque
    collapsing = growth > COLLAPSE_GROWTH
    ok = bool(np.all(frac <= MAX_KNEE_LOAD_FRACTION)
              and np.all(worst_frac[collapsing] <= COLLAPSE_LOAD_FRACTION))
    return ok, float(frac.max())


def plane_up(tilt_x: float, tilt_y: float) -> np.ndarray:
    """Gravity-up in the body frame of a robot whose feet stand on a level floor on the plan's
    plane tilted by (tilt_x, tilt_y) rad (:func:`hexopt.calibration.plan.plan`): the plane's
    unit normal."""
    n = np.array([math.tan(tilt_x), math.tan(tilt_y), 1.0])
    return n / np.linalg.norm(n)
