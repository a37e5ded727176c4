"""``python -m hexopt.bench.count_size MODEL``: how coarse a PCA9685's count is on a 3-DOF
robot — at each joint and in the body's tilt at the model's stance.

A PCA9685 output's pulse is a whole number of counts, (PRE_SCALE + 1) / oscillator each
(:func:`hexopt.robot.servo.pwm_count_us`: 4.88 µs at 50 Hz), against the Maestro's 0.25 µs.
One count turns a joint by count / (µs per rad) and, the feet staying where they stand,
tilts the body by the turn of the plane through the six feet (the least-squares plane of
:func:`hexopt.robot.tilt.fit_plane`, the feet by :func:`hexopt.levelling.serial_path.feet_of`)
when that joint alone moves by one count. Rounding every joint to its nearest count leaves
each up to half a count off; the spread of the tilt that leaves is drawn (uniform, seeded).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from hexopt.errors import HexoptError

#: Draws of the all-joints rounding, and their seed.
ROUNDING_DRAWS, ROUNDING_SEED = 4000, 0


def _normal(model, q) -> np.ndarray:
    from hexopt.levelling.serial_path import feet_of
    from hexopt.robot.tilt import fit_plane

    n = np.asarray(fit_plane(feet_of(model, q))[0], float)
    n /= np.linalg.norm(n)
    return n if n[2] > 0 else -n


def _angle_deg(a, b) -> float:
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), float(a @ b)))


def count_size(model) -> dict:
    """The count of ``model``'s PCA9685 boards (µs), per joint (deg), and in body tilt (deg).

    Returns
    -------
    dict
        ``count_us``; ``joint_deg`` {servo name: one count at that joint}; ``tilt_deg``
        {servo name: body tilt of one count at that joint alone, at the stance};
        ``rounding_tilt_deg`` {"median", "p95", "max"}: every joint up to half a count off;
        ``maestro_joint_deg``: the Maestro's 0.25 µs at the first joint.

    Raises
    ------
    HexoptError
        ``model``'s servos are not on PCA9685 boards, or its legs are not serial 3-DOF.
    """
    from hexopt.robot.leg_kinds import SERIAL_3DOF
    from hexopt.robot.serial_leg import stance_joints
    from hexopt.robot.servo import pca9685_prescale, pwm_count_us

    c = model.controller
    if c.kind != "pca9685" or model.leg_kind != SERIAL_3DOF:
        raise HexoptError(f"{model.path}: count_size needs a serial-3dof model on PCA9685 boards")
    count_us = pwm_count_us(pca9685_prescale(c.oscillator_hz, c.frequency_hz), c.oscillator_hz)
    q0 = stance_joints(model)
    n0 = _normal(model, q0)
    step = np.array([[count_us / s.us_per_rad for s in leg.servos] for leg in model.legs])
    tilt = {}
    for i, leg in enumerate(model.legs):
        for j, servo in enumerate(leg.servos):
            q = q0.copy()
            q[i, j] += step[i, j]
            tilt[servo.name] = _angle_deg(n0, _normal(model, q))
    rng = np.random.default_rng(ROUNDING_SEED)
    drawn = np.array([_angle_deg(n0, _normal(model, q0 + rng.uniform(-0.5, 0.5, q0.shape) * step))
                      for _ in range(ROUNDING_DRAWS)])
    return {"count_us": count_us,
            "joint_deg": {s.name: math.degrees(count_us / s.us_per_rad) for s in model.servos},
            "tilt_deg": tilt,
            "rounding_tilt_deg": {"median": float(np.median(drawn)), "p95": float(np.percentile(drawn, 95)),
                                  "max": float(drawn.max())},
            "maestro_joint_deg": math.degrees(0.25 / model.servos[0].us_per_rad)}


def format_table(res: dict) -> str:
    """The figures as text, one line per joint kind (its range over the legs)."""
    lines = [f"one count {res['count_us']:.3f} us (the Maestro's 0.25 us: "
             f"{res['maestro_joint_deg']:.4f} deg at a joint)",
             f"{'joint':8s} {'at the joint deg':>17s} {'body tilt deg (range over legs)':>32s}"]
    for kind in ("coxa", "femur", "tibia"):
        names = [n for n in res["joint_deg"] if n.endswith("." + kind)]
        j = [res["joint_deg"][n] for n in names]
        t = [res["tilt_deg"][n] for n in names]
        lines.append(f"{kind:8s} {min(j):8.4f}-{max(j):<8.4f} {min(t):15.4f}-{max(t):<8.4f}")
    r = res["rounding_tilt_deg"]
    lines.append(f"every joint up to half a count off ({ROUNDING_DRAWS} draws): body tilt median "
                 f"{r['median']:.4f}, 95 % {r['p95']:.4f}, max {r['max']:.4f} deg")
    return "\n".join(lines)


def main(argv=None) -> int:
    """Print :func:`format_table` of the model given (default the Freenove PCA9685 robot)."""
    from hexopt.robot.model import load_model

    argv = sys.argv[1:] if argv is None else argv
    path = argv[0] if argv else "models/freenove_big_hexapod_pca9685.toml"
    try:
        model = load_model(path)
    except (OSError, ValueError) as exc:
        raise HexoptError(f"cannot load model {path}: {exc}") from None
    print(format_table(count_size(model)))
    return 0


if __name__ == "__main__":
    from hexopt.errors import run_command

    sys.exit(run_command(main))
