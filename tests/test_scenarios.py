"""Scenarios of the synthetic world (mutualmocap.synth.scenarios) and `mutualmocap synth`."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.io.recording import open_recording
from mutualmocap.synth.scenarios import SCENARIOS, build_scenario, table1_angles_rad, write_scenario


def test_table1_sequence():
    a = math.radians(10)
    times = np.array([0.5, 1.0, 1.5, 2.0, 2.5, 4.0, 5.0, 5.5, 6.5, 7.0, 9.9])
    expected = [0, 0, a / 2, a, a, 0, -a, -a, -a / 2, 0, 0]
    np.testing.assert_allclose(table1_angles_rad(times, 10.0), expected, atol=1e-12)


@pytest.mark.parametrize("name", SCENARIOS)
def test_scenarios_build(name):
    scenario = build_scenario(name, seconds=1.0, seed=3, frame_rate_hz=20.0)
    assert scenario.frame_count == 21
    assert np.all(np.diff(scenario.timestamps_ns) > 0) and scenario.timestamps_ns[0] == 0
    for node in scenario.nodes:
        for pose in (node.world_from_camera_true, node.world_from_camera_believed):
            assert pose.shape == (21, 4, 4)
            for m in pose[::5]:
                mm.validate_rigid(m)
    ids = [p.person_id for p in scenario.performers]
    assert ids == list(range(1, len(ids) + 1))
    if name == "group":
        assert len(ids) in (3, 4)


def test_headset_cameras_watch_each_other():
    scenario = build_scenario("face-to-face", seconds=0.5, seed=2, frame_rate_hz=10.0)
    first, second = scenario.nodes
    other_head = scenario.performers[1].body.tracker_joints(scenario.performers[1].motion, 0)[0]
    in_camera = mm.transform_points(mm.invert_rigid(first.world_from_camera_true[0]), other_head[None])[0]
    u, v = first.intrinsics.project(in_camera[None])[0]
    assert in_camera[2] > 1.0 and 0 <= u < first.intrinsics.width and 0 <= v < first.intrinsics.height


def test_written_recordings_hold_what_the_cameras_saw(tmp_path):
    scenario = build_scenario("face-to-face", seconds=0.3, seed=5, frame_rate_hz=10.0)
    paths = write_scenario(scenario, tmp_path, seed=5)
    assert len(paths) == 2
    rec = open_recording(paths[0])
    assert rec.intrinsics == scenario.nodes[0].intrinsics
    frames = list(rec.frames())
    assert len(frames) == scenario.frame_count
    for k, f in enumerate(frames):
        assert f.timestamp_ns == scenario.timestamps_ns[k]
        assert set(f.joints_in_world) == {1, 2}
        np.testing.assert_allclose(f.world_from_camera_true, scenario.nodes[0].world_from_camera_true[k])
        partner = f.object_ids == 2
        assert partner.sum() > 200                      # the other user is in view
        assert not (f.object_ids == 1).any()            # the wearer is not drawn in its own view
        assert (f.labels[partner] > 0).all()            # and every pixel of them has a part
        assert (f.depth_m[partner] > 0).mean() > 0.7    # the sensor keeps most of them
        assert f.joints_visible[2].mean() > 0.5         # the partner's joints are mostly seen
        assert not f.joints_visible[1].any()            # the wearer's own are not
    again = build_scenario("face-to-face", seconds=0.3, seed=5, frame_rate_hz=10.0)
    paths_again = write_scenario(again, tmp_path / "again", seed=5)
    second = list(open_recording(paths_again[0]).frames())
    for a, b in zip(frames, second):
        assert np.array_equal(a.depth_m, b.depth_m)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 5])
def test_everyone_at_the_table_faces_its_centre(seed):
    # seats all round the table (3 or 4 users in "group"): each headset looks inwards
    scenario = build_scenario("group", seconds=0.2, seed=seed, frame_rate_hz=10.0)
    for node in scenario.nodes:
        pose = node.world_from_camera_true[0]
        forward = pose[:3, 2] * [1, 0, 1]
        inwards = -pose[:3, 3] * [1, 0, 1]
        cosine = forward @ inwards / np.linalg.norm(forward) / np.linalg.norm(inwards)
        assert cosine > 0.9, (node.node_id, cosine)


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match="scenario: expected one of paper-table1"):
        build_scenario("duel")
    with pytest.raises(ValueError, match="seconds"):
        build_scenario("group", seconds=-1)
    with pytest.raises(ValueError, match="sensor"):
        build_scenario("group", sensor="realsense-d435")
    with pytest.raises(ValueError, match="axis"):
        build_scenario("paper-table1", axis="sideways")
    with pytest.raises(ValueError, match="seed: expected an integer >= 0"):
        build_scenario("group", seed=-1)
    with pytest.raises(ValueError, match="amplitude_deg"):
        build_scenario("paper-table1", amplitude_deg=float("nan"))
    with pytest.raises(ValueError, match=r"translation_m: expected a distance in \[0, 1\] metres, got -0.1"):
        build_scenario("paper-table1", translation_m=-0.1)


def test_the_tripod_slides_by_table1_when_asked():
    # beyond the paper: translation_m sideways and half of it up at the profile's peaks (2-3 s
    # at +A, 5-6 s at -A), back home at the end; the rotation is the same as without
    still = build_scenario("paper-table1", seconds=10.0, frame_rate_hz=10.0, amplitude_deg=30.0)
    moved = build_scenario("paper-table1", seconds=10.0, frame_rate_hz=10.0, amplitude_deg=30.0,
                           translation_m=0.3)
    home = still.nodes[0].world_from_camera_true[0, :3, 3]
    assert np.allclose(home, [0.0, 1.0, 0.0])
    positions = moved.nodes[0].world_from_camera_true[:, :3, 3]
    assert np.allclose(positions[25], home + [0.3, 0.15, 0.0]) and np.allclose(positions[55], home - [0.3, 0.15, 0.0])
    assert np.allclose(positions[-1], home)
    assert np.allclose(moved.nodes[0].world_from_camera_true[:, :3, :3], still.nodes[0].world_from_camera_true[:, :3, :3])
    assert moved.parameters["translation_m"] == 0.3


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "mutualmocap.cli", *args], capture_output=True, text=True)


def test_cli_synth(tmp_path):
    result = run_cli("synth", "paper-table1", "--out", str(tmp_path), "--seconds", "0.2", "--rate", "10",
                     "--axis", "pitch")
    assert result.returncode == 0, result.stderr
    assert "wrote 1 recordings" in result.stdout and "did not write" not in result.stderr
    (tmp_path / "headset9.mcap").write_bytes(b"")  # as if left by an earlier run
    again = run_cli("synth", "paper-table1", "--out", str(tmp_path), "--seconds", "0.2", "--rate", "10")
    assert again.returncode == 0 and "did not write: headset9.mcap" in again.stderr
    bad = run_cli("synth", "duel", "--out", str(tmp_path))
    assert bad.returncode == 2 and "scenario: expected one of" in bad.stderr
    missing = run_cli("synth", "group", "--out", str(tmp_path), "--body-assets", str(tmp_path / "nowhere"))
    assert missing.returncode == 2 and "--body-assets" in missing.stderr
    rate = run_cli("synth", "group", "--out", str(tmp_path), "--rate", "-3")
    assert rate.returncode == 2 and "--rate: expected" in rate.stderr
    amplitude = run_cli("synth", "paper-table1", "--out", str(tmp_path / "nan"), "--amplitude", "nan")
    assert amplitude.returncode == 2 and "--amplitude: expected" in amplitude.stderr
    assert not (tmp_path / "nan").exists()  # nothing written for a refused run
    (tmp_path / "wrote.txt").write_text("x")
    onto_a_file = run_cli("synth", "paper-table1", "--out", str(tmp_path / "wrote.txt"), "--seconds", "0.1")
    assert onto_a_file.returncode == 2 and "Traceback" not in onto_a_file.stderr


@pytest.mark.parametrize("name", ["face-to-face", "paper-table1"])
def test_ground_truth_joints_land_on_their_own_body(name):
    """Every in-view ground-truth joint projects onto its own person's pixels, or onto something
    nearer to the camera than the joint (occluded)."""
    from mutualmocap.synth.mesh_renderer import STATIC_SCENE_ID, MeshRenderer
    from mutualmocap.synth.room import scene_boxes_mesh

    scenario = build_scenario(name, seconds=1.0, seed=6, frame_rate_hz=10.0)
    room_vertices, room_triangles = scene_boxes_mesh(scenario.room)
    node = scenario.nodes[0]
    K = node.intrinsics
    renderer = MeshRenderer(K)
    checked = on_body = 0
    for frame in range(0, scenario.frame_count, 3):
        camera_from_world = mm.invert_rigid(node.world_from_camera_true[frame])
        renderer.clear()
        renderer.draw(room_vertices, room_triangles, camera_from_mesh=camera_from_world, object_id=STATIC_SCENE_ID)
        for p in scenario.performers:
            if p.person_id != node.wearer:
                renderer.draw(p.body.pose(p.motion, frame), p.body.faces, labels=p.body.part_labels,
                              camera_from_mesh=camera_from_world, object_id=p.person_id)
        image = renderer.read()
        for p in scenario.performers:
            if p.person_id == node.wearer:
                continue
            joints = mm.transform_points(camera_from_world, p.body.tracker_joints(p.motion, frame))
            for joint in joints:
                if joint[2] <= 0.1:
                    continue
                u, v = np.rint(K.project(joint)).astype(int)
                if not (0 <= u < K.width and 0 <= v < K.height):
                    continue
                checked += 1
                if image.object_ids[v, u] == p.person_id:
                    on_body += 1
                else:  # occluded: something nearer than the joint covers it
                    assert 0 < image.depth_m[v, u] < joint[2], (frame, joint, image.object_ids[v, u])
    assert checked >= 20 and on_body / checked > 0.8


ASSETS = __import__("pathlib").Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bodymodel" / "makehuman"


@pytest.mark.skipif(not (ASSETS / "3dobjs" / "base.obj").is_file(),
                    reason=f"MakeHuman assets not found at {ASSETS} (shared data folder absent)")
def test_makehuman_people_differ_and_match_their_motion():
    scenario = build_scenario("face-to-face", seconds=0.2, seed=4, frame_rate_hz=10.0, body_assets=ASSETS)
    heights = [p.body.height_m for p in scenario.performers]
    assert abs(heights[0] - heights[1]) > 0.005 and all(1.5 < h < 1.95 for h in heights)
    for p in scenario.performers:
        head = p.body.tracker_joints(p.motion, 0)[0]
        assert abs(head[1] - 0.93 * p.body.height_m) < 0.15  # the head joint near the top


DATA = ASSETS.parents[1]


@pytest.mark.skipif(not (DATA / "mocap" / "cmu").is_dir() or not (DATA / "headtraces").is_dir(),
                    reason=f"mocap clips or head traces not found under {DATA} (shared data folder absent)")
def test_mocap_clips_and_head_traces(tmp_path):
    plain = build_scenario("face-to-face", seconds=0.5, seed=3, frame_rate_hz=20.0)
    scenario = build_scenario("face-to-face", seconds=0.5, seed=3, frame_rate_hz=20.0,
                              mocap=DATA / "mocap" / "cmu",
                              head_traces=DATA / "headtraces" / "multiviewpoint360")
    for person, node in zip(scenario.performers, scenario.nodes):
        roots = person.motion.root_positions_m
        assert np.ptp(roots[:, 0]) < 1e-9 and np.ptp(roots[:, 2]) < 1e-9  # played in place
        # a CMU clip's skeleton, not the built-in one (same names, other bone lengths)
        assert not np.allclose(person.motion.skeleton.offsets_m, plain.performers[0].motion.skeleton.offsets_m)
        # the traces turn the headsets away from where the plain head would look
        assert not np.allclose(node.world_from_camera_true[:, :3, :3],
                               node.world_from_camera_true[:1, :3, :3])
    assert scenario.parameters["mocap"].endswith("cmu")
    # a head trace shakes the still tripod too (the eval paper's head-trace case)
    tripod = build_scenario("paper-table1", seconds=2.0, frame_rate_hz=10.0, amplitude_deg=0.0,
                            head_traces=DATA / "headtraces" / "multiviewpoint360")
    rotations = tripod.nodes[0].world_from_camera_true[:, :3, :3]
    assert not np.allclose(rotations, rotations[:1])
    assert np.allclose(tripod.nodes[0].world_from_camera_true[:, :3, 3], [0.0, 1.0, 0.0])
    with pytest.raises(FileNotFoundError, match="mocap: expected a folder"):
        build_scenario("group", mocap=tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match=r"mocap: expected BVH clips"):
        build_scenario("group", mocap=tmp_path)
