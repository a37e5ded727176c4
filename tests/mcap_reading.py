"""Reading a run's MCAP back with the mcap library, and its CSV, for the MCAP log's unit tests
and their twin half."""

import csv

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

TOPICS = {"/imu/data": "sensor_msgs/msg/Imu", "/joint_states": "sensor_msgs/msg/JointState",
          "/rosout": "rcl_interfaces/msg/Log"}


def rotation(x, y, z, w) -> np.ndarray:
    """World-from-frame rotation of a unit quaternion (the textbook formula)."""
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_mcap(path):
    """(summary, header profile, metadata, {topic: [(log_time, message)]}) by the mcap
    library, in file order."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        out = {t: [] for t in TOPICS}
        for _, channel, message, ros in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, ros))  # 3-DOF: /servo_pulses
    return summary, header.profile, meta, out


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))
