"""Recordings: one node's sequence of depth frames, poses and ground truth in one MCAP file.

The layout is documented in ``docs/recording-format.md`` (format version 1). In short: an MCAP
file, chunked and zstd-compressed, with one JSON message per frame on ``/<node>/frame`` (the
timestamp, both camera poses, every person's 15 joints in the world), the images as ROS 2
``sensor_msgs/msg/Image`` messages (CDR; ``32FC1`` depth in metres, ``rgb8``, ``mono8``
labels and object ids), and, for viewers, Foxglove ``FrameTransform``, ``CameraCalibration``
and ``SceneUpdate`` messages in JSON. Every message of a frame has the frame's timestamp as its
MCAP log time.

Writing streams frame by frame (only the current compressed chunk is held in memory) and is
atomic: the file appears at ``path`` only when the writer closes without an error.

>>> import tempfile, os, numpy as np
>>> from mutualmocap import Intrinsics
>>> K = Intrinsics.from_fov(4, 3, 60.0)
>>> path = os.path.join(tempfile.mkdtemp(), "node0.mcap")
>>> with RecordingWriter(path, K, node_id="node0") as writer:
...     writer.write(0, np.ones((3, 4), np.float32), np.eye(4), np.eye(4), {0: np.zeros((15, 3))})
>>> rec = open_recording(path)
>>> len(rec), rec.node_id, [f.depth_m.shape for f in rec.frames()]
(1, 'node0', [(3, 4)])
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, BinaryIO, Iterator, Optional, Union

import numpy as np

from ..camera import Intrinsics
from ..geometry import quaternion_from_rotation, validate_rigid
from ..skeleton import BONES, JOINT_INDEX, JOINTS

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "RecordedFrame",
    "Recording",
    "RecordingFormatError",
    "RecordingWriter",
    "open_recording",
]

#: The MCAP metadata record that marks a mutualmocap recording, and its format version.
FORMAT_NAME = "mutualmocap.recording"
FORMAT_VERSION = 1

#: Image channels: (key, ROS encoding, channels per pixel).
_IMAGE_KINDS = (("depth", "32FC1", 4), ("rgb", "rgb8", 3), ("labels", "mono8", 1),
                ("object_ids", "mono8", 1))
_IMAGE_ENCODING = {key: enc for key, enc, _ in _IMAGE_KINDS}
_IMAGE_DTYPE = {"depth": np.dtype("<f4"), "rgb": np.dtype(np.uint8), "labels": np.dtype(np.uint8),
                "object_ids": np.dtype(np.uint8)}

#: The latest timestamp the ROS 2 header stamp (int32 seconds) can carry.
_MAX_TIMESTAMP_NS = (2**31) * 1_000_000_000 - 1
_NODE_ID = re.compile(r"[A-Za-z0-9_\-]{1,64}")
_CHUNK_SIZE = 1024 * 1024  # ~2 frames at 320x240: short compression stalls (docs)

_TIME_SCHEMA = {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                 "nsec": {"type": "integer", "minimum": 0}}}
_VEC3_SCHEMA = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT_SCHEMA = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE_SCHEMA = {"type": "object", "properties": {"position": _VEC3_SCHEMA,
                                                 "orientation": _QUAT_SCHEMA}}
_COLOR_SCHEMA = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}
_MATRIX16_SCHEMA = {"type": "array", "items": {"type": "number"}, "minItems": 16, "maxItems": 16,
                    "description": "4x4 rigid transform, row-major, metres"}

_FRAME_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mutualmocap.Frame",
    "description": "One frame of one node (docs/recording-format.md, format version 1)",
    "type": "object",
    "required": ["frame_index", "timestamp_ns", "world_from_camera", "world_from_camera_true",
                 "people", "images"],
    "properties": {
        "frame_index": {"type": "integer", "minimum": 0},
        "timestamp_ns": {"type": "integer", "minimum": 0,
                         "description": "capture time, int64 nanoseconds (= MCAP log time)"},
        "world_from_camera": dict(_MATRIX16_SCHEMA, description="estimated camera pose, "
                                  "p_world = M @ p_camera, row-major, metres"),
        "world_from_camera_true": dict(_MATRIX16_SCHEMA, description="true camera pose, "
                                       "row-major, metres"),
        "people": {"type": "array", "items": {
            "type": "object", "required": ["id", "joints_in_world"],
            "properties": {
                "id": {"type": ["integer", "string"]},
                "joints_in_world": {"type": "array", "minItems": 15, "maxItems": 15,
                                    "items": {"type": "array", "minItems": 3, "maxItems": 3,
                                              "items": {"type": "number"}},
                                    "description": "metres, world frame, mutualmocap.skeleton."
                                                   "JOINTS order"},
                "visible": {"type": "array", "minItems": 15, "maxItems": 15,
                            "items": {"type": "boolean"},
                            "description": "optional: the joint projects into the image onto "
                                           "its own person (not occluded, not outside)"}}}},
        "images": {"type": "array", "items": {"enum": [k for k, _, _ in _IMAGE_KINDS]},
                   "description": "the image channels that carry this frame"},
    },
}

_FRAME_TRANSFORM_SCHEMA = {
    "title": "foxglove.FrameTransform", "type": "object",
    "properties": {"timestamp": _TIME_SCHEMA, "parent_frame_id": {"type": "string"},
                   "child_frame_id": {"type": "string"}, "translation": _VEC3_SCHEMA,
                   "rotation": _QUAT_SCHEMA},
}
_CAMERA_CALIBRATION_SCHEMA = {
    "title": "foxglove.CameraCalibration", "type": "object",
    "properties": {"timestamp": _TIME_SCHEMA, "frame_id": {"type": "string"},
                   "width": {"type": "integer"}, "height": {"type": "integer"},
                   "distortion_model": {"type": "string"},
                   "D": {"type": "array", "items": {"type": "number"}},
                   "K": {"type": "array", "items": {"type": "number"}},
                   "R": {"type": "array", "items": {"type": "number"}},
                   "P": {"type": "array", "items": {"type": "number"}}},
}
_SCENE_UPDATE_SCHEMA = {
    "title": "foxglove.SceneUpdate", "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": _TIME_SCHEMA, "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": _TIME_SCHEMA, "frame_locked": {"type": "boolean"},
            "metadata": {"type": "array", "items": {"type": "object"}},
            "arrows": {"type": "array"}, "cubes": {"type": "array"},
            "spheres": {"type": "array", "items": {"type": "object", "properties": {
                "pose": _POSE_SCHEMA, "size": _VEC3_SCHEMA, "color": _COLOR_SCHEMA}}},
            "cylinders": {"type": "array"},
            "lines": {"type": "array", "items": {"type": "object", "properties": {
                "type": {"type": "integer"}, "pose": _POSE_SCHEMA,
                "thickness": {"type": "number"}, "scale_invisible": {"type": "boolean"},
                "points": {"type": "array", "items": _VEC3_SCHEMA}, "color": _COLOR_SCHEMA,
                "colors": {"type": "array"}, "indices": {"type": "array"}}}},
            "triangles": {"type": "array"}, "texts": {"type": "array"},
            "models": {"type": "array"}}}},
    },
}

# ROS 2 message definitions (schema encoding "ros2msg"): the message, then each dependency
# after a line of 80 '=' and "MSG: <name>".
_SEPARATOR = "=" * 80
_IMAGE_MSG = "\n".join([
    "std_msgs/Header header", "uint32 height", "uint32 width", "string encoding",
    "uint8 is_bigendian", "uint32 step", "uint8[] data",
    _SEPARATOR, "MSG: std_msgs/Header", "builtin_interfaces/Time stamp", "string frame_id",
    _SEPARATOR, "MSG: builtin_interfaces/Time", "int32 sec", "uint32 nanosec", ""])

_CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation: plain CDR, little-endian


class RecordingFormatError(ValueError):
    """A file that is not a readable mutualmocap recording (corrupt, truncated, other version)."""


# --------------------------------------------------------------------------- helpers


def _mcap():
    try:
        from mcap import writer as mcap_writer
        from mcap import reader as mcap_reader
        from mcap import exceptions as mcap_exceptions
    except ImportError as exc:  # pragma: no cover - mcap is a core dependency
        raise ImportError("recordings need the 'mcap' package: pip install mcap") from exc
    return mcap_writer, mcap_reader, mcap_exceptions


def _stamp(timestamp_ns: int) -> dict:
    return {"sec": timestamp_ns // 1_000_000_000, "nsec": timestamp_ns % 1_000_000_000}


def _dumps(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def _align(buf: bytearray, n: int) -> None:
    # CDR aligns each primitive to its size, counted from the end of the encapsulation header.
    buf.extend(b"\x00" * (-(len(buf) - 4) % n))


def _cdr_string(buf: bytearray, text: str) -> None:
    raw = text.encode() + b"\x00"
    _align(buf, 4)
    buf.extend(struct.pack("<I", len(raw)))
    buf.extend(raw)


class _ImageEncoder:
    """Builds ``sensor_msgs/msg/Image`` CDR messages of one fixed size and encoding."""

    def __init__(self, frame_id: str, height: int, width: int, encoding: str, pixel_bytes: int):
        self.nbytes = height * width * pixel_bytes
        tail = bytearray(_CDR_LE + b"\x00" * 8)  # header.stamp, filled per message
        _cdr_string(tail, frame_id)
        _align(tail, 4)
        tail.extend(struct.pack("<II", height, width))
        _cdr_string(tail, encoding)
        tail.append(0)  # is_bigendian
        _align(tail, 4)
        tail.extend(struct.pack("<II", width * pixel_bytes, self.nbytes))
        self._after_stamp = bytes(tail[12:])

    def encode(self, timestamp_ns: int, data: bytes) -> bytes:
        sec, nsec = divmod(timestamp_ns, 1_000_000_000)
        return b"".join((_CDR_LE, struct.pack("<iI", sec, nsec), self._after_stamp, data))


def _decode_image(message: bytes) -> tuple[int, int, str, int, memoryview]:
    """(height, width, encoding, step, data) of a little-endian CDR ``sensor_msgs/msg/Image``."""
    view = memoryview(message)
    if bytes(view[:4]) != _CDR_LE:
        raise ValueError(f"expected a little-endian CDR header, got {bytes(view[:4])!r}")
    pos = 4 + 8

    def align(p: int, n: int) -> int:
        return p + (-(p - 4) % n)

    def u32(p: int) -> tuple[int, int]:
        p = align(p, 4)
        return struct.unpack_from("<I", view, p)[0], p + 4

    def string(p: int) -> tuple[str, int]:
        n, p = u32(p)
        if n < 1 or p + n > len(view):
            raise ValueError("string runs past the end of the message")
        return bytes(view[p:p + n - 1]).decode(), p + n

    _, pos = string(pos)
    height, pos = u32(pos)
    width, pos = u32(pos)
    encoding, pos = string(pos)
    big_endian = view[pos]
    pos += 1
    step, pos = u32(pos)
    n, pos = u32(pos)
    if big_endian:
        raise ValueError("expected is_bigendian = 0")
    if pos + n != len(view):
        raise ValueError(f"expected {n} data bytes to end the message, got {len(view) - pos}")
    return height, width, encoding, step, view[pos:pos + n]


def _check_image(value: Any, name: str, dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        raise TypeError(f"{name}: expected a numpy array of {dtype.name} with shape {shape}, "
                        f"got {type(value).__name__}")
    if value.dtype != dtype:
        raise TypeError(f"{name}: expected dtype {dtype.name}, got {value.dtype}")
    if value.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} (from the intrinsics), got {value.shape}")
    return value


def _check_person_id(pid: Any) -> Union[int, str]:
    if isinstance(pid, (bool, np.bool_)):
        raise TypeError(f"joints_in_world: expected person ids that are integers or strings, "
                        f"got {pid!r}")
    if isinstance(pid, (int, np.integer)):
        return int(pid)
    if isinstance(pid, str) and pid:
        return pid
    raise TypeError(f"joints_in_world: expected person ids that are integers or non-empty "
                    f"strings, got {pid!r}")


def _as_timestamp(value: Any, name: str = "timestamp_ns") -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name}: expected an integer number of nanoseconds, got "
                        f"{type(value).__name__} {value!r}")
    t = int(value)
    if not 0 <= t <= _MAX_TIMESTAMP_NS:
        raise ValueError(f"{name}: expected 0 <= t <= {_MAX_TIMESTAMP_NS} ns, got {t}")
    return t


def _intrinsics_dict(k: Intrinsics) -> dict:
    return {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height}


def _transform_json(timestamp_ns: int, parent: str, child: str, parent_from_child: np.ndarray):
    qw, qx, qy, qz = quaternion_from_rotation(parent_from_child[:3, :3]).tolist()
    x, y, z = parent_from_child[:3, 3].tolist()
    return _dumps({"timestamp": _stamp(timestamp_ns), "parent_frame_id": parent,
                   "child_frame_id": child, "translation": {"x": x, "y": y, "z": z},
                   "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}})


_IDENTITY_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                  "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
_BONE_INDICES = [JOINT_INDEX[j] for bone in BONES for j in bone]
_PALETTE = ((0.90, 0.30, 0.25), (0.25, 0.55, 0.90), (0.30, 0.75, 0.35), (0.95, 0.70, 0.20),
            (0.65, 0.40, 0.85), (0.20, 0.75, 0.75))


def _scene_json(timestamp_ns: int, people: list) -> bytes:
    entities = []
    stamp = _stamp(timestamp_ns)
    for i, person in enumerate(people):
        r, g, b = _PALETTE[i % len(_PALETTE)]
        color = {"r": r, "g": g, "b": b, "a": 1.0}
        points = [{"x": x, "y": y, "z": z} for x, y, z in person["joints_in_world"]]
        entities.append({
            "timestamp": stamp, "frame_id": "world", "id": f"person/{person['id']}",
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
            "arrows": [], "cubes": [], "cylinders": [], "triangles": [], "texts": [],
            "models": [],
            "spheres": [{"pose": {"position": p, "orientation": _IDENTITY_POSE["orientation"]},
                         "size": {"x": 0.06, "y": 0.06, "z": 0.06}, "color": color}
                        for p in points],
            "lines": [{"type": 2, "pose": _IDENTITY_POSE, "thickness": 0.02,
                       "scale_invisible": False, "points": [points[j] for j in _BONE_INDICES],
                       "color": color, "colors": [], "indices": []}],
        })
    return _dumps({"deletions": [{"timestamp": stamp, "type": 1, "id": ""}],
                   "entities": entities})


# --------------------------------------------------------------------------- writer


class RecordingWriter:
    """Writes one node's frames to an MCAP recording at ``path``, frame by frame.

    Args:
        path: where the file appears when the writer closes (an existing file is replaced).
            Until then the data goes to a temporary file beside it, which is deleted if the
            ``with`` block raises or :meth:`abort` is called.
        intrinsics: the depth camera's ``mutualmocap.Intrinsics``; every image must have its
            shape (height, width).
        node_id: names the node's topics (``/<node_id>/...``) and camera frames; letters,
            digits, ``_`` and ``-``, at most 64.
        metadata: JSON-serialisable dict with string keys, stored as is (e.g. the scenario).

    Use it as a context manager; ``write`` validates everything before it writes anything, so
    a rejected frame leaves the recording as it was.
    """

    def __init__(self, path: Union[str, os.PathLike], intrinsics: Intrinsics, *,
                 node_id: str = "node0", metadata: Optional[Mapping[str, Any]] = None):
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"path: expected a str or os.PathLike, got {type(path).__name__}")
        if not isinstance(intrinsics, Intrinsics):
            raise TypeError(f"intrinsics: expected mutualmocap.Intrinsics, got "
                            f"{type(intrinsics).__name__}")
        if not isinstance(node_id, str) or not _NODE_ID.fullmatch(node_id):
            raise ValueError(f"node_id: expected 1-64 letters, digits, '_' or '-', got {node_id!r}")
        if metadata is None:
            metadata = {}
        if not isinstance(metadata, Mapping) or not all(isinstance(k, str) for k in metadata):
            raise TypeError(f"metadata: expected a dict with string keys, got {metadata!r:.200}")
        try:
            metadata_json = json.dumps(dict(metadata), allow_nan=False, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"metadata: expected JSON-serialisable values, got {exc}") from None
        self.path = os.path.abspath(os.fspath(path))
        directory = os.path.dirname(self.path)
        if not os.path.isdir(directory):
            raise FileNotFoundError(f"path: the folder {directory!r} does not exist")
        self.intrinsics = intrinsics
        self.node_id = node_id
        self.frame_count = 0
        self._last_timestamp_ns: Optional[int] = None
        self._shape = intrinsics.shape
        self._camera = f"{node_id}/camera"
        self._camera_true = f"{node_id}/camera_true"

        mcap_writer, _, _ = _mcap()
        fd, self._tmp_path = tempfile.mkstemp(prefix=f".{os.path.basename(self.path)}.",
                                              suffix=".partial", dir=directory)
        self._file: Optional[BinaryIO] = os.fdopen(fd, "wb")
        try:
            self._writer = mcap_writer.Writer(self._file, chunk_size=_CHUNK_SIZE,
                                              compression=mcap_writer.CompressionType.ZSTD)
            w = self._writer
            w.start(profile="", library="mutualmocap")
            w.add_metadata(FORMAT_NAME, {
                "format_version": str(FORMAT_VERSION),
                "node_id": node_id,
                "intrinsics": json.dumps(_intrinsics_dict(intrinsics)),
                "joints": json.dumps(list(JOINTS)),
                "metadata": metadata_json,
            })
            json_schema = {}
            for name, schema in (("mutualmocap.Frame", _FRAME_SCHEMA),
                                 ("foxglove.FrameTransform", _FRAME_TRANSFORM_SCHEMA),
                                 ("foxglove.CameraCalibration", _CAMERA_CALIBRATION_SCHEMA),
                                 ("foxglove.SceneUpdate", _SCENE_UPDATE_SCHEMA)):
                json_schema[name] = w.register_schema(name, "jsonschema", _dumps(schema))
            image_schema = w.register_schema("sensor_msgs/msg/Image", "ros2msg",
                                             _IMAGE_MSG.encode())
            self._channels = {
                "frame": w.register_channel(f"/{node_id}/frame", "json",
                                            json_schema["mutualmocap.Frame"]),
                "tf": w.register_channel("/tf", "json", json_schema["foxglove.FrameTransform"]),
                "camera_info": w.register_channel(f"/{node_id}/camera_info", "json",
                                                  json_schema["foxglove.CameraCalibration"]),
                "joints": w.register_channel(f"/{node_id}/joints", "json",
                                             json_schema["foxglove.SceneUpdate"]),
            }
            h, wd = self._shape
            self._images = {}
            for key, encoding, pixel_bytes in _IMAGE_KINDS:
                self._channels[key] = w.register_channel(f"/{node_id}/{key}", "cdr", image_schema)
                self._images[key] = _ImageEncoder(self._camera, h, wd, encoding, pixel_bytes)
        except BaseException:
            self.abort()
            raise

    # -- context manager / lifetime

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self) -> None:  # never leave a temporary file behind
        if getattr(self, "_file", None) is not None:
            self.abort()

    @property
    def closed(self) -> bool:
        return self._file is None

    def close(self) -> None:
        """Finishes the file and moves it to ``path`` (atomically); idempotent."""
        if self._file is None:
            return
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None
            # mkstemp makes the file private (0600); a recording gets the usual permissions
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self._tmp_path, 0o666 & ~umask)
            os.replace(self._tmp_path, self.path)
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        """Discards everything written: deletes the temporary file; nothing appears at path."""
        f, self._file = getattr(self, "_file", None), None
        if f is not None:
            try:
                f.close()
            except OSError:
                pass
        tmp = getattr(self, "_tmp_path", None)
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            self._tmp_path = None

    # -- frames

    def write(self, timestamp_ns: int, depth_m: np.ndarray, world_from_camera,
              world_from_camera_true,
              joints_in_world: Mapping[Union[int, str], Any], *, rgb: Optional[np.ndarray] = None,
              labels: Optional[np.ndarray] = None, object_ids: Optional[np.ndarray] = None,
              joints_visible: Optional[Mapping[Union[int, str], Any]] = None) -> None:
        """Appends one frame.

        Args:
            timestamp_ns: capture time, int nanoseconds, >= 0 and strictly after the previous
                frame's (at most 2**31 s: the ROS 2 header stamp of the image messages).
            depth_m: (H, W) float32 metres, finite, >= 0 (0 = no measurement).
            world_from_camera: (4, 4) rigid, the camera pose the node used (estimated).
            world_from_camera_true: (4, 4) rigid, the true camera pose.
            joints_in_world: ``{person_id: (15, 3)}`` metres in the world frame, joints in
                ``mutualmocap.skeleton.JOINTS`` order; ids are ints or strings (kept as given).
            rgb: optional (H, W, 3) uint8. labels: optional (H, W) uint8 body-part labels
                (``mutualmocap.parts``). object_ids: optional (H, W) uint8.
            joints_visible: optional ``{person_id: (15,) bool}`` for people in
                ``joints_in_world``: the joint is seen (projects onto its own person's pixels);
                False marks it occluded or outside the image.
        """
        if self._file is None:
            raise ValueError(f"write: the recording {self.path!r} is already closed")
        t = _as_timestamp(timestamp_ns)
        if self._last_timestamp_ns is not None and t <= self._last_timestamp_ns:
            raise ValueError(f"timestamp_ns: expected strictly after the previous frame's "
                             f"{self._last_timestamp_ns} ns, got {t}")
        depth = _check_image(depth_m, "depth_m", np.dtype(np.float32), self._shape)
        lo, hi = float(depth.min()), float(depth.max())
        if not (lo >= 0.0 and hi < math.inf):
            raise ValueError(f"depth_m: expected finite depths >= 0 metres (0 = no measurement), "
                             f"got values in [{lo}, {hi}]")
        world_from_camera = validate_rigid(world_from_camera, "world_from_camera")
        world_from_camera_true = validate_rigid(world_from_camera_true, "world_from_camera_true")
        if not isinstance(joints_in_world, Mapping):
            raise TypeError(f"joints_in_world: expected a dict {{person_id: (15, 3) array}}, got "
                            f"{type(joints_in_world).__name__}")
        people = []
        for pid, joints in joints_in_world.items():
            pid = _check_person_id(pid)
            try:
                j = np.asarray(joints, dtype=np.float64)
            except (TypeError, ValueError):
                raise TypeError(f"joints_in_world[{pid!r}]: expected a (15, 3) array of metres, "
                                f"got {type(joints).__name__}") from None
            if j.shape != (len(JOINTS), 3):
                raise ValueError(f"joints_in_world[{pid!r}]: expected shape ({len(JOINTS)}, 3), "
                                 f"got {j.shape}")
            if not np.isfinite(j).all():
                raise ValueError(f"joints_in_world[{pid!r}]: expected finite positions in metres, "
                                 f"got non-finite values")
            person = {"id": pid, "joints_in_world": j.tolist()}
            if joints_visible is not None and pid in joints_visible:
                visible = np.asarray(joints_visible[pid])
                if visible.shape != (len(JOINTS),) or visible.dtype != np.bool_:
                    raise ValueError(f"joints_visible[{pid!r}]: expected ({len(JOINTS)},) bool, got "
                                     f"shape {visible.shape} dtype {visible.dtype}")
                person["visible"] = visible.tolist()
            people.append(person)
        if joints_visible is not None:
            unknown = [pid for pid in joints_visible if pid not in joints_in_world]
            if unknown:
                raise ValueError(f"joints_visible: expected people of joints_in_world, got {unknown!r}")
        h, w = self._shape
        images = {"depth": depth}
        for key, value, shape in (("rgb", rgb, (h, w, 3)), ("labels", labels, (h, w)),
                                  ("object_ids", object_ids, (h, w))):
            if value is not None:
                images[key] = _check_image(value, key, _IMAGE_DTYPE[key], shape)

        # Everything is valid: encode, then write.
        frame = _dumps({
            "frame_index": self.frame_count, "timestamp_ns": t,
            "world_from_camera": world_from_camera.ravel().tolist(),
            "world_from_camera_true": world_from_camera_true.ravel().tolist(),
            "people": people, "images": list(images),
        })
        messages = [("frame", frame)]
        for key, image in images.items():
            data = image.astype(_IMAGE_DTYPE[key], copy=False).tobytes()
            messages.append((key, self._images[key].encode(t, data)))
        if self.frame_count == 0:
            messages.append(("camera_info", self._calibration_json(t)))
            # Foxglove's 3D panel puts +Z up; this static transform shows our Y-up world upright.
            z_up_from_world = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
            messages.append(("tf", _transform_json(t, "z_up", "world", z_up_from_world)))
        messages.append(("tf", _transform_json(t, "world", self._camera, world_from_camera)))
        messages.append(("tf", _transform_json(t, "world", self._camera_true,
                                               world_from_camera_true)))
        messages.append(("joints", _scene_json(t, people)))
        try:
            for key, payload in messages:
                self._writer.add_message(self._channels[key], log_time=t, data=payload,
                                         publish_time=t, sequence=self.frame_count)
        except BaseException:
            # A failed write (disk full, ...) leaves an unusable file: discard it.
            self.abort()
            raise
        self._last_timestamp_ns = t
        self.frame_count += 1

    def _calibration_json(self, timestamp_ns: int) -> bytes:
        k = self.intrinsics
        return _dumps({
            "timestamp": _stamp(timestamp_ns), "frame_id": self._camera,
            "width": k.width, "height": k.height, "distortion_model": "plumb_bob",
            "D": [0.0] * 5, "K": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "P": [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        })


# --------------------------------------------------------------------------- reader


@dataclass(frozen=True)
class RecordedFrame:
    """One frame read back from a recording (arrays are fresh, writable copies)."""

    index: int
    timestamp_ns: int
    depth_m: np.ndarray                    # (H, W) float32 metres, 0 = no measurement
    world_from_camera: np.ndarray          # (4, 4) float64, estimated
    world_from_camera_true: np.ndarray     # (4, 4) float64, true
    joints_in_world: dict                  # {person_id: (15, 3) float64 metres}
    joints_visible: dict = field(default_factory=dict)  # {person_id: (15,) bool}, if written
    rgb: Optional[np.ndarray] = None       # (H, W, 3) uint8
    labels: Optional[np.ndarray] = None    # (H, W) uint8
    object_ids: Optional[np.ndarray] = None  # (H, W) uint8


class Recording:
    """A recording opened by :func:`open_recording`; frames are read lazily, in time order."""

    def __init__(self, path: str, intrinsics: Intrinsics, node_id: str, metadata: dict,
                 frame_count: int, format_version: int, start_ns: Optional[int],
                 end_ns: Optional[int]):
        self.path = path
        self.intrinsics = intrinsics
        self.node_id = node_id
        self.metadata = metadata
        self.frame_count = frame_count
        self.format_version = format_version
        self.start_ns = start_ns  #: first frame's timestamp (None when empty)
        self.end_ns = end_ns      #: last frame's timestamp (None when empty)

    def __len__(self) -> int:
        return self.frame_count

    def __repr__(self) -> str:
        k = self.intrinsics
        return (f"Recording({self.path!r}, node_id={self.node_id!r}, frames={self.frame_count}, "
                f"{k.width}x{k.height})")

    def frames(self) -> Iterator[RecordedFrame]:
        """Yields every frame in time order, reading one chunk of the file at a time."""
        _, mcap_reader, _ = _mcap()
        topics = {f"/{self.node_id}/{key}": key for key in ("frame",) + tuple(_IMAGE_ENCODING)}
        count = 0
        try:
            with open(self.path, "rb") as f:
                reader = mcap_reader.make_reader(f, validate_crcs=True)
                pending: dict = {}
                pending_t: Optional[int] = None
                for _, channel, message in reader.iter_messages(topics=list(topics)):
                    if pending_t is not None and message.log_time != pending_t:
                        yield self._assemble(pending, pending_t)
                        count += 1
                        pending = {}
                    pending_t = message.log_time
                    key = topics[channel.topic]
                    if key in pending:
                        raise ValueError(f"two {key} messages at {pending_t} ns")
                    pending[key] = message.data
                if pending_t is not None:
                    yield self._assemble(pending, pending_t)
                    count += 1
        except RecordingFormatError:
            raise
        except Exception as exc:  # ours (ValueError, KeyError ...) and mcap's (McapError, zstd)
            raise RecordingFormatError(
                f"{self.path}: corrupt recording at frame {count}: {type(exc).__name__}: {exc}"
            ) from exc
        if count != self.frame_count:
            raise RecordingFormatError(f"{self.path}: the summary lists {self.frame_count} frames "
                                       f"but {count} were found")

    def _assemble(self, parts: dict, log_time: int) -> RecordedFrame:
        if "frame" not in parts:
            raise ValueError(f"image messages at {log_time} ns without a frame message")
        meta = json.loads(parts["frame"])
        if meta["timestamp_ns"] != log_time:
            raise ValueError(f"frame timestamp {meta['timestamp_ns']} differs from its log time "
                             f"{log_time}")
        h, w = self.intrinsics.shape
        images = {}
        if set(parts) - {"frame"} != set(meta["images"]):
            raise ValueError(f"frame at {log_time} ns lists images {meta['images']} but has "
                             f"{sorted(set(parts) - {'frame'})}")
        for key in meta["images"]:
            height, width, encoding, step, data = _decode_image(parts[key])
            dtype = _IMAGE_DTYPE[key]
            shape = (h, w, 3) if key == "rgb" else (h, w)
            if (height, width, encoding) != (h, w, _IMAGE_ENCODING[key]):
                raise ValueError(f"{key} image is {width}x{height} {encoding}, expected "
                                 f"{w}x{h} {_IMAGE_ENCODING[key]}")
            expected = int(np.prod(shape)) * dtype.itemsize
            if len(data) != expected or step * h != expected:
                raise ValueError(f"{key} image has {len(data)} bytes, expected {expected}")
            images[key] = np.frombuffer(data, dtype=dtype).reshape(shape).astype(
                dtype.newbyteorder("="), copy=True)
        joints, visible = {}, {}
        for person in meta["people"]:
            j = np.array(person["joints_in_world"], dtype=np.float64)
            if j.shape != (len(JOINTS), 3):
                raise ValueError(f"person {person['id']!r} has joints of shape {j.shape}")
            joints[person["id"]] = j
            if "visible" in person:
                seen = np.array(person["visible"], dtype=bool)
                if seen.shape != (len(JOINTS),):
                    raise ValueError(f"person {person['id']!r} has {seen.size} visibility flags")
                visible[person["id"]] = seen
        if "depth" not in images:
            raise ValueError(f"frame at {log_time} ns has no depth image")

        def pose(name: str) -> np.ndarray:
            m = np.array(meta[name], dtype=np.float64)
            if m.shape != (16,):
                raise ValueError(f"{name} has {m.size} numbers, expected 16")
            return m.reshape(4, 4)

        return RecordedFrame(
            index=int(meta["frame_index"]), timestamp_ns=log_time, depth_m=images["depth"],
            world_from_camera=pose("world_from_camera"),
            world_from_camera_true=pose("world_from_camera_true"), joints_in_world=joints,
            joints_visible=visible,
            rgb=images.get("rgb"), labels=images.get("labels"),
            object_ids=images.get("object_ids"))


def open_recording(path: Union[str, os.PathLike]) -> Recording:
    """Opens a recording written by :class:`RecordingWriter`; reads only its header and summary.

    Raises ``FileNotFoundError`` for a missing file and :class:`RecordingFormatError` (a
    ``ValueError``) naming the path for a file that is not a complete recording of a format
    version this library reads (garbage, truncated, corrupt summary, newer version).

    >>> rec = open_recording("seq/node0.mcap")                      # doctest: +SKIP
    >>> for f in rec.frames():                                      # doctest: +SKIP
    ...     f.timestamp_ns, f.depth_m, f.world_from_camera, f.joints_in_world
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path: expected a str or os.PathLike, got {type(path).__name__}")
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"path: no recording at {path!r}")
    _, mcap_reader, _ = _mcap()

    def bad(what: str) -> RecordingFormatError:
        return RecordingFormatError(f"{path}: not a readable mutualmocap recording: {what}")

    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise bad("it does not start with the MCAP magic bytes")
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - 8))
        if f.read(8) != b"\x89MCAP0\r\n":
            raise bad(f"it does not end with the MCAP magic bytes (truncated? {size} bytes)")
        f.seek(0)
        try:
            reader = mcap_reader.make_reader(f)
            summary = reader.get_summary()
            records = [m for m in reader.iter_metadata() if m.name == FORMAT_NAME]
        except Exception as exc:  # mcap raises its own errors, struct errors, EOFError ...
            raise bad(f"unreadable MCAP summary ({type(exc).__name__}: {exc})") from exc
    if summary is None or summary.statistics is None:
        raise bad("the MCAP file has no summary section (not written by RecordingWriter)")
    if not records:
        raise bad(f"no {FORMAT_NAME!r} metadata record (an MCAP file from another program?)")
    info = records[0].metadata
    try:
        version = int(info["format_version"])
    except (KeyError, ValueError):
        got = info.get("format_version")
        raise bad(f"format_version is {got!r}, expected an integer") from None
    if version != FORMAT_VERSION:
        newer = " (written by a newer mutualmocap)" if version > FORMAT_VERSION else ""
        raise bad(f"format version {version}{newer}; this library reads version {FORMAT_VERSION}")
    try:
        node_id = info["node_id"]
        k = json.loads(info["intrinsics"])
        intrinsics = Intrinsics(k["fx"], k["fy"], k["cx"], k["cy"], k["width"], k["height"])
        metadata = json.loads(info["metadata"])
        joints = json.loads(info["joints"])
    except (KeyError, ValueError, TypeError) as exc:
        raise bad(f"bad {FORMAT_NAME!r} metadata record ({type(exc).__name__}: {exc})") from None
    if joints != list(JOINTS):
        raise bad(f"its joint order {joints} differs from mutualmocap.skeleton.JOINTS")
    frame_topic = f"/{node_id}/frame"
    channel_ids = [c.id for c in summary.channels.values() if c.topic == frame_topic]
    if len(channel_ids) != 1:
        raise bad(f"expected one {frame_topic!r} channel, found {len(channel_ids)}")
    count = summary.statistics.channel_message_counts.get(channel_ids[0], 0)
    stats = summary.statistics
    start = stats.message_start_time if count else None
    end = stats.message_end_time if count else None
    return Recording(path, intrinsics, node_id, metadata, count, version, start, end)
