"""Intel RealSense cameras and their recordings (issue 7; docs/sources.md), through
``pyrealsense2`` (``pip install "mutualmocap[realsense]"``; on Linux it needs libusb-1.0).

- ``realsense:PATH``: a recording made by librealsense (the RealSense Viewer, ``rs.recorder``):
  ``.bag`` (ROS 1, older releases) or ``.db3`` (ROS 2, newer). It is played back as fast as it
  is read, never in real time, so no frame is dropped.
- ``realsense`` or ``realsense:SERIAL``: a live camera (the only one, or the one with that
  serial number), depth at 640×480 and 30 frames/s, and its IMU where it has one (D435i,
  D455...). When the node falls behind a live camera, the oldest frames are dropped (newest wins).

The depth comes in the camera's depth units (read from each frame); intrinsics from the depth
stream's profile. IMU samples (accelerometer and gyroscope, each with its own timestamps) are
paired, each gyroscope sample with the latest accelerometer sample, and turned into the depth
camera's axes by the streams' extrinsics; each frame carries the samples since the previous one.
"""

from __future__ import annotations

import queue
from pathlib import Path
from typing import Iterator

import numpy as np

from ..camera import Intrinsics
from .base import ImuSample, Source, SourceError, SourceFrame

__all__ = ["RealSenseSource"]

_LIVE_SIZE = (640, 480, 30)


def _pyrealsense2():
    try:
        import pyrealsense2 as rs
    except ImportError as error:
        raise SourceError(f"realsense: pyrealsense2 is not usable here ({error}); install it with "
                          "pip install 'mutualmocap[realsense]' (on Linux it also needs libusb-1.0)") from None
    return rs


class RealSenseSource(Source):
    """target: a recording's path (``.bag``, ``.db3``), a serial number, or None for the only
    camera."""

    def __init__(self, target: str | None = None):
        rs = self._rs = _pyrealsense2()
        self.context = rs.context()
        self.live = target is None or not (target.endswith(".bag") or target.endswith(".db3") or Path(target).exists())
        if self.live:
            devices = list(self.context.query_devices())
            serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
            if not devices:
                raise SourceError("realsense: no RealSense camera is connected")
            if target is None and len(devices) > 1:
                raise SourceError(f"realsense: {len(devices)} cameras are connected ({', '.join(serials)}); "
                                  "name one: --source realsense:SERIAL")
            if target is not None and target not in serials:
                raise SourceError(f"realsense: no camera with serial {target!r}; connected: {', '.join(serials)}")
            self.device = devices[0] if target is None else devices[serials.index(target)]
            self.node_id = f"realsense{self.device.get_info(rs.camera_info.serial_number)}"
        else:
            path = Path(target)
            if not path.is_file():
                raise FileNotFoundError(f"realsense: no such recording {target!r}")
            try:
                self.device = self.context.load_device(str(path))
            except RuntimeError as error:
                raise SourceError(f"realsense: {path} is not a RealSense recording librealsense can read ({error})") from None
            self.device.as_playback().set_real_time(False)
            self.node_id = "".join(ch if ch.isalnum() or ch in "_.-" else "_" for ch in path.stem)[:64] or "realsense"
        self._depth_sensor, self._depth_profile = self._find_depth()
        self._motion = self._find_motion()
        self.has_imu = self._motion is not None
        video = self._depth_profile.as_video_stream_profile()
        i = video.get_intrinsics()
        self.intrinsics = Intrinsics(float(i.fx), float(i.fy), float(i.ppx), float(i.ppy), int(i.width), int(i.height))
        self.description = (f"RealSense {'camera' if self.live else 'recording'} {self.node_id}: depth "
                            f"{i.width}x{i.height}{', with IMU' if self.has_imu else ''}")
        self._count = 0
        if not self.live:
            try:
                duration_s = self.device.as_playback().get_duration().total_seconds()
                self._count = int(round(duration_s * video.fps())) + 1
            except (RuntimeError, AttributeError):
                self._count = 0

    def __len__(self) -> int:
        return self._count  # an estimate from the recording's length; 0 for a live camera

    def _find_depth(self):
        rs = self._rs
        for sensor in self.device.query_sensors():
            profiles = [p for p in sensor.get_stream_profiles()
                        if p.stream_type() == rs.stream.depth and p.format() == rs.format.z16]
            if not profiles:
                continue
            if self.live:
                wanted = [p for p in profiles if (p.as_video_stream_profile().width(), p.as_video_stream_profile().height(),
                                                  p.fps()) == _LIVE_SIZE]
                profiles = wanted or profiles
            return sensor, profiles[0]
        raise SourceError(f"realsense: {self.node_id} has no z16 depth stream")

    def _find_motion(self):
        rs = self._rs
        for sensor in self.device.query_sensors():
            accel = [p for p in sensor.get_stream_profiles() if p.stream_type() == rs.stream.accel]
            gyro = [p for p in sensor.get_stream_profiles() if p.stream_type() == rs.stream.gyro]
            if accel and gyro:
                accel_p, gyro_p = accel[0], gyro[0]
                try:  # the IMU's axes into the depth camera's
                    e = accel_p.get_extrinsics_to(self._depth_profile)
                    camera_from_imu = np.asarray(e.rotation, np.float64).reshape(3, 3).T  # column-major
                except RuntimeError:
                    camera_from_imu = np.eye(3)
                return sensor, accel_p, gyro_p, camera_from_imu
        return None

    def frames(self) -> Iterator[SourceFrame]:
        rs = self._rs
        # one queue for every stream; live, it holds 8, so a node that falls behind loses the
        # oldest frames, not latency (a recording's is unbounded: nothing is lost)
        frames: queue.Queue = queue.Queue(maxsize=8 if self.live else 0)

        def take(frame) -> None:
            frame.keep()
            while True:
                try:
                    frames.put_nowait(frame)
                    return
                except queue.Full:  # live and behind: the oldest frame goes, the newest stays
                    try:
                        frames.get_nowait()
                    except queue.Empty:
                        pass

        sensors = [(self._depth_sensor, [self._depth_profile])]
        if self._motion is not None:
            motion_sensor, accel_p, gyro_p, camera_from_imu = self._motion
            sensors.append((motion_sensor, [accel_p, gyro_p]))
        for sensor, profiles in sensors:
            sensor.open(profiles if len(profiles) > 1 else profiles[0])
            sensor.start(take)
        playback = None if self.live else self.device.as_playback()
        index, last_ns, accel, pending = 0, None, None, []
        try:
            while True:
                try:
                    frame = frames.get(timeout=0.5)
                except queue.Empty:
                    if playback is not None and playback.current_status() == rs.playback_status.stopped:
                        return
                    continue
                t_ns = int(round(frame.get_timestamp() * 1e6))
                stream = frame.profile.stream_type()
                if stream == rs.stream.accel:
                    accel = _xyz(frame.as_motion_frame().get_motion_data())
                    continue
                if stream == rs.stream.gyro:
                    if accel is not None:
                        gyro = _xyz(frame.as_motion_frame().get_motion_data())
                        pending.append(ImuSample(t_ns, camera_from_imu @ gyro, camera_from_imu @ accel))
                    continue
                if stream != rs.stream.depth or (last_ns is not None and t_ns <= last_ns):
                    continue
                last_ns = t_ns
                depth = frame.as_depth_frame()
                image = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(depth.get_units())
                imu = tuple(sorted((s for s in pending if s.t_ns <= t_ns), key=lambda s: s.t_ns))
                pending = [s for s in pending if s.t_ns > t_ns]
                yield SourceFrame(index, t_ns, image, None, imu=imu)
                index += 1
        finally:
            for sensor, _ in sensors:
                try:
                    sensor.stop()
                    sensor.close()
                except RuntimeError:
                    pass


def _xyz(vector) -> np.ndarray:
    return np.array([vector.x, vector.y, vector.z], dtype=np.float64)
