"""Flight logs: MCAP files that Foxglove and Rerun open, written by `FlightRecorder` at 200 Hz.

    from drone.log import FlightRecorder, TOPICS, read
    with FlightRecorder("logs/hover.mcap", metadata, model_attachments(folder)) as rec:
        rec.write("/sensors/imu", t_s, (ax, ay, az, gx, gy, gz))
    arrays = read("logs/hover.mcap")["/sensors/imu"]["acc_z"]
"""

from __future__ import annotations

from drone.log.meta import model_attachments
from drone.log.reader import FlightLog, read, read_log
from drone.log.recover import Recovery, recover
from drone.log.topics import LOG_SCHEMA_VERSION, TOPICS, Field, Topic, doubles_topic
from drone.log.writer import FlightRecorder

__all__ = ["FlightRecorder", "TOPICS", "Topic", "Field", "doubles_topic", "LOG_SCHEMA_VERSION",
           "read", "read_log", "FlightLog", "recover", "Recovery", "model_attachments"]
