"""Servos with torque: the as-built twin's servos push their joints through the real load path.

The rigid :class:`~hexopt.sim.servo_model.ServoBank` moves each shaft kinematically and MuJoCo's
stiff position actuators make the joint follow. :class:`LoadedServoBank` instead computes the
torque each servo's DC motor puts on its joint, every physics step, from the joint's state in
MuJoCo; the load (the foot's ground reaction, through the leg) is whatever the physics says.
Per servo, in the servo's own terms (knee θ or hip φ, rad; torque at the servo shaft, N·m):

* **Setpoint and dead band.** A pulse means a commanded angle (through the servo as built:
  offset and gain, :func:`~hexopt.sim.servo_model.actual_angle`). When the command leaves the
  dead band around the servo's current setpoint, a *move* starts: the new setpoint is the
  command minus a stop error drawn uniformly inside the dead band (``stop_rng``; without one,
  the band's edge on the side the shaft came from). Commands that stay inside the band do not
  move the servo.
* **Amplifier.** Drive u = clip((setpoint − shaft) / proportional band, −1, 1): full drive
  beyond the band, proportional inside it. (Idealisation: a real analog servo switches its
  motor off inside its dead band and leans on the gear train's friction, hunting when the load
  exceeds it; here the amplifier keeps regulating to the stop point, so no buzz is modelled.)
* **Motor.** τ = τ_stall · (u − ω/ω₀): the DC motor's torque–speed line, with ω the shaft
  speed. Under a load τ_L a fully driven servo turns at ω₀ (1 − τ_L/τ_stall), slower than its
  no-load speed (and than the Maestro's ramp); at rest it sags by τ_L / stiffness, stiffness =
  τ_stall / proportional band.
* **Backlash.** The shaft (where the potentiometer is) and the joint are joined with a play
  of ``backlash`` full width, outside the position loop: the shaft is massless, pushes the joint
  only at an edge of the play and stays there, moving with the joint, for as long as it pushes
  (the force decides, not the position); separated, it moves freely at u · ω₀ inside the play,
  transmitting nothing, until it meets an edge again.

The twin turns the knee torque into the torque on MuJoCo's arm hinge through the four-bar's
virtual work, τ_β = τ_θ · dθ/dβ, and the joint speed the other way, ω_θ = dθ/dβ · β̇
(:class:`hexopt.sim.as_built.ArmToKnee`); the hips act directly. The integration is explicit
(torques from the state at the start of each step): at 1 ms steps the stiffness (≈ 2.7 N·m/rad)
and the motor's damping (τ_stall/ω₀ ≈ 0.05 N·m·s/rad) are far inside its stability limit for
the joints' ≥ 2e-3 kg·m² armature.
"""

from __future__ import annotations

import math

import numpy as np

from hexopt.sim.servo_model import ServoBank, ServoParams

#: A servo whose shaft turns slower than this counts as stopped (``moving`` False), rad/s.
STOPPED_SPEED_RAD_S = math.radians(0.5)
_CONTACT_EPS_RAD = 1e-9


class LoadedServoBank(ServoBank):
    """All servos with torque, stepped together (vectorised); see the module doc.

    Parameters
    ----------
    calibrations, params, initial_angles, offset, gain
        As :class:`~hexopt.sim.servo_model.ServoBank` (``params`` gives the dead band).
    spec : hexopt.sim.as_built.AsBuiltSpec
        Stall torque, no-load speed, proportional band, backlash.
    stop_rng : numpy.random.Generator, optional
        Draws each move's stop point inside the dead band; None: the band's edge.

    Attributes
    ----------
    angle : numpy.ndarray
        Shaft angles (what each servo's potentiometer reads), rad.
    setpoint : numpy.ndarray
        Where each servo's loop is taking its shaft (command minus this move's stop error), rad.
    speed : numpy.ndarray
        Shaft speeds, rad/s.
    torque_nm : numpy.ndarray
        Torque each servo put on its joint in the last step, N·m at the shaft.
    """

    def __init__(self, calibrations, params: ServoParams, initial_angles, *, spec, offset=None,
                 gain=None, deadband_us=None, stop_rng=None):
        super().__init__(calibrations, params, initial_angles, offset=offset, gain=gain,
                         deadband_us=deadband_us)
        self.spec = spec
        self._move_rng = stop_rng
        self.stall_torque = float(spec.stall_torque_nm)
        self.no_load_speed = float(spec.no_load_speed_rad_s)
        self.band = math.radians(spec.proportional_band_deg)
        self.half_play = 0.5 * math.radians(spec.backlash_deg)
        n = len(self.calibrations)
        self.setpoint = self.angle.copy()
        self.speed = np.zeros(n)
        self.torque_nm = np.zeros(n)
        self._was_blocked = np.zeros(n, dtype=bool)
        #: +1: the shaft pushes its joint towards larger angles (at joint + half play), -1:
        #: towards smaller ones, 0: free inside the play.
        self._side = [0] * n
        self._check_moves = True

    def step(self, dt: float) -> np.ndarray:  # pragma: no cover - guard
        raise TypeError("LoadedServoBank is stepped with torque(dt, q, qd), from the physics")

    def _new_moves(self) -> None:
        """Start a move on every servo whose command left the dead band around its setpoint;
        a blocked servo (fault injection) holds where its shaft stands."""
        blocked = self.blocked
        if blocked.any() or self._was_blocked.any():
            newly = blocked & ~self._was_blocked
            self.setpoint[newly] = self.angle[newly]
            self._was_blocked = blocked.copy()
        db = self.deadband_half
        move = ~blocked & (np.abs(self.command - self.setpoint) > db)
        if not move.any():
            return
        if self._move_rng is not None:
            stop_err = self._move_rng.uniform(-1.0, 1.0, int(move.sum())) * db[move]
        else:
            stop_err = np.sign(self.command - self.angle)[move] * db[move]
        self.setpoint[move] = self.command[move] - stop_err

    def set_pulses(self, pulses_us) -> None:
        """As :meth:`ServoBank.set_pulses`; moves start in the next :meth:`torque` step."""
        super().set_pulses(pulses_us)
        self._check_moves = True

    def torque(self, dt: float, q, qd) -> np.ndarray:
        """Advance ``dt`` s given the joints' state; returns each servo's torque on its joint.

        Parameters
        ----------
        dt : float
            Step, s.
        q, qd : sequence of float, length 12
            Joint angles (rad) and speeds (rad/s) in the servos' terms (knee θ, hip φ),
            ``model.servos`` order, at the start of the step.

        Returns
        -------
        numpy.ndarray, shape (12,)
            Torque at each servo shaft acting on its joint, N·m (positive: towards larger
            angles).
        """
        if self._check_moves or self.blocked.any() or self._was_blocked.any():
            self._new_moves()
            self._check_moves = False
        # plain floats: this runs every physics step on 12 numbers, where NumPy's per-call
        # overhead would cost more than the physics step itself
        q, qd = list(q), list(qd)
        angle, setpoint, side = self.angle.tolist(), self.setpoint.tolist(), self._side
        inv_band, w0, stall, hp = 1.0 / self.band, self.no_load_speed, self.stall_torque, self.half_play
        tau, speed = [0.0] * len(q), [0.0] * len(q)
        for i, (qi, vi) in enumerate(zip(q, qd)):
            u = (setpoint[i] - angle[i]) * inv_band
            u = 1.0 if u > 1.0 else (-1.0 if u < -1.0 else u)
            t = stall * (u - vi / w0)  # the torque if the shaft moves with the joint
            if hp == 0.0:
                tau[i], speed[i], angle[i] = t, vi, qi
                continue
            # stay in contact while the contact pushes (massless shaft: the force decides)
            s = side[i]
            if (s > 0 and t <= 0.0) or (s < 0 and t >= 0.0):
                s = 0
            hi, lo = qi + hp, qi - hp
            if s == 0:
                shaft = angle[i] + u * w0 * dt
                # a free shaft that reaches an edge of the play takes the joint along
                s = 1 if shaft >= hi else (-1 if shaft <= lo else 0)
            if s > 0:
                angle[i], speed[i] = hi, vi
                tau[i] = t if t > 0.0 else 0.0
            elif s < 0:
                angle[i], speed[i] = lo, vi
                tau[i] = t if t < 0.0 else 0.0
            else:
                angle[i], speed[i] = shaft, u * w0
            side[i] = s
        self.angle[:] = angle
        self.speed[:] = speed
        self.torque_nm = np.array(tau)
        self.moving = np.abs(self.speed) > STOPPED_SPEED_RAD_S
        return self.torque_nm
