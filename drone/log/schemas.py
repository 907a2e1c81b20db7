"""Protobuf schemas of the topics as FileDescriptorSets (what MCAP stores), events, and generic
decoding with the protobuf library for messages that are not in our fixed layout.

Built once per recorder, never in the 200 Hz path.
"""

from __future__ import annotations

from functools import lru_cache

from google.protobuf import descriptor_pb2
from google.protobuf.descriptor_pool import DescriptorPool
from google.protobuf.message_factory import GetMessageClass

from drone.log.topics import Topic

LEVELS = ("debug", "info", "warning", "error", "fatal")  # foxglove.Log.Level 1..5


def _foxglove_class(name: str):
    if name == "foxglove.PoseInFrame":
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame as cls
    elif name == "foxglove.FrameTransform":
        from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform as cls
    elif name == "foxglove.Log":
        from foxglove_schemas_protobuf.Log_pb2 import Log as cls
    elif name == "foxglove.CompressedImage":
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage as cls
    else:
        raise KeyError(name)
    return cls


def _closure(file_descriptor, out: descriptor_pb2.FileDescriptorSet, seen: set[str]) -> None:
    for dep in file_descriptor.dependencies:
        if dep.name not in seen:
            seen.add(dep.name)
            _closure(dep, out, seen)
    file_descriptor.CopyToProto(out.file.add())


@lru_cache(maxsize=None)
def _foxglove_fds(name: str) -> bytes:
    fds = descriptor_pb2.FileDescriptorSet()
    _closure(_foxglove_class(name).DESCRIPTOR.file, fds, set())
    return fds.SerializeToString()


def _doubles_fds(topic: Topic) -> bytes:
    fds = descriptor_pb2.FileDescriptorSet()
    fd = fds.file.add()
    fd.name = f"drone/log/{topic.message}.proto"
    fd.package = "drone.log"
    fd.syntax = "proto3"
    msg = fd.message_type.add()
    msg.name = topic.message
    for k, field in enumerate(topic.fields, start=1):
        f = msg.field.add()
        f.name = field.name
        f.number = k
        f.type = descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE
        f.label = descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL
    return fds.SerializeToString()


def schema_data(topic: Topic) -> bytes:
    """Serialized FileDescriptorSet of the topic's message (with its dependencies)."""
    if topic.kind == "doubles":
        return _doubles_fds(topic)
    return _foxglove_fds(topic.schema_name)


def message_class(schema_name: str, fds_bytes: bytes):
    """A protobuf message class from a schema as stored in the file (no project code needed)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(fds_bytes)
    pool = DescriptorPool()
    pending = {fd.name: fd for fd in fds.file}

    def add(fd):
        for dep in fd.dependency:
            if dep in pending:
                add(pending.pop(dep))
        pool.Add(fd)

    while pending:
        add(pending.popitem()[1])
    return GetMessageClass(pool.FindMessageTypeByName(schema_name))


def encode_event(t_ns: int, level: str, text: str) -> bytes:
    cls = _foxglove_class("foxglove.Log")
    msg = cls(level=LEVELS.index(level) + 1, message=text, name="supervisor")
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(int(t_ns), 1_000_000_000)
    return msg.SerializeToString()


def encode_image(t_ns: int, frame_id: str, fmt: str, data: bytes) -> bytes:
    cls = _foxglove_class("foxglove.CompressedImage")
    msg = cls(frame_id=frame_id, format=fmt, data=data)
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(int(t_ns), 1_000_000_000)
    return msg.SerializeToString()


def decode_image(cls, data: bytes) -> tuple[str, bytes]:
    msg = cls.FromString(data)
    return msg.format, msg.data


def decode_event(cls, data: bytes) -> tuple[str, str]:
    msg = cls.FromString(data)
    level = LEVELS[msg.level - 1] if 1 <= msg.level <= len(LEVELS) else "info"
    return level, msg.message


def decode_generic(cls, topic: Topic, data: bytes) -> tuple[float, ...]:
    """Values of one message in the topic's field order, through the protobuf library."""
    msg = cls.FromString(data)
    if topic.kind == "doubles":
        return tuple(getattr(msg, f.name) for f in topic.fields)
    if topic.kind == "pose":
        p, q = msg.pose.position, msg.pose.orientation
    else:
        p, q = msg.translation, msg.rotation
    return p.x, p.y, p.z, q.w, q.x, q.y, q.z
