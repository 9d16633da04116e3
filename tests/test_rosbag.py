"""ROS 1 and ROS 2 bags as sources (issue 7), written with rosbags' own writers the way the
drivers record them, read back to the same depth, intrinsics, poses and IMU samples; unreadable
bags and wrong topics give clear errors."""

from __future__ import annotations

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.geometry import invert_rigid, quaternion_from_rotation
from mutualmocap.sources import PosedSource, SourceError, open_source
from mutualmocap.sources.imu import GRAVITY_M_S2
from mutualmocap.sources.rosbag import OURS_FROM_ROS, RosbagSource

rosbags = pytest.importorskip("rosbags", reason="rosbags is not installed")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from mutualmocap.synth.scenarios import build_scenario, write_scenario

    scenario = build_scenario("paper-table1", seconds=1.0, frame_rate_hz=10, axis="roll", amplitude_deg=10)
    return write_scenario(scenario, tmp_path_factory.mktemp("recording"))[0]


def write_bag(path, recording, *, ros1: bool, encoding: str = "16UC1", with_pose: bool = True, imu: bool = True):
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    t = typestore.types
    if ros1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), typestore.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, serialize = Writer(path, version=9), typestore.serialize_cdr
    rec = mm.open_recording(recording)
    K = rec.intrinsics

    def header(t_ns, frame="camera_depth_optical_frame"):
        stamp = t["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        return t["std_msgs/msg/Header"](**({"seq": 0} if ros1 else {}), stamp=stamp, frame_id=frame)

    with writer:
        conns = {
            "depth": writer.add_connection("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", typestore=typestore),
            "info": writer.add_connection("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", typestore=typestore),
            "colour": writer.add_connection("/camera/color/image_raw", "sensor_msgs/msg/Image", typestore=typestore),
        }
        if with_pose:
            conns["pose"] = writer.add_connection("/camera/pose", "geometry_msgs/msg/PoseStamped", typestore=typestore)
        if imu:
            conns["imu"] = writer.add_connection("/camera/imu", "sensor_msgs/msg/Imu", typestore=typestore)
        for frame in rec.frames():
            ts = frame.timestamp_ns + 1_700_000_000_000_000_000  # a Unix time, as drivers stamp
            if encoding == "16UC1":
                data = np.round(frame.depth_m * 1000).astype("<u2").tobytes()
            else:
                data = np.where(frame.depth_m > 0, frame.depth_m, np.nan).astype("<f4").tobytes()
            pixel = 2 if encoding == "16UC1" else 4
            image = t["sensor_msgs/msg/Image"](header=header(ts), height=K.height, width=K.width, encoding=encoding,
                                               is_bigendian=0, step=K.width * pixel, data=np.frombuffer(data, np.uint8))
            writer.write(conns["depth"], ts, serialize(image, image.__msgtype__))
            info_fields = dict(header=header(ts), height=K.height, width=K.width, distortion_model="plumb_bob",
                               binning_x=0, binning_y=0,
                               roi=t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                                          do_rectify=False))
            matrices = {"d": np.zeros(5), "k": K.matrix.reshape(-1), "r": np.eye(3).reshape(-1),
                        "p": np.hstack([K.matrix, np.zeros((3, 1))]).reshape(-1)}
            if ros1:
                matrices = {key.upper(): value for key, value in matrices.items()}  # ROS 1's field names
            info = t["sensor_msgs/msg/CameraInfo"](**info_fields, **matrices)
            writer.write(conns["info"], ts, serialize(info, info.__msgtype__))
            if with_pose:
                ros_pose = invert_rigid(OURS_FROM_ROS) @ frame.world_from_camera_true
                w, x, y, z = quaternion_from_rotation(ros_pose[:3, :3])
                g = t["geometry_msgs/msg/Pose"]
                pose = t["geometry_msgs/msg/PoseStamped"](
                    header=header(ts, "map"),
                    pose=g(position=t["geometry_msgs/msg/Point"](x=ros_pose[0, 3], y=ros_pose[1, 3], z=ros_pose[2, 3]),
                           orientation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)))
                writer.write(conns["pose"], ts, serialize(pose, pose.__msgtype__))
            if imu:
                up = frame.world_from_camera_true[:3, :3].T @ [0.0, GRAVITY_M_S2, 0.0]  # at rest: the specific force
                for k in range(5):  # 50 Hz between 10 Hz frames
                    tk = ts - 90_000_000 + k * 20_000_000
                    v3 = t["geometry_msgs/msg/Vector3"]
                    sample = t["sensor_msgs/msg/Imu"](
                        header=header(tk, "camera_imu_optical_frame"),
                        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                        orientation_covariance=np.zeros(9), angular_velocity=v3(x=0.0, y=0.0, z=0.0),
                        angular_velocity_covariance=np.zeros(9), linear_acceleration=v3(x=up[0], y=up[1], z=up[2]),
                        linear_acceleration_covariance=np.zeros(9))
                    writer.write(conns["imu"], tk, serialize(sample, sample.__msgtype__))
    return path


@pytest.mark.parametrize("ros1, encoding", [(False, "16UC1"), (True, "32FC1")])
def test_a_bag_reads_back(recording, tmp_path, ros1, encoding):
    path = write_bag(tmp_path / ("d.bag" if ros1 else "d2"), recording, ros1=ros1, encoding=encoding)
    source = open_source(str(path), pose_topic="/camera/pose", imu_topic="/camera/imu")
    assert isinstance(source, RosbagSource) and len(source) == 11
    assert source.intrinsics.as_tuple() == pytest.approx(mm.open_recording(recording).intrinsics.as_tuple())
    originals = list(mm.open_recording(recording).frames())
    frames = list(source.frames())
    assert len(frames) == 11
    for frame, original in zip(frames, originals):
        tolerance = 0.0005 + 1e-6 if encoding == "16UC1" else 1e-6
        assert np.abs(frame.depth_m - original.depth_m).max() <= tolerance
        np.testing.assert_allclose(frame.world_from_camera, original.world_from_camera_true, atol=1e-6)
    assert len(frames[0].imu) == 5 and all(len(f.imu) == 5 for f in frames)
    # the IMU pose source: at rest, the accelerometer alone levels the camera
    posed = list(PosedSource(open_source(str(path), imu_topic="/camera/imu"), "imu").frames())
    for frame, original in zip(posed, originals):
        gravity = frame.world_from_camera[:3, :3].T @ [0, -1, 0]
        true = original.world_from_camera_true[:3, :3].T @ [0, -1, 0]
        assert np.degrees(np.arccos(np.clip(gravity @ true, -1, 1))) < 2.0


def test_bag_errors_are_named(recording, tmp_path):
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    with pytest.raises(SourceError, match="not a readable ROS 1 or ROS 2 bag"):
        RosbagSource(junk)
    with pytest.raises(FileNotFoundError, match="rosbag"):
        RosbagSource(tmp_path / "none.bag")
    path = write_bag(tmp_path / "b2", recording, ros1=False, with_pose=False, imu=False)
    with pytest.raises(SourceError, match="--depth-topic: the bag has no topic '/nope'.*image_rect_raw"):
        RosbagSource(path, depth_topic="/nope")
    with pytest.raises(SourceError, match="--pose-topic: /camera/depth/camera_info is a sensor_msgs/msg/CameraInfo"):
        RosbagSource(path, pose_topic="/camera/depth/camera_info")
    with pytest.raises(SourceError, match="--imu-topic"):
        RosbagSource(path, imu_topic="/camera/imu")
    frames = list(RosbagSource(path).frames())
    assert all(f.world_from_camera is None for f in frames)  # no pose topic: the pose sources give them
    with pytest.raises(SourceError, match="no IMU"):
        PosedSource(RosbagSource(path), "imu")
