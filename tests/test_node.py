"""The per-headset node (mutualmocap.node) and ``mutualmocap run``."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.node import STAGES

K = mm.sensor_profile("xtion-pro-live").intrinsics
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
ASSETS = DATA / "bodymodel" / "makehuman"


class CentreTracker(mm.Tracker):
    """A stand-in tracker: one 'person' whose every joint is the 3-D point of the image's
    centre pixel; it keeps the images it was given."""

    def __init__(self):
        self.images = []

    def track(self, depth_m, intrinsics, timestamp_ns):
        self.images.append(depth_m)
        v, u = int(round(intrinsics.cy)), int(round(intrinsics.cx))
        z = float(depth_m[v, u])
        point = np.array([(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z])
        joints = np.tile(point, (15, 1))
        return [mm.TrackedPerson(1, joints, np.ones(15), np.ones(15, bool), None, timestamp_ns)]

    def reset(self):
        self.images = []


def wall_frame(roll_deg=20.0, pitch_deg=0.0, distance_m=2.0):
    """A wall perpendicular to the optical axis, seen by a camera 1.6 m high that is rolled
    (and pitched) by the given angles; returns (depth, world_from_camera)."""
    world_from_camera = mm.camera_pose((0.3, 1.6, -0.5), roll_rad=math.radians(roll_deg),
                                       pitch_rad=math.radians(pitch_deg))
    return np.full(K.shape, distance_m, np.float32), world_from_camera


@pytest.mark.parametrize("condition", mm.CONDITIONS)
def test_joints_reach_the_world_through_the_base(condition):
    # the centre pixel looks along the optical axis whatever the roll, so every condition must
    # put the point 2 m ahead of the camera, in the world
    depth, world_from_camera = wall_frame(roll_deg=20.0)
    tracker = CentreTracker()
    node = mm.Node(K, condition=condition, tracker=tracker)
    result = node.process(depth, world_from_camera, 1)
    expected = mm.transform_points(world_from_camera, np.array([[0.0, 0.0, 2.0]]))[0]
    assert len(result.people) == 1
    assert np.allclose(result.people[0].joints_in_world, expected, atol=0.01)
    assert np.allclose(result.people[0].joints_in_world,
                       mm.to_world(result.people[0].joints_in_base, result.world_from_base))
    if condition == "naive":
        assert np.array_equal(result.world_from_base, world_from_camera)
        assert tracker.images[0] is depth
    else:  # a level Base: its y axis along gravity (world -Y)
        assert np.allclose(result.world_from_base[:3, 1], [0.0, -1.0, 0.0])
        assert tracker.images[0] is result.depth_m and tracker.images[0] is not depth
    assert set(result.timings_ms) == set(STAGES) | {"total"}
    assert all(v >= 0 for v in result.timings_ms.values())
    assert result.timings_ms["total"] >= result.timings_ms["track"]


def test_the_target_base_follows_the_partner_each_frame():
    # a target Base aims at the partner given with the frame, at the height given with it, and
    # the joints still reach the world: the wall point ahead of the camera stays where it is
    depth, world_from_camera = wall_frame(roll_deg=0.0)
    node = mm.Node(K, condition="transform", base="target", tracker=CentreTracker(),
                   target_in_world=[9.0, 0.0, 9.0])
    partner = mm.transform_points(world_from_camera, np.array([[0.0, 0.0, 2.5]]))[0]
    result = node.process(depth, world_from_camera, 1, target_in_world=partner, base_height_m=1.2)
    base = result.world_from_base
    assert base[1, 3] == pytest.approx(1.2)
    to_partner = partner - base[:3, 3]
    assert np.allclose(base[:3, 2], to_partner * [1, 0, 1] / np.linalg.norm(to_partner * [1, 0, 1]))
    # without the per-frame values the constructor's target and the camera's height hold
    other = node.process(depth, world_from_camera, 2).world_from_base
    assert other[1, 3] == pytest.approx(world_from_camera[1, 3])
    assert not np.allclose(other[:3, 2], base[:3, 2])


def test_transform_levels_the_image():
    # rolled 30 degrees, the raw frame of a floor-and-wall scene is tilted; the corrected one
    # is what a level camera sees: rows of equal depth on the floor are level again
    floor_v = np.arange(K.height)[:, None] * np.ones((1, K.width))
    world_from_camera = mm.camera_pose((0.0, 1.6, 0.0), roll_rad=math.radians(30))
    # depth of a horizontal floor 1.6 m below, for each pixel of the rolled camera
    rays = np.stack([(np.arange(K.width)[None, :] - K.cx) / K.fx * np.ones((K.height, 1)),
                     (floor_v - K.cy) / K.fy, np.ones(K.shape)], axis=-1)
    down = rays @ world_from_camera[:3, :3].T  # world directions
    t = np.where(down[..., 1] < -1e-3, 1.6 / np.maximum(-down[..., 1], 1e-9), 0.0)
    depth = np.where((t > 0) & (t < 8), t, 0.0).astype(np.float32)
    node = mm.Node(K, condition="transform+fill", tracker=CentreTracker())
    level = node.process(depth, world_from_camera, 1).depth_m
    row = int(K.cy + 100)  # the floor 4.6 m ahead
    seen = level[row][level[row] > 0]
    assert seen.size > 150 and np.ptp(seen) < 0.01 * seen.mean()  # one floor depth per level row
    assert np.ptp(depth[row][depth[row] > 0]) > 0.5                # not so in the rolled frame


@pytest.mark.parametrize("kwargs, error, match", [
    ({"condition": "bogus"}, ValueError, "condition: expected one of naive, transform, transform"),
    ({"base": "sideways"}, ValueError, "base: expected one of"),
    ({"tracker": object()}, TypeError, "tracker: expected a mutualmocap.Tracker"),
    ({"fill_threshold_m": -1.0}, ValueError, "fill_threshold_m"),
])
def test_node_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        mm.Node(K, **kwargs)
    with pytest.raises(TypeError, match="intrinsics"):
        mm.Node("320x240", tracker=CentreTracker())


def test_node_bad_frames_are_named():
    node = mm.Node(K, tracker=CentreTracker())
    depth, world_from_camera = wall_frame()
    with pytest.raises(ValueError, match="world_from_camera"):
        node.process(depth, np.eye(3), 1)
    with pytest.raises((ValueError, TypeError), match="depth"):
        node.process(np.zeros((10, 10), np.float32), world_from_camera, 1)


def test_latest_frame_keeps_the_newest_and_counts_the_dropped():
    slot = mm.LatestFrame()
    assert slot.take(timeout_s=0.01) is None
    for k in range(3):
        slot.put(k)
    assert slot.take() == 2 and slot.dropped == 2
    assert slot.take(timeout_s=0.01) is None
    slot.put("last")
    slot.close()
    assert slot.take() == "last" and slot.take() is None
    with pytest.raises(RuntimeError, match="put after close"):
        slot.put(4)


def test_latest_frame_between_threads():
    slot = mm.LatestFrame()
    taken = []

    def consume():
        while (frame := slot.take(timeout_s=2.0)) is not None:
            taken.append(frame)

    worker = threading.Thread(target=consume)
    worker.start()
    for k in range(200):
        slot.put(k)
    slot.close()
    worker.join(timeout=5)
    assert not worker.is_alive()
    assert taken == sorted(taken) and taken[-1] == 199  # newest last, in order, never stale
    assert len(taken) + slot.dropped == 200


# --------------------------------------------------------------------------------------------
# mutualmocap run
# --------------------------------------------------------------------------------------------

def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "mutualmocap.cli", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    result = run_cli("synth", "face-to-face", "--out", str(out), "--seconds", "0.5")
    assert result.returncode == 0, result.stderr
    return sorted(out.glob("*.mcap"))[0]


def test_run_writes_one_line_per_frame(recording, tmp_path):
    out = tmp_path / "skeletons.jsonl"
    result = run_cli("run", "--source", str(recording), "--out", str(out), "--condition", "transform")
    assert result.returncode == 0, result.stderr
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(lines) == len(mm.open_recording(recording))
    assert [line["index"] for line in lines] == list(range(len(lines)))
    assert set(lines[0]["timings_ms"]) == set(STAGES) | {"total"}
    for line in lines:
        for person in line["people"]:
            assert np.array(person["joints_in_world"]).shape == (15, 3)
    assert "frames/s" in result.stdout and "people per frame" in result.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["skeletons.jsonl"]  # no temporary left


def test_run_bad_arguments(recording, tmp_path):
    result = run_cli("run", "--source", str(tmp_path / "missing.mcap"), "--out", str(tmp_path / "o.jsonl"))
    assert result.returncode == 2 and "--source: " in result.stderr and "does not exist" in result.stderr
    result = run_cli("run", "--source", str(recording), "--out", str(tmp_path / "no" / "o.jsonl"))
    assert result.returncode == 2 and "--out" in result.stderr
    result = run_cli("run", "--source", str(recording), "--out", str(tmp_path / "o.jsonl"), "--condition", "magic")
    assert result.returncode == 2 and "--condition" in result.stderr
    not_a_recording = tmp_path / "junk.mcap"
    not_a_recording.write_bytes(b"not an mcap file at all")
    result = run_cli("run", "--source", str(not_a_recording), "--out", str(tmp_path / "o.jsonl"))
    assert result.returncode == 2 and "junk.mcap" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.mcap"]


@pytest.mark.skipif(not ASSETS.is_dir(), reason=f"MakeHuman assets not found under {DATA} (shared data absent)")
def test_run_tracks_makehuman_people_in_the_world(tmp_path):
    # the face-to-face scenario with MakeHuman bodies: the node puts the joints it tracks
    # near the true ones, in the world (the shipped model: about 70 mm)
    synth = tmp_path / "synth"
    synth.mkdir()
    result = run_cli("synth", "face-to-face", "--out", str(synth), "--seconds", "1", "--body-assets", str(ASSETS))
    assert result.returncode == 0, result.stderr
    result = run_cli("run", "--source", str(sorted(synth.glob("*.mcap"))[0]), "--out", str(tmp_path / "s.jsonl"))
    assert result.returncode == 0, result.stderr
    error_mm = float(result.stdout.split("true ones: ")[1].split(" mm")[0])
    assert error_mm < 110, result.stdout
