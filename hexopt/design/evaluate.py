"""One sweep's shared problem, and scoring candidates of it (a chunk per sweep task).

A :class:`Problem` holds the base model file's text, not its path, so a worker on another
machine needs only the package: every candidate is that text with its keys set
(:func:`hexopt.design.space.apply`), written as TOML and loaded as any model file is — what
does not load is a rejected candidate with the loader's reason, not an error of the sweep.
A candidate is scored by its leg kind's figures: :mod:`hexopt.design.score` for rod-linkage
legs, :mod:`hexopt.design.serial_score` for 3-DOF serial ones.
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
from hexopt.robot.leg_kinds import ROD_LINKAGE_2DOF, SERIAL_3DOF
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
    leg_kind : str
        The base model's ``[legs] kind``: which figures score a candidate.
    """

    base_text: str
    base_path: str
    varies: tuple[Vary, ...]
    limits: score.Limits
    headings: int = 72
    leg_kind: str = ROD_LINKAGE_2DOF

    @property
    def joint_word(self) -> str:
        """What carries the load in the reasons: a knee, or a femur or tibia."""
        return "a femur or tibia" if self.leg_kind == SERIAL_3DOF else "a knee"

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


def violations(row: dict, limits: score.Limits, joint: str = "a knee") -> list[str]:
    """Why a scored candidate is not a valid design (empty: it is); a limit that is None (of
    the other leg kind) is not checked, ``joint`` names what carries the load."""
    checks = (
        (limits.min_transmission_deg, lambda lim: row["transmission_margin_deg"] >= lim,
         lambda lim: f"transmission angle {row['transmission_margin_deg']:.1f} deg from a dead point "
                     f"(at least {lim:.1f})"),
        (limits.min_assembly_reach_deg, lambda lim: row["assembly_reach_deg"] >= lim,
         lambda lim: f"the linkage assembles only {row['assembly_reach_deg']:.2f} deg beyond a knee limit "
                     f"(at least {lim:.1f})"),
        (limits.min_crank_deg, lambda lim: row["crank_margin_deg"] >= lim,
         lambda lim: f"the crank comes within {row['crank_margin_deg']:.1f} deg of changing branch past a "
                     f"knee limit (at least {lim:.1f})"),
        (limits.min_joint_margin_deg, lambda lim: row["joint_margin_deg"] >= lim,
         lambda lim: f"a stance joint {row['joint_margin_deg']:.1f} deg from its limit (at least {lim:.1f})"),
        (limits.max_stance_fraction, lambda lim: row["stance_load_fraction"] <= lim,
         lambda lim: f"{joint} carries {100 * row['stance_load_fraction']:.0f} % of stall standing "
                     f"(at most {100 * lim:.0f} %)"),
        (limits.max_lift_fraction, lambda lim: row["lift_load_fraction"] <= lim,
         lambda lim: f"{joint} carries {100 * row['lift_load_fraction']:.0f} % of stall with a leg lifted "
                     f"(at most {100 * lim:.0f} %)"),
        (limits.max_slope_fraction, lambda lim: row["slope_load_fraction"] <= lim,
         lambda lim: f"{joint} carries {100 * row['slope_load_fraction']:.0f} % of stall levelled on the "
                     f"rated slope (at most {100 * lim:.0f} %)"),
        (limits.min_stability_margin_mm, lambda lim: row["stability_margin_mm"] >= lim,
         lambda lim: f"stability margin {row['stability_margin_mm']:.1f} mm at the envelope (at least {lim:.1f})"),
        (limits.min_ground_clearance_mm, lambda lim: row["ground_clearance_mm"] >= lim,
         lambda lim: f"ground clearance {row['ground_clearance_mm']:.1f} mm (at least {lim:.1f})"),
        (limits.min_leg_gap_mm, lambda lim: row["leg_gap_mm"] >= lim,
         lambda lim: f"neighbouring legs {row['leg_gap_mm']:.1f} mm apart (at least {lim:.1f})"),
    )
    return [why(lim) for lim, ok, why in checks if lim is not None and not ok(lim)]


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
    serial = problem.leg_kind == SERIAL_3DOF
    try:
        model = problem.candidate_model(values)
        if serial:
            from hexopt.design.serial_score import figures

            row.update(figures(model, problem.yaws()))
        else:
            row.update(_figures(model, problem.yaws(), problem.limits))
    except HexoptError as exc:  # a ModelError (does not assemble, limits...) or a failed envelope
        prefix = f"{problem.base_path} (candidate): "
        text = str(exc)
        row.update(valid=False, reasons=[f"does not load: {text[len(prefix):]}" if text.startswith(prefix) else text])
        return row
    reasons = violations(row, problem.limits, problem.joint_word)
    if not reasons and not serial:  # the loader's checks once more, past the knee limits (10 ms: valid ones only)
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
