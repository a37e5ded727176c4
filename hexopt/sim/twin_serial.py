"""The MuJoCo twin of a robot with 3-DOF serial legs (``[legs] kind = "serial-3dof"``).

:class:`SerialTwin` is :class:`hexopt.sim.twin.Twin` (``Twin(model, ...)`` returns one for
such a model) with the leg kind's parts swapped in: the MJCF of :mod:`hexopt.sim.mjcf_serial`,
eighteen servos that drive their joints directly (:class:`hexopt.sim.twin_servos.SerialServoDrive`),
the Maestro set up for eighteen servo channels, and the read-outs in the serial layer's layout.
Everything else — the lock-step clock, the MPU-6050 emulator and its as-built errors, the
Maestro on its pty (or the PCA9685 boards), the ground, the slip, the faults' hooks — is the
rod-linkage twin's, unchanged.

Layout of every joint read-out: a (6, 3) array, rows the legs in ``model.leg_names`` order,
columns (coxa, femur, tibia) rad (or N·m), as :func:`hexopt.levelling.serial_nlp.solve_serial`
takes ``joints``. The rod-linkage twin's read-outs stay (knees, hips) tuples.

The servos are the same models as the rod-linkage twin's, per joint: as drawn, rigid and exact,
stopping at the dead band's edge; as built (:func:`hexopt.sim.as_built.draw`), each of the
eighteen with its own neutral offset and gain, a stop point drawn in its dead band on each
move, backlash, a torque limited to the model's ``[servos] stall_torque_Nm`` on the motor's
torque–speed line at the model's ``speed_s_per_60deg``, and the closed-loop stiffness of the
spec's proportional band. A pulse becomes a joint angle exactly as the servo map's formula
inverted (:func:`hexopt.robot.servo.pulse_to_angle`), then through the servo as built.
"""

from __future__ import annotations

import numpy as np

from hexopt.emulators.maestro_settings import (HOME_IGNORE, ChannelSettings, MaestroSettings,
                                               channel_limits_covering)
from hexopt.robot import serial_leg as sl
from hexopt.sim import mjcf_serial
from hexopt.sim.twin import Twin
from hexopt.sim.twin_servos import SerialServoDrive


def serial_maestro_settings(model) -> MaestroSettings:
    """The Channel Settings a builder makes for a 3-DOF ``model``'s Maestro, as
    :func:`hexopt.emulators.maestro_settings.builder_settings` does for the rod-linkage robot:
    the model's ``[controller] channels`` (a Mini Maestro 24 for the Freenove robot), each
    servo channel's Min/Max covering its calibrated pulse limits (rounded out to 16 µs),
    "On startup or error" = Ignore, start-up speed and acceleration 0; the other channels
    as shipped (Off)."""
    chans = [ChannelSettings() for _ in range(model.controller.channels)]
    for cal in model.servos:
        lo, hi = channel_limits_covering(cal.min_us, cal.max_us)
        chans[cal.channel] = ChannelSettings(min_us=lo, max_us=hi, home=HOME_IGNORE)
    return MaestroSettings(channels=tuple(chans))


class SerialTwin(Twin):
    """The twin of a ``serial-3dof`` model (module doc); made by :class:`Twin`.

    Parameters
    ----------
    model, inclination, yaw, seed, config, build, ground_motion, terrain, stand, ambient_c
        As :class:`hexopt.sim.twin.Twin`.
    stance : array_like, (6, 3) or (18,), optional
        (coxa, femur, tibia) per leg at t = 0, rad; default the model's ``[stance]``. The feet
        are placed by the serial kinematics of the legs as built
        (:func:`hexopt.sim.mjcf_serial.initial_qpos`), ``drop_height_m`` above the slope.
    """

    # -- the leg kind's hooks ----------------------------------------------------------------

    def _stance_pose(self, stance):
        """The (6, 3) joints to start at, rad."""
        if stance is None:
            return sl.stance_joints(self.model)
        return np.asarray(stance, float).reshape(len(self.model.legs), 3).copy()

    def _servo_angles(self, pose):
        """``model.servos`` order is the (6, 3) layout read row by row."""
        return np.asarray(pose, float).ravel()

    def _pose_of(self, angles):
        return np.asarray(angles, float).reshape(len(self.model.legs), 3).copy()

    def _mjcf(self, pose) -> str:
        return mjcf_serial.serial_twin_mjcf(self.model, self.inclination, self.yaw, pose,
                                            self.config, self.build,
                                            ground_turns=self.ground_motion is not None,
                                            terrain=self.terrain, stand=self.stand)

    def _servo_drive(self, m):
        drive = SerialServoDrive(self.model, self.servos, m, self.mj_data)
        self._joint_q = drive.joint_q
        self._link_geoms = frozenset(int(m.geom(n).id) for n in mjcf_serial.link_geom_names(self.model))
        return drive

    def _maestro_settings(self):
        return serial_maestro_settings(self.model)

    # -- read-outs (the truth, (6, 3): legs x (coxa, femur, tibia)) -----------------------------

    def joint_angles(self):
        """The joints from the physics, (6, 3) rad: (coxa, femur, tibia) per leg."""
        return self.mj_data.qpos[self._joint_q].copy()

    def servo_angles(self):
        """The servo shafts' angles (the potentiometers' readings), (6, 3) rad."""
        return self.servos.angle.reshape(len(self.model.legs), 3).copy()

    def servo_torques(self):
        """The torque each servo put on its joint in the last step, (6, 3) N·m (positive: towards
        larger joint angles); zeros for rigid servos (the robot as drawn)."""
        t = getattr(self.servos, "torque_nm", None)
        n = len(self.model.legs)
        return np.zeros((n, 3)) if t is None else np.asarray(t, float).reshape(n, 3).copy()

    def feet_as_built(self, joints=None) -> np.ndarray:
        """The foot tips (6, 3), body frame, m, that the serial kinematics of the legs as built
        give for ``joints`` ((6, 3) rad; default :meth:`joint_angles`): what the MuJoCo sites
        must agree with."""
        q = self.joint_angles() if joints is None else joints
        return mjcf_serial.feet(mjcf_serial.legs_as(self.model, self.build), q)

    def links_touching_ground(self) -> list:
        """Names of the leg links' capsules (coxa, femur, tibia; not the feet) in contact with
        the ground now: a knee or a femur the pose drove into it."""
        d, m = self.mj_data, self.mj_model
        ground = m.geom("ground").id  # the plane, or a terrain's height field
        out = set()
        for k in range(d.ncon):
            c = d.contact[k]
            pair = (int(c.geom1), int(c.geom2))
            for g, other in (pair, pair[::-1]):
                if g in self._link_geoms and other == ground:
                    out.add(m.geom(g).name)
        return sorted(out)
