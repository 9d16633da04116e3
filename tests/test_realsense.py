"""RealSense recordings as a source (issue 7), tested against librealsense itself: a software
device with a depth sensor and an IMU is recorded by librealsense's own recorder
(``rs.recorder``), and our source reads the file back through librealsense's playback."""

from __future__ import annotations

import numpy as np
import pytest

from mutualmocap.sources import PosedSource, SourceError, open_source
from mutualmocap.sources.imu import GRAVITY_M_S2


def _pyrealsense2():
    try:
        import pyrealsense2 as rs
    except ImportError as error:  # the extra is not installed, or libusb-1.0 is missing
        pytest.skip(f"pyrealsense2 is not usable here: {error}")
    return rs


W, H, FX, FY, CX, CY = 320, 240, 285.0, 286.0, 159.5, 119.5


def record(path, depths, *, imu=True, rolled_deg=0.0):
    """Records ``depths`` (uint16 mm frames at 30 frames/s) and, with imu, accelerometer and
    gyroscope samples at 180 Hz of a camera at rest, rolled by ``rolled_deg``, with librealsense's
    recorder of a software device."""
    rs = _pyrealsense2()
    device = rs.software_device()
    device.register_info(rs.camera_info.name, "mutualmocap test camera")
    device.register_info(rs.camera_info.serial_number, "0001")
    depth_sensor = device.add_sensor("Depth")
    intrinsics = rs.intrinsics()
    intrinsics.width, intrinsics.height, intrinsics.fx, intrinsics.fy, intrinsics.ppx, intrinsics.ppy = W, H, FX, FY, CX, CY
    intrinsics.model, intrinsics.coeffs = rs.distortion.none, [0.0] * 5
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid, stream.width, stream.height = rs.stream.depth, 0, 0, W, H
    stream.fps, stream.bpp, stream.fmt, stream.intrinsics = 30, 2, rs.format.z16, intrinsics
    depth_profile = depth_sensor.add_video_stream(stream)
    depth_sensor.add_read_only_option(rs.option.depth_units, 0.001)
    motion = None
    if imu:
        motion = device.add_sensor("Motion Module")
        profiles = []
        for kind, uid in ((rs.stream.accel, 1), (rs.stream.gyro, 2)):
            m = rs.motion_stream()
            m.type, m.index, m.uid, m.fps, m.fmt = kind, 0, uid, 200, rs.format.motion_xyz32f
            m.intrinsics = rs.motion_device_intrinsic()
            profiles.append(motion.add_motion_stream(m))
        accel_profile, gyro_profile = profiles
    recorder = rs.recorder(str(path), device)
    depth_sensor.open(depth_profile)
    depth_sensor.start(lambda frame: None)
    if motion is not None:
        motion.open([accel_profile, gyro_profile])
        motion.start(lambda frame: None)
    roll = np.radians(rolled_deg)
    up = GRAVITY_M_S2 * np.array([-np.sin(roll), -np.cos(roll), 0.0])  # at rest, rolled about the optical axis
    for k, depth in enumerate(depths):
        t_ms = 1000.0 + k * 1000.0 / 30
        if motion is not None:
            for j in range(6):
                for profile, value in ((accel_profile, up), (gyro_profile, (0.0, 0.0, 0.0))):
                    sample = rs.software_motion_frame()
                    vector = rs.vector()
                    vector.x, vector.y, vector.z = (float(v) for v in value)
                    sample.data = vector
                    sample.timestamp = t_ms - 1000.0 / 30 + (j + 0.5) * 1000.0 / 180
                    sample.domain, sample.frame_number = rs.timestamp_domain.hardware_clock, k * 6 + j
                    sample.profile = profile.as_motion_stream_profile()
                    motion.on_motion_frame(sample)
        frame = rs.software_video_frame()
        frame.pixels, frame.bpp, frame.stride, frame.timestamp = depth.tobytes(), 2, W * 2, t_ms
        frame.domain, frame.frame_number = rs.timestamp_domain.hardware_clock, k
        frame.profile, frame.depth_units = depth_profile.as_video_stream_profile(), 0.001
        depth_sensor.on_video_frame(frame)
    depth_sensor.stop()
    depth_sensor.close()
    if motion is not None:
        motion.stop()
        motion.close()
    del recorder  # closes the file
    return path


def test_a_librealsense_recording_reads_back(tmp_path):
    rng = np.random.default_rng(0)
    depths = [rng.integers(500, 4000, (H, W)).astype(np.uint16) for _ in range(6)]
    path = record(tmp_path / "capture.db3", depths, rolled_deg=20.0)
    source = open_source(f"realsense:{path}")
    assert source.intrinsics.as_tuple() == pytest.approx((FX, FY, CX, CY, W, H))
    assert source.has_imu
    frames = list(source.frames())
    assert [f.index for f in frames] == list(range(6))
    for frame, depth in zip(frames, depths):
        np.testing.assert_allclose(frame.depth_m, depth.astype(np.float32) * 0.001, atol=1e-6)
    assert frames[1].timestamp_ns - frames[0].timestamp_ns == pytest.approx(1e9 / 30, abs=1e3)
    # each gyroscope sample with the latest accelerometer one; librealsense plays each sensor back
    # on its own thread, so a gyroscope sample that comes before any accelerometer one, or after
    # the last depth frame, has no frame: most of the 36 arrive
    assert sum(len(f.imu) for f in frames) >= 18
    # the IMU levels the camera: it was rolled 20° about its optical axis
    posed = list(PosedSource(open_source(f"realsense:{path}"), "imu").frames())
    gravity = posed[-1].world_from_camera[:3, :3].T @ [0.0, -1.0, 0.0]
    expected = np.array([np.sin(np.radians(20)), np.cos(np.radians(20)), 0.0])
    assert np.degrees(np.arccos(np.clip(gravity @ expected, -1, 1))) < 1.0


def test_realsense_errors_are_named(tmp_path):
    _pyrealsense2()
    with pytest.raises(FileNotFoundError, match="realsense: no such recording"):
        open_source(f"realsense:{tmp_path / 'none.bag'}")
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"not a database")
    with pytest.raises(SourceError, match="not a RealSense recording"):
        open_source(f"realsense:{junk}")
    path = record(tmp_path / "no-imu.db3", [np.full((H, W), 1500, np.uint16)] * 2, imu=False)
    with pytest.raises(SourceError, match="no IMU"):
        PosedSource(open_source(f"realsense:{path}"), "imu")
    with pytest.raises(SourceError, match="no RealSense camera|no camera with serial"):
        open_source("realsense:123456789")  # no camera on this machine
