"""One sweep's shared problem, and scoring candidates of it (a chunk per sweep task).

A :class:`Problem` holds the base model file's text, not its path, so a worker on another
machine needs only the package: every candidate is that text with its keys set
(:func:`hexopt.design.space.apply`), written as TOML and loaded as any model file is — what
does not load is a rejected candidate with the loader's reason, not an error of the sweep.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

import numpy as np

from hexopt.design import score
from hexopt.design.space import Vary, apply
from hexopt.design.toml_out import dumps
from hexopt.errors import HexoptError, ModelError
from hexopt.robot.model import check_widened_knee_range, model_from_bytes


@dataclass(frozen=True)
class Problem:
    """What every candidate of one sweep shares.

    Attributes
    ----------
    base_text : str
        The base model file's text.
    base_path : str
        Its path (named in candidates' load errors and their files' headers).
    varies : tuple of Vary
    limits : score.Limits
    headings : int
        Headings of the envelope, evenly spaced over 360°.
    """

    base_text: str
    base_path: str
    varies: tuple[Vary, ...]
    limits: score.Limits
    headings: int = 72

    def yaws(self) -> np.ndarray:
        return np.linspace(0.0, 2 * math.pi, self.headings, endpoint=False)

    def candidate_text(self, values, name: str | None = None) -> str:
        """The model file of the candidate with these values (one per varied key), named
        ``name`` (default: the base's name with ``_design``, so that its build/<name>/ and
        calibration files are never taken for the base robot's)."""
        doc = apply(tomllib.loads(self.base_text), self.varies, values)
        doc["name"] = name or f"{doc['name']}_design"
        sets = ", ".join(f"{v.key} = {float(x):.6g}" for v, x in zip(self.varies, values))
        return dumps(doc, header=f"A candidate of hexopt design on {self.base_path}: {sets}")

    def candidate_model(self, values):
        """The candidate as a :class:`~hexopt.robot.model.Model` (raises ``ModelError``)."""
        return model_from_bytes(self.candidate_text(values).encode(), f"{self.base_path} (candidate)")


def violations(row: dict, limits: score.Limits) -> list[str]:
    """Why a scored candidate is not a valid design (empty: it is)."""
    checks = (
        (row["transmission_margin_deg"] >= limits.min_transmission_deg,
         f"transmission angle {row['transmission_margin_deg']:.1f} deg from a dead point "
         f"(at least {limits.min_transmission_deg:.1f})"),
        (row["assembly_reach_deg"] >= limits.min_assembly_reach_deg,
         f"the linkage assembles only {row['assembly_reach_deg']:.2f} deg beyond a knee limit "
         f"(at least {limits.min_assembly_reach_deg:.1f})"),
        (row["crank_margin_deg"] >= limits.min_crank_deg,
         f"the crank comes within {row['crank_margin_deg']:.1f} deg of changing branch past a knee limit "
         f"(at least {limits.min_crank_deg:.1f})"),
        (row["stance_load_fraction"] <= limits.max_stance_fraction,
         f"a knee carries {100 * row['stance_load_fraction']:.0f} % of stall standing "
         f"(at most {100 * limits.max_stance_fraction:.0f} %)"),
        (row["lift_load_fraction"] <= limits.max_lift_fraction,
         f"a knee carries {100 * row['lift_load_fraction']:.0f} % of stall with a leg lifted "
         f"(at most {100 * limits.max_lift_fraction:.0f} %)"),
        (row["slope_load_fraction"] <= limits.max_slope_fraction,
         f"a knee carries {100 * row['slope_load_fraction']:.0f} % of stall levelled on the rated slope "
         f"(at most {100 * limits.max_slope_fraction:.0f} %)"),
        (row["stability_margin_mm"] >= limits.min_stability_margin_mm,
         f"stability margin {row['stability_margin_mm']:.1f} mm at the envelope "
         f"(at least {limits.min_stability_margin_mm:.1f})"),
        (row["ground_clearance_mm"] >= limits.min_ground_clearance_mm,
         f"ground clearance {row['ground_clearance_mm']:.1f} mm (at least {limits.min_ground_clearance_mm:.1f})"),
        (row["leg_gap_mm"] >= limits.min_leg_gap_mm,
         f"neighbouring legs {row['leg_gap_mm']:.1f} mm apart (at least {limits.min_leg_gap_mm:.1f})"),
    )
    return [why for ok, why in checks if not ok]


def envelope_of(model, yaws, geometry=None):
    """The fixed-hip envelope the sweep scores with (the fast closed-form path; ``geometry``:
    the stance's :meth:`~hexopt.levelling.fast_envelope.EnvelopeGeometry.of`, when at hand)."""
    from hexopt.levelling.fast_envelope import fast_envelope

    return fast_envelope(model, yaws, geometry=geometry)


def _figures(model, yaws, limits: score.Limits) -> dict:
    from hexopt.levelling.fast_envelope import EnvelopeGeometry

    f = score.stance_figures(model)
    geo = EnvelopeGeometry.of(model, *model.stance())  # the envelope's and the rated slope's poses
    env = envelope_of(model, yaws, geo)
    j = int(np.argmin(env.max_inclination))
    margins = env.stability_margin if env.stability_margin is not None else np.array([math.nan])
    return {"envelope_min_deg": math.degrees(float(env.max_inclination[j])),
            "envelope_mean_deg": math.degrees(float(np.mean(env.max_inclination))),
            "envelope_min_yaw_deg": math.degrees(float(env.yaw[j])),
            "binding": f"{env.binding_leg[j]} {env.binding_limit[j]}".strip(),
            "torque_margin": 1.0 - f["stance_load_fraction"],
            "stance_load_fraction": f["stance_load_fraction"],
            "lift_load_fraction": f["lift_load_fraction"],
            "slope_load_fraction": score.slope_load_fraction(model, env, geometry=geo),
            "stability_margin_mm": 1e3 * float(np.min(margins)),
            "stance_stability_margin_mm": 1e3 * f["stance_stability_margin"],
            "transmission_margin_deg": math.degrees(f["transmission_margin"]),
            "assembly_reach_deg": math.degrees(f["assembly_reach"]),
            "crank_margin_deg": math.degrees(score.crank_margin(model, math.radians(limits.min_assembly_reach_deg))),
            "ground_clearance_mm": 1e3 * f["ground_clearance"],
            "leg_gap_mm": 1e3 * f["leg_gap"],
            "envelope_deg": [round(math.degrees(float(x)), 4) for x in env.max_inclination]}


def evaluate(problem: Problem, index: int, values) -> dict:
    """The row of candidate ``index``: its values, ``valid`` and ``reasons``, its figures
    (:mod:`hexopt.design.score`; absent for a candidate that does not load)."""
    row = {"index": int(index), "params": {v.key: float(x) for v, x in zip(problem.varies, values)}}
    try:
        model = problem.candidate_model(values)
        row.update(_figures(model, problem.yaws(), problem.limits))
    except HexoptError as exc:  # a ModelError (does not assemble, limits...) or a failed envelope
        prefix = f"{problem.base_path} (candidate): "
        text = str(exc)
        row.update(valid=False, reasons=[f"does not load: {text[len(prefix):]}" if text.startswith(prefix) else text])
        return row
    reasons = violations(row, problem.limits)
    if not reasons:  # the loader's checks once more, past the knee limits (10 ms: valid ones only)
        try:
            check_widened_knee_range(model, math.radians(problem.limits.min_assembly_reach_deg))
        except ModelError as exc:
            text = str(exc).split(": ", 1)[-1]
            reasons.append(f"{problem.limits.min_assembly_reach_deg:g} deg beyond the knee limits: {text}")
    row.update(valid=not reasons, reasons=reasons)
    return row


def evaluate_chunk(task) -> list[dict]:
    """A sweep task: ``(problem, first_index, values)`` with ``values`` (n, n_keys) → n rows."""
    problem, first, values = task
    return [evaluate(problem, first + k, v) for k, v in enumerate(np.asarray(values, float))]
