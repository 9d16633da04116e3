"""BVH export (mutualmocap.io.bvh_writer), read back by the project's own BVH parser."""

from __future__ import annotations

import numpy as np
import pytest

from mutualmocap.io.bvh_writer import _tree, write_bvh
from mutualmocap.skeleton import JOINTS
from mutualmocap.synth.bvh import load_bvh

RNG = np.random.default_rng(8)


def skeletons(frames: int, jitter_m: float = 0.0) -> np.ndarray:
    """People with fixed bone lengths and random bone directions (and lengths jittered by up to
    ``jitter_m``), moving about."""
    lengths = {bone: RNG.uniform(0.1, 0.45) for bone in _tree()}
    out = np.zeros((frames, len(JOINTS), 3))
    for f in range(frames):
        out[f, JOINTS.index("torso")] = [RNG.uniform(-2, 2), RNG.uniform(0.8, 1.2), RNG.uniform(-2, 2)]
        for parent, child in _tree():
            direction = RNG.normal(size=3)
            direction /= np.linalg.norm(direction)
            length = lengths[(parent, child)] + RNG.uniform(-jitter_m, jitter_m)
            out[f, JOINTS.index(child)] = out[f, JOINTS.index(parent)] + length * direction
    return out


def read_back(path) -> np.ndarray:
    motion = load_bvh(path, unit_m=0.01)
    positions = motion.joint_positions()
    names = list(motion.skeleton.names)
    return positions[:, [names.index(j) for j in JOINTS]]


def test_every_joint_reads_back_where_it_was(tmp_path):
    joints = skeletons(40)
    path = write_bvh(tmp_path / "person.bvh", joints, 30.0)
    back = read_back(path)
    assert back.shape == joints.shape
    assert np.abs(back - joints).max() < 1e-4  # micrometres: only the file's six decimals
    motion = load_bvh(path, unit_m=0.01)
    assert motion.frame_rate_hz == pytest.approx(30.0)


def test_with_bone_lengths_that_vary_the_error_stays_within_the_variation(tmp_path):
    # a tracker's bones vary by a few millimetres; the file keeps each bone's median, and a
    # joint is off by at most the summed variations along its chain (here under 1 cm)
    joints = skeletons(60, jitter_m=0.002)
    back = read_back(write_bvh(tmp_path / "p.bvh", joints, 60.0))
    assert np.abs(back - joints).max() < 0.01


def test_bad_input_is_named(tmp_path):
    with pytest.raises(ValueError, match=r"joints_in_world: expected \(F, 15, 3\)"):
        write_bvh(tmp_path / "x.bvh", np.zeros((3, 14, 3)), 30)
    with pytest.raises(ValueError, match="joints_in_world: expected finite"):
        write_bvh(tmp_path / "x.bvh", np.full((2, 15, 3), np.nan), 30)
    with pytest.raises(ValueError, match="frame_rate_hz"):
        write_bvh(tmp_path / "x.bvh", np.zeros((2, 15, 3)), 0)
    assert not (tmp_path / "x.bvh").exists()


def test_the_rest_pose_is_a_t_pose(tmp_path):
    motion = load_bvh(write_bvh(tmp_path / "p.bvh", skeletons(1), 30.0), unit_m=0.01)
    names, offsets = list(motion.skeleton.names), motion.skeleton.offsets_m
    up = lambda name: offsets[names.index(name)]  # noqa: E731
    assert up("neck")[1] > 0 and up("head")[1] > 0                      # spine and head up
    assert up("left_elbow")[0] > 0 and up("right_elbow")[0] < 0         # arms out, left at +X
    assert up("left_knee")[1] < 0 and up("right_foot")[1] < 0           # legs down
    assert "-0.000000" not in (tmp_path / "p.bvh").read_text()
