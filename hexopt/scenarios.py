"""The paper's experiment placements (§VI, Figs. 7 and 8), as slope inclination and yaw.

Yaw is the robot's heading from the uphill direction, counter-clockwise seen from above (see
:func:`hexopt.robot.tilt.up_on_slope`). The paper gives the Fig. 7 placement as "initial pitch and
roll deviation of about 3.8° and −6°" on a 7.6° slope: the yaw below gives exactly that
pitch/roll ratio under the paper's eqs. 1–2 and IMU axes (pitch 4.06°, roll −6.41°: the
paper's "about" figures are for a 7.1° tilt; the slope is what we keep). For Fig. 8 the text
only says "placed differently" on the same slope, and the caption says "high initial *pitch*
deviation": we follow the caption, with the magnitudes read off the plot's starting values
(7.4° and 1.8°): pitch 7.4°, roll −1.8° in ratio — an assumption. (An earlier reading took
the plot's larger trace as roll; nothing in the text supports that against the caption.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Placement:
    """A robot placement on a plain slope; angles in rad."""

    inclination: float
    yaw: float
    tolerance: float  # the band the paper used, rad
    paper_iterations: str
    paper_time_s: float


def _yaw_for(pitch_deg: float, roll_deg: float) -> float:
    # With up = (sin i cos y, -sin i sin y, cos i) in the body frame (tilt.up_on_slope, flat
    # stance) and the paper's IMU axes (IMU x = body -y, IMU y = body x):
    # sin(pitch) = sin i cos y and sin(roll) = sin i sin y.
    return math.atan2(math.sin(math.radians(roll_deg)), math.sin(math.radians(pitch_deg)))


PAPER_PLACEMENTS = {
    "Fig. 7": Placement(math.radians(7.6), _yaw_for(3.8, -6.0), math.radians(0.3), "2", 6.0),
    "Fig. 8": Placement(math.radians(7.6), _yaw_for(7.4, -1.8), math.radians(0.035), "several", 20.0),
}


#: The paper's robot, found as ``models/paper_hexapod.toml`` in the working directory (the copied
#: checkout on the robot) or in the source checkout hexopt runs from; see :func:`default_model`.
DEFAULT_MODEL_FILE = Path("models") / "paper_hexapod.toml"


def default_model(file: str | None = None) -> str:
    """The default ``--model``: ``file`` (default ``models/paper_hexapod.toml``;
    ``hexopt walk``: its own) in the working directory, else in the checkout this package was
    installed from (editable), else a clear error."""
    file = file or DEFAULT_MODEL_FILE
    for base in (Path.cwd(), Path(__file__).resolve().parents[1]):
        if (base / file).is_file():
            return str(base / file)
    from hexopt.errors import ModelError

    raise ModelError(f"no default model: {file} is not in the working directory "
                     "or the source checkout; pass --model FILE")
