"""Calibration of the robot as built (docs/design.md §15): what ``hexopt calibrate`` identifies
and how the runner uses it.

- :mod:`~hexopt.calibration.observation` — the tilt an IMU reads on a robot with knee gain and
  offset errors, an IMU level reference and a slightly sloping floor: pure functions, one code
  path for floats and CasADi symbols (the robot's kinematics).
- :mod:`~hexopt.calibration.plan` — the planned poses: feet on level planes at three stance
  heights, at two headings (the reversal).
- :mod:`~hexopt.calibration.knee_load` — the knee torque each planned pose asks of the
  model's servos: the plan keeps its poses where the fit's linear compliance holds.
- :mod:`~hexopt.calibration.estimate` — nonlinear least squares with 1σ uncertainties and the
  combinations the measurements cannot observe.
- :mod:`~hexopt.calibration.procedure` — driving a robot (or the twin) through the plan with
  the real drivers and measuring each pose.
- :mod:`~hexopt.calibration.file` — the calibration file (TOML, units in the keys) and how it
  corrects the servo map and the IMU reference.
"""
