"""The design space: model-file keys varied over ranges, and the candidates drawn from it.

A varied key is written as its TOML path, with an index for one element of an array
(``linkage.EG_mm``, ``linkage.E_mm[1]``, ``legs.knee_limits_deg[0]``, ``legs.LF.hip_mm[0]``).
A key under ``legs.`` (or a per-leg table such as ``stance.hip_deg``) that names no leg sets
every leg alike — and where the legs' values are mirror images (``hip_mm[1]`` is +88.5 mm on
the left, −88.5 mm on the right; a front leg's splay is −15°, a rear leg's +15°), it sets each
leg's magnitude and keeps its sign, so a symmetric robot stays symmetric; a zero stays zero.

The model's ties hold while a key varies, so that every candidate is a file that loads and
describes one mechanism (docs/design-exploration.md "Ties"):

- the parallelogram DFGE: ``FD_mm`` follows ``EG_mm``;
- the rocker D-I-C keeps its bend: varying ``DC_mm`` scales ``IC_mm`` and ``ID_mm``;
- D sits on the foot's line: ``D_mm`` = E + |DE| (sin lean, cos lean), re-derived when
  ``E_mm`` or ``foot_angle_deg`` varies (|DE| as in the base file);
- a knee's pulse limits follow its joint limits with the base file's margins in µs.

Keys that are derived (``FD_mm``, ``D_mm``, ``IC_mm``, ``ID_mm``) cannot be varied themselves.

A model with 3-DOF serial legs (``[legs] kind = "serial-3dof"``) varies its own keys
(``linkage.coxa_mm``, ``linkage.femur_mm``, ``linkage.tibia_mm``, ``legs.mount_mm[0]``,
``legs.femur_limits_deg[0]``, ``stance.tibia_deg``, ...) with the same rules; it has no linkage
ties, and its joints' pulse limits follow their joint limits as a knee's do. A key of the other
leg kind is refused naming the keys this kind varies (:data:`KIND_KEYS`).
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass

import numpy as np

from hexopt.errors import HexoptError
from hexopt.robot.leg_kinds import ROD_LINKAGE_2DOF, SERIAL_3DOF

LEG_NAMES = ("LF", "LM", "LR", "RF", "RM", "RR")
#: Keys that follow others (the ties above): what to vary instead.
DERIVED = {"linkage.FD_mm": "linkage.EG_mm (FD follows EG: DFGE is a parallelogram)",
           "linkage.D_mm": "linkage.E_mm or linkage.foot_angle_deg (D is re-derived on the foot's line)",
           "linkage.IC_mm": "linkage.DC_mm (the rocker keeps its bend)",
           "linkage.ID_mm": "linkage.DC_mm (the rocker keeps its bend)"}
#: The keys of one leg kind's model files (a leg's name left out: ``legs.hip_mm`` stands for
#: ``legs.LF.hip_mm`` too): a ``--vary`` naming one on a model of the other kind is refused
#: with this list of what that model varies instead.
KIND_KEYS = {
    ROD_LINKAGE_2DOF: ("linkage.AB_mm", "linkage.BC_mm", "linkage.DC_mm", "linkage.IC_mm", "linkage.ID_mm",
                       "linkage.FD_mm", "linkage.EG_mm", "linkage.GH_mm", "linkage.D_mm", "linkage.E_mm",
                       "linkage.foot_angle_deg", "linkage.hip_offset_mm", "legs.hip_mm", "legs.knee_limits_deg",
                       "legs.hip_limits_deg", "stance.knee_deg", "stance.hip_deg"),
    SERIAL_3DOF: ("linkage.coxa_mm", "linkage.femur_mm", "linkage.tibia_mm", "linkage.tibia_bend_deg",
                  "legs.mount_mm", "legs.mount_yaw_deg", "legs.coxa_limits_deg", "legs.femur_limits_deg",
                  "legs.tibia_limits_deg", "stance.coxa_deg", "stance.femur_deg", "stance.tibia_deg"),
}
_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)(?:\[(\d+)\])?$")


class DesignSpaceError(HexoptError, ValueError):
    """A ``--vary`` that names no key of the model file, a derived key, or a bad range."""


@dataclass(frozen=True)
class Vary:
    """One varied key: ``key`` as written, its TOML ``path``, an array ``index`` (or None) and
    the range [lo, hi] in the key's own unit."""

    key: str
    path: tuple[str, ...]
    index: int | None
    lo: float
    hi: float


def parse_vary(text: str) -> Vary:
    """``KEY=LO:HI`` → :class:`Vary` (the key is checked against a model by :func:`check`)."""
    key, sep, rng = text.partition("=")
    m = _KEY.match(key.strip())
    if not sep or m is None:
        raise DesignSpaceError(f"--vary {text!r}: expected KEY=LO:HI, e.g. linkage.EG_mm=42:62")
    lo_s, sep2, hi_s = rng.partition(":")
    try:
        lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        lo = hi = math.nan
    if not sep2 or not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise DesignSpaceError(f"--vary {text!r}: the range must be LO:HI with LO < HI, two numbers")
    index = None if m.group(2) is None else int(m.group(2))
    return Vary(key=key.strip(), path=tuple(m.group(1).split(".")), index=index, lo=lo, hi=hi)


def _targets(doc: dict, path: tuple[str, ...]) -> list[tuple[dict, str]]:
    """The (table, key) pairs a path sets: one, or one per leg for a path over every leg."""
    if path[0] == "legs" and len(path) >= 2 and path[1] not in LEG_NAMES and path[1] != "kind":
        return [pair for leg in LEG_NAMES for pair in _targets(doc, ("legs", leg, *path[1:]))]
    table = doc
    for part in path[:-1]:
        table = table.get(part) if isinstance(table, dict) else None
        if not isinstance(table, dict):
            return []
    if not isinstance(table, dict) or path[-1] not in table:
        return []
    if isinstance(table[path[-1]], dict) and set(table[path[-1]]) == set(LEG_NAMES):
        return [(table[path[-1]], leg) for leg in LEG_NAMES]  # a per-leg table (stance.knee_deg)
    return [(table, path[-1])]


def _current(table: dict, k: str, index: int | None):
    v = table[k]
    return v[index] if index is not None else v


def leg_kind_of(doc: dict) -> str:
    """The leg kind of the model document ``doc`` (``[legs] kind``, the rod linkage by default)."""
    legs = doc.get("legs")
    return legs.get("kind", ROD_LINKAGE_2DOF) if isinstance(legs, dict) else ROD_LINKAGE_2DOF


def _generic(path: tuple[str, ...]) -> str:
    """The path with a leg's name left out (``legs.LF.hip_mm`` → ``legs.hip_mm``), and a per-leg
    table's leg (``stance.knee_deg.LF`` → ``stance.knee_deg``)."""
    parts = [p for k, p in enumerate(path) if not (p in LEG_NAMES and k > 0)]
    return ".".join(parts)


def _check_kind(doc: dict, vary: Vary) -> None:
    """Refuse a key of the other leg kind, naming what this model's kind varies."""
    kind, generic = leg_kind_of(doc), _generic(vary.path)
    for other, keys in KIND_KEYS.items():
        if other != kind and generic in keys and generic not in KIND_KEYS.get(kind, ()):
            own = ", ".join(KIND_KEYS.get(kind, ()))
            raise DesignSpaceError(f"--vary {vary.key}: a {other} key, and this model's legs are {kind}"
                                   + (f" (its keys: {own})" if own else ""))


def check(doc: dict, vary: Vary) -> None:
    """Refuse a varied key the model ``doc`` does not have (or of the other leg kind, or that
    is derived, or not a number)."""
    joined = ".".join(vary.path)
    _check_kind(doc, vary)
    if joined in DERIVED:
        raise DesignSpaceError(f"--vary {vary.key}: a derived key; vary {DERIVED[joined]}")
    targets = _targets(doc, vary.path)
    if not targets:
        raise DesignSpaceError(f"--vary {vary.key}: the model has no key {joined}")
    values = []
    for table, k in targets:
        v = table[k]
        if vary.index is not None:
            if not isinstance(v, list) or vary.index >= len(v):
                raise DesignSpaceError(f"--vary {vary.key}: {joined} has no element [{vary.index}]")
            v = v[vary.index]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise DesignSpaceError(f"--vary {vary.key}: {joined} is not a number"
                                   + (" (give an index, e.g. [0])" if isinstance(v, list) else ""))
        values.append(float(v))
    mags = {abs(v) for v in values if v != 0.0}
    if len(mags) > 1:
        raise DesignSpaceError(f"--vary {vary.key}: the legs' values differ ({sorted(mags)}), not "
                               f"mirror images; vary each leg's key (legs.LF.{'.'.join(vary.path[1:])})")
    if _mirrored(values) and vary.lo < 0:
        raise DesignSpaceError(f"--vary {vary.key}: sets the legs' magnitudes (mirrored), so the "
                               f"range must not be negative")


def _mirrored(values) -> bool:
    """Values of several legs that are mirror images (signs differ, or zeros among them),
    rather than one value set alike."""
    return len(set(values)) > 1


def _set(doc: dict, vary: Vary, value: float) -> None:
    targets = _targets(doc, vary.path)
    mirrored = _mirrored([float(_current(t, k, vary.index)) for t, k in targets])
    for table, k in targets:
        old = float(_current(table, k, vary.index))
        new = math.copysign(value, old) if mirrored else value
        if mirrored and old == 0.0:
            new = 0.0
        if vary.index is None:
            table[k] = new
        else:
            table[k] = list(table[k])
            table[k][vary.index] = new


def _tie_linkage(base: dict, doc: dict, varied: set[str]) -> None:
    link, ref = doc.get("linkage", {}), base.get("linkage", {})
    if "linkage.EG_mm" in varied and "FD_mm" in link:
        link["FD_mm"] = link["EG_mm"]
    if "linkage.DC_mm" in varied and {"IC_mm", "ID_mm"} <= set(link):
        bend = math.atan2(ref["IC_mm"], ref["ID_mm"])
        link["IC_mm"], link["ID_mm"] = link["DC_mm"] * math.sin(bend), link["DC_mm"] * math.cos(bend)
    if varied & {"linkage.E_mm", "linkage.foot_angle_deg"} and {"D_mm", "E_mm"} <= set(link):
        de = math.dist(ref["D_mm"], ref["E_mm"])
        lean = math.radians(link["foot_angle_deg"])
        e = link["E_mm"]
        link["D_mm"] = [e[0] + de * math.sin(lean), e[1] + de * math.cos(lean)]


def _pulse(servo: dict, deg: float) -> float:
    return servo["neutral_us"] + servo["direction"] * servo["us_per_rad"] * math.radians(deg - servo["neutral_deg"])


def _tie_pulse_limits(base: dict, doc: dict) -> None:
    """Each joint's pulse limits follow its joint limits, with the base file's margins (µs)."""
    for leg in LEG_NAMES:
        new, ref = doc.get("legs", {}).get(leg), base.get("legs", {}).get(leg)
        if not isinstance(new, dict) or not isinstance(ref, dict):
            continue
        for key in [k for k in new if k.endswith("_limits_deg")]:
            servo_key = key[: -len("_limits_deg")] + "_servo"
            if servo_key not in new or new[key] == ref.get(key):
                continue
            s_ref, s_new = ref[servo_key], dict(new[servo_key])
            p_ref = sorted(_pulse(s_ref, q) for q in ref[key])
            p_new = sorted(_pulse(s_new, q) for q in new[key])
            s_new["min_us"] = round(p_new[0] - (p_ref[0] - s_ref["min_us"]), 3)
            s_new["max_us"] = round(p_new[1] + (s_ref["max_us"] - p_ref[1]), 3)
            new[servo_key] = s_new


def apply(base: dict, varies: tuple[Vary, ...], values) -> dict:
    """The model document ``base`` with each varied key set to its value (a new dict), the
    ties of the module doc re-derived."""
    doc = copy.deepcopy(base)
    for vary, value in zip(varies, values):
        _set(doc, vary, float(value))
    _tie_linkage(base, doc, {".".join(v.path) for v in varies})
    _tie_pulse_limits(base, doc)
    return doc


def latin_hypercube(n: int, d: int, seed: int) -> np.ndarray:
    """``n`` points in the unit cube [0, 1)^d, one in each of ``n`` equal strata of every
    axis (a Latin hypercube), the strata paired at random and each point placed at random
    inside its cell; seeded, so one seed gives one design."""
    if n < 1 or d < 1:
        raise DesignSpaceError("a design needs at least one sample and one varied key")
    rng = np.random.default_rng(seed)
    strata = np.stack([rng.permutation(n) for _ in range(d)], axis=1)
    return (strata + rng.random((n, d))) / n


def samples(varies: tuple[Vary, ...], n: int, seed: int) -> np.ndarray:
    """``n`` candidates' values, shape (n, len(varies)), in each key's own unit."""
    u = latin_hypercube(n, len(varies), seed)
    lo = np.array([v.lo for v in varies])
    hi = np.array([v.hi for v in varies])
    return lo + u * (hi - lo)


def base_value(doc: dict, vary: Vary) -> float:
    """The value ``doc`` has for a varied key (a mirrored key's magnitude): what the base
    design is as a point of the space."""
    targets = _targets(doc, vary.path)
    values = [float(_current(t, k, vary.index)) for t, k in targets]
    return max(abs(v) for v in values) if _mirrored(values) else values[0]
