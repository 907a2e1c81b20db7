"""Flight logs: every value written is read back, by our reader and by independent ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drone.log import TOPICS, FlightRecorder, read, read_log
from drone.log import wire
from drone.log.synthetic import model_files

RNG_SEED = 7


def _random_flight(path, n=700, flush_interval_s=0.0):
    """Random values on every topic (not a smooth flight: any decoding slip shows)."""
    rng = np.random.default_rng(RNG_SEED)
    rec = FlightRecorder(path, {"seed": 7, "controller": "pid", "gains": {"kp": 1.5, "ki": [1, 2]},
                                "git": "abc123"}, model_files(), flush_interval_s=flush_interval_s)
    internals = rec.declare("/control/internals", [f"term{i}" for i in range(20)])  # > 15 tags
    written: dict[str, list] = {}
    topics = [t for t in rec.topics.values() if t.writable and t.kind != "events"]
    for k in range(n):
        t = k * 0.005
        for topic in topics:
            values = tuple(float(v) for v in rng.normal(scale=100.0, size=len(topic.fields)))
            if topic.name == "/motors":
                values = tuple(float(int(v)) for v in rng.integers(0, 501, 4)) + values[4:]
            rec.write(topic.name, t, values)
            written.setdefault(topic.name, []).append((t, *values))
        if k % 97 == 0:
            rec.event(t, ["info", "warning", "error"][k % 3], f"event {k}: ü ✓")
    rec.write("/sensors/imu", n * 0.005, (math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e308))
    written["/sensors/imu"].append((n * 0.005, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e308))
    arrays_before_close = rec.arrays()
    rec.close()
    return rec, written, internals, arrays_before_close


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "random.mcap"
    rec, written, internals, before = _random_flight(path)
    return path, rec, written, internals, before


def _assert_equal(cols, rows, fields):
    rows = np.array(rows)
    np.testing.assert_allclose(cols["t_s"], rows[:, 0], rtol=0, atol=1e-9)  # ns log time
    for i, f in enumerate(fields, start=1):
        np.testing.assert_array_equal(cols[f], rows[:, i], err_msg=f)


def test_every_value_on_every_topic_reads_back_equal(flight):
    path, rec, written, _, _ = flight
    data = read(path)
    for name, rows in written.items():
        _assert_equal(data[name], rows, rec.topics[name].field_names)
    assert set(written) >= {n for n, t in TOPICS.items() if t.writable and t.kind != "events"}


def test_tf_carries_the_same_pose_as_truth_pose(flight):
    path, rec, written, _, _ = flight
    data = read(path)
    _assert_equal(data["/tf"], written["/truth/pose"], TOPICS["/tf"].field_names)


def test_events_metadata_and_attachments_read_back(flight):
    path, rec, _, _, _ = flight
    log = read_log(path)
    assert log.complete and log.stopped == ""
    assert log.metadata == rec.metadata
    assert log.attachments == model_files()
    ev = log.topics["/events"]
    assert list(ev["text"]) == [f"event {k}: ü ✓" for k in range(0, 700, 97)]
    assert list(ev["level"]) == [["info", "warning", "error"][k % 3] for k in range(0, 700, 97)]


def test_in_memory_arrays_equal_the_file(flight):
    path, rec, written, _, before = flight
    data = read(path)
    for name in written:
        for f, col in before[name].items():
            np.testing.assert_array_equal(col, rec.arrays()[name][f])
            if f != "t_s":
                np.testing.assert_array_equal(col, data[name][f])


def test_recorder_without_path_keeps_arrays_only(tmp_path):
    rec = FlightRecorder(None, {"seed": 1})
    rec.write("/sensors/sonar", 0.0, (1.5,))
    rec.write("/sensors/sonar", 0.005, (1.25,))
    rec.event(0.005, "info", "hello")
    assert rec.close() is None
    a = rec.arrays()
    assert list(a["/sensors/sonar"]["sonar_m"]) == [1.5, 1.25]
    assert list(a["/events"]["text"]) == ["hello"]
    assert list(tmp_path.iterdir()) == []


def test_doubles_wire_format_is_what_protobuf_itself_encodes():
    from drone.log import schemas

    topic = TOPICS["/estimate"]
    cls = schemas.message_class(topic.schema_name, schemas.schema_data(topic))
    values = np.array([[0.5, -1.0, 2.0, 1e-3, 7.0, -8.5, 1.25, 3.0, -0.25, 0.125, 4.5, -0.75]])
    assert values.shape[1] == len(topic.fields)
    rec = wire.encode_records(wire.layout_for(topic), 3, 0, np.array([5], dtype=np.uint64), values)
    payload = rec[wire.RECORD_HEADER:]
    expected = cls(**dict(zip(topic.field_names, values[0]))).SerializeToString()
    assert payload == expected
    # every field non-zero above; zero fields are written explicitly but decode to 0
    zero = wire.encode_records(wire.layout_for(topic), 3, 0, np.array([5], dtype=np.uint64),
                               np.zeros((1, len(topic.fields))))
    assert cls.FromString(zero[wire.RECORD_HEADER:]) == cls()


def test_pose_wire_format_decodes_with_the_official_foxglove_classes():
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

    t_ns = np.array([12_345_678_901], dtype=np.uint64)
    v = np.array([[1.5, -2.0, 0.25, 0.9, 0.1, -0.2, 0.3]])
    for kind, cls in (("/truth/pose", PoseInFrame), ("/tf", FrameTransform)):
        rec = wire.encode_records(wire.layout_for(TOPICS[kind]), 1, 0, t_ns, v)
        msg = cls.FromString(rec[wire.RECORD_HEADER:])
        assert (msg.timestamp.seconds, msg.timestamp.nanos) == (12, 345_678_901)
        if kind == "/tf":
            p, q = msg.translation, msg.rotation
            assert (msg.parent_frame_id, msg.child_frame_id) == ("world", "drone")
        else:
            p, q = msg.pose.position, msg.pose.orientation
            assert msg.frame_id == "world"
        assert (p.x, p.y, p.z, q.w, q.x, q.y, q.z) == tuple(v[0])


def test_mcap_library_reads_and_decodes_every_message_without_project_code(flight):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    path, rec, written, _, _ = flight
    got: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            got.setdefault(channel.topic, []).append((message.log_time, decoded))
        names = [m.name for m in reader.iter_metadata()]
    assert names == ["drone"]
    assert all(c.compression == "zstd" for c in summary.chunk_indexes)
    for name, rows in written.items():
        fields = rec.topics[name].field_names
        msgs = sorted(got[name], key=lambda m: m[0])
        assert len(msgs) == len(rows), name
        for (t_ns, m), row in zip(msgs, rows):
            assert t_ns == round(row[0] * 1e9)
            if name == "/truth/pose":
                vals = (m.pose.position.x, m.pose.position.y, m.pose.position.z,
                        m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y,
                        m.pose.orientation.z)
            else:
                vals = tuple(getattr(m, f) for f in fields)
            assert vals == row[1:], name
    assert len(got["/tf"]) == len(written["/truth/pose"])
    first_event = min(got["/events"], key=lambda m: m[0])[1]
    assert first_event.message == "event 0: ü ✓"
    assert summary.statistics.message_count == sum(len(v) for v in got.values())
