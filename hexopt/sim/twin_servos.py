"""The twin's servos (twelve, or eighteen on 3-DOF legs) between the emulated servo controller
and the MuJoCo actuators:
which servo model a robot has (rigid and exact as drawn, rigid as built, or torque-limited as
built), where each stands at the start, and every physics step the controller's pulses in (the
Maestro emulator's, or what the PCA9685 boards emit: :class:`BoardOutputs`) and the actuators'
controls out. One :class:`ServoDrive` per :class:`hexopt.sim.Twin`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hexopt.emulators.i2c_bus import I2cBus
from hexopt.emulators.maestro_emulator import TICK_S
from hexopt.sim import mjcf
from hexopt.sim.as_built import ArmToKnee
from hexopt.sim.loaded_servo import LoadedServoBank
from hexopt.sim.servo_model import ServoBank


def servo_bank(model, config, build, nominal, rng_stop):
    """The servos, in ``model.servos`` order (hip, knee per leg) at the angles ``nominal``
    (rad): rigid and exact (``build`` None), rigid as built, or with torque."""
    cal = model.servos
    if build is None:
        return ServoBank(cal, config.servo, nominal)
    spec = build.spec
    params = dataclasses.replace(config.servo, deadband_us=spec.deadband_us,
                                 speed_s_per_60deg=spec.speed_s_per_60deg)
    stop_rng = rng_stop if spec.random_stop_point else None
    bands = build.servo_deadband_us if len(build.servo_deadband_us) else None
    if spec.rigid_servos:
        return ServoBank(cal, params, nominal, offset=build.servo_offset, gain=build.servo_gain,
                         deadband_us=bands, stop_rng=stop_rng)
    return LoadedServoBank(cal, params, nominal, spec=spec, offset=build.servo_offset,
                           gain=build.servo_gain, deadband_us=bands, stop_rng=stop_rng)


def place_servos(servos, model, initial_us: dict):
    """Stand servos that map pulses as built where the pulses ``initial_us`` ({channel: µs})
    put them; returns their angles (rad, ``model.servos`` order), or None when they map
    exactly (an exact servo stands where it was drawn)."""
    if not servos._as_built_map:
        return None
    pulses = np.zeros(1 + max(c.channel for c in model.servos))
    for ch, us in initial_us.items():
        pulses[ch] = us
    servos.set_pulses(pulses)
    servos.angle = servos.command.copy()
    if isinstance(servos, LoadedServoBank):
        servos.setpoint = servos.angle.copy()
    return servos.angle.copy()


class ServoDrive:
    """The servos driving the MuJoCo model's hip and arm actuators.

    Parameters
    ----------
    model : hexopt.Model
    servos : ServoBank or LoadedServoBank
    build : hexopt.sim.as_built.AsBuilt or None
    mj_model, mj_data : mujoco.MjModel, mujoco.MjData

    Attributes
    ----------
    hip_q, arm_q : numpy.ndarray
        ``qpos`` addresses of each leg's hip and arm hinge (``model.leg_names`` order).
    """

    def __init__(self, model, servos, build, mj_model, mj_data):
        self.model, self.servos, self.mj_data = model, servos, mj_data
        m, names = mj_model, model.leg_names
        self.hip_q = np.array([m.jnt_qposadr[m.joint(f"{n}_hip").id] for n in names])
        self.arm_q = np.array([m.jnt_qposadr[m.joint(f"{n}_arm").id] for n in names])
        self._hip_u = np.array([m.actuator(f"{n}_hip").id for n in names])
        self._arm_u = np.array([m.actuator(f"{n}_arm").id for n in names])
        hip_v = np.array([m.jnt_dofadr[m.joint(f"{n}_hip").id] for n in names])
        arm_v = np.array([m.jnt_dofadr[m.joint(f"{n}_arm").id] for n in names])
        self._arm_to_knee = ArmToKnee(model, build) if isinstance(servos, LoadedServoBank) else None
        # plain-int copies for the torque servos' per-step loop
        self._arm_q_list, self._hip_q_list = self.arm_q.tolist(), self.hip_q.tolist()
        self._arm_v_list, self._hip_v_list = arm_v.tolist(), hip_v.tolist()
        self._arm_u_list, self._hip_u_list = self._arm_u.tolist(), self._hip_u.tolist()
        self._maestro_dirty = True
        self._maestro_tick = None

    def on_maestro_change(self, _emulator) -> None:
        """The Maestro's outputs changed: take its pulses at the next step."""
        self._maestro_dirty = True

    def update(self, h: float, t: float, maestro) -> None:
        """One physics step of ``h`` s from twin time ``t``: the controller's pulses (``maestro``:
        the Maestro emulator or :class:`BoardOutputs`; on each 20 ms tick, or when they changed)
        into the servos, the servos into the actuators."""
        tick = math.floor(t / TICK_S + 1e-9)
        if self._maestro_dirty or tick != self._maestro_tick:
            self._maestro_dirty = False
            self._maestro_tick = tick
            self.servos.set_pulses(maestro.positions_us())
        self._actuate(h)

    def _actuate(self, h: float) -> None:
        """The servos stepped by ``h`` s into the actuators' controls."""
        if self._arm_to_knee is not None:
            self._update_loaded(h)
            return
        changed = self.servos.step(h)
        if changed.any():
            ctrl = self.mj_data.ctrl
            ang = self.servos.angle
            for i in np.flatnonzero(changed):
                leg = i // 2
                if i % 2 == 0:
                    ctrl[self._hip_u[leg]] = ang[i]
                else:
                    ctrl[self._arm_u[leg]] = mjcf.arm_joint_angle(self.model, ang[i])

    def _update_loaded(self, h: float) -> None:
        """Torque servos (as built): each servo's torque from its joint's state, through the
        four-bar for the knees (τ_β = τ_θ · dθ/dβ)."""
        q, v = self.mj_data.qpos.tolist(), self.mj_data.qvel.tolist()
        theta, ratio = self._arm_to_knee([q[i] for i in self._arm_q_list])
        angles, speeds = [0.0] * 12, [0.0] * 12
        angles[0::2], angles[1::2] = [q[i] for i in self._hip_q_list], theta
        speeds[0::2] = [v[i] for i in self._hip_v_list]
        speeds[1::2] = [r * v[i] for r, i in zip(ratio, self._arm_v_list)]
        tau = self.servos.torque(h, angles, speeds).tolist()
        ctrl = self.mj_data.ctrl
        for k, (u_hip, u_arm) in enumerate(zip(self._hip_u_list, self._arm_u_list)):
            ctrl[u_hip] = tau[2 * k]
            ctrl[u_arm] = tau[2 * k + 1] * ratio[k]


class SerialServoDrive(ServoDrive):
    """The servos of a 3-DOF robot driving its joints directly (no linkage between a servo's
    shaft and its joint): servo k (``model.servos`` order: coxa, femur, tibia per leg) is the
    actuator and joint "<leg>_<joint>" of :mod:`hexopt.sim.mjcf_serial`; the pulses come in
    as :meth:`ServoDrive.update` takes them.

    Attributes
    ----------
    joint_q : numpy.ndarray, (6, 3)
        ``qpos`` address of each leg's coxa, femur and tibia hinge.
    """

    def __init__(self, model, servos, mj_model, mj_data):  # noqa: D107 - the class says it
        self.model, self.servos, self.mj_data = model, servos, mj_data
        m = mj_model
        names = [f"{leg.name}_{j}" for leg in model.legs for j in leg.joint_names]
        self.joint_q = np.array([m.jnt_qposadr[m.joint(n).id] for n in names]).reshape(len(model.legs), -1)
        self._q = self.joint_q.ravel().tolist()
        self._v = [int(m.jnt_dofadr[m.joint(n).id]) for n in names]
        self._u = [int(m.actuator(n).id) for n in names]
        self._loaded = isinstance(servos, LoadedServoBank)
        self._maestro_dirty = True
        self._maestro_tick = None

    def _actuate(self, h: float) -> None:
        """Torque servos: each servo's torque from its joint's angle and speed; rigid ones:
        the position actuators' targets are the shafts' angles."""
        ctrl = self.mj_data.ctrl
        if self._loaded:
            q, v = self.mj_data.qpos, self.mj_data.qvel
            tau = self.servos.torque(h, [q[i] for i in self._q], [v[i] for i in self._v]).tolist()
            for u, t in zip(self._u, tau):
                ctrl[u] = t
            return
        changed = self.servos.step(h)
        if changed.any():
            ang = self.servos.angle
            for i in np.flatnonzero(changed):
                ctrl[self._u[i]] = ang[i]


class BoardOutputs:
    """The pulses the twin's PCA9685 boards really emit, by global channel (board × 16 +
    output): each board's counts × its own period (its clock with the error it was built with,
    :class:`hexopt.emulators.pca9685_emulator.Pca9685Emulator`); 0 where an output is off.
    What :meth:`ServoDrive.update` takes in place of the Maestro emulator."""

    def __init__(self, boards):
        self.boards = list(boards)

    def positions_us(self) -> np.ndarray:
        return np.array([us for board in self.boards for us in board.pulses_us()])


class WatchedBus(I2cBus):
    """The twin's I²C bus (the MPU-6050 and the PCA9685 boards, :class:`I2cBus`) that tells
    ``on_change`` after every transfer to a board: the emulator acts inside the transfer, so
    its new pulses reach the servos at the next physics step, before the clock moves on (the
    I²C path's lock-step barrier; the Maestro's pty needs :meth:`PtyMaestroServer.sync`)."""

    def __init__(self, *devices, boards=(), on_change=None):
        super().__init__(*devices)
        self._boards = frozenset(int(b.address) for b in boards)
        self._on_change = on_change

    def _touched(self, address) -> None:
        if self._on_change is not None and int(address) in self._boards:
            self._on_change(self)

    def _call(self, name, address, *args, **kwargs):
        try:
            return super()._call(name, address, *args, **kwargs)
        finally:
            self._touched(address)

    def i2c_rdwr(self, *i2c_msgs) -> None:
        try:
            super().i2c_rdwr(*i2c_msgs)
        finally:
            for address in {m.addr for m in i2c_msgs}:
                self._touched(address)


def pca9685_boards(model, build, imu, on_change):
    """The PCA9685 boards of a ``kind = "pca9685"`` model at power-on (asleep, every output off:
    the driver starts them cold), each on the clock it was built with (``build`` None, as drawn:
    a perfect clock), on one :class:`WatchedBus` with the MPU-6050 emulator ``imu`` as on a
    Raspberry Pi; returns (the boards, the bus, the :class:`BoardOutputs` the servos read)."""
    from hexopt.emulators.pca9685_emulator import Pca9685Emulator

    c = model.controller
    errors = np.zeros(c.boards) if build is None else build.board_clock_error
    boards = [Pca9685Emulator(a, oscillator_error=float(e), oscillator_hz=c.oscillator_hz)
              for a, e in zip(c.addresses, errors)]
    return boards, WatchedBus(imu, *boards, boards=boards, on_change=on_change), BoardOutputs(boards)
