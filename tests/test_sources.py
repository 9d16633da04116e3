"""Sources and pose sources (issue 7): TUM RGB-D read and written, recorded trajectories,
gravity from the floor (within 1° on synthetic scenes), orientation from an IMU (within 2° over
60 s of realistic synthetic data), the headset mount, ``--source`` parsing; bad folders,
missing files, mismatched timestamps and corrupt PNGs give clear errors and write nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.geometry import LEVEL_CAMERA_AXES, camera_pose, rotation_from_euler, transform_points
from mutualmocap.sources import (ImuSample, OrientationFilter, PosedSource, RecordingSource, SourceError, Trajectory,
                                 TumSource, find_floor, load_mount, mount_from_angles, open_source, subsample,
                                 world_from_camera_on_floor, write_tum)
from mutualmocap.sources.imu import GRAVITY_M_S2
from mutualmocap.sources.trajectory import format_seconds, parse_seconds_ns
from mutualmocap.synth.headset import camera_mount

K = mm.sensor_profile("xtion-pro-live").intrinsics


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from mutualmocap.synth.scenarios import build_scenario, write_scenario

    folder = tmp_path_factory.mktemp("recording")
    scenario = build_scenario("paper-table1", seconds=1.0, frame_rate_hz=10, axis="roll", amplitude_deg=10)
    return write_scenario(scenario, folder)[0]


# ------------------------------------------------------------------ trajectories


def test_times_are_parsed_exactly():
    assert parse_seconds_ns("1305031102.175304") == 1305031102175304000
    assert format_seconds(1305031102175304000) == "1305031102.175304"
    assert format_seconds(0) == "0.000000"
    with pytest.raises(ValueError, match="seconds"):
        parse_seconds_ns("12:00")


def test_a_trajectory_interpolates_and_round_trips(tmp_path):
    poses = np.stack([camera_pose((0.0, 1.5, 0.0)), camera_pose((1.0, 1.5, 0.0), yaw_rad=math.radians(40))])
    trajectory = Trajectory([0, 1_000_000_000], poses, max_gap_s=2.0)
    middle = trajectory.at(500_000_000)
    np.testing.assert_allclose(middle[:3, 3], [0.5, 1.5, 0.0])
    np.testing.assert_allclose(middle[:3, :3], camera_pose((0, 0, 0), yaw_rad=math.radians(20))[:3, :3], atol=1e-12)
    assert trajectory.at(-1) is None and trajectory.at(1_000_000_001) is None
    np.testing.assert_allclose(trajectory.at(1_000_000_000), poses[1])
    back = Trajectory.read_tum(trajectory.write_tum(tmp_path / "t.txt"))
    np.testing.assert_array_equal(back.times_ns, trajectory.times_ns)
    np.testing.assert_allclose(back.poses, poses, atol=1e-6)
    gapped = Trajectory([0, 1_000_000_000], poses, max_gap_s=0.5)
    assert gapped.at(500_000_000) is None  # a motion-capture dropout: no pose, not a guess


@pytest.mark.parametrize("line, message", [
    ("1.0 0 0 0 0 0 0", "expected 8 fields"),
    ("1.0 0 0 0 0 0 0 2", "unit quaternion"),
    ("x 0 0 0 0 0 0 1", "time in seconds"),
    ("1.0 0 nan 0 0 0 0 1", "finite"),
])
def test_bad_trajectory_lines_are_named(tmp_path, line, message):
    path = tmp_path / "t.txt"
    path.write_text("# comment\n0.5 0 0 0 0 0 0 1\n" + line + "\n")
    with pytest.raises(SourceError, match=f"t.txt:3: .*{message}"):
        Trajectory.read_tum(path)


def test_trajectory_duplicate_times_and_missing_files(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("1.0 0 0 0 0 0 0 1\n1.0 1 0 0 0 0 0 1\n")
    with pytest.raises(SourceError, match="same time"):
        Trajectory.read_tum(path)
    with pytest.raises(FileNotFoundError, match="trajectory"):
        Trajectory.read_tum(tmp_path / "none.txt")
    (tmp_path / "empty.txt").write_text("# nothing\n")
    with pytest.raises(SourceError, match="no poses"):
        Trajectory.read_tum(tmp_path / "empty.txt")


# ------------------------------------------------------------------ TUM RGB-D


def test_a_recording_written_as_tum_reads_back(recording, tmp_path):
    source = RecordingSource(recording)
    out = write_tum(source, tmp_path / "rgbd_dataset_synthetic")
    assert {p.name for p in out.iterdir()} == {"depth", "rgb", "depth.txt", "rgb.txt", "groundtruth.txt", "camera.txt"}
    tum = TumSource(out, up="+y")
    assert len(tum) == len(source) == 11
    assert tum.intrinsics.as_tuple() == pytest.approx(source.intrinsics.as_tuple())
    originals = list(mm.open_recording(recording).frames())
    for frame, original in zip(tum.frames(), originals):
        assert frame.timestamp_ns == original.timestamp_ns
        assert np.abs(frame.depth_m - original.depth_m).max() <= 1.0 / 5000 / 2 + 1e-7  # TUM's 0.2 mm units
        np.testing.assert_allclose(frame.world_from_camera, original.world_from_camera_true, atol=1e-5)
    # the world's up found from the floor seen through the poses: ours is +Y already
    auto = TumSource(out)
    assert np.degrees(np.arccos(np.clip(auto.level_from_tum()[1, 1], -1, 1))) < 1.0


def test_tum_intrinsics_come_from_the_sensor_name(tmp_path):
    folder = tmp_path / "rgbd_dataset_freiburg3_sitting_xyz"
    folder.mkdir()
    (folder / "depth.txt").write_text("# depth\n1.0 depth/1.png\n")
    tum = TumSource(folder, up="+z")
    assert tum.intrinsics.as_tuple() == (535.4, 539.2, 320.1, 247.6, 640, 480)
    unknown = tmp_path / "my_sequence"
    unknown.mkdir()
    (unknown / "depth.txt").write_text("1.0 depth/1.png\n")
    with pytest.raises(SourceError, match="freiburg1, 2 or 3"):
        TumSource(unknown)
    assert TumSource(unknown, intrinsics=K).intrinsics == K


def _tum_folder(tmp_path, depth_lines, files=()):
    folder = tmp_path / "rgbd_dataset_freiburg1_xyz"
    (folder / "depth").mkdir(parents=True)
    (folder / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    for name, data in files:
        (folder / name).write_bytes(data)
    return folder


def test_tum_bad_folders_and_files_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a folder"):
        TumSource(tmp_path / "none")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SourceError, match="no depth.txt"):
        TumSource(tmp_path / "empty")
    folder = _tum_folder(tmp_path, ["1.0 depth/a.png extra"])
    with pytest.raises(SourceError, match="depth.txt:1: expected 'timestamp filename'"):
        TumSource(folder, up="+z")


def test_tum_missing_and_corrupt_pngs_are_named(tmp_path):
    folder = _tum_folder(tmp_path, ["1.0 depth/missing.png", "2.0 depth/corrupt.png"],
                         [("depth/corrupt.png", b"\x89PNG\r\n\x1a\n" + bytes(40))])
    frames = TumSource(folder, up="+z").frames()
    with pytest.raises(SourceError, match="line 1: .*missing.png"):
        next(frames)
    folder.joinpath("depth.txt").write_text("2.0 depth/corrupt.png\n")
    with pytest.raises(SourceError, match="line 1: .*not a readable PNG"):
        next(TumSource(folder, up="+z").frames())


def test_tum_mismatched_timestamps(tmp_path):
    folder = _tum_folder(tmp_path, ["1.0 depth/a.png", "1.0 depth/b.png"])
    with pytest.raises(SourceError, match="same time"):
        TumSource(folder, up="+z")
    # a colour frame further than 0.02 s from the depth frame is not paired
    from mutualmocap.io import write_depth_png, write_rgb_png

    folder = _tum_folder(tmp_path / "b", ["1.0 depth/a.png", "2.0 depth/b.png"])
    (folder / "rgb").mkdir()
    for name in ("a", "b"):
        write_depth_png(folder / "depth" / f"{name}.png", np.full((480, 640), 2.0, np.float32), 1 / 5000)
    write_rgb_png(folder / "rgb" / "a.png", np.zeros((480, 640, 3), np.uint8))
    (folder / "rgb.txt").write_text("1.01 rgb/a.png\n2.5 rgb/a.png\n")
    frames = list(TumSource(folder, up="+z").frames())
    assert frames[0].rgb is not None and frames[1].rgb is None
    assert all(f.world_from_camera is None for f in frames)  # no groundtruth.txt: no poses


def test_write_tum_refuses_a_full_folder_and_leaves_nothing_on_failure(recording, tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep").write_text("x")
    with pytest.raises(FileExistsError, match="out_dir"):
        write_tum(RecordingSource(recording), full)

    class Failing(RecordingSource):
        def frames(self):
            yield from list(super().frames())[:2]
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_tum(Failing(recording), tmp_path / "out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]


# ------------------------------------------------------------------ floor


def _scene_views(count, seed):
    """Depth frames of the synthetic room with the Xtion model, from cameras 1.0–1.8 m high
    pitched 0–40° down and rolled ±30°, with the true gravity and height."""
    from mutualmocap.synth import render, room_scene
    from mutualmocap.synth.sensor_noise import sensor_model

    rng = np.random.default_rng(seed)
    model = sensor_model("xtion-pro-live")
    for k in range(count):
        height = rng.uniform(1.0, 1.8)
        pose = camera_pose((rng.uniform(-0.5, 0.5), height, 0.0), pitch_rad=math.radians(rng.uniform(0, 40)),
                           yaw_rad=rng.uniform(-0.8, 0.8), roll_rad=math.radians(rng.uniform(-30, 30)))
        depth, _ = render(room_scene(person_distance_m=rng.uniform(1.5, 3.5), seed=k), K, pose)
        depth = model.apply(depth.astype(np.float32), K, rng)
        points = transform_points(pose, K.unproject(depth).reshape(-1, 3))
        floor_share = float(np.mean((depth.reshape(-1) > 0) & (np.abs(points[:, 1]) < 0.05)))
        yield depth, pose[:3, :3].T @ np.array([0.0, -1.0, 0.0]), height, floor_share


def test_the_floor_gives_gravity_within_a_degree():
    errors, missed = [], 0
    for depth, gravity, height, floor_share in _scene_views(24, seed=3):
        floor = find_floor(depth, K)
        if floor is None:
            missed += floor_share > 0.2  # a floor that fills a fifth of the view must be found
            continue
        errors.append(math.degrees(math.acos(np.clip(floor.gravity_in_camera @ gravity, -1, 1))))
        if floor_share > 0.1:  # with little floor in view a level box top may win: gravity, not height
            assert abs(floor.height_m - height) < 0.05
    assert len(errors) >= 18 and missed == 0
    assert max(errors) < 1.0, errors


def test_no_floor_no_answer():
    assert find_floor(np.full(K.shape, 2.0, np.float32), K) is None  # a wall filling the view
    assert find_floor(np.zeros(K.shape, np.float32), K) is None
    with pytest.raises(ValueError, match="depth_m: expected shape"):
        find_floor(np.zeros((10, 10), np.float32), K)


def test_a_pose_from_the_floor_is_level_at_the_cameras_height():
    for depth, gravity, height, _ in _scene_views(3, seed=5):
        floor = find_floor(depth, K)
        pose = world_from_camera_on_floor(floor)
        np.testing.assert_allclose(pose[:3, :3] @ floor.gravity_in_camera, [0.0, -1.0, 0.0], atol=1e-9)
        assert pose[1, 3] == pytest.approx(floor.height_m)


# ------------------------------------------------------------------ IMU


def _imu_stream(seconds=60.0, rate_hz=200.0, seed=0):
    """Head motion (yaw ±40°, pitch ±20°, roll ±10°, sway of a few cm) seen by a MEMS IMU:
    gyroscope noise 0.01 rad/s per sample (0.06°/s/√Hz), bias about 0.6°/s per axis with a
    random walk, accelerometer noise 0.08 m/s²; returns (samples, true world_from_camera)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz) + 1
    t = np.arange(n) / rate_hz

    def smooth(amplitude, frequencies):
        phases = rng.uniform(0, 2 * np.pi, len(frequencies))
        return sum(amplitude / len(frequencies) * np.sin(2 * np.pi * f * t + p) for f, p in zip(frequencies, phases))

    yaw, pitch, roll = (np.radians(smooth(a, f)) for a, f in
                        ((40, [0.05, 0.13, 0.31]), (20, [0.07, 0.21, 0.5]), (10, [0.09, 0.27, 0.6])))
    rotations = np.stack([rotation_from_euler(p, y, r) @ LEVEL_CAMERA_AXES for p, y, r in zip(pitch, yaw, roll)])
    position = np.stack([smooth(0.06, [0.3, 0.7]), smooth(0.03, [0.4, 0.9]), smooth(0.06, [0.2, 0.5])], axis=1)
    acceleration = np.gradient(np.gradient(position, 1 / rate_hz, axis=0), 1 / rate_hz, axis=0)
    rates = np.einsum("nji,njk->nik", rotations, np.gradient(rotations, 1 / rate_hz, axis=0))
    gyro = np.stack([rates[:, 2, 1], rates[:, 0, 2], rates[:, 1, 0]], axis=1)
    bias = np.array([0.01, -0.0075, 0.005]) + np.cumsum(rng.normal(0, 5e-5, (n, 3)), axis=0)
    gyro = gyro + bias + rng.normal(0, 0.01, (n, 3))
    specific_force = acceleration + np.array([0.0, GRAVITY_M_S2, 0.0])
    accel = np.einsum("nji,nj->ni", rotations, specific_force) + rng.normal(0, 0.08, (n, 3))
    samples = [ImuSample(int(round(t[k] * 1e9)), gyro[k], accel[k]) for k in range(n)]
    return samples, rotations


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_imu_gives_gravity_within_two_degrees_over_a_minute(seed):
    samples, truth = _imu_stream(seed=seed)
    imu = OrientationFilter()
    tilt = []
    for sample, true in zip(samples, truth):
        estimate = imu.update(sample)
        up_true, up_estimated = true.T @ [0.0, 1.0, 0.0], estimate.T @ [0.0, 1.0, 0.0]
        tilt.append(math.degrees(math.acos(np.clip(up_true @ up_estimated, -1.0, 1.0))))
    assert max(tilt[200:]) < 2.0  # after the first second, which starts from one noisy sample


def test_imu_samples_are_checked():
    imu = OrientationFilter()
    assert imu.update(ImuSample(0, np.zeros(3), np.zeros(3))) is None  # no gravity seen yet
    imu.update(ImuSample(1, np.zeros(3), np.array([0.0, -GRAVITY_M_S2, 0.0])))
    np.testing.assert_allclose(imu.rotation, LEVEL_CAMERA_AXES, atol=1e-12)  # level, facing +Z
    with pytest.raises(ValueError, match="increasing"):
        imu.update(ImuSample(1, np.zeros(3), np.array([0.0, -GRAVITY_M_S2, 0.0])))
    with pytest.raises(ValueError, match="finite"):
        imu.update(ImuSample(2, np.array([np.nan, 0, 0]), np.zeros(3)))
    with pytest.raises(ValueError, match="kp"):
        OrientationFilter(kp=-1)


# ------------------------------------------------------------------ mount


def test_the_mount_from_angles_is_the_synthetic_headsets(tmp_path):
    np.testing.assert_allclose(mount_from_angles((0.0, 0.07, 0.09), 10.0), camera_mount(), atol=1e-12)
    path = tmp_path / "mount.toml"
    path.write_text("[mount]\nposition_m = [0.0, 0.05, 0.1]\npitch_down_deg = 20.0\nroll_deg = 5\n")
    mount = load_mount(path)
    np.testing.assert_allclose(mount, mount_from_angles((0.0, 0.05, 0.1), 20.0, 0.0, 5.0))
    matrix = tmp_path / "matrix.toml"
    matrix.write_text("[mount]\nhmd_from_camera = " + str(camera_mount().tolist()) + "\n")
    np.testing.assert_allclose(load_mount(matrix), camera_mount())


@pytest.mark.parametrize("text, message", [
    ("[mount\n", "not valid TOML"),
    ("[other]\n", "no \\[mount\\] table"),
    ("[mount]\npitch = 3\n", "unknown key"),
    ("[mount]\npitch_down_deg = 400\n", "pitch_down_deg"),
    ("[mount]\nposition_m = [0, 1]\n", "position_m"),
    ("[mount]\nhmd_from_camera = [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n", "hmd_from_camera"),
    ("[mount]\nhmd_from_camera = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nroll_deg = 1\n", "not both"),
])
def test_bad_mount_files_are_named(tmp_path, text, message):
    path = tmp_path / "mount.toml"
    path.write_text(text)
    with pytest.raises(SourceError, match=message):
        load_mount(path)


def test_missing_mount_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="--mount"):
        load_mount(tmp_path / "none.toml")


# ------------------------------------------------------------------ pose sources and --source


def test_pose_sources_on_a_recording(recording, tmp_path):
    truth = [f.world_from_camera_true for f in mm.open_recording(recording).frames()]
    floor = PosedSource(RecordingSource(recording), "floor")
    for frame, true in zip(floor.frames(), truth):
        gravity_true = true[:3, :3].T @ [0.0, -1.0, 0.0]
        gravity = frame.world_from_camera[:3, :3].T @ [0.0, -1.0, 0.0]
        assert math.degrees(math.acos(np.clip(gravity @ gravity_true, -1, 1))) < 1.0
        assert frame.world_from_camera[1, 3] == pytest.approx(true[1, 3], abs=0.05)
    assert floor.stats == {"posed": 11, "without_pose": 0}
    # recorded poses from a trajectory file, here the true ones
    path = Trajectory([f.timestamp_ns for f in mm.open_recording(recording).frames()], truth).write_tum(tmp_path / "t.txt")
    posed = list(PosedSource(RecordingSource(recording), str(path)).frames())
    np.testing.assert_allclose(posed[5].world_from_camera, truth[5], atol=1e-5)
    with pytest.raises(SourceError, match="no IMU"):
        PosedSource(RecordingSource(recording), "imu")
    with pytest.raises(ValueError, match="--mount"):
        PosedSource(RecordingSource(recording), "floor", hmd_from_camera=camera_mount())
    with pytest.raises(FileNotFoundError, match="--pose"):
        PosedSource(RecordingSource(recording), "nonsense")


def test_open_source_syntax(recording, tmp_path):
    assert isinstance(open_source(str(recording)), RecordingSource)
    folder = write_tum(RecordingSource(recording), tmp_path / "seq")
    assert isinstance(open_source(f"tum:{folder}", up="+y"), TumSource)
    assert isinstance(open_source(str(folder), up="+y"), TumSource)
    with pytest.raises(FileNotFoundError, match="--source"):
        open_source(str(tmp_path / "none.mcap"))
    with pytest.raises(ValueError, match="unknown kind 'kinect'"):
        open_source("kinect:0")
    (tmp_path / "plain").mkdir()
    with pytest.raises(SourceError, match="neither a TUM sequence"):
        open_source(str(tmp_path / "plain"))


def test_subsample_keeps_pixels_and_rays_consistent():
    big = mm.Intrinsics(520.0, 521.0, 318.6, 255.3, 640, 480)
    depth = np.arange(480 * 640, dtype=np.float32).reshape(480, 640)
    small, K2 = subsample(depth, big, 2)
    assert small.shape == (240, 320) and K2.shape == (240, 320)
    point = np.array([0.3, -0.2, 2.0])
    u, v = big.project(point)
    u2, v2 = K2.project(point)
    assert (u2, v2) == pytest.approx((u / 2, v / 2))
    assert small[100, 50] == depth[200, 100]


# ------------------------------------------------------------------ the command line


def run_cli(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "mutualmocap.cli", *args], capture_output=True, text=True)


def test_export_and_run_on_a_tum_sequence_with_each_pose_source(recording, tmp_path):
    tum = tmp_path / "rgbd_dataset_synthetic"
    result = run_cli("export", "--source", str(recording), "--out", str(tum))
    assert result.returncode == 0, result.stderr
    assert "11 frames" in result.stdout
    for pose in ("source", "floor", str(tum / "groundtruth.txt")):
        out = tmp_path / f"{len(list(tmp_path.iterdir()))}.jsonl"
        result = run_cli("run", "--source", f"tum:{tum}", "--pose", pose, "--out", str(out))
        assert result.returncode == 0, result.stderr
        lines = out.read_text().splitlines()
        assert len(lines) == 11 and "11 frames" in result.stdout
    result = run_cli("run", "--source", f"tum:{tum}", "--pose", "imu", "--out", str(tmp_path / "x.jsonl"))
    assert result.returncode == 2 and "--pose imu" in result.stderr and "no IMU" in result.stderr
    result = run_cli("export", "--source", str(recording), "--out", str(tum))
    assert result.returncode == 2 and "out_dir" in result.stderr  # never over an existing sequence


def test_run_source_arguments_are_named(recording, tmp_path):
    out = tmp_path / "o.jsonl"
    result = run_cli("run", "--source", "kinect:0", "--out", str(out))
    assert result.returncode == 2 and "unknown kind 'kinect'" in result.stderr
    result = run_cli("run", "--source", str(recording), "--intrinsics", "1,2,3", "--out", str(out))
    assert result.returncode == 2 and "--intrinsics" in result.stderr
    result = run_cli("run", "--source", str(recording), "--mount", str(tmp_path / "none.toml"), "--out", str(out))
    assert result.returncode == 2 and "--mount" in result.stderr
    assert not out.exists()


def test_the_floor_command_reads_the_mount_of_a_level_headset(tmp_path):
    from mutualmocap.synth.scenarios import build_scenario, write_scenario

    scenario = build_scenario("paper-table1", seconds=0.5, frame_rate_hz=10, axis="pitch", amplitude_deg=0)
    path = write_scenario(scenario, tmp_path)[0]
    result = run_cli("floor", "--source", str(path))
    assert result.returncode == 0, result.stderr
    import re

    pitch, roll, height = (float(v) for v in re.search(r"pitched ([-+\d.]+)°.*rolled ([-+\d.]+)°, ([\d.]+) m", result.stdout).groups())
    assert abs(pitch) < 0.5 and abs(roll) < 0.5 and abs(height - 1.0) < 0.03  # the tripod: level, 1.0 m high
    result = run_cli("floor", "--source", str(path), "--frames", "0")
    assert result.returncode == 2 and "--frames" in result.stderr
