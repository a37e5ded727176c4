"""The MuJoCo twin of the robot, behind the *real* drivers, in lock-step with a ManualClock.

::

    hexopt.imu.MPU6050(twin.i2c_bus, time_source=twin.clock.now, sleep=twin.clock.sleep)
        └─ Mpu6050Emulator ◄── MuJoCo accelerometer + gyro at site "imu"
                               (+ DLPF, datasheet noise and bias; int16 quantisation)
    hexopt.servo.Maestro(twin.maestro_port, timeout=MAESTRO_REPLY_TIMEOUT_S)
        └─ pty ─ PtyMaestroServer ─ MaestroEmulator ──► pulses ──► ServoBank (finite speed,
                                                        dead band) ──► MuJoCo position actuators

A model whose ``[controller]`` is a PCA9685 has no Maestro and no pty: its boards' register
emulators sit on one emulated I²C bus with the MPU-6050 (:attr:`Twin.bus`, a
:class:`~hexopt.sim.twin_servos.WatchedBus`), as on a Raspberry Pi, and the servos take the
pulse each board really emits, counts × its own period (its clock with the error it was built
with)::

    hexopt.servo.pca9685.Pca9685(twin.bus, addresses) ─┐   MPU6050(twin.bus) ─┐
        └─ WatchedBus ── Pca9685Emulator(0x40, clock error) ──► pulses ──► ServoBank ...
                     └── Mpu6050Emulator (0x68)

The I²C path needs no barrier: an emulator acts inside the transfer, so a command's pulses are
in the boards before the driver's call returns, and the bus marks the servos' input changed,
so they take it at the next physics step, as a Maestro command synced through the pty does.

Lock-step: the twin subscribes to :attr:`Twin.clock`. Whenever anybody advances the clock
(a driver's ``sleep``, :meth:`Twin.settle`, the runner), the twin first makes sure the pty
server has fed the emulator every byte written to the port so far, so commands take effect at
the emulated time they were sent, then steps the physics up to the clock's new time (fixed
steps of ``config.timestep_s``; a last partial step lands exactly on the new time). Nothing
moves while the clock stands still, and a run goes as fast as the physics computes.

The "every byte so far" barrier is exact, not a timing guess, and puts no byte of its own on
the line (every byte value belongs to some Maestro protocol: 0xFF starts a Mini SSC packet):
:meth:`PtyMaestroServer.sync <hexopt.emulators.pty_server.PtyMaestroServer.sync>` asks the
server thread, through a pipe of its own, to drain the pty master until it is empty and waits
for it; on Linux a read of an empty pty master first waits for the tty layer's pending input,
so every byte the driver's ``write`` returned for is fed before the barrier returns. (Why not a
fence byte in the serial stream: every value, 0xFF included, means something to a Maestro
protocol; nor a quiet-time heuristic: on a loaded 2-core machine it is late by a physics step
about once in 25 runs.)

The emulators read time from the physics (``twin.time``), which equals ``clock.now()``
between advances and runs through the intermediate steps during one, so servo pulses are
sampled at every physics step, not once per advance.

Usage (the runner's code is the robot's code; only the buses and the clock differ)::

    from hexopt.imu import MPU6050, GravityEstimator
    from hexopt.servo import Maestro, ServoMap
    from hexopt.sim import Twin

    with Twin(model, inclination=math.radians(7.6), yaw=math.radians(40), seed=0) as twin:
        twin.settle(1.0)                                  # drop onto the slope, come to rest
        imu = MPU6050(twin.i2c_bus, time_source=twin.clock.now, sleep=twin.clock.sleep)
        with Maestro(twin.maestro_port, timeout=MAESTRO_REPLY_TIMEOUT_S) as maestro:
            up = GravityEstimator(model.imu_rotation).estimate(imu.read_samples(100)).up_body
            maestro.set_targets(ServoMap(model).targets(knees, hips))
            while maestro.get_moving_state():             # with a Maestro speed limit set
                twin.clock.sleep(0.01)                    # 10 ms of physics per poll
        print(twin.body_tilt(), twin.max_foot_slip())    # the truth, for checking

Anything that waits must wait through ``twin.clock.sleep`` (or ``clock.advance``): a real
``time.sleep`` leaves the robot frozen. Advancing in steps of ~10 ms keeps the lock-step
overhead small (one pty round trip per advance); the physics itself costs ~20–30 µs per
1 ms step.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from hexopt.errors import HexoptError
from hexopt.emulators import ManualClock, MaestroEmulator, Mpu6050Emulator, PtyMaestroServer
from hexopt.emulators.maestro_settings import builder_settings
from hexopt.imu import registers as reg
from hexopt.robot.kinematics import knee_from_arm_angle
from hexopt.robot.leg_kinds import SERIAL_3DOF
from hexopt.sim import mjcf
from hexopt.sim.as_built import conditions_rng, die_temperature, draw_run_conditions
from hexopt.sim.config import TwinConfig
from hexopt.sim.terrain import floor_for_run
from hexopt.sim.twin_imu import DLPF_BANDWIDTH_HZ, ImuSignal  # noqa: F401 - DLPF_BANDWIDTH_HZ re-exported
from hexopt.sim.twin_servos import ServoDrive, pca9685_boards, place_servos, servo_bank

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - depends on the install
    raise ImportError("hexopt.sim needs MuJoCo: pip install 'hexopt[sim]' (mujoco>=3.1)") from exc


class TwinDivergenceError(HexoptError):
    """The twin's physics blew up (MuJoCo reset its state): the run cannot go on. Raised from
    inside a driver call (the lock-step clock advances the physics), so the runner records it
    as a fault like any hardware fault."""

_MIN_PARTIAL_STEP_S = 1e-7

#: The Maestro driver's read timeout on the twin's pty, s, wall clock. The emulator answers from
#: a thread of the host, which shares its cores with the physics and, in a test run or a sweep,
#: with other workers: a reply can take longer than a real Maestro's (about a millisecond over
#: USB) with no robot time passing, since the lock-step clock stands still while the driver
#: waits. The driver's own default (0.1 s) is for the real board; a query the twin leaves
#: unanswered (the ``maestro-silent`` fault) still ends in the same timeout error.
MAESTRO_REPLY_TIMEOUT_S = 0.5


class _PhysicsClock:
    """``now()`` = the twin's physics time (what the emulators read)."""

    def __init__(self, twin):
        self._twin = twin

    def now(self):
        return self._twin._t


class _RodLinkageLegs:
    """The rod-linkage leg kind's parts of :class:`Twin`: its pose (knees, hips), MJCF, servo
    drive, Maestro settings and joint read-outs. The 3-DOF twin
    (:class:`hexopt.sim.twin_serial.SerialTwin`) overrides each with its own."""

    def _stance_pose(self, stance):
        """The pose to start at: (knees, hips), each (6,) rad (default ``model.stance()``)."""
        if stance is None:
            return self.model.stance()
        return np.asarray(stance[0], float), np.asarray(stance[1], float)

    def _servo_angles(self, pose):
        """The pose's joint angles in ``model.servos`` order (hip, knee per leg), rad."""
        knees, hips = pose
        return np.ravel(np.column_stack([hips, knees]))

    def _pose_of(self, angles):
        """The inverse of :meth:`_servo_angles`: (knees, hips) of servo-order angles."""
        return angles[1::2].copy(), angles[0::2].copy()

    def _mjcf(self, pose) -> str:
        """The MJCF of the robot standing at ``pose``."""
        knees, hips = pose
        return mjcf.twin_mjcf(self.model, self.inclination, self.yaw, knees, hips, self.config,
                              self.build, ground_turns=self.ground_motion is not None,
                              terrain=self.terrain, stand=self.stand)

    def _servo_drive(self, m):
        """The servos' drive of the MuJoCo model ``m``; indexes the hip and arm hinges."""
        drive = ServoDrive(self.model, self.servos, self.build, m, self.mj_data)
        self._hip_q, self._arm_q = drive.hip_q, drive.arm_q
        self._servo_hip = np.arange(0, 12, 2)
        self._servo_knee = np.arange(1, 12, 2)
        return drive

    def _maestro_settings(self):
        """The emulated Maestro's settings as a builder makes them, "On startup or error" = Ignore."""
        return builder_settings(self.model, on_error="ignore")

    def joint_angles(self):
        """(knees, hips), each (6,) rad, ``model.leg_names`` order, from the physics.

        Knees are recovered from the arm hinge angle β through the four-bar.
        """
        q = self.mj_data.qpos
        hips = q[self._hip_q].copy()
        if self.build is not None:
            knees = np.array([self.build.knee_from_arm(self.model, i, float(b))
                              for i, b in enumerate(q[self._arm_q])])
        else:
            knees = np.array([knee_from_arm_angle(self.model, n, float(b))
                              for n, b in zip(self.model.leg_names, q[self._arm_q])])
        return knees, hips

    def servo_angles(self):
        """(knees, hips), each (6,) rad: the servo shafts' angles (the actuators' targets)."""
        a = self.servos.angle
        return a[self._servo_knee].copy(), a[self._servo_hip].copy()

    def servo_torques(self):
        """(knees, hips), each (6,) N·m: the torque each servo put on its joint in the last
        step, at the servo shaft (torque servos only; zeros for rigid ones)."""
        t = getattr(self.servos, "torque_nm", np.zeros(12))
        return t[self._servo_knee].copy(), t[self._servo_hip].copy()


class Twin(_RodLinkageLegs):
    """MuJoCo twin of ``model`` standing on a slope, served through the hardware emulators.

    A ``serial-3dof`` model gets the 3-DOF twin, :class:`hexopt.sim.twin_serial.SerialTwin`
    (a subclass: its legs, its servos and its read-outs' (6, 3) joint layout).

    Parameters
    ----------
    model : hexopt.Model
    inclination : float
        Slope of the ground, rad.
    yaw : float
        Heading of the robot from the uphill direction, rad, counter-clockwise seen from above
        (0: facing uphill) — the convention of :func:`hexopt.robot.tilt.up_on_slope`.
    seed : int, optional
        Seeds the IMU biases and noise.
    config : TwinConfig, optional
    stance : (knees, hips), optional
        Initial joint angles (6,) each, rad; default ``model.stance()`` (a 3-DOF model: a (6, 3)
        array of (coxa, femur, tibia), :class:`hexopt.sim.twin_serial.SerialTwin`). The Maestro emulator
        starts with these angles' pulses (by the model's calibration), the servos at the
        angles those pulses mean to them (these angles, unless ``build`` says otherwise).
    build : hexopt.sim.as_built.AsBuilt, optional
        The robot as built: its servos (offset, gain, dead-band stop point, backlash,
        stiffness, torque), IMU (offsets, scale, cross-axis, mounting, temperature) and
        geometry (links, hips, centre of mass) drive the physics; the drivers and the solver
        still believe ``model``. None (default): the robot as drawn, exactly. Either way the
        Maestro is set up as the README tells a builder
        (:func:`hexopt.emulators.maestro_settings.builder_settings`): each servo channel's
        Min/Max covers its calibrated pulse limits, "On startup or error" = Ignore. The run
        seed also draws the ambient temperature and time since power-on
        (:func:`hexopt.sim.as_built.draw_run_conditions` from
        :func:`~hexopt.sim.as_built.conditions_rng`'s ``"run"`` stream; ``ambient_c`` (°C)
        replaces the ambient drawn) and, with a random stop point,
        where each servo stops in its dead band on each move.

    Attributes
    ----------
    clock : ManualClock
        Emulated time; pass ``clock.now`` / ``clock.sleep`` to the drivers.
    i2c_bus : Mpu6050Emulator
        The MPU-6050 emulator (its registers, the faults' hooks).
    bus : Mpu6050Emulator or WatchedBus
        What the drivers open as the I²C bus: the MPU-6050 emulator itself (a Maestro robot),
        or one bus with it and the PCA9685 boards (``[controller] kind = "pca9685"``).
    boards : list of Pca9685Emulator
        The PCA9685 boards (board order; empty for a Maestro), started at power-on, each with
        ``build.board_clock_error`` (none as drawn).
    gpio : hexopt.emulators.gpio_edges_emulator.EmulatedGpio or None
        The host's GPIO lines, the model's ``[controller] clock_probes`` wired to the boards'
        outputs (None for a Maestro).
    maestro_port : str or None
        pty path that :class:`hexopt.servo.Maestro` opens (None with PCA9685 boards).
    maestro : MaestroEmulator or BoardOutputs
        What the servos take their pulses from.
    server : PtyMaestroServer or None
    servos : ServoBank or LoadedServoBank
        The 12 servos, in ``model.servos`` order (hip, knee per leg; a 3-DOF model's 18: coxa,
        femur, tibia): rigid (as drawn, or a build with ``rigid_servos``) or torque-limited (as
        built).
    accel_bias_m_s2, gyro_bias_rad_s : numpy.ndarray
        The biases drawn for this twin, IMU frame (``config.imu``; the as-built offsets are
        in ``build``).
    build : AsBuilt or None
    conditions : hexopt.sim.as_built.RunConditions or None
        The run's ambient temperature and time since power-on (with a build).
    mj_model, mj_data : mujoco.MjModel, mujoco.MjData
    xml : str
        The generated MJCF.
    """

    def __new__(cls, model, *args, **kwargs):
        # A 3-DOF model's twin is the serial one (its legs, servos and read-outs): Twin(model)
        # is the one way in for every leg kind.
        if cls is Twin and getattr(model, "leg_kind", None) == SERIAL_3DOF:
            from hexopt.sim.twin_serial import SerialTwin  # noqa: PLC0415 - only for such a model

            cls = SerialTwin
        return super().__new__(cls)

    def __init__(self, model, *, inclination, yaw, seed=0, config=TwinConfig(), stance=None,
                 build=None, ground_motion=None, terrain=None, stand=None, ambient_c=None):
        self.model = model
        #: A ground that is not one plane (:class:`hexopt.sim.terrain.Ramp`; a build whose
        #: family has an uneven floor: :class:`hexopt.sim.terrain.UnevenFloor` on the ramp or
        #: on the plane, its bumps drawn from the run seed), None: the plane of ``inclination``
        #: and ``yaw``.
        self.terrain = floor_for_run(terrain, build, seed, inclination, yaw, ground_motion)
        #: A box under the body (:class:`hexopt.sim.stand.Stand`): the body rests on it, legs in
        #: the air; None: the robot stands on its feet.
        self.stand = stand
        #: How the ground turns once :meth:`start_ground_motion` is called
        #: (:class:`hexopt.sim.ground_motion.GroundMotion`); None: it stands still.
        self.ground_motion = ground_motion
        self.inclination = float(inclination)
        self.yaw = float(yaw)
        self.seed = seed
        self.config = config
        self.build = build
        pose = self._stance_pose(stance)
        # run seed: gyro bias, noise (as always), the stop points; the fourth child is no longer
        # used (the run conditions have their own stream, conditions_rng)
        rng_bias, rng_noise, rng_stop, _ = (np.random.default_rng(s) for s in
                                            np.random.SeedSequence(seed).spawn(4))
        initial_us, pose = self._place_servos(pose, rng_stop)
        self._load_physics(pose)
        self._index_model()
        self.imu_signal = ImuSignal(config.imu, build, rng_bias, rng_noise, self.mj_data.sensordata,
                                    self._acc_adr, self._gyr_adr)
        self.accel_bias_m_s2 = self.imu_signal.accel_bias_m_s2
        self.gyro_bias_rad_s = self.imu_signal.gyro_bias_rad_s
        self.conditions = None if build is None else draw_run_conditions(
            build.spec, conditions_rng(seed, "run", build.build_seed))
        if self.conditions is not None and ambient_c is not None:
            self.conditions = replace(self.conditions, ambient_c=float(ambient_c))
        if build is not None:
            self.imu_signal.gyro_t0_c = float(self.die_temperature(0.0))
        self._start_emulators(initial_us, 25.0 if build is None else self.die_temperature)

        self._foot_ref = None
        self._max_slip = 0.0
        self.steps = 0
        #: Fault injection (:class:`hexopt.sim.faults.FaultSet`): ``faults.step(twin)`` runs at
        #: the start of every physics step, before the servos are updated; None: no faults.
        self.faults = None
        #: Called as ``on_step(twin)`` after every physics step (the video recorder,
        #: :mod:`hexopt.sim.video`; it must not change the physics); None: nothing.
        self.on_step = None

    # -- start-up --------------------------------------------------------------------------

    def _place_servos(self, pose, rng_stop):
        """The servos at the stance's pulses (by the model's calibration), turned into angles by
        the servos as built; returns (the pulses {channel: µs}, the pose as they stand)."""
        nominal = self._servo_angles(pose)
        initial_us = {cal.channel: cal.pulse_us(a) for cal, a in zip(self.model.servos, nominal)}
        self.servos = servo_bank(self.model, self.config, self.build, nominal, rng_stop)
        placed = place_servos(self.servos, self.model, initial_us)
        return initial_us, (pose if placed is None else self._pose_of(placed))

    def _load_physics(self, pose):
        """The MJCF of the robot standing at ``pose``, loaded and at its keyframe."""
        self.xml = self._mjcf(pose)
        self.mj_model = mujoco.MjModel.from_xml_string(self.xml)
        if self.terrain is not None:
            self.mj_model.hfield_data[:] = self.terrain.mjcf("")[2]
        self.mj_data = mujoco.MjData(self.mj_model)
        mujoco.mj_resetDataKeyframe(self.mj_model, self.mj_data, 0)
        mujoco.mj_forward(self.mj_model, self.mj_data)
        self._dt = float(self.config.timestep_s)
        self._t = 0.0
        self._closed = False

    def _index_model(self):
        """The MuJoCo ids the twin reads and writes, the ground plane's pose and the servo drive."""
        m = self.mj_model
        self._body_id = m.body("body").id
        self._tip_ids = np.array([m.site(f"{n}_tip").id for n in self.model.leg_names])
        acc = m.sensor("imu_accel")
        gyr = m.sensor("imu_gyro")
        self._acc_adr = slice(m.sensor_adr[acc.id], m.sensor_adr[acc.id] + 3)
        self._gyr_adr = slice(m.sensor_adr[gyr.id], m.sensor_adr[gyr.id] + 3)
        self._normal = mjcf.ground_normal(self.inclination, self.yaw)
        # the ground plane: world_from_ground now (its origin stays at the world's: the turning
        # axis goes through it); with a ground motion, the hinge the twin prescribes per step
        self._ground_o = np.zeros(3)
        self._ground_R = mjcf.world_from_ground(self.inclination, self.yaw)
        self._ground_t0 = None
        if self.ground_motion is not None:
            from hexopt.sim.ground_motion import GroundPose

            j = m.joint("ground_turn").id
            self._ground_q, self._ground_v = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
            self._ground_pose = GroundPose(self.inclination, self.yaw, np.zeros(3))
        self._drive = self._servo_drive(m)

    def _probe_lines(self):
        """The host's GPIO lines with the model's clock probes wired to the boards
        (:class:`hexopt.emulators.gpio_edges_emulator.EmulatedGpio`), stamped by the host's
        clock as built."""
        from hexopt.emulators.gpio_edges_emulator import EmulatedGpio, probe_wiring

        host = 0.0 if self.build is None else self.build.host_clock_error
        return EmulatedGpio(probe_wiring(self.model, self.boards), now=self.clock.now, sleep=self.clock.sleep,
                            seed=[int(self.seed or 0), 0x6770696F], host_clock_error=host)

    def _start_emulators(self, initial_us, temperature):
        """The clock, the MPU-6050 emulator and the servo controller's: the Maestro and its pty
        server, or the PCA9685 boards on the MPU-6050's bus (:meth:`_start_boards`)."""
        self._phys_clock = _PhysicsClock(self)
        self.clock = ManualClock()
        self.i2c_bus = Mpu6050Emulator(self._imu_signal, clock=self._phys_clock,
                                       accel_bias_m_s2=self.accel_bias_m_s2,
                                       gyro_bias_rad_s=self.gyro_bias_rad_s,
                                       temperature_c=temperature,
                                       self_test=(0, 0, 0, 0) if self.build is None else self.build.imu_self_test)
        self.bus = self.i2c_bus
        self.boards, self.gpio = [], None
        self.fence_timeouts = 0  # lock-step barriers that timed out (server dead)
        if self.model.controller.kind == "pca9685":  # no Maestro: the boards on the IMU's bus
            self.boards, self.bus, self.maestro = pca9685_boards(self.model, self.build, self.i2c_bus,
                                                                 self._drive.on_maestro_change)
            self.gpio = self._probe_lines()
            self.server = self.maestro_port = None
            self.clock.subscribe(self._on_advance)
            return
        # the builder's Channel Settings (README, "Pololu Mini Maestro 12 (servos)"), as drawn
        # and as built: on the smallest Mini Maestro that fits, each servo channel's Min/Max
        # covers its calibrated limits (rounded out to the 16 us the Maestro stores), "On
        # startup or error" = Ignore, start-up speed/acceleration 0 (the runner sets its own)
        self.maestro = MaestroEmulator(clock=self._phys_clock, initial_us=initial_us,
                                       settings=self._maestro_settings(),
                                       on_change=self._drive.on_maestro_change)
        self.server = PtyMaestroServer(self.maestro).start()
        self.maestro_port = self.server.port_path
        self.clock.subscribe(self._on_advance)

    # -- lifecycle -------------------------------------------------------------------------

    def close(self):
        """Stop the pty server and detach from the clock (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.clock.unsubscribe(self._on_advance)
        except ValueError:
            pass
        if self.server is not None:
            self.server.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- lock-step -------------------------------------------------------------------------

    def _on_advance(self, _t_old, t_new):
        if self._closed:
            return
        self.sync_port()
        self._step_to(t_new)

    def sync_port(self, timeout=None):
        """Block until the Maestro emulator has processed every byte written to the port so
        far (called before each clock advance). Returns False on timeout (server dead). With
        PCA9685 boards there is nothing to wait for (True): a transfer acts before it returns."""
        if self.server is None:
            return True
        if not self.server.running:
            return False
        timeout = self.config.pty_sync_timeout_s if timeout is None else timeout
        ok = self.server.sync(timeout)
        if not ok and self.server.running:
            self.fence_timeouts += 1
        return ok

    def _step_to(self, t_end):
        m, d = self.mj_model, self.mj_data
        dt = self._dt
        while True:
            rem = t_end - self._t
            if rem < _MIN_PARTIAL_STEP_S:
                break
            h = dt if rem > dt - _MIN_PARTIAL_STEP_S else rem
            if self.faults is not None:
                self.faults.step(self)
            if self.ground_motion is not None:
                self._move_ground(self._t)
            self._drive.update(h, self._t, self.maestro)
            if h != dt:
                m.opt.timestep = h
                mujoco.mj_step(m, d)
                m.opt.timestep = dt
            else:
                mujoco.mj_step(m, d)
            self._t = t_end if rem - h < _MIN_PARTIAL_STEP_S else self._t + h
            d.time = self._t
            self.steps += 1
            self.imu_signal.filter(h, self.mj_data.sensordata, self._dlpf_cfg())
            # the chip samples on its own clock: every sample due by the end of this step is
            # taken from this step's physics, not when the driver later reads it
            self.i2c_bus.update()
            if self._foot_ref is not None:
                self._track_slip()
            if self.on_step is not None:
                self.on_step(self)
        self._t = max(self._t, t_end)
        d.time = self._t
        # mj_step leaves positions (xpos, xmat, site_xpos) at the start of its last step;
        # bring them to the final qpos so every read-out describes the same instant
        mujoco.mj_kinematics(m, d)
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise TwinDivergenceError(
                f"twin physics diverged at t = {self._t:.4f} s (MuJoCo reset the state: "
                f"bad qacc); try a smaller config.timestep_s or softer contacts")

    def die_temperature(self, t=None):
        """The IMU's die temperature, °C, at twin time ``t`` (default now): the run's ambient
        plus the power-on warm-up (as built); 25 °C for the robot as drawn."""
        t = self._t if t is None else t
        if self.build is None:
            return 25.0
        return float(die_temperature(t, self.conditions, self.build.spec))

    def _dlpf_cfg(self):
        return self.i2c_bus.regs[reg.CONFIG] & 0x07

    def _imu_signal(self, _t):
        """Specific force (m/s²) and rate (rad/s), IMU frame, at twin time ``_t`` (the
        emulator's sample source, :class:`hexopt.sim.twin_imu.ImuSignal`)."""
        temperature = None if self.build is None else self.die_temperature(_t)
        return self.imu_signal.sample(self._dlpf_cfg(), temperature)

    def _move_ground(self, t):
        """Prescribe the ground's hinge for the step from twin time ``t``: the angle and rate
        :attr:`ground_motion` has then (held at 0 before it starts), so the contacts see the
        plane's true velocity."""
        if self._ground_t0 is None:
            delta = rate = 0.0
        else:
            delta = self.ground_motion.added(t - self._ground_t0)
            rate = self.ground_motion.rate(t - self._ground_t0)
        self.mj_data.qpos[self._ground_q] = delta
        self.mj_data.qvel[self._ground_v] = rate
        self._ground_o, R = self._ground_pose.pose(delta)
        self._ground_R, self._normal = R, R[:, 2].copy()

    def _feet_on_ground(self):
        """Foot tips in the ground plane's own frame (z along its normal), m."""
        return (self.mj_data.site_xpos[self._tip_ids] - self._ground_o) @ self._ground_R

    def _track_slip(self):
        d = self._feet_on_ground() - self._foot_ref
        d[:, 2] = 0.0  # along the plane only
        s = float(np.sqrt((d * d).sum(axis=1)).max())
        if s > self._max_slip:
            self._max_slip = s

    # -- driving ---------------------------------------------------------------------------

    def settle(self, seconds=None):
        """Advance the clock by ``seconds`` (default ``config.settle_s``) so the robot drops
        onto the slope and comes to rest; then start measuring foot slip from here.

        Returns
        -------
        float
            Largest generalised speed |qvel| at the end (rad/s or m/s): ~0 when at rest.
        """
        self.clock.advance(self.config.settle_s if seconds is None else float(seconds))
        self.reset_slip()
        return float(np.abs(self.mj_data.qvel).max())

    def reset_slip(self):
        """Measure foot slip from the current foot positions on (in the ground's frame: a
        moving ground carries its feet without slip)."""
        self._foot_ref = self._feet_on_ground()
        self._max_slip = 0.0

    def start_ground_motion(self, t0=None):
        """Start :attr:`ground_motion` at twin time ``t0`` (default now): from then on the
        ground plane turns about the horizontal axis in it through the world's origin (under
        the body's centre as placed) that steepens the slope (:mod:`hexopt.sim.ground_motion`).
        No-op without one, or once started."""
        if self.ground_motion is None or self._ground_t0 is not None:
            return
        self._ground_t0 = self._t if t0 is None else float(t0)

    def ground_added(self):
        """The turn the ground has added to the slope so far, rad (0 standing still)."""
        if self._ground_t0 is None:
            return 0.0
        return self.ground_motion.added(self._t - self._ground_t0)

    # -- read-outs (truth from the physics, for checking) ----------------------------------

    @property
    def time(self):
        """Physics time, s (equals ``clock.now()`` between clock advances)."""
        return self._t

    def body_rotation(self):
        """World-from-body rotation (3, 3)."""
        return self.mj_data.xmat[self._body_id].reshape(3, 3).copy()

    def true_up_body(self):
        """Gravity-up unit vector in the body frame (from MuJoCo's state and gravity)."""
        g = np.asarray(self.mj_model.opt.gravity, float)
        return self.body_rotation().T @ (-g / np.linalg.norm(g))

    def body_tilt(self):
        """Angle between body z and the world vertical, rad."""
        u = self.true_up_body()
        return math.atan2(math.hypot(u[0], u[1]), u[2])

    def servos_moving(self):
        """True while any servo shaft is moving toward its command."""
        return bool(self.servos.moving.any())

    def foot_positions_world(self):
        """Foot tips H (6, 3), world frame, m."""
        return self.mj_data.site_xpos[self._tip_ids].copy()

    def foot_positions_body(self):
        """Foot tips H (6, 3), body frame, m (compare with :func:`hexopt.feet`)."""
        d = self.mj_data
        return (self.foot_positions_world() - d.xpos[self._body_id]) @ self.body_rotation()

    def max_foot_slip(self):
        """Largest displacement of a foot in the ground plane since :meth:`settle`, m."""
        return self._max_slip

    def ground_normal(self):
        """Unit normal of the slope, world frame (as it is now, for a moving ground; for a
        terrain, the plane the robot was placed on)."""
        return self._normal.copy()

    def ground_normals_at(self, points):
        """Unit normals (N, 3), world, of the ground under ``points`` (N, 3): the terrain's
        at each point's x-y, or the plane's."""
        P = np.atleast_2d(np.asarray(points, float))
        if self.terrain is not None:
            return self.terrain.normals(P)
        return np.tile(self._normal, (len(P), 1))

    def body_position(self):
        """The body frame's origin, world, m."""
        return self.mj_data.xpos[self._body_id].copy()

    def body_touches_ground(self):
        """Whether the body's box is in contact with the ground (a fallen or bellied robot)."""
        d, m = self.mj_data, self.mj_model
        box, ground = m.geom("body_box").id, m.geom("ground").id
        for k in range(d.ncon):
            c = d.contact[k]
            if {int(c.geom1), int(c.geom2)} == {box, ground}:
                return True
        return False
