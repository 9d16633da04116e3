"""The camera on the headset: mount, HMD from the performer's head, real head traces, the pose
the node believes (mutualmocap.synth.headset)."""

import math

import numpy as np
import pytest
from pathlib import Path

from mutualmocap.geometry import (
    LEVEL_CAMERA_AXES,
    camera_angles,
    camera_pose,
    quaternion_from_rotation,
    rotation_from_quaternion,
    rotation_x,
    rotation_y,
    rotation_z,
)
from mutualmocap.synth import headset as H
from mutualmocap.synth.procedural import conversation_motion

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TRACES = DATA / "headtraces" / "multiviewpoint360"
needs_traces = pytest.mark.skipif(not TRACES.is_dir(), reason=f"head traces not found at {TRACES}")

MS = 1_000_000
S = 1_000_000_000


def pose(rotation=np.eye(3), position=(0.0, 0.0, 0.0)):
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = position
    return m


def angle_between(a, b):
    """Angles (radians) between rotation matrices (..., 3, 3)."""
    # |A - B|_F = 2 sqrt(2) sin(θ / 2): accurate for small angles, unlike arccos of the trace
    difference = np.linalg.norm(np.asarray(a) - np.asarray(b), axis=(-2, -1))
    return 2 * np.arcsin(np.clip(difference / (2 * math.sqrt(2)), 0, 1))


def synthetic_trace(seconds=20.0, rate_hz=60.0):
    """A head looking around: yaw ±40° at 0.2 Hz, pitch ±10° at 0.37 Hz, a little roll."""
    t = np.arange(int(seconds * rate_hz) + 1) / rate_hz
    rotations = np.stack([rotation_y(math.radians(40) * math.sin(2 * math.pi * 0.2 * s) + 0.3)
                          @ rotation_x(math.radians(10) * math.sin(2 * math.pi * 0.37 * s))
                          @ rotation_z(math.radians(3) * math.sin(2 * math.pi * 0.11 * s)) for s in t])
    q = quaternion_from_rotation(rotations)
    return H.HeadTrace(np.round(t * S).astype(np.int64), q, np.zeros(len(t), dtype=np.int64))


# --------------------------------------------------------------------------------------------
# Mount and chains
# --------------------------------------------------------------------------------------------

def test_mount_with_zero_offsets_and_pitch_is_the_level_camera():
    mount = H.camera_mount(0.0, 0.0, 0.0)
    np.testing.assert_allclose(mount, pose(LEVEL_CAMERA_AXES), atol=1e-15)
    camera = H.world_from_camera(np.eye(4), mount)
    np.testing.assert_allclose(camera, camera_pose((0.0, 0.0, 0.0)), atol=1e-15)


@pytest.mark.parametrize("pitch_deg", [0.0, 5.0, 10.0, 25.0, -8.0])
@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0])
def test_pitch_down_tilts_the_optical_axis_down_by_that_angle(pitch_deg, yaw_deg):
    hmd = pose(rotation_y(math.radians(yaw_deg)), (1.0, 1.6, -2.0))
    camera = H.world_from_camera(hmd, H.camera_mount(0.09, 0.07, pitch_deg))
    axis = camera[:3, 2]
    assert math.degrees(math.asin(-axis[1])) == pytest.approx(pitch_deg, abs=1e-9)  # below horizon
    assert math.degrees(math.atan2(axis[0], axis[2])) == pytest.approx(yaw_deg, abs=1e-9)
    if yaw_deg == 0:  # the paper's angles: a pure pitch, as camera_pose(pitch_rad=φ)
        pitch, yaw, roll = camera_angles(camera)
        assert (math.degrees(pitch), yaw, roll) == pytest.approx((pitch_deg, 0.0, 0.0), abs=1e-9)
        np.testing.assert_allclose(camera[:3, :3], camera_pose(pitch_rad=math.radians(pitch_deg))[:3, :3],
                                   atol=1e-12)
    # the image x axis stays horizontal (no roll), pointing to the wearer's right
    assert abs(camera[1, 0]) < 1e-12
    right_of_wearer = -hmd[:3, 0]
    assert camera[:3, 0] @ right_of_wearer == pytest.approx(1.0)


def test_mount_puts_the_camera_above_and_in_front_of_the_eyes():
    hmd = pose(rotation_y(math.pi / 2), (0.5, 1.6, 0.0))  # facing +X
    camera = H.world_from_camera(hmd, H.camera_mount(forward_m=0.09, up_m=0.07, pitch_down_deg=10.0))
    np.testing.assert_allclose(camera[:3, 3], (0.59, 1.67, 0.0), atol=1e-12)


def test_world_from_camera_is_the_product_and_broadcasts():
    rng = np.random.default_rng(3)
    hmds = np.stack([pose(rotation_y(a) @ rotation_x(b), p) for a, b, p in
                     zip(rng.uniform(-3, 3, 5), rng.uniform(-0.5, 0.5, 5), rng.normal(size=(5, 3)))])
    mount = H.camera_mount()
    np.testing.assert_allclose(H.world_from_camera(hmds, mount), hmds @ mount)
    np.testing.assert_allclose(H.world_from_camera(hmds[0], mount), hmds[0] @ mount)


def test_openxr_view_axes():
    # OpenXR's view: x right, y up, z backward; ours: x left, y up, z forward.
    np.testing.assert_allclose(H.HMD_FROM_OPENXR_VIEW @ [0, 0, -1.0], [0, 0, 1.0])   # forward
    np.testing.assert_allclose(H.HMD_FROM_OPENXR_VIEW @ [1.0, 0, 0], [-1.0, 0, 0])   # right
    assert np.linalg.det(H.HMD_FROM_OPENXR_VIEW) == pytest.approx(1.0)


@pytest.mark.parametrize("kwargs, name", [
    ({"forward_m": float("nan")}, "forward_m"),
    ({"up_m": "high"}, "up_m"),
    ({"pitch_down_deg": 120.0}, "pitch_down_deg"),
])
def test_mount_rejects_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        H.camera_mount(**kwargs)


def test_world_from_camera_rejects_bad_matrices():
    with pytest.raises(ValueError, match="world_from_hmd"):
        H.world_from_camera(np.eye(3), H.camera_mount())
    with pytest.raises(ValueError, match="hmd_from_camera"):
        H.world_from_camera(np.eye(4), 2 * np.eye(4))
    with pytest.raises(ValueError, match="hmd_from_camera"):
        H.world_from_camera(np.stack([np.eye(4)] * 3), np.stack([np.eye(4)] * 2))
    mirrored = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="world_from_hmd"):
        H.world_from_camera(mirrored, H.camera_mount())


# --------------------------------------------------------------------------------------------
# The HMD on the performer's head
# --------------------------------------------------------------------------------------------

def test_hmd_follows_the_head_joint():
    motion = conversation_motion(12.0, frame_rate_hz=30.0, seed=4)
    head = motion.skeleton.index("Head")
    world_from_head = motion.world_from_joints()[:, head]
    hmds = H.world_from_hmd_from_motion(motion)
    assert hmds.shape == (motion.frame_count, 4, 4)
    # the HMD turns exactly with the head and sits at the eyes, a fixed offset from the joint
    assert np.max(angle_between(hmds[:, :3, :3], world_from_head[:, :3, :3])) < 1e-9
    distance = np.linalg.norm(hmds[:, :3, 3] - world_from_head[:, :3, 3], axis=1)
    np.testing.assert_allclose(distance, np.linalg.norm(H.DEFAULT_EYE_OFFSET_M), atol=1e-9)
    assert distance.max() < 0.15
    eyes_in_head = np.einsum("fba,fb->fa", world_from_head[:, :3, :3], hmds[:, :3, 3] - world_from_head[:, :3, 3])
    np.testing.assert_allclose(eyes_in_head, np.broadcast_to(H.DEFAULT_EYE_OFFSET_M, eyes_in_head.shape), atol=1e-9)
    # eye height of a 1.75 m person standing with soft knees (0.936 H = 1.64 m upright)
    assert 1.55 < hmds[:, 1, 3].min() and hmds[:, 1, 3].max() < 1.70
    # one frame
    np.testing.assert_allclose(H.world_from_hmd_from_motion(motion, 7), hmds[7])
    np.testing.assert_allclose(H.world_from_hmd_from_motion(motion, -1), hmds[-1])
    np.testing.assert_allclose(H.world_from_hmd_from_motion(motion, "all"), hmds)


def test_hmd_turns_when_the_head_turns():
    motion = conversation_motion(12.0, frame_rate_hz=30.0, seed=2, behaviours=["head_turn"])
    hmds = H.world_from_hmd_from_motion(motion)
    heading = np.degrees(H.heading_rad(hmds))
    assert abs(heading[0]) < 5.0                 # starts facing +Z
    assert np.ptp(heading) > 15.0                # head turns are 15-40°
    neck = motion.world_from_joints()[:, motion.skeleton.index("Neck1")]
    # the eyes swing around the neck: the HMD moves sideways when the head turns
    eyes_from_neck = hmds[:, :3, 3] - neck[:, :3, 3]
    swing = np.degrees(np.arctan2(eyes_from_neck[:, 0], eyes_from_neck[:, 2]))
    assert np.corrcoef(swing, heading)[0, 1] > 0.9


def test_hmd_faces_where_the_performer_faces():
    motion = conversation_motion(1.0, frame_rate_hz=10.0, seed=1, facing_rad=math.pi / 2,
                                 position_m=(2.0, 0.0, -1.0), behaviours=[])
    hmd = H.world_from_hmd_from_motion(motion, 0)
    assert hmd[:3, 2] @ [1.0, 0.0, 0.0] > math.cos(math.radians(10))  # forward is +X
    assert hmd[0, 3] > 2.0 + 0.05                                     # eyes in front of the body
    camera = H.world_from_camera(hmd, H.camera_mount())
    assert camera[:3, 2] @ [1.0, 0.0, 0.0] > math.cos(math.radians(25))


def test_hmd_from_motion_rejects_bad_arguments():
    motion = conversation_motion(1.0, frame_rate_hz=10.0)
    with pytest.raises(TypeError, match="motion"):
        H.world_from_hmd_from_motion("motion")
    with pytest.raises(IndexError, match="frame_or_all"):
        H.world_from_hmd_from_motion(motion, 11)
    with pytest.raises(ValueError, match="frame_or_all"):
        H.world_from_hmd_from_motion(motion, 1.5)
    with pytest.raises(ValueError, match="eye_offset_m"):
        H.world_from_hmd_from_motion(motion, eye_offset_m=(0.0, 0.1))


# --------------------------------------------------------------------------------------------
# Quaternion conventions
# --------------------------------------------------------------------------------------------

def test_unity_plus_90_about_y_turns_the_head_to_its_right():
    # Unity is left-handed (X right, Y up, Z forward). Its quaternion for +90° about Y is
    # (cos 45°, 0, sin 45°, 0); Unity turns vectors with the same matrix formula as ours, so
    # forward (0, 0, 1) goes to (1, 0, 0) = Unity's +X = the wearer's right: seen from above
    # (looking down -Y) the head turns clockwise. In our right-handed world a head facing +Z
    # has its left at +X, so its right is -X, and turning clockwise seen from above is a
    # *negative* rotation about +Y. The converted quaternion must be -90° about +Y.
    unity = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
    np.testing.assert_allclose(rotation_from_quaternion(unity) @ [0, 0, 1.0], [1.0, 0, 0], atol=1e-12)
    ours = H.quaternion_from_unity(unity)
    np.testing.assert_allclose(rotation_from_quaternion(ours), rotation_y(-math.pi / 2), atol=1e-12)
    np.testing.assert_allclose(rotation_from_quaternion(ours) @ [0, 0, 1.0], [-1.0, 0, 0], atol=1e-12)


def test_unity_conversion_is_the_mirror_conjugation():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    mirror = np.diag([-1.0, 1.0, 1.0])   # v_ours = M v_unity
    expected = mirror @ rotation_from_quaternion(q) @ mirror
    np.testing.assert_allclose(rotation_from_quaternion(H.quaternion_from_unity(q)), expected, atol=1e-12)
    # Unity's pitch (+X, nose down in Unity) stays nose down; roll keeps its sense too
    down = H.quaternion_from_unity([math.cos(0.2), math.sin(0.2), 0.0, 0.0])
    assert (rotation_from_quaternion(down) @ [0, 0, 1.0])[1] < 0


def test_corbillon_conversion_maps_their_axes_to_ours():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ours_from_theirs = np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]])  # x fwd, y left, z up
    expected = ours_from_theirs @ rotation_from_quaternion(q) @ ours_from_theirs.T
    np.testing.assert_allclose(rotation_from_quaternion(H.quaternion_from_corbillon(q)), expected, atol=1e-12)
    np.testing.assert_allclose(ours_from_theirs @ [1.0, 0, 0], [0, 0, 1.0])   # forward -> +Z
    np.testing.assert_allclose(ours_from_theirs @ [0, 0, 1.0], [0, 1.0, 0])   # up -> +Y


# --------------------------------------------------------------------------------------------
# Real head traces
# --------------------------------------------------------------------------------------------

@needs_traces
@pytest.mark.parametrize("user", [1, 2, 3, 4])
def test_real_traces_load(user):
    trace = H.load_head_trace(TRACES / f"user{user}_quaternion.txt")
    assert trace.timestamps_ns.dtype == np.int64 and trace.timestamps_ns[0] == 0
    assert np.all(np.diff(trace.timestamps_ns) > 0)
    assert 55.0 < trace.rate_hz < 65.0
    assert 4.0 * 60 < trace.duration_ns / S < 5.5 * 60
    np.testing.assert_allclose(np.linalg.norm(trace.quaternions, axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(trace.quaternions[1:] * trace.quaternions[:-1], axis=1) >= 0)  # continuous
    assert set(np.unique(trace.viewpoints)) <= {0, 1, 2}
    # A real head stays upright: its up axis near world +Y, its lateral axis near level, while
    # its forward axis looks up and down more than the head rolls (which is how the files'
    # convention was identified: x forward, z up; docs/headset.md).
    r = trace.rotation_at(trace.timestamps_ns)
    assert r[:, 1, 1].mean() > 0.9
    pitch_spread = np.degrees(np.arcsin(r[:, 1, 2])).std()
    roll_spread = np.degrees(np.arcsin(r[:, 1, 0])).std()
    assert roll_spread < pitch_spread
    assert np.degrees(np.ptp(np.unwrap(H.heading_rad(r)))) > 90  # a 360° video: they look around


@needs_traces
def test_reading_the_traces_as_unity_would_lay_the_head_on_its_side():
    trace = H.load_head_trace(TRACES / "user1_quaternion.txt", convention="unity")
    r = trace.rotation_at(trace.timestamps_ns)
    assert r[:, 1, 1].mean() < 0.5   # why "corbillon", not "unity", is the default


def test_orientation_at_interpolates_between_samples(tmp_path):
    path = tmp_path / "trace.txt"
    half = math.sin(math.radians(45)), math.cos(math.radians(45))
    # their +90° about z (up) at t = 1 s: our +90° about Y
    path.write_text("timestamp viewpoint w x y z\n"
                    "10.0 0 1 0 0 0\n"
                    f"11.0 0 {half[1]} 0 0 {half[0]}\n"
                    "13.0 1 1 0 0 0\n")
    trace = H.load_head_trace(path)
    np.testing.assert_array_equal(trace.timestamps_ns, [0, S, 3 * S])
    np.testing.assert_array_equal(trace.viewpoints, [0, 0, 1])
    np.testing.assert_allclose(trace.rotation_at(S), rotation_y(math.pi / 2), atol=1e-12)
    np.testing.assert_allclose(trace.rotation_at(S // 2), rotation_y(math.pi / 4), atol=1e-12)
    np.testing.assert_allclose(trace.rotation_at(2 * S), rotation_y(math.pi / 4), atol=1e-12)
    assert trace.orientation_at(np.array([0, S, 3 * S])).shape == (3, 4)
    with pytest.raises(ValueError, match="t_ns"):
        trace.orientation_at(3 * S + 1)
    with pytest.raises(ValueError, match="t_ns"):
        trace.orientation_at(-1)


@pytest.mark.parametrize("lines, problem", [
    (["0.0 0 1 0 0 0", "0.1 0 1 0 0", "0.2 0 1 0 0 0"], r":3: expected 6 columns"),
    (["0.0 0 1 0 0 0", "0.1 0 1 0 0 0", "0.2 0 one 0 0 0"], r":4: expected numbers"),
    (["0.0 0 1 0 0 0", "0.1 0 nan 0 0 0"], r":3: expected numbers"),
    (["0.0 0 1 0 0 0", "0.1 0 2 0 0 0"], r":3: expected a unit quaternion"),
    (["0.0 0 1 0 0 0", "0.1 0 1 0 0 0", "0.1 0 1 0 0 0"], r":4: expected the timestamp to increase"),
    (["0.0 0.5 1 0 0 0", "0.1 0 1 0 0 0"], r":2: expected an integer viewpoint"),
    (["0.0 0 1 0 0 0"], r"expected at least 2 samples"),
])
def test_malformed_traces_name_the_line(tmp_path, lines, problem):
    path = tmp_path / "bad.txt"
    path.write_text("timestamp viewpoint w x y z\n" + "\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=problem):
        H.load_head_trace(path)


def test_trace_loading_rejects_bad_headers_paths_and_conventions(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("time yaw pitch roll\n0.0 0 1 0 0 0\n")
    with pytest.raises(ValueError, match=r":1: expected the header"):
        H.load_head_trace(path)
    with pytest.raises(FileNotFoundError, match="path"):
        H.load_head_trace(tmp_path / "missing.txt")
    with pytest.raises(ValueError, match="convention"):
        H.load_head_trace(path, convention="unreal")


# --------------------------------------------------------------------------------------------
# Applying a trace to the HMD
# --------------------------------------------------------------------------------------------

def motion_hmds(seconds=8.0, rate=30.0):
    motion = conversation_motion(seconds, frame_rate_hz=rate, seed=5, facing_rad=1.0)
    hmds = H.world_from_hmd_from_motion(motion)
    times = np.round(np.arange(motion.frame_count) / rate * S).astype(np.int64) + 7 * S
    return hmds, times


def test_replace_takes_the_trace_orientation_with_the_motions_heading():
    hmds, times = motion_hmds()
    trace = synthetic_trace()
    out = H.apply_head_trace(hmds, trace, times, "replace", start_ns=2 * S)
    np.testing.assert_array_equal(out[:, :3, 3], hmds[:, :3, 3])             # positions kept
    assert H.heading_rad(out[0]) == pytest.approx(H.heading_rad(hmds[0]), abs=1e-9)
    trace_r = trace.rotation_at(2 * S + (times - times[0]))
    # the same motion as the trace's, relative to the first sample
    relative_out = np.swapaxes(out[:1, :3, :3], -1, -2) @ out[:, :3, :3]
    relative_trace = np.swapaxes(trace_r[:1], -1, -2) @ trace_r
    assert np.max(angle_between(relative_out, relative_trace)) < 1e-9
    # and the same tilt: only a turn about +Y separates them
    np.testing.assert_allclose(out[:, 1, :3], trace_r[:, 1, :3], atol=1e-9)


def test_perturb_adds_the_traces_deviation_scaled_by_strength():
    hmds, times = motion_hmds()
    trace = synthetic_trace()
    np.testing.assert_allclose(H.apply_head_trace(hmds, trace, times, "perturb", 0.0), hmds, atol=1e-12)
    full = H.apply_head_trace(hmds, trace, times, "perturb", 1.0)
    half = H.apply_head_trace(hmds, trace, times, "perturb", 0.5)
    np.testing.assert_array_equal(full[:, :3, 3], hmds[:, :3, 3])
    deviation_full = angle_between(hmds[:, :3, :3], full[:, :3, :3])
    deviation_half = angle_between(hmds[:, :3, :3], half[:, :3, :3])
    np.testing.assert_allclose(deviation_half, 0.5 * deviation_full, atol=1e-9)
    # the deviation is the trace's own relative to its mean: ~±40° yaw over this window
    assert math.radians(20) < deviation_full.max() < math.radians(60)
    r = trace.rotation_at(times - times[0])
    mean_r = rotation_from_quaternion(H._quaternion_mean(trace.orientation_at(times - times[0])))
    expected = hmds[:, :3, :3] @ mean_r.T @ r
    assert np.max(angle_between(full[:, :3, :3], expected)) < 1e-9


@needs_traces
def test_real_trace_drives_the_hmd():
    hmds, times = motion_hmds(seconds=30.0)
    trace = H.load_head_trace(TRACES / "user2_quaternion.txt")
    out = H.apply_head_trace(hmds, trace, times, "replace", start_ns=60 * S)
    assert out[:, 1, 1].min() > 0.5      # still upright
    camera = H.world_from_camera(out, H.camera_mount())
    assert np.all(np.isfinite(camera))


def test_apply_head_trace_rejects_bad_arguments():
    hmds, times = motion_hmds(seconds=2.0)
    trace = synthetic_trace(seconds=5.0)
    with pytest.raises(ValueError, match="mode"):
        H.apply_head_trace(hmds, trace, times, "blend")
    with pytest.raises(ValueError, match="strength"):
        H.apply_head_trace(hmds, trace, times, "perturb", -1.0)
    with pytest.raises(ValueError, match="strength"):
        H.apply_head_trace(hmds, trace, times, "replace", 0.5)
    with pytest.raises(ValueError, match="times_ns"):
        H.apply_head_trace(hmds, trace, times.astype(np.float64))
    with pytest.raises(ValueError, match="times_ns"):
        H.apply_head_trace(hmds, trace, times[:-1])
    with pytest.raises(ValueError, match="start_ns"):
        H.apply_head_trace(hmds, trace, times, start_ns=4 * S)
    with pytest.raises(TypeError, match="trace"):
        H.apply_head_trace(hmds, "trace", times)
    with pytest.raises(ValueError, match="world_from_hmd"):
        H.apply_head_trace(hmds[0], trace, times[:1])


# --------------------------------------------------------------------------------------------
# The pose the node believes
# --------------------------------------------------------------------------------------------

QUIET = dict(gyro_noise_dps=0.0, gyro_bias_walk=0.0, position_noise_m=0.0, latency_ms=0.0,
             drift_heading_deg_per_min=0.0)


def still(count, rate_hz=100.0):
    times = np.round(np.arange(count) / rate_hz * S).astype(np.int64)
    return np.broadcast_to(pose(position=(0.0, 1.6, 0.0)), (count, 4, 4)).copy(), times


def test_believed_poses_are_deterministic_for_a_seed():
    hmds, times = motion_hmds()
    a = H.believed_poses(hmds, times, seed=11)
    b = H.believed_poses(hmds, times, seed=11)
    c = H.believed_poses(hmds, times, seed=12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.shape == hmds.shape
    # rigid, and close to the truth (mm, a fraction of a degree, one frame of lag)
    np.testing.assert_allclose(np.swapaxes(a[:, :3, :3], -1, -2) @ a[:, :3, :3],
                               np.broadcast_to(np.eye(3), (len(a), 3, 3)), atol=1e-12)
    assert np.max(np.linalg.norm(a[:, :3, 3] - hmds[:, :3, 3], axis=1)) < 0.03


def test_without_noise_the_belief_is_the_truth():
    hmds, times = motion_hmds()
    np.testing.assert_allclose(H.believed_poses(hmds, times, seed=0, **QUIET), hmds, atol=1e-12)


def test_latency_shifts_by_the_given_delay():
    rate = 90.0
    times = np.round(np.arange(200) / rate * S).astype(np.int64)
    seconds = times / S
    omega = math.radians(60)   # turning at 60°/s while walking at 1.2 m/s along +X
    truth = np.stack([pose(rotation_y(omega * s), (1.2 * s, 1.6, 0.0)) for s in seconds])
    latency_ms = 23.0
    quiet = {**QUIET, "latency_ms": latency_ms}
    believed = H.believed_poses(truth, times, seed=0, **quiet)
    late = seconds - latency_ms / 1000
    ok = late >= 0
    np.testing.assert_allclose(believed[ok, 0, 3], 1.2 * late[ok], atol=1e-9)
    np.testing.assert_allclose(H.heading_rad(believed[ok]), omega * late[ok], atol=1e-9)
    np.testing.assert_allclose(believed[~ok], np.broadcast_to(truth[0], believed[~ok].shape))  # held


def test_gyro_white_noise_has_the_configured_density():
    hmds, times = still(20001)        # 200 s at 100 Hz
    density = 0.05                    # °/s/√Hz
    quiet = {**QUIET, "gyro_noise_dps": density}
    believed = H.believed_poses(hmds, times, seed=3, **quiet)
    heading = np.degrees(H.heading_rad(believed))
    steps = np.diff(heading)
    assert steps.std() == pytest.approx(density * math.sqrt(0.01), rel=0.05)
    # angle random walk: the heading error wanders like N √t, pitch/roll do not
    forward = believed[:, :3, 2]
    tilt = np.degrees(np.arcsin(np.abs(forward[:, 1])))
    assert tilt.max() < 5 * density * math.sqrt(H.DEFAULT_TILT_CORRECTION_S)


def test_position_noise_has_the_configured_spread():
    hmds, times = still(20000)
    believed = H.believed_poses(hmds, times, seed=5, **{**QUIET, "position_noise_m": 0.002})
    error = believed[:, :3, 3] - hmds[:, :3, 3]
    np.testing.assert_allclose(error.std(axis=0), 0.002, rtol=0.05)
    np.testing.assert_allclose(error.mean(axis=0), 0.0, atol=1e-4)
    assert np.max(angle_between(believed[:, :3, :3], hmds[:, :3, :3])) == 0.0


def test_heading_drift_grows_with_time_while_pitch_and_roll_stay_bounded():
    hmds, times = still(30001, rate_hz=50.0)     # 10 minutes
    seconds = times / S
    drift_only = H.believed_poses(hmds, times, seed=0, **{**QUIET, "drift_heading_deg_per_min": 1.5})
    np.testing.assert_allclose(np.degrees(H.heading_rad(drift_only)), 1.5 * seconds / 60, atol=1e-9)

    heading, tilt = [], []
    for seed in range(12):   # the defaults (noise, bias walk, drift) and no latency
        believed = H.believed_poses(hmds, times, seed=seed, latency_ms=0.0, position_noise_m=0.0,
                                    drift_heading_deg_per_min=0.0)
        heading.append(np.degrees(H.heading_rad(believed)))
        up = believed[:, :3, 1]
        tilt.append(np.degrees(np.arccos(np.clip(up[:, 1], -1, 1))))
    heading, tilt = np.array(heading), np.array(tilt)
    rms = np.sqrt(np.mean(heading ** 2, axis=0))
    at = {s: rms[np.searchsorted(seconds, s)] for s in (10, 60, 300, 600)}
    assert at[10] < at[60] < at[300] < at[600]
    assert at[600] > 10 * at[10]
    # tilt: bounded by gravity's correction, far below the heading error
    late_tilt = tilt[:, seconds > 60]
    assert late_tilt.max() < 0.5
    assert np.sqrt(np.mean(late_tilt ** 2)) < 0.1 * at[600]
    # the late tilt does not grow like the heading does
    first, last = np.sqrt(np.mean(tilt[:, (seconds > 60) & (seconds < 120)] ** 2)), \
        np.sqrt(np.mean(tilt[:, seconds > 540] ** 2))
    assert last < 5 * first


@pytest.mark.parametrize("kwargs, name", [
    ({"gyro_noise_dps": -1.0}, "gyro_noise_dps"),
    ({"gyro_bias_walk": float("nan")}, "gyro_bias_walk"),
    ({"position_noise_m": -0.001}, "position_noise_m"),
    ({"latency_ms": -5.0}, "latency_ms"),
    ({"drift_heading_deg_per_min": float("inf")}, "drift_heading_deg_per_min"),
    ({"tilt_correction_s": 0.0}, "tilt_correction_s"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
])
def test_believed_poses_reject_bad_parameters(kwargs, name):
    hmds, times = still(10)
    arguments = {"seed": 0, **kwargs}
    with pytest.raises(ValueError, match=name):
        H.believed_poses(hmds, times, **arguments)


def test_believed_poses_reject_bad_poses_and_times():
    hmds, times = still(10)
    with pytest.raises(ValueError, match="times_ns"):
        H.believed_poses(hmds, times / S, seed=0)
    with pytest.raises(ValueError, match="times_ns"):
        H.believed_poses(hmds, times[::-1].copy(), seed=0)
    with pytest.raises(ValueError, match="times_ns"):
        H.believed_poses(hmds, times[:5], seed=0)
    bad = hmds.copy()
    bad[3, :3, :3] *= 1.1
    with pytest.raises(ValueError, match="world_from_hmd_true"):
        H.believed_poses(bad, times, seed=0)
    with pytest.raises(ValueError, match="world_from_hmd_true"):
        H.believed_poses(hmds[0], times[:1], seed=0)
    with pytest.raises(TypeError):
        H.believed_poses(hmds, times)   # seed is required

