"""The run log as MCAP with ROS 2 messages (``hexopt level --mcap run.mcap``), and back.

:class:`McapSink` is a sink of :class:`hexopt.record.RunLog`: it gets every row the CSV gets
(the same ``write(t, roll, pitch, iteration, knees, hips, event, detail, sample)``), plus, on
``sample`` rows, the IMU sample the row was computed from, and writes them as ROS 2 messages
(CDR, ``ros2msg`` schemas, the ``ros2`` MCAP profile), so ``ros2 bag`` (the MCAP storage
plugin) and Foxglove open the run next to the rest of a robot's data:

==================  ==============================  ============================================
topic               type                            one message per
==================  ==============================  ============================================
``/imu/data``       ``sensor_msgs/msg/Imu``         ``sample`` row
``/joint_states``   ``sensor_msgs/msg/JointState``  ``sample`` row
``/rosout``         ``rcl_interfaces/msg/Log``      event row (every other row)
``/servo_pulses``   ``sensor_msgs/msg/JointState``  ``sample`` row (3-DOF legs only)
==================  ==============================  ============================================

``/imu/data`` (frame ``imu_link``, the IMU's own axes): ``linear_acceleration`` is the
sample's specific force, m/s² (the calibration's IMU correction applied, as the runner used
it); ``angular_velocity`` the sample's rate, rad/s, as the sensor gives it (bias not removed:
the run's ``gyro_bias`` event has it); ``orientation`` the attitude the runner logged for the
row (the paper's roll and pitch, eqs. 1–2, of its fused gravity-up), as the rotation of
``imu_link`` in a gravity-aligned frame (z up) with yaw 0: the IMU measures no heading.
Covariances (row-major, x y z): the orientation's yaw variance is :data:`YAW_UNKNOWN_VARIANCE`
(no estimate, so it is marked unknown; the Imu message's own marker, -1 in element 0, means
"no orientation at all" and would discard the roll and pitch too); roll, pitch, rate and
acceleration variances are the MPU-6050's noise at the driver's DLPF (:data:`TILT_VARIANCE`,
:data:`ACCEL_VARIANCE`, :data:`GYRO_VARIANCE`). A row without a sample gets -1 in element 0 of
the rate and acceleration covariances (no estimate).

``/joint_states``: names ``<LEG>_knee`` then ``<LEG>_hip`` (the model's leg names), positions
in rad: the pose the runner holds at that row (no velocity, no effort); NaN for legs without
knees and hips. A sink made with other ``joint_names`` (a 3-DOF model's coxa, femur, tibia)
appends ``<LEG>_<joint>`` for each of them, joint by joint (``LF_coxa … RR_coxa, LF_femur …``),
and writes a fourth stream, :data:`PULSES_TOPIC` (``sensor_msgs/msg/JointState``, the same
names, ``position`` the pulse each joint's channel was last sent or read back, µs, not rad:
NaN before any), one message per ``sample`` row.

``/rosout``: ``name`` ``hexopt``, ``function`` the event (:data:`hexopt.record.EVENTS`),
``msg`` ``"<event>: <detail>"`` plus a tail ``" (roll R deg, pitch P deg, iteration N)"``
(roll and pitch as in the CSV, left out when the row has none), ``level`` by event
(:data:`EVENT_LEVELS`).

Time: every stamp (header, log and publish time) is the row's ``t_s`` plus the run's clock
offset, ns; ``hexopt level`` makes the offset the wall-clock time (UNIX epoch) at which the
runner's clock read its start, so stamps are UTC, like the rest of a robot's recording. The
offset is in the file's ``hexopt`` metadata record (``clock_offset_ns``), so
:func:`read_rows` gives back ``t_s`` exactly.

No lost data: every row is its own chunk, written and flushed at once (an MCAP chunk is
written whole, so a run killed outright leaves every row but no summary section: ``mcap
recover`` restores the index); :meth:`McapSink.close` writes the summary and footer, which
``hexopt level`` does after faults, SIGTERM and Ctrl-C as it closes the CSV.

Writing needs the ``mcap`` package (the messages are encoded here: :class:`_Cdr`, checked
against ``mcap-ros2-support``'s decoder by the tests); reading (:func:`read_rows`, ``hexopt
plot run.mcap``) also ``mcap-ros2-support``; both: ``pip install '.[logs]'``. The robot path
imports this module only for ``--mcap``.
"""

from __future__ import annotations

import math
import re
import struct

from hexopt.errors import HexoptError
from hexopt.record import KNEE_HIP, RunLogError

#: The streams (topic -> ROS 2 type).
TOPICS = {"/imu/data": "sensor_msgs/msg/Imu", "/joint_states": "sensor_msgs/msg/JointState",
          "/rosout": "rcl_interfaces/msg/Log"}
#: The pulses' stream of a sink with joints beyond the knees and hips (a JointState in µs).
PULSES_TOPIC = "/servo_pulses"
#: frame_id of the IMU messages (the IMU's own axes: hexopt.robot.model.Model.imu_rotation
#: turns them into the body frame).
IMU_FRAME = "imu_link"
#: ``name`` of the /rosout messages.
LOGGER_NAME = "hexopt"

#: rcl_interfaces/msg/Log levels.
DEBUG, INFO, WARN, ERROR, FATAL = 10, 20, 30, 40, 50
#: Level of each event's /rosout message (any event not listed: INFO).
EVENT_LEVELS = {"give_up": WARN, "maestro_errors": WARN, "reinit": WARN, "resync": WARN,
                "interrupted": WARN, "fault": ERROR}

#: MPU-6050 noise through the driver's default DLPF (DLPF_CFG 3: 44 Hz accelerometer, 42 Hz
#: gyro bandwidth), as variances per sample and axis. MPU-6000/6050 Product Specification
#: rev. 3.4, §6.2: accelerometer noise power spectral density 400 µg/√Hz; §6.1: gyro rate noise
#: spectral density 0.005 °/s/√Hz; a first-order low-pass of bandwidth f passes the noise of
#: π/2·f Hz. Accelerometer, (m/s²)²: (400e-6 · 9.80665 · √(π/2 · 44))² ≈ 1.06e-3.
ACCEL_VARIANCE = (400e-6 * 9.80665 * math.sqrt(math.pi / 2 * 44.0)) ** 2
#: Gyro, (rad/s)²: (0.005 · π/180 · √(π/2 · 42))² ≈ 5.0e-7. See :data:`ACCEL_VARIANCE`.
GYRO_VARIANCE = (math.radians(0.005) * math.sqrt(math.pi / 2 * 42.0)) ** 2
#: Roll and pitch variance of the logged attitude, rad²: the tilt noise of one accelerometer
#: sample (σ_a / g)², an upper bound for the fused trace (the filter averages ~0.5 s of them);
#: calibration and mounting errors are not in it.
TILT_VARIANCE = ACCEL_VARIANCE / 9.80665 ** 2
#: Yaw variance, rad²: no estimate (no magnetometer; the yaw of the quaternion is 0 by
#: convention). A huge variance, so a fusing consumer ignores the yaw.
YAW_UNKNOWN_VARIANCE = 1e6

_STD_HEADER = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
_SEP = "================================================================================\n"
#: The message definitions, as rosbag2 stores them (the type, then each dependency).
MSGDEFS = {
    "sensor_msgs/msg/Imu": """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
""" + _STD_HEADER + _SEP + """MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
""" + _SEP + """MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
""",
    "sensor_msgs/msg/JointState": """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
""" + _STD_HEADER,
    "rcl_interfaces/msg/Log": """byte DEBUG=10
byte INFO=20
byte WARN=30
byte ERROR=40
byte FATAL=50
builtin_interfaces/Time stamp
uint8 level
string name
string msg
string file
string function
uint32 line
""" + _SEP + """MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
""",
}

#: The tail of a /rosout message: roll and pitch (when the row has them) and the iteration.
_TAIL = re.compile(r" \((?:roll (\S+) deg, pitch (\S+) deg, )?iteration (\d+)\)$")

#: The Python packages this module needs (import name, pip name).
PACKAGES = (("mcap", "mcap"), ("mcap_ros2", "mcap-ros2-support"))


class McapUnavailableError(HexoptError, ImportError):
    """``mcap`` or ``mcap-ros2-support`` is not installed (the message names it)."""


def require_mcap(needed_by: str, packages=PACKAGES) -> None:
    """Raise :class:`McapUnavailableError` naming the missing package and its pip command
    (``packages``: (import name, pip name) pairs; writing needs ``mcap`` only, reading both).

    Checked before anything moves (``hexopt level --mcap`` must not find out after the run).
    """
    import importlib.util

    for module, pip_name in packages:
        if importlib.util.find_spec(module) is None:
            raise McapUnavailableError(
                f"{needed_by} needs the Python package {pip_name!r}, which is not installed "
                f"here: pip install mcap mcap-ros2-support (the extra 'logs': pip install '.[logs]')")


def quaternion_from_paper_roll_pitch(roll: float, pitch: float) -> tuple:
    """The IMU's orientation (x, y, z, w) in a gravity-aligned frame (z up), yaw 0, from the
    paper's roll and pitch (rad, eqs. 1–2, IMU axes).

    The paper's angles are the tilts of IMU x and y from the horizontal: gravity-up in IMU axes
    is u = (sin roll, sin pitch, √(1 − sin² roll − sin² pitch)) (the IMU upright). The rotation
    R = Rz(0)·Ry(θ)·Rx(φ) (ROS's fixed-axis roll φ about x, then pitch θ about y) with
    Rᵀ·ẑ = u has θ = asin(−u_x), φ = atan2(u_y, u_z).
    """
    sx, sy = math.sin(roll), math.sin(pitch)
    ux, uy, uz = sx, sy, math.sqrt(max(0.0, 1.0 - sx * sx - sy * sy))
    phi, theta = math.atan2(uy, uz), math.asin(max(-1.0, min(1.0, -ux)))
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    return (sr * cp, cr * sp, -sr * sp, cr * cp)


def paper_roll_pitch_from_quaternion(x: float, y: float, z: float, w: float) -> tuple:
    """The inverse of :func:`quaternion_from_paper_roll_pitch`: the paper's roll and pitch (rad)
    of the IMU's orientation (gravity-up in IMU axes is the rotation's third row)."""
    ux = 2 * (x * z - w * y)
    uy = 2 * (y * z + w * x)
    uz = 1 - 2 * (x * x + y * y)
    return math.atan2(ux, math.hypot(uy, uz)), math.atan2(uy, math.hypot(ux, uz))


def _diag(a: float, b: float, c: float) -> tuple:
    return (a, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, c)


class _Cdr:
    """A little-endian CDR (XCDR1, what ROS 2's rmw writes) message: the 4-byte encapsulation
    header, then each field aligned to its own size from the end of the header. Hand-written
    for the three message types here: mcap-ros2-support's generic encoder costs ~1 ms a row in
    Python, this ~0.03 ms (tests/unit/records/test_mcap_log.py reads every message back with that package's
    decoder)."""

    __slots__ = ("buf",)

    def __init__(self):
        self.buf = bytearray(b"\x00\x01\x00\x00")

    def _align(self, n: int) -> None:
        self.buf += bytes(-(len(self.buf) - 4) % n)

    def u8(self, v: int) -> "_Cdr":
        self.buf += _U8.pack(v)
        return self

    def u32(self, v: int) -> "_Cdr":
        self._align(4)
        self.buf += _U32.pack(v)
        return self

    def stamp(self, ns: int) -> "_Cdr":
        self._align(4)
        self.buf += _STAMP.pack(ns // 1_000_000_000, ns % 1_000_000_000)
        return self

    def string(self, text: str) -> "_Cdr":
        data = text.encode("utf-8") + b"\x00"
        self.u32(len(data))
        self.buf += data
        return self

    def f64s(self, values) -> "_Cdr":
        """Fixed-size float64 fields or arrays (no length)."""
        self._align(8)
        self.buf += struct.pack(f"<{len(values)}d", *values)
        return self

    def f64_seq(self, values) -> "_Cdr":
        self.u32(len(values))
        return self.f64s(values) if len(values) else self

    def string_seq(self, texts) -> "_Cdr":
        self.u32(len(texts))
        for text in texts:
            self.string(text)
        return self


_U8, _U32, _STAMP = struct.Struct("<B"), struct.Struct("<I"), struct.Struct("<iI")


class McapSink:
    """Writes a run's rows as MCAP (a :class:`hexopt.record.RunLog` sink; see the module).

    Parameters
    ----------
    path : str
        The MCAP file (created or overwritten).
    leg_names : sequence of str
        The model's leg names, in the order of the rows' knee and hip arrays.
    clock_offset_s : float, optional
        Added to every row's ``t_s`` for the stamps, s (``hexopt level``: UNIX time at the
        clock's zero). Kept in the ``hexopt`` metadata record.
    metadata : dict of str, optional
        More ``hexopt`` metadata (model name, robot or twin).
    joint_names : sequence of str, optional
        The model's joints (``Model.joint_names``); those beyond the knee and hip get their
        own ``/joint_states`` names and the :data:`PULSES_TOPIC` stream.

    Attributes
    ----------
    counts : dict
        Messages handed to the writer per topic (the row that failed included).
    error : str or None
        Why the file failed, once it has (later rows are dropped and counted in ``dropped``).

    Raises
    ------
    McapUnavailableError
        The ``mcap`` package is missing.
    RunLogError
        The file cannot be created.
    """

    def __init__(self, path, leg_names, *, clock_offset_s: float = 0.0, metadata=None,
                 joint_names=KNEE_HIP):
        require_mcap("--mcap", packages=PACKAGES[:1])
        from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
        from mcap.writer import CompressionType, Writer

        self.path = str(path)
        self.leg_names = tuple(leg_names)
        #: The joints beyond the knee and hip (none for rod-linkage legs).
        self.more_joints = tuple(j for j in joint_names if j not in KNEE_HIP)
        self._more_names = [f"{n}_{j}" for j in self.more_joints for n in self.leg_names]
        self.joint_names = ([f"{n}_knee" for n in self.leg_names] + [f"{n}_hip" for n in self.leg_names]
                            + self._more_names)
        self.topics = {**TOPICS, PULSES_TOPIC: TOPICS["/joint_states"]} if self.more_joints else TOPICS
        self.offset_ns = int(round(clock_offset_s * 1e9))
        self.counts = dict.fromkeys(self.topics, 0)
        self.dropped = 0
        self.error = None
        self._f = self._w = None
        try:
            self._f = open(self.path, "wb")
            # one chunk per row: Writer.flush() after each (no lost data); a chunk_size no row
            # reaches; no compression (a row's chunk is ~1 kB)
            self._w = Writer(self._f, chunk_size=1 << 30, compression=CompressionType.NONE)
            self._w.start(profile=Profile.ROS2, library="hexopt")
            self._channels = {}
            for topic, kind in self.topics.items():
                schema = self._w.register_schema(kind, SchemaEncoding.ROS2, MSGDEFS[kind].encode())
                self._channels[topic] = self._w.register_channel(topic, MessageEncoding.CDR, schema)
            meta = {"clock_offset_ns": str(self.offset_ns), "leg_names": ",".join(self.leg_names),
                    **{str(k): str(v) for k, v in (metadata or {}).items()}}
            self._w.add_metadata("hexopt", meta)
            self._w.flush()
        except OSError as exc:
            self._abandon()
            raise RunLogError(f"cannot write the MCAP log {self.path}: {exc.strerror or exc}") from None

    def _abandon(self) -> None:
        if self._f is not None:
            try:
                self._f.close()
            except OSError:
                pass
        self._f = self._w = None

    def write(self, t, roll, pitch, iteration, knees, hips, event, detail="", sample=None,
              joints=None) -> None:
        """Write one row's messages and flush them (the arguments of
        :meth:`hexopt.record.RunLog.write`; ``sample``: the :class:`hexopt.imu.ImuSample` of a
        ``sample`` row; ``joints``: its :class:`hexopt.record.JointRow`, None: NaN).

        Raises
        ------
        RunLogError
            The file could not be written (once; later rows are dropped and counted).
        """
        if self._w is None:
            self.dropped += 1
            return
        ns = self.offset_ns + int(round(float(t) * 1e9))
        try:
            if event == "sample":
                self._put("/imu/data", _imu(ns, roll, pitch, sample), ns)
                angles, pulses = self._more(joints)
                self._put("/joint_states", _joint_state(ns, self.joint_names, [float(q) for q in knees]
                                                        + [float(q) for q in hips] + angles), ns)
                if self.more_joints:
                    self._put(PULSES_TOPIC, _joint_state(ns, self._more_names, pulses), ns)
            else:
                self._put("/rosout", _log(ns, roll, pitch, iteration, event, detail), ns)
            self._w.flush()
        except OSError as exc:
            self.error = (f"cannot write the MCAP log {self.path}: {exc.strerror or exc} after "
                          f"{sum(self.counts.values())} messages")
            self.dropped += 1
            self._abandon()
            raise RunLogError(self.error) from None

    def _more(self, joints) -> tuple[list, list]:
        """The angles (rad) and pulses (µs) of :attr:`more_joints`, in name order."""
        if not self.more_joints:
            return [], []
        if joints is None:
            nan = [math.nan] * len(self._more_names)
            return nan, nan
        return ([float(v) for j in self.more_joints for v in joints.angles[j]],
                [float(v) for j in self.more_joints for v in joints.pulses[j]])

    def _put(self, topic, data, ns) -> None:
        self._w.add_message(self._channels[topic], log_time=ns, data=bytes(data), publish_time=ns,
                            sequence=self.counts[topic])
        self.counts[topic] += 1

    def close(self) -> None:
        """Write the summary section and footer, close the file (idempotent; a failure is
        recorded in :attr:`error`)."""
        if self._w is None:
            return
        try:
            self._w.finish()
            self._f.close()
        except OSError as exc:
            self.error = self.error or f"cannot write the MCAP log {self.path}: {exc.strerror or exc}"
        self._abandon()


_NO_ESTIMATE = (-1.0,) + (0.0,) * 8  # sensor_msgs/Imu: element 0 = -1, "no estimate"
_ORIENTATION_COV = _diag(TILT_VARIANCE, TILT_VARIANCE, YAW_UNKNOWN_VARIANCE)
_ACCEL_COV, _GYRO_COV = _diag(*[ACCEL_VARIANCE] * 3), _diag(*[GYRO_VARIANCE] * 3)


def _imu(ns, roll, pitch, sample) -> bytearray:
    """sensor_msgs/msg/Imu, CDR (see the module)."""
    if math.isfinite(roll) and math.isfinite(pitch):
        q, q_cov = quaternion_from_paper_roll_pitch(roll, pitch), _ORIENTATION_COV
    else:
        q, q_cov = (0.0, 0.0, 0.0, 1.0), _NO_ESTIMATE
    if sample is not None:
        gyro, g_cov = [float(v) for v in sample.gyro], _GYRO_COV
        accel, a_cov = [float(v) for v in sample.accel], _ACCEL_COV
    else:
        gyro = accel = (0.0, 0.0, 0.0)
        g_cov = a_cov = _NO_ESTIMATE
    return (_Cdr().stamp(ns).string(IMU_FRAME).f64s(q).f64s(q_cov).f64s(gyro).f64s(g_cov)
            .f64s(accel).f64s(a_cov).buf)


def _joint_state(ns, names, positions) -> bytearray:
    """sensor_msgs/msg/JointState, CDR: names and positions, no velocity, no effort."""
    return _Cdr().stamp(ns).string("").string_seq(names).f64_seq(positions).f64_seq(()).f64_seq(()).buf


def _log(ns, roll, pitch, iteration, event, detail) -> bytearray:
    """rcl_interfaces/msg/Log, CDR (see the module)."""
    angles = (f"roll {math.degrees(roll):+.5f} deg, pitch {math.degrees(pitch):+.5f} deg, "
              if math.isfinite(roll) and math.isfinite(pitch) else "")
    text = f"{event}: {detail}" if detail else event
    return (_Cdr().stamp(ns).u8(EVENT_LEVELS.get(event, INFO)).string(LOGGER_NAME)
            .string(f"{text} ({angles}iteration {int(iteration)})").string("").string(event)
            .u32(0).buf)


def read_rows(path) -> list:
    """The rows of an MCAP run log as :func:`hexopt.plotting.trace.read_log` reads a CSV's:
    dicts with ``t_s``, ``roll_deg``, ``pitch_deg`` (str, deg), ``iteration``, ``event`` and
    ``detail``, in time order (at one instant: the file's order).

    Raises
    ------
    McapUnavailableError
        The packages are missing.
    HexoptError
        Not an MCAP file of a hexopt run, or unreadable (the message names the file).
    """
    require_mcap("reading an MCAP log")
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rows = []
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            meta = next((m.metadata for m in reader.iter_metadata() if m.name == "hexopt"), None)
            if meta is None:
                raise HexoptError(f"{path}: not a hexopt run log (no 'hexopt' metadata record)")
            offset = int(meta["clock_offset_ns"])
            for _, channel, message, ros in reader.iter_decoded_messages(
                    topics=["/imu/data", "/rosout"], log_time_order=False):
                t = f"{(message.log_time - offset) / 1e9:.9f}"
                if channel.topic == "/imu/data":
                    q = ros.orientation
                    r, p = paper_roll_pitch_from_quaternion(q.x, q.y, q.z, q.w)
                    rows.append({"t_s": t, "roll_deg": repr(math.degrees(r)),
                                 "pitch_deg": repr(math.degrees(p)), "iteration": "",
                                 "event": "sample", "detail": ""})
                    continue
                event, text = ros.function, ros.msg
                m = _TAIL.search(text)
                roll, pitch, iteration = (m.groups() if m else (None, None, "0"))
                body = text[:m.start()] if m else text
                detail = body[len(event) + 2:] if body.startswith(event + ": ") else ""
                rows.append({"t_s": t, "roll_deg": roll or "nan", "pitch_deg": pitch or "nan",
                             "iteration": iteration, "event": event, "detail": detail})
    except OSError as exc:
        raise HexoptError(f"{path}: cannot read the log: {exc.strerror or exc}") from None
    except (McapError, KeyError, ValueError) as exc:
        raise HexoptError(f"{path}: not a readable MCAP run log ({exc})") from None
    rows.sort(key=lambda r: float(r["t_s"]))  # stable: the file's order at one instant
    return rows
