"""The calibration of the robot as drawn (``--ideal``): nothing to correct, and each PCA9685
board's clock known. The twin as drawn runs its boards on a perfect clock, but the robot path
does not know that: uncalibrated, it keeps every command ±5 % inside the pulse limits, which
cuts the reference robot's knee range (docs/pca9685.md). Runs of the robot as drawn that test
something else (the fault matrix's PCA9685 rows, the twin's own tests) give it this file, as a
builder who measured the board's clock with a scope would state it.
"""

from __future__ import annotations

#: The clock's 1σ the file states (a frequency counter's reading of the board's PWM frame).
CLOCK_SIGMA = 0.0005


def as_drawn_calibration(model, clock_sigma: float = CLOCK_SIGMA):
    """A :class:`hexopt.calibration.file.Calibration` of ``model`` as drawn: a level IMU, exact
    knees, and (on PCA9685 boards) every board's clock factor 1 to ``clock_sigma``."""
    from hexopt.calibration.file import Calibration

    legs = model.leg_names
    boards = model.controller.boards if model.controller.kind == "pca9685" else 0
    clock = {} if not boards else {"clock_factor": (1.0,) * boards, "clock_factor_sigma": (clock_sigma,) * boards}
    return Calibration(model.sha256, model.name, "1970-01-01T00:00:00+00:00",
                       "the robot as drawn: nothing to correct, the boards' clocks known", 25.0,
                       (0.0, 0.0), (1e-4, 1e-4), {n: 1.0 for n in legs}, {n: 1e-3 for n in legs},
                       {n: 0.0 for n in legs}, {n: 1e-4 for n in legs}, **clock)
