"""ROS 1 and ROS 2 bags (issue 7; docs/sources.md), read with ``rosbags`` (pure Python).

- Depth: a ``sensor_msgs/Image`` topic, ``16UC1`` (millimetres, as OpenNI and RealSense
  drivers publish) or ``32FC1`` (metres); ``--depth-topic`` names it, or the bag's only image
  topic with "depth" in its name is taken.
- Intrinsics: the ``sensor_msgs/CameraInfo`` beside it (``<namespace>/camera_info``), or
  ``--camera-info-topic``, or ``--intrinsics``. Only the pinhole part (K) is used: depth images
  from these drivers are already rectified.
- Poses (optional, ``--pose-topic``): ``geometry_msgs/PoseStamped``, ``TransformStamped`` or
  ``nav_msgs/Odometry``: the depth camera's optical frame in a world that is z-up as ROS's REP
  103 says (x forward, y left, z up). They are turned into ours (Y up: our X = ROS y, Y = z,
  Z = x) and interpolated to the frame times. A pose of another frame of the rig is the
  "headset's": give the mount from it to the optical frame with ``--mount``.
- IMU (optional, ``--imu-topic``): ``sensor_msgs/Imu``, in the camera's optical axes (as
  realsense-ros publishes it on ``camera_imu_optical_frame``); each frame carries the samples
  since the previous one, for ``--pose imu``.

Every time is the message header's stamp.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from ..camera import Intrinsics
from ..geometry import rigid, rotation_from_quaternion
from .base import ImuSample, Source, SourceError, SourceFrame
from .trajectory import Trajectory

__all__ = ["RosbagSource", "OURS_FROM_ROS"]

#: Our world (Y up) from a REP 103 world (z up): our X = ROS y, Y = ROS z, Z = ROS x.
OURS_FROM_ROS = rigid(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), np.zeros(3))
_IMAGE = "sensor_msgs/msg/Image"
_INFO = "sensor_msgs/msg/CameraInfo"
_IMU = "sensor_msgs/msg/Imu"
_POSES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TransformStamped", "nav_msgs/msg/Odometry")


def _stamp_ns(message) -> int:
    return int(message.header.stamp.sec) * 1_000_000_000 + int(message.header.stamp.nanosec)


class RosbagSource(Source):
    def __init__(self, path, *, depth_topic: str | None = None, pose_topic: str | None = None,
                 imu_topic: str | None = None, camera_info_topic: str | None = None,
                 intrinsics: Intrinsics | None = None):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"rosbag: no such bag {str(path)!r}")
        self.path = path
        self._reader_class = AnyReader
        self._typestore = get_typestore(Stores.ROS2_HUMBLE)
        try:
            with self._open() as reader:
                topics = {c.topic: c.msgtype for c in reader.connections}
                self._count = {c.topic: c.msgcount for c in reader.connections}
        except SourceError:
            raise
        except Exception as error:  # rosbags' own errors (ReaderError, ...), not ours
            raise SourceError(f"rosbag: {path} is not a readable ROS 1 or ROS 2 bag ({type(error).__name__}: {error})") from None
        self.depth_topic = self._pick(topics, depth_topic, _IMAGE, "--depth-topic", prefer="depth")
        self.pose_topic = None if pose_topic is None else self._pick(topics, pose_topic, _POSES, "--pose-topic")
        self.imu_topic = None if imu_topic is None else self._pick(topics, imu_topic, (_IMU,), "--imu-topic")
        self.has_imu = self.imu_topic is not None
        self.node_id = "".join(ch if ch.isalnum() or ch in "_.-" else "_" for ch in path.stem)[:64] or "rosbag"
        self.intrinsics = intrinsics or self._camera_info(topics, camera_info_topic)
        self.trajectory = self._poses() if self.pose_topic is not None else None
        self.description = f"ROS bag {path.name}: {self._count[self.depth_topic]} frames on {self.depth_topic}"

    def _open(self):
        return self._reader_class([self.path], default_typestore=self._typestore)

    def __len__(self) -> int:
        return self._count[self.depth_topic]

    @staticmethod
    def _pick(topics: dict, wanted: str | None, types, option: str, prefer: str | None = None) -> str:
        types = (types,) if isinstance(types, str) else tuple(types)
        offered = sorted(t for t, kind in topics.items() if kind in types)
        if wanted is not None:
            if wanted not in topics:
                raise SourceError(f"{option}: the bag has no topic {wanted!r}; its topics of type "
                                  f"{', '.join(types)}: {', '.join(offered) or 'none'}")
            if topics[wanted] not in types:
                raise SourceError(f"{option}: {wanted} is a {topics[wanted]}, expected {' or '.join(types)}")
            return wanted
        candidates = [t for t in offered if prefer is None or prefer in t]
        if len(candidates) != 1:
            raise SourceError(f"{option}: expected one {' or '.join(types)} topic{' named *' + prefer + '*' if prefer else ''}"
                              f", the bag has {', '.join(offered) or 'none'}; name it with {option}")
        return candidates[0]

    def _camera_info(self, topics: dict, wanted: str | None) -> Intrinsics:
        if wanted is None:
            beside = self.depth_topic.rsplit("/", 1)[0] + "/camera_info"
            infos = [t for t, kind in topics.items() if kind == _INFO]
            wanted = beside if beside in infos else (infos[0] if len(infos) == 1 else None)
            if wanted is None:
                raise SourceError(f"rosbag: no CameraInfo beside {self.depth_topic} (topics: {', '.join(infos) or 'none'}); "
                                  "name it with --camera-info-topic or give --intrinsics")
        else:
            self._pick(topics, wanted, _INFO, "--camera-info-topic")
        with self._open() as reader:
            for connection, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == wanted]):
                info = reader.deserialize(raw, connection.msgtype)
                k = np.asarray(info.k if hasattr(info, "k") else info.K, dtype=np.float64)  # ROS 2's name, ROS 1's
                try:
                    return Intrinsics(float(k[0]), float(k[4]), float(k[2]), float(k[5]), int(info.width), int(info.height))
                except ValueError as error:
                    raise SourceError(f"rosbag: {wanted}: unusable intrinsics ({error})") from None
        raise SourceError(f"rosbag: {wanted} has no message; give --intrinsics")

    def _poses(self) -> Trajectory:
        times, poses = [], []
        with self._open() as reader:
            for connection, _, raw in reader.messages(connections=[c for c in reader.connections
                                                                   if c.topic == self.pose_topic]):
                message = reader.deserialize(raw, connection.msgtype)
                if connection.msgtype.endswith("TransformStamped"):
                    t, q = message.transform.translation, message.transform.rotation
                else:
                    pose = message.pose.pose if connection.msgtype.endswith("Odometry") else message.pose
                    t, q = pose.position, pose.orientation
                times.append(_stamp_ns(message))
                poses.append(OURS_FROM_ROS @ rigid(rotation_from_quaternion([q.w, q.x, q.y, q.z]), [t.x, t.y, t.z]))
        if not times:
            raise SourceError(f"--pose-topic: {self.pose_topic} has no message")
        order = np.argsort(times, kind="stable")
        keep = np.concatenate([[True], np.diff(np.asarray(times)[order]) > 0])  # repeated stamps: the first
        return Trajectory(np.asarray(times)[order][keep], np.asarray(poses)[order][keep],
                          source=f"{self.path.name}:{self.pose_topic}")

    def _depth(self, message, index: int) -> np.ndarray:
        K = self.intrinsics
        if (message.height, message.width) != K.shape:
            raise SourceError(f"rosbag: depth frame {index} on {self.depth_topic} is {message.width}x{message.height}, "
                              f"the camera is {K.width}x{K.height}")
        kinds = {"16UC1": ("u2", 0.001), "mono16": ("u2", 0.001), "32FC1": ("f4", 1.0)}
        if message.encoding not in kinds:
            raise SourceError(f"rosbag: depth frame {index} on {self.depth_topic} has encoding {message.encoding!r}, "
                              "expected 16UC1 (mm) or 32FC1 (m)")
        code, scale = kinds[message.encoding]
        dtype = np.dtype(code).newbyteorder(">" if message.is_bigendian else "<")
        row = K.width * dtype.itemsize
        data = np.asarray(message.data, dtype=np.uint8)
        if message.step < row or len(data) < message.step * K.height:
            raise SourceError(f"rosbag: depth frame {index} on {self.depth_topic} holds {len(data)} bytes with step "
                              f"{message.step}, too few for {K.width}x{K.height} {message.encoding}")
        rows = data[:message.step * K.height].reshape(K.height, message.step)[:, :row]
        depth = np.ascontiguousarray(rows).view(dtype).reshape(K.shape).astype(np.float32) * np.float32(scale)
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0  # NaN is "no measurement" in 32FC1
        return depth

    def frames(self) -> Iterator[SourceFrame]:
        topics = {self.depth_topic} | ({self.imu_topic} if self.imu_topic else set())
        pending_imu: list[ImuSample] = []
        index = 0
        last_ns = None
        with self._open() as reader:
            for connection, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic in topics]):
                message = reader.deserialize(raw, connection.msgtype)
                t_ns = _stamp_ns(message)
                if connection.topic == self.imu_topic:
                    w, a = message.angular_velocity, message.linear_acceleration
                    pending_imu.append(ImuSample(t_ns, np.array([w.x, w.y, w.z]), np.array([a.x, a.y, a.z])))
                    continue
                if last_ns is not None and t_ns <= last_ns:
                    continue  # a depth stamp out of order or repeated: the node needs increasing times
                last_ns = t_ns
                imu = tuple(sorted((s for s in pending_imu if s.t_ns <= t_ns), key=lambda s: s.t_ns))
                pending_imu = [s for s in pending_imu if s.t_ns > t_ns]
                pose = None if self.trajectory is None else self.trajectory.at(t_ns)
                yield SourceFrame(index, t_ns, self._depth(message, index), pose, imu=imu)
                index += 1
