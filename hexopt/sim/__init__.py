"""MuJoCo twin of the robot, built from the model file, behind the real drivers (docs/design.md §12).

* :class:`Twin` (:mod:`hexopt.sim.twin`) — the twin: physics, MPU-6050 register emulator as
  ``twin.i2c_bus``, Maestro emulator on a pty as ``twin.maestro_port``, lock-step
  ``twin.clock``. Needs ``mujoco`` (``pip install 'hexopt[sim]'``).
* :func:`twin_mjcf` (:mod:`hexopt.sim.mjcf`) — the generated MJCF text; a 3-DOF model's is
  :func:`hexopt.sim.mjcf_serial.serial_twin_mjcf`, and ``Twin(model)`` of such a model is
  :class:`hexopt.sim.twin_serial.SerialTwin` (joint read-outs as (6, 3) arrays).
* :class:`TwinConfig`, :class:`ImuErrorModel` (:mod:`hexopt.sim.config`) — every tunable number.
* :class:`ServoParams`, :data:`S3111` (:mod:`hexopt.sim.servo_model`) — the servo type.
* :class:`AsBuilt`, :class:`AsBuiltSpec`, :func:`draw_as_built` (:mod:`hexopt.sim.as_built`) —
  the robot as built: every imperfection's figure with its source, one robot per build seed;
  :class:`~hexopt.sim.loaded_servo.LoadedServoBank` — its torque-limited servos.

Only :class:`Twin` imports MuJoCo (on first use), so the rest imports without it.
"""

from hexopt.sim.as_built import AsBuilt, AsBuiltSpec
from hexopt.sim.as_built import draw as draw_as_built
from hexopt.sim.config import ImuErrorModel, TwinConfig
from hexopt.sim.mjcf import twin_mjcf
from hexopt.sim.servo_model import S3111, ServoBank, ServoParams

__all__ = ["Twin", "TwinConfig", "ImuErrorModel", "ServoParams", "ServoBank", "S3111",
           "twin_mjcf", "mujoco_available", "AsBuilt", "AsBuiltSpec", "draw_as_built"]


def mujoco_available() -> bool:
    """True if ``import mujoco`` works."""
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def __getattr__(name):
    if name == "Twin":
        from hexopt.sim.twin import Twin

        return Twin
    raise AttributeError(f"module 'hexopt.sim' has no attribute {name!r}")
