"""Recordings (mutualmocap.io.recording): round trips, streaming, compression, errors, viewers."""

from __future__ import annotations

import json
import os
import struct
import time
import tracemalloc

import numpy as np
import pytest

import mutualmocap as mm
import mutualmocap.io.recording as recording
from mutualmocap.geometry import rotation_from_quaternion
from mutualmocap.io.recording import (
    FORMAT_VERSION,
    RecordingFormatError,
    RecordingWriter,
    open_recording,
)
from mutualmocap.skeleton import BONES, JOINTS
from mutualmocap.synth.analytic import render, room_scene

K = mm.sensor_profile("xtion-pro-live").intrinsics  # 320x240
SMALL = mm.Intrinsics.from_fov(32, 24, 60.0)
STEP_NS = 16_666_667


def pose(i: int = 0) -> np.ndarray:
    return mm.camera_pose([0.1 * i, 1.6, -0.05 * i], pitch_rad=0.1 + 0.01 * i, yaw_rad=0.3,
                          roll_rad=-0.02 * i)


def random_frame(rng, intrinsics=SMALL, i=0, extras=True):
    h, w = intrinsics.shape
    depth = rng.uniform(0.5, 4.0, (h, w)).astype(np.float32)
    depth[rng.random((h, w)) < 0.1] = 0.0
    frame = dict(
        timestamp_ns=1_000_000_000 + i * STEP_NS, depth_m=depth, world_from_camera=pose(i),
        world_from_camera_true=pose(i + 1),
        joints_in_world={0: rng.normal(size=(15, 3)), "guest": rng.normal(size=(15, 3))},
    )
    if extras:
        frame.update(rgb=rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
                     labels=rng.integers(0, 33, (h, w), dtype=np.uint8),
                     object_ids=rng.integers(0, 5, (h, w), dtype=np.uint8))
    return frame


def write_frames(path, frames, intrinsics=SMALL, **kwargs):
    with RecordingWriter(path, intrinsics, **kwargs) as writer:
        for frame in frames:
            args = dict(frame)
            writer.write(args.pop("timestamp_ns"), args.pop("depth_m"),
                         args.pop("world_from_camera"), args.pop("world_from_camera_true"),
                         args.pop("joints_in_world"), **args)
    return path


def assert_same(frame, expected):
    assert frame.timestamp_ns == expected["timestamp_ns"]
    assert type(frame.timestamp_ns) is int
    for name in ("depth_m", "world_from_camera", "world_from_camera_true"):
        got, want = getattr(frame, name), np.asarray(expected[name])
        assert got.dtype == (np.float32 if name == "depth_m" else np.float64)
        assert got.shape == want.shape and got.tobytes() == want.astype(got.dtype).tobytes(), name
    assert list(frame.joints_in_world) == list(expected["joints_in_world"])
    for pid, joints in expected["joints_in_world"].items():
        assert frame.joints_in_world[pid].dtype == np.float64
        assert frame.joints_in_world[pid].tobytes() == np.asarray(joints, np.float64).tobytes()
    for name in ("rgb", "labels", "object_ids"):
        got, want = getattr(frame, name), expected.get(name)
        if want is None:
            assert got is None, name
        else:
            assert got.dtype == np.uint8 and got.shape == want.shape
            assert np.array_equal(got, want), name


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("extras", [True, False])
def test_round_trip_is_bit_exact(tmp_path, extras):
    rng = np.random.default_rng(1)
    frames = [random_frame(rng, i=i, extras=extras) for i in range(5)]
    path = write_frames(tmp_path / "rec.mcap", frames, node_id="alice",
                        metadata={"scenario": "talk", "seed": 3, "nested": {"a": [1.5, None]}})
    rec = open_recording(path)
    assert rec.intrinsics == SMALL
    assert rec.node_id == "alice"
    assert rec.metadata == {"scenario": "talk", "seed": 3, "nested": {"a": [1.5, None]}}
    assert len(rec) == rec.frame_count == 5
    assert rec.format_version == FORMAT_VERSION
    assert rec.start_ns == frames[0]["timestamp_ns"] and rec.end_ns == frames[-1]["timestamp_ns"]
    got = list(rec.frames())
    assert [f.index for f in got] == list(range(5))
    for frame, expected in zip(got, frames):
        assert_same(frame, expected)
    # frames() can be iterated again, and arrays are writable copies
    again = next(iter(rec.frames()))
    again.depth_m[0, 0] = 7.0
    assert next(iter(rec.frames())).depth_m[0, 0] == frames[0]["depth_m"][0, 0]


def test_optional_images_may_differ_per_frame(tmp_path):
    rng = np.random.default_rng(2)
    frames = [random_frame(rng, i=i) for i in range(4)]
    frames[1].pop("rgb")
    frames[2].pop("labels")
    frames[2].pop("object_ids")
    frames[3].pop("rgb")
    frames[3].pop("object_ids")
    write_frames(tmp_path / "r.mcap", frames)
    for frame, expected in zip(open_recording(tmp_path / "r.mcap").frames(), frames):
        assert_same(frame, expected)


def test_people_may_come_and_go_and_ids_keep_their_type(tmp_path):
    rng = np.random.default_rng(3)
    frames = [random_frame(rng, i=i, extras=False) for i in range(3)]
    frames[0]["joints_in_world"] = {}
    frames[1]["joints_in_world"] = {np.int64(7): rng.normal(size=(15, 3)).tolist()}
    frames[2]["joints_in_world"] = {"7": rng.normal(size=(15, 3)).astype(np.float32),
                                    7: np.zeros((15, 3))}
    write_frames(tmp_path / "r.mcap", frames)
    got = list(open_recording(tmp_path / "r.mcap").frames())
    assert got[0].joints_in_world == {}
    assert list(got[1].joints_in_world) == [7] and type(list(got[1].joints_in_world)[0]) is int
    assert list(got[2].joints_in_world) == ["7", 7]
    np.testing.assert_array_equal(got[2].joints_in_world["7"],
                                  frames[2]["joints_in_world"]["7"].astype(np.float64))


def test_frames_come_in_time_order_with_irregular_steps(tmp_path):
    rng = np.random.default_rng(4)
    times = [0, 1, 5, 1_000, 33_333_333, 10**12, 2**31 * 10**9 - 1]
    frames = []
    for i, t in enumerate(times):
        frame = random_frame(rng, i=i, extras=i % 2 == 0)
        frame["timestamp_ns"] = t
        frames.append(frame)
    write_frames(tmp_path / "t.mcap", frames)
    got = list(open_recording(tmp_path / "t.mcap").frames())
    assert [f.timestamp_ns for f in got] == times
    for frame, expected in zip(got, frames):
        assert_same(frame, expected)


def test_empty_recording(tmp_path):
    with RecordingWriter(tmp_path / "e.mcap", SMALL):
        pass
    rec = open_recording(tmp_path / "e.mcap")
    assert len(rec) == 0 and list(rec.frames()) == [] and rec.start_ns is None


def test_existing_file_is_replaced_only_on_close(tmp_path):
    rng = np.random.default_rng(5)
    path = write_frames(tmp_path / "r.mcap", [random_frame(rng, i=i) for i in range(2)])
    with RecordingWriter(path, SMALL) as writer:
        frame = random_frame(rng)
        call_write(writer, frame)
        assert len(open_recording(path)) == 2  # the old file is still there, whole
    assert len(open_recording(path)) == 1



# --------------------------------------------------------------------------- streaming, size, speed


def test_streams_300_frames_without_holding_them(tmp_path):
    depth = render(room_scene(), K, pose(0))[0]
    labels = np.minimum(depth * 10, 255).astype(np.uint8)
    ids = (depth > 2).astype(np.uint8)
    rng = np.random.default_rng(6)
    joints = {0: np.zeros((15, 3))}
    tracemalloc.start()
    try:
        with RecordingWriter(tmp_path / "long.mcap", K) as writer:
            for i in range(300):
                noisy = depth + rng.normal(0, 0.002, depth.shape).astype(np.float32)
                np.maximum(noisy, 0, out=noisy)
                writer.write(i * STEP_NS, noisy, pose(0), pose(0), joints, labels=labels,
                             object_ids=ids)
                del noisy
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    raw_bytes = 300 * (depth.nbytes + labels.nbytes + ids.nbytes)  # 138 MB
    assert peak < 25e6, f"held {peak / 1e6:.1f} MB for {raw_bytes / 1e6:.0f} MB of frames"
    rec = open_recording(tmp_path / "long.mcap")
    assert len(rec) == 300
    n = 0
    tracemalloc.start()
    try:
        for n, frame in enumerate(rec.frames(), 1):
            assert frame.depth_m.shape == (240, 320)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert n == 300 and peak < 25e6, f"reading held {peak / 1e6:.1f} MB"


def per_frame_bytes(path, depth, **images):
    sizes = {}
    for n in (1, 6):
        with RecordingWriter(path, K) as writer:
            for i in range(n):
                writer.write(i * STEP_NS, depth, pose(3), pose(3), {}, **images)
        sizes[n] = os.path.getsize(path)
    return (sizes[6] - sizes[1]) / 5, sizes[1]


def test_compression_shrinks_a_rendered_room(tmp_path):
    from mutualmocap.synth.sensor_noise import sensor_model

    depth, rgb = render(room_scene(), K, pose(3))
    labels = (depth > 2.0).astype(np.uint8)
    raw = depth.nbytes + rgb.nbytes + 2 * labels.nbytes
    per_frame, first = per_frame_bytes(tmp_path / "all.mcap", depth, rgb=rgb, labels=labels,
                                       object_ids=labels)
    assert per_frame < 0.7 * raw and first < 0.8 * raw, f"{per_frame:.0f} bytes for {raw} raw"
    # ideal float depth of tilted planes has noisy mantissas: little to gain, but some
    per_frame, _ = per_frame_bytes(tmp_path / "ideal.mcap", depth)
    assert per_frame < 0.9 * depth.nbytes
    # a structured-light sensor's quantised depth compresses well
    noisy = sensor_model("xtion-pro-live").apply(depth, K, np.random.default_rng(0))
    per_frame, _ = per_frame_bytes(tmp_path / "xtion.mcap", noisy)
    assert per_frame < 0.2 * depth.nbytes


def test_write_speed(tmp_path):
    depth = render(room_scene(), K, pose(2))[0]
    labels = np.minimum(depth * 10, 255).astype(np.uint8)
    joints = {0: np.zeros((15, 3)), 1: np.ones((15, 3))}
    with RecordingWriter(tmp_path / "speed.mcap", K) as writer:
        start = time.perf_counter()
        for i in range(60):
            writer.write(i * STEP_NS, depth, pose(2), pose(2), joints, labels=labels,
                         object_ids=labels)
        per_frame = (time.perf_counter() - start) / 60
    # ~1.5 ms on the development machine (docs/recording-format.md); loose for slow CI.
    assert per_frame < 0.025, f"{per_frame * 1e3:.1f} ms per frame"


# --------------------------------------------------------------------------- bad arguments


def call_write(writer, f):
    f = dict(f)
    return writer.write(f.pop("timestamp_ns"), f.pop("depth_m"), f.pop("world_from_camera"),
                        f.pop("world_from_camera_true"), f.pop("joints_in_world"), **f)


h, w = SMALL.shape
BAD_WRITES = [
    ("timestamp_ns", 1.5, TypeError, "timestamp_ns"),
    ("timestamp_ns", True, TypeError, "timestamp_ns"),
    ("timestamp_ns", "5", TypeError, "timestamp_ns"),
    ("timestamp_ns", -1, ValueError, "timestamp_ns"),
    ("timestamp_ns", 2**31 * 10**9, ValueError, "timestamp_ns"),
    ("depth_m", np.ones((h, w)), TypeError, "depth_m: expected dtype float32, got float64"),
    ("depth_m", np.ones((h, w), np.uint16), TypeError, "depth_m: expected dtype float32"),
    ("depth_m", [[1.0] * w] * h, TypeError, "depth_m: expected a numpy array"),
    ("depth_m", np.ones((w, h), np.float32), ValueError, r"depth_m: expected shape \(24, 32\)"),
    ("depth_m", np.ones((h, w, 1), np.float32), ValueError, "depth_m: expected shape"),
    ("depth_m", np.full((h, w), np.nan, np.float32), ValueError, "depth_m: expected finite"),
    ("depth_m", np.full((h, w), np.inf, np.float32), ValueError, "depth_m: expected finite"),
    ("depth_m", np.full((h, w), -1.0, np.float32), ValueError, "depth_m: expected finite depths"),
    ("world_from_camera", np.eye(3), ValueError, "world_from_camera"),
    ("world_from_camera", np.diag([1.0, 1.0, -1.0, 1.0]), ValueError, "world_from_camera"),
    ("world_from_camera", np.full((4, 4), np.nan), ValueError, "world_from_camera"),
    ("world_from_camera_true", 2 * np.eye(4), ValueError, "world_from_camera_true"),
    ("world_from_camera_true", "eye", (TypeError, ValueError), "world_from_camera_true"),
    ("joints_in_world", [np.zeros((15, 3))], TypeError, "joints_in_world: expected a dict"),
    ("joints_in_world", {0: np.zeros((14, 3))}, ValueError, r"\[0\]: expected shape \(15, 3\)"),
    ("joints_in_world", {0: np.zeros(45)}, ValueError, r"joints_in_world\[0\]"),
    ("joints_in_world", {0: np.full((15, 3), np.nan)}, ValueError, r"\[0\]: expected finite"),
    ("joints_in_world", {0: "head"}, (TypeError, ValueError), r"joints_in_world\[0\]"),
    ("joints_in_world", {1.5: np.zeros((15, 3))}, TypeError, "expected person ids"),
    ("joints_in_world", {True: np.zeros((15, 3))}, TypeError, "expected person ids"),
    ("joints_in_world", {"": np.zeros((15, 3))}, TypeError, "expected person ids"),
    ("rgb", np.zeros((h, w), np.uint8), ValueError, r"rgb: expected shape \(24, 32, 3\)"),
    ("rgb", np.zeros((h, w, 3), np.float32), TypeError, "rgb: expected dtype uint8"),
    ("labels", np.zeros((h, w), np.int32), TypeError, "labels: expected dtype uint8"),
    ("labels", np.zeros((h + 1, w), np.uint8), ValueError, "labels: expected shape"),
    ("object_ids", np.zeros((h, w), np.uint16), TypeError, "object_ids: expected dtype uint8"),
    ("object_ids", np.zeros((h, w, 1), np.uint8), ValueError, "object_ids: expected shape"),
]


@pytest.mark.parametrize("name, value, error, match", BAD_WRITES,
                         ids=[f"{b[0]}-{i}" for i, b in enumerate(BAD_WRITES)])
def test_bad_write_arguments_are_named_and_leave_the_recording_unchanged(tmp_path, name, value,
                                                                        error, match):
    rng = np.random.default_rng(7)
    first, second = random_frame(rng, i=0), random_frame(rng, i=1)
    bad = dict(second, **{name: value})
    with RecordingWriter(tmp_path / "r.mcap", SMALL) as writer:
        call_write(writer, first)
        with pytest.raises(error, match=match):
            call_write(writer, bad)
        call_write(writer, second)  # the writer goes on after a rejected frame
    got = list(open_recording(tmp_path / "r.mcap").frames())
    assert len(got) == 2
    assert_same(got[0], first)
    assert_same(got[1], second)


@pytest.mark.parametrize("delta", [0, -1])
def test_timestamps_must_increase_strictly(tmp_path, delta):
    rng = np.random.default_rng(8)
    first, second = random_frame(rng, i=0), random_frame(rng, i=1)
    second["timestamp_ns"] = first["timestamp_ns"] + delta
    with RecordingWriter(tmp_path / "r.mcap", SMALL) as writer:
        call_write(writer, first)
        with pytest.raises(ValueError, match="timestamp_ns: expected strictly after the previous "
                                             f"frame's {first['timestamp_ns']} ns"):
            call_write(writer, second)


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(intrinsics=(1, 2, 3)), TypeError, "intrinsics: expected mutualmocap.Intrinsics"),
    (dict(node_id=""), ValueError, "node_id"),
    (dict(node_id="a/b"), ValueError, "node_id"),
    (dict(node_id=3), ValueError, "node_id"),
    (dict(metadata=[1, 2]), TypeError, "metadata: expected a dict"),
    (dict(metadata={1: "a"}), TypeError, "metadata: expected a dict with string keys"),
    (dict(metadata={"a": np.zeros(2)}), TypeError, "metadata: expected JSON-serialisable"),
    (dict(metadata={"a": float("nan")}), TypeError, "metadata: expected JSON-serialisable"),
    (dict(path=3), TypeError, "path"),
])
def test_bad_writer_arguments(tmp_path, kwargs, error, match):
    args = dict(path=tmp_path / "r.mcap", intrinsics=SMALL)
    args.update(kwargs)
    path, intrinsics = args.pop("path"), args.pop("intrinsics")
    with pytest.raises(error, match=match):
        RecordingWriter(path, intrinsics, **args)
    assert os.listdir(tmp_path) == []


def test_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        RecordingWriter(tmp_path / "no" / "r.mcap", SMALL)


def test_write_after_close(tmp_path):
    writer = RecordingWriter(tmp_path / "r.mcap", SMALL)
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(ValueError, match="already closed"):
        call_write(writer, random_frame(np.random.default_rng(0)))


# --------------------------------------------------------------------------- atomic writes


def test_exception_inside_with_leaves_nothing(tmp_path):
    rng = np.random.default_rng(9)
    with pytest.raises(RuntimeError, match="boom"):
        with RecordingWriter(tmp_path / "r.mcap", SMALL) as writer:
            call_write(writer, random_frame(rng))
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []


def test_exception_keeps_an_older_file_whole(tmp_path):
    rng = np.random.default_rng(10)
    path = write_frames(tmp_path / "r.mcap", [random_frame(rng, i=i) for i in range(3)])
    before = path.read_bytes()
    with pytest.raises(KeyboardInterrupt):
        with RecordingWriter(path, SMALL) as writer:
            call_write(writer, random_frame(rng))
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == ["r.mcap"] and path.read_bytes() == before


def test_abandoned_writer_leaves_nothing(tmp_path):
    writer = RecordingWriter(tmp_path / "r.mcap", SMALL)
    call_write(writer, random_frame(np.random.default_rng(11)))
    assert len(os.listdir(tmp_path)) == 1  # the temporary file, under another name
    assert not (tmp_path / "r.mcap").exists()
    writer.abort()
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- bad files


@pytest.fixture
def good_file(tmp_path):
    rng = np.random.default_rng(12)
    return write_frames(tmp_path / "good.mcap", [random_frame(rng, i=i) for i in range(6)])


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.mcap"):
        open_recording(tmp_path / "nothing.mcap")


@pytest.mark.parametrize("content", [b"", b"hello world", bytes(range(256)) * 100,
                                     b"\x89MCAP0\r\n" + b"\x00" * 50])
def test_garbage_file(tmp_path, content):
    path = tmp_path / "garbage.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingFormatError, match="garbage.mcap: not a readable mutualmocap"):
        open_recording(path)


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.99])
def test_truncated_file(good_file, fraction):
    data = good_file.read_bytes()
    good_file.write_bytes(data[:int(len(data) * fraction)])
    with pytest.raises(RecordingFormatError, match=r"good.mcap: .*truncated"):
        open_recording(good_file)


def test_corrupt_chunk_is_caught_when_read(good_file):
    data = bytearray(good_file.read_bytes())
    from mcap.reader import make_reader
    with open(good_file, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 16] = bytes(255 - b for b in data[middle:middle + 16])
    good_file.write_bytes(bytes(data))
    rec = open_recording(good_file)
    with pytest.raises(RecordingFormatError, match="good.mcap: corrupt recording at frame"):
        list(rec.frames())


def test_other_format_version(tmp_path, monkeypatch):
    monkeypatch.setattr(recording, "FORMAT_VERSION", FORMAT_VERSION + 1)
    write_frames(tmp_path / "new.mcap", [random_frame(np.random.default_rng(0))])
    monkeypatch.setattr(recording, "FORMAT_VERSION", FORMAT_VERSION)
    with pytest.raises(RecordingFormatError, match=f"new.mcap: .*format version "
                                                   f"{FORMAT_VERSION + 1} .*newer.*reads version "
                                                   f"{FORMAT_VERSION}"):
        open_recording(tmp_path / "new.mcap")


def test_mcap_from_another_program(tmp_path):
    from mcap.writer import Writer
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        channel = writer.register_channel("/x", "json", 0)
        writer.add_message(channel, log_time=1, data=b"{}", publish_time=1)
        writer.finish()
    with pytest.raises(RecordingFormatError, match="other.mcap: .*no 'mutualmocap.recording'"):
        open_recording(path)


# --------------------------------------------------------------------------- viewer channels


def read_cdr_image(data: bytes):
    """An independent little-endian CDR reader of sensor_msgs/msg/Image."""
    assert data[:4] == b"\x00\x01\x00\x00"
    body = data[4:]
    pos = 0

    def take(fmt):
        nonlocal pos
        size = struct.calcsize(fmt)
        pos += -pos % size
        value = struct.unpack_from("<" + fmt, body, pos)[0]
        pos += size
        return value

    def text():
        nonlocal pos
        n = take("I")
        value = body[pos:pos + n]
        pos += n
        assert value.endswith(b"\x00")
        return value[:-1].decode()

    stamp = (take("i"), take("I"))
    frame_id = text()
    height, width = take("I"), take("I")
    encoding = text()
    big_endian = take("B")
    step = take("I")
    n = take("I")
    assert pos + n == len(body)
    return dict(stamp=stamp, frame_id=frame_id, height=height, width=width, encoding=encoding,
                is_bigendian=big_endian, step=step, data=body[pos:])


def test_viewer_channels(good_file):
    from mcap.reader import make_reader
    rng = np.random.default_rng(12)
    frames = [random_frame(rng, i=i) for i in range(6)]  # as in the fixture
    with open(good_file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert {"mutualmocap.Frame", "foxglove.FrameTransform", "foxglove.CameraCalibration",
                "foxglove.SceneUpdate", "sensor_msgs/msg/Image"} <= set(schemas)
        for name, schema in schemas.items():
            if schema.encoding == "jsonschema":
                assert json.loads(schema.data)["type"] == "object"
            else:
                assert schema.encoding == "ros2msg" and b"MSG: std_msgs/Header" in schema.data
        messages = {}
        for schema, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append((schema, channel, message))
    assert set(messages) == {"/tf", "/node0/frame", "/node0/camera_info", "/node0/joints",
                             "/node0/depth", "/node0/rgb", "/node0/labels", "/node0/object_ids"}
    for topic, items in messages.items():
        for schema, channel, message in items:
            assert channel.message_encoding == ("cdr" if schema.encoding == "ros2msg" else "json")

    for i, (_, _, message) in enumerate(messages["/node0/depth"]):
        image = read_cdr_image(message.data)
        assert image["stamp"] == divmod(frames[i]["timestamp_ns"], 10**9)
        assert (image["frame_id"], image["height"], image["width"], image["encoding"],
                image["is_bigendian"], image["step"]) == ("node0/camera", 24, 32, "32FC1", 0, 128)
        assert np.frombuffer(image["data"], "<f4").reshape(24, 32).tobytes() == \
            frames[i]["depth_m"].tobytes()
    rgb = read_cdr_image(messages["/node0/rgb"][0][2].data)
    assert (rgb["encoding"], rgb["step"]) == ("rgb8", 96)
    assert read_cdr_image(messages["/node0/labels"][0][2].data)["encoding"] == "mono8"

    (_, _, calibration), = messages["/node0/camera_info"]
    cal = json.loads(calibration.data)
    assert (cal["frame_id"], cal["width"], cal["height"]) == ("node0/camera", 32, 24)
    np.testing.assert_array_equal(np.reshape(cal["K"], (3, 3)), SMALL.matrix)
    assert len(cal["P"]) == 12 and len(cal["R"]) == 9 and len(cal["D"]) == 5

    transforms = [json.loads(m.data) for _, _, m in messages["/tf"]]
    assert transforms[0]["parent_frame_id"] == "z_up" and transforms[0]["child_frame_id"] == "world"
    by_child = {}
    for t in transforms[1:]:
        by_child.setdefault(t["child_frame_id"], []).append(t)
        assert t["parent_frame_id"] == "world"
        assert set(t) == {"timestamp", "parent_frame_id", "child_frame_id", "translation",
                          "rotation"}
    for child, key in (("node0/camera", "world_from_camera"),
                       ("node0/camera_true", "world_from_camera_true")):
        assert len(by_child[child]) == 6
        for t, frame in zip(by_child[child], frames):
            r = t["rotation"]
            rotation = rotation_from_quaternion([r["w"], r["x"], r["y"], r["z"]])
            np.testing.assert_allclose(rotation, frame[key][:3, :3], atol=1e-12)
            np.testing.assert_allclose([t["translation"][a] for a in "xyz"], frame[key][:3, 3])
            assert t["timestamp"] == dict(zip(("sec", "nsec"),
                                              divmod(frame["timestamp_ns"], 10**9)))

    for (_, _, message), frame in zip(messages["/node0/joints"], frames):
        scene = json.loads(message.data)
        assert [e["id"] for e in scene["entities"]] == ["person/0", "person/guest"]
        for entity, joints in zip(scene["entities"], frame["joints_in_world"].values()):
            assert entity["frame_id"] == "world"
            centres = [[s["pose"]["position"][a] for a in "xyz"] for s in entity["spheres"]]
            np.testing.assert_array_equal(centres, joints)
            assert entity["lines"][0]["type"] == 2  # LINE_LIST: pairs of points, one per bone
            assert len(entity["lines"][0]["points"]) == 2 * len(BONES)

    meta = json.loads(messages["/node0/frame"][0][2].data)
    assert set(meta) == {"frame_index", "timestamp_ns", "world_from_camera",
                         "world_from_camera_true", "people", "images"}
    assert meta["images"] == ["depth", "rgb", "labels", "object_ids"]
    assert len(meta["people"][0]["joints_in_world"]) == len(JOINTS)


def test_joint_visibility_round_trip_and_errors(tmp_path):
    K = mm.Intrinsics.from_fov(8, 6, 60.0)
    path = tmp_path / "visible.mcap"
    joints = {1: np.zeros((15, 3)), 2: np.ones((15, 3))}
    seen = np.arange(15) % 2 == 0
    with RecordingWriter(path, K) as writer:
        depth = np.ones((6, 8), np.float32)
        with pytest.raises(ValueError, match=r"joints_visible\[1\]: expected \(15,\) bool"):
            writer.write(0, depth, np.eye(4), np.eye(4), joints, joints_visible={1: np.ones(14, bool)})
        with pytest.raises(ValueError, match="joints_visible: expected people of joints_in_world"):
            writer.write(0, depth, np.eye(4), np.eye(4), joints, joints_visible={3: seen})
        writer.write(0, depth, np.eye(4), np.eye(4), joints, joints_visible={1: seen})
        writer.write(1, depth, np.eye(4), np.eye(4), joints)
    first, second = open_recording(path).frames()
    assert set(first.joints_visible) == {1} and np.array_equal(first.joints_visible[1], seen)
    assert second.joints_visible == {}
