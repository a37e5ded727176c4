"""A scripted hardware interface for the loop's unit tests: an IMU whose samples come from a
rigid-body plant of the model's own kinematics, and a servo controller whose replies are data.
No MuJoCo, no bytes: the loop's rules in milliseconds.

The plant: the body's gravity-up (body frame) is the start's, turned as the rigid six-foot
model predicts for the pose the controller outputs now (:func:`hexopt.levelling.sag_aim.predicted_up`
without sag), the turn scaled by ``gain`` (a plant that over- or under-responds) and with
``jammed`` knees held where they started. Samples carry seeded Gaussian noise (a noise-free
reading is refused as a dead sensor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hexopt.hardware import MAESTRO, ServoCapabilities
from hexopt.imu.mpu6050 import ImuSample
from hexopt.levelling.sag_aim import predicted_up
from hexopt.robot import tilt
from hexopt.robot.servo import QUARTERS_PER_US

G = 9.80665


class Clock:
    """Simulated time, s: advances only when the IMU is read (or ``sleep`` is called)."""

    def __init__(self):
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(0.0, dt)


@dataclass
class ScriptedServo:
    """A servo controller whose state is a dict of pulses; ``script`` maps the n-th call of
    ``get_position_us`` rounds (one round = every joint channel once) to a pulse override
    ``{channel: µs}`` that the controller 'moved to by itself' from then on."""

    capabilities: ServoCapabilities = MAESTRO
    pulses_us: dict = field(default_factory=dict)
    sent: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    moving_polls: int = 0
    port_name: str = "scripted"
    moved_behind_back: dict | None = None
    move_after_sends: int | None = None
    position_reads: int = 0

    def set_targets(self, targets: dict) -> None:
        self.sent.append(dict(targets))
        for ch, q in targets.items():
            self.pulses_us[ch] = q / QUARTERS_PER_US
        if self.move_after_sends is not None and len(self.sent) == self.move_after_sends:
            self.pulses_us.update(self.moved_behind_back)

    def set_speed(self, channel, speed):
        pass

    def set_acceleration(self, channel, acceleration):
        pass

    def get_position_us(self, channel: int) -> float:
        self.position_reads += 1
        return self.pulses_us[channel]

    def get_moving_state(self) -> bool:
        if self.moving_polls > 0:
            self.moving_polls -= 1
            return True
        return False

    def get_error_names(self) -> list:
        out, self.errors = list(self.errors), []
        return out

    limped: tuple | None = None
    limp_error: Exception | None = None

    def limp(self, channels) -> None:
        if self.limp_error is not None:
            raise self.limp_error
        self.limped = tuple(channels)


class PlantImu:
    """An MPU-6050 stand-in whose gravity-up follows the rigid plant (module doc)."""

    sample_rate_hz = 100.0

    def __init__(self, model, servo_map, servo: ScriptedServo, clock: Clock, up_start, *,
                 gain: float = 1.0, jammed=(), seed: int = 0, accel_noise: float = 0.03,
                 gyro_noise: float = 5e-4, gyro_bias=(0.01, -0.02, 0.005), ground_rate=None):
        self.model, self.servo_map, self.servo, self.clock = model, servo_map, servo, clock
        self.up_start = tilt.unit(up_start)
        self.gain, self.jammed = gain, tuple(jammed)
        self.rng = np.random.default_rng(seed)
        self.accel_noise, self.gyro_noise = accel_noise, gyro_noise
        self.gyro_bias = np.asarray(gyro_bias, float)
        self.ground_rate = None if ground_rate is None else np.asarray(ground_rate, float)
        self.start_pose = None
        self._last_up = None

    def pose(self):
        knees, hips = self.servo_map.pose_from_pulses(self.servo.pulses_us)
        if self.start_pose is None:
            self.start_pose = (knees.copy(), hips.copy())
        for i in self.jammed:
            knees[i] = self.start_pose[0][i]
        return knees, hips

    def up_body(self) -> np.ndarray:
        knees, hips = self.pose()
        k0, h0 = self.start_pose
        up = self.up_start
        if self.ground_rate is not None:  # the ground turns under the robot (body frame, rad/s)
            up = tilt.from_rotation_vector(-self.ground_rate * self.clock.t) @ up
        rigid = predicted_up(self.model, k0, h0, knees, hips, up, None)
        turn = tilt.rotation_vector(up, rigid) * self.gain
        return tilt.from_rotation_vector(turn) @ up

    def read_samples(self, n: int, period=None) -> list:
        out = []
        R = self.model.imu_rotation
        for _ in range(n):
            self.clock.t += 1.0 / self.sample_rate_hz
            up = self.up_body()
            # the body turns the other way from its gravity-up (yaw is not seen: none is made)
            turn = np.zeros(3) if self._last_up is None else -tilt.rotation_vector(self._last_up, up)
            self._last_up = up
            accel = G * (R.T @ up) + self.rng.normal(0.0, self.accel_noise, 3)
            gyro = self.gyro_bias + R.T @ turn * self.sample_rate_hz + self.rng.normal(0.0, self.gyro_noise, 3)
            out.append(ImuSample(accel=accel, gyro=gyro, temp_c=25.0, accel_saturated=(False,) * 3,
                                 gyro_saturated=(False,) * 3, raw=(0,) * 7, t_s=self.clock.t))
        return out


def tilted_up(deg: float, azimuth_deg: float = 30.0) -> np.ndarray:
    """Gravity-up (body frame) of a body tilted by ``deg`` towards ``azimuth_deg``."""
    a, b = math.radians(deg), math.radians(azimuth_deg)
    return np.array([math.sin(a) * math.cos(b), math.sin(a) * math.sin(b), math.cos(a)])


def rig(model, up_start, *, capabilities: ServoCapabilities = MAESTRO, **plant):
    """(servo, imu, servo_map, clock) standing at the model's stance under ``up_start``."""
    from hexopt.servo import ServoMap

    servo_map = ServoMap.from_model(model)
    knees, hips = model.stance()
    servo = ScriptedServo(capabilities=capabilities, pulses_us=dict(servo_map.pulses_us(knees, hips)))
    clock = Clock()
    imu = PlantImu(model, servo_map, servo, clock, up_start, **plant)
    imu.pose()
    return servo, imu, servo_map, clock


def kabsch(body_points, world_points) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of the rigid motion taking ``body_points`` (n, 3) onto ``world_points`` best in
    least squares (Kabsch, with the reflection excluded): world ≈ R body + t."""
    b, w = np.asarray(body_points, float), np.asarray(world_points, float)
    cb, cw = b.mean(axis=0), w.mean(axis=0)
    u, _, vt = np.linalg.svd((b - cb).T @ (w - cw))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return R, cw - R @ cb


class SerialPlantImu(PlantImu):
    """:class:`PlantImu` of a 3-DOF robot whose feet stay where they stood: the body is the
    rigid motion (:func:`kabsch`, not the solver's own pose) that puts the feet of the joints
    the controller outputs now onto the feet of the start, and reads the start's gravity-up
    turned by it, the turn scaled by ``gain``; ``jammed`` legs keep their start joints, and so
    do the ``jammed_joints`` (``"LF.femur"``, …)."""

    def __init__(self, *args, jammed_joints=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.jammed_joints = tuple(jammed_joints)

    def pose(self):
        angles = self.servo_map.angles_from_pulses(self.servo.pulses_us)
        q = np.column_stack([angles[j] for j in self.model.joint_names])
        if self.start_pose is None:
            self.start_pose = q.copy()
        for i in self.jammed:
            q[i] = self.start_pose[i]
        for name in self.jammed_joints:
            leg, joint = name.split(".")
            i, k = self.model.leg_names.index(leg), self.model.joint_names.index(joint)
            q[i, k] = self.start_pose[i, k]
        return q

    def up_body(self) -> np.ndarray:
        from hexopt.levelling.serial_path import feet_of

        q = self.pose()
        up = self.up_start
        if self.ground_rate is not None:
            up = tilt.from_rotation_vector(-self.ground_rate * self.clock.t) @ up
        R, _ = kabsch(feet_of(self.model, q), feet_of(self.model, self.start_pose))
        turn = tilt.rotation_vector(up, R.T @ up) * self.gain
        return tilt.from_rotation_vector(turn) @ up


def serial_rig(model, up_start, *, capabilities: ServoCapabilities = MAESTRO, **plant):
    """(servo, imu, servo_map, clock) of a 3-DOF ``model`` standing at its stance under ``up_start``."""
    from hexopt.servo import ServoMap

    servo_map = ServoMap.from_model(model)
    q = np.array([leg.stance for leg in model.legs])
    joints = {j: q[:, k] for k, j in enumerate(model.joint_names)}
    servo = ScriptedServo(capabilities=capabilities, pulses_us=dict(servo_map.pulses_us(joints=joints)))
    clock = Clock()
    imu = SerialPlantImu(model, servo_map, servo, clock, up_start, **plant)
    imu.pose()
    return servo, imu, servo_map, clock
