"""Labelled depth images of people for training and testing the body tracker (issue 4).

Each image is one person, rendered by :class:`~mutualmocap.synth.mesh_renderer.MeshRenderer`
standing on a floor, seen by a level camera (small pitch and roll, as a fixed sensor has, or
any roll and pitch for the augmentation experiment) at a realistic height and 1.5–3.5 m away,
with the sensor's noise model (:mod:`mutualmocap.synth.sensor_noise`). The person is then cut
out by the tracker's own :class:`~mutualmocap.tracking.segmentation.PersonSegmenter`, so a
classifier trains on exactly what it will be given. Half the images are mirrored (the image
flipped left to right, left and right labels and joints swapped).

Poses come from a :class:`PoseSource`: frames of CMU clips, blends of two frames of clips on
the same skeleton, random poses within the joint limits of :mod:`mutualmocap.synth.procedural`,
and conversation motion; every facing direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..camera import Intrinsics, sensor_profile
from ..geometry import (camera_pose, invert_rigid, quaternion_from_rotation, rotation_from_quaternion, rotation_y,
                        slerp, transform_points)
from ..parts import JOINT_SURFACE_PARTS, PART_INDEX, PARTS
from ..skeleton import JOINTS
from ..synth.motion import Motion
from .segmentation import PersonSegmenter

__all__ = ["LabelledImage", "PoseSource", "CameraRange", "render_labelled_images", "MIRRORED_PARTS",
           "MIRRORED_JOINTS", "joint_visibility", "load_clips"]

FLOOR_OBJECT_ID = 2
PERSON_OBJECT_ID = 1


def _swap_sides(names: Sequence[str]) -> np.ndarray:
    index = {n: i for i, n in enumerate(names)}
    out = []
    for name in names:
        if name.startswith("left_"):
            out.append(index["right_" + name[5:]])
        elif name.startswith("right_"):
            out.append(index["left_" + name[6:]])
        elif name.endswith("_left"):
            out.append(index[name[:-5] + "_right"])
        elif name.endswith("_right"):
            out.append(index[name[:-6] + "_left"])
        else:
            out.append(index[name])
    return np.array(out)


MIRRORED_PARTS = _swap_sides(PARTS)    # label -> the label of the same part on the other side
MIRRORED_JOINTS = _swap_sides(JOINTS)
# per joint, a lookup over labels: True for the parts that meet at the joint
_SURFACE_OF_JOINT = np.zeros((len(JOINTS), 256), bool)
for _j, _joint in enumerate(JOINTS):
    _SURFACE_OF_JOINT[_j, [PART_INDEX[p] for p in JOINT_SURFACE_PARTS[_joint]]] = True
del _j, _joint


@dataclass(frozen=True)
class LabelledImage:
    """depth_m: (H, W) float32, the segmented person (0 elsewhere). labels: (H, W) uint8 part
    labels on the person's pixels (0 elsewhere). joints: (15, 3) ground-truth joints in the
    camera frame, metres. visible: (15,) the joint's own surface is seen (:func:`joint_visibility`;
    a joint hidden behind the body is not visible).
    source: "clip", "blend" or "procedural"."""

    depth_m: np.ndarray
    labels: np.ndarray
    joints: np.ndarray
    visible: np.ndarray
    source: str
    full_depth_m: np.ndarray | None = None   # the whole sensor image, floor included (keep_full)


@dataclass(frozen=True)
class CameraRange:
    """Where the camera is: height above the floor, distance to the person, and how far from
    level it may be (uniform in ±pitch, ±roll unless ``exact``)."""

    height_m: tuple[float, float] = (0.9, 1.8)
    distance_m: tuple[float, float] = (1.5, 3.5)
    pitch_deg: float = 5.0
    roll_deg: float = 3.0
    exact: bool = False        # pitch and roll exactly ±pitch_deg, ±roll_deg (random sign)
    aim: bool = False          # look at the body's middle (0.9 m up) along a ray pitched down by
                               # the pitch, from the distance (the height follows; for pitch curves)


class PoseSource:
    """Poses drawn at random from clips, blends and procedural poses (see the module docstring).

    clips: CMU clips (:class:`Motion`); blend_share, procedural_share: the share of poses that
    are blends of two clip frames and procedural (random within the joint limits, or
    conversation); the rest are clip frames. Without clips every pose is procedural.
    """

    def __init__(self, clips: Sequence[Motion], *, blend_share: float = 0.25, procedural_share: float = 0.35,
                 seed: int = 0, procedural_count: int = 2000):
        from ..synth.procedural import conversation_motion, random_poses

        self.clips = list(clips)
        self.blend_share = blend_share if self.clips else 0.0
        self.procedural_share = procedural_share if self.clips else 1.0
        self.random = random_poses(procedural_count, seed=seed)
        self.talk = conversation_motion(procedural_count / 30.0, frame_rate_hz=30.0, seed=seed)

    def draw(self, rng: np.random.Generator) -> tuple[Motion, int, str]:
        """(motion, frame, what) for one pose."""
        r = rng.uniform()
        if r < self.procedural_share:
            motion = self.random if rng.uniform() < 0.5 else self.talk
            return motion, int(rng.integers(motion.frame_count)), "procedural"
        a = self.clips[int(rng.integers(len(self.clips)))]
        fa = int(rng.integers(a.frame_count))
        if r < self.procedural_share + self.blend_share:
            same = [c for c in self.clips if c.skeleton.names == a.skeleton.names]
            b = same[int(rng.integers(len(same)))]
            fb = int(rng.integers(b.frame_count))
            return _blend(a, fa, b, fb, float(rng.uniform(0.25, 0.75))), 0, "blend"
        return a, fa, "clip"


def _blend(a: Motion, fa: int, b: Motion, fb: int, t: float) -> Motion:
    """One frame between frame fa of a and frame fb of b: each joint's rotation by slerp, the
    root position linearly."""
    qa = quaternion_from_rotation(a.local_rotations[fa])
    qb = quaternion_from_rotation(b.local_rotations[fb])
    rotations = rotation_from_quaternion(slerp(qa, qb, t))
    root = (1 - t) * a.root_positions_m[fa] + t * b.root_positions_m[fb]
    return Motion(a.skeleton, a.frame_rate_hz, root[None], rotations[None])


def _floor_mesh(size_m: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    s = size_m / 2
    vertices = np.array([[-s, 0, -s], [s, 0, -s], [s, 0, s], [-s, 0, s]], np.float32)
    return vertices, np.array([[0, 2, 1], [0, 3, 2]], np.int32)


def render_labelled_images(count: int, *, seed: int, poses: PoseSource, bodies: Sequence,
                           sensor: str = "xtion-pro-live", cameras: CameraRange = CameraRange(),
                           mirror_share: float = 0.5, keep_full: bool = False,
                           progress=None) -> list[LabelledImage]:
    """``count`` labelled images, deterministic for ``seed``.

    bodies: body models (MakeHuman :class:`~mutualmocap.synth.makehuman.BodyModel` or
    :class:`~mutualmocap.synth.capsule_body.CapsuleBody`), one drawn per image; a capsule body
    only takes motions on its own skeleton's names, so capsule bodies get procedural poses.
    keep_full: also keep each whole sensor image (``full_depth_m``; for timing the tracker).
    progress: called with 1 after each image (a progress bar's update).
    Images where the segmenter finds no person (the body out of view) are drawn again.
    """
    from ..synth.capsule_body import CapsuleBody
    from ..synth.mesh_renderer import MeshRenderer
    from ..synth.sensor_noise import sensor_model

    profile = sensor_profile(sensor)
    K = profile.intrinsics
    noise = sensor_model(sensor)
    renderer = MeshRenderer(K)
    segmenter = PersonSegmenter(K)
    floor_vertices, floor_faces = _floor_mesh()
    rng = np.random.default_rng(seed)
    out: list[LabelledImage] = []
    tries = 0
    while len(out) < count:
        tries += 1
        if tries > 20 * count + 100:
            raise RuntimeError("render_labelled_images: the cameras see too few people; check cameras")
        body = bodies[int(rng.integers(len(bodies)))]
        if isinstance(body, CapsuleBody):
            motion = poses.random if rng.uniform() < 0.5 else poses.talk
            frame, what = int(rng.integers(motion.frame_count)), "procedural"
        else:
            motion, frame, what = poses.draw(rng)
        vertices = body.pose(motion, frame)
        joints = (motion.tracker_joints()[frame] if isinstance(body, CapsuleBody)
                  else body.tracker_joints(motion, frame))
        # Stand the person at the origin, lowest point on the floor, facing anywhere.
        centre = np.array([vertices[:, 0].mean(), vertices[:, 1].min(), vertices[:, 2].mean()])
        turn = rotation_y(rng.uniform(0, 2 * math.pi))[:3, :3]
        vertices = (vertices - centre) @ turn.T
        joints = (joints - centre) @ turn.T
        # The camera: level but for a little pitch and roll, at a height, looking at the person
        # from a distance, the person anywhere across the image.
        distance = rng.uniform(*cameras.distance_m)
        bearing = rng.uniform(-0.8, 0.8) * math.atan2(K.width / 2, K.fx)
        if cameras.exact:
            pitch = math.radians(cameras.pitch_deg) * (1.0 if cameras.aim else rng.choice((-1.0, 1.0)))
            roll = math.radians(cameras.roll_deg) * rng.choice((-1.0, 1.0))
        else:
            pitch = math.radians(rng.uniform(-cameras.pitch_deg, cameras.pitch_deg))
            roll = math.radians(rng.uniform(-cameras.roll_deg, cameras.roll_deg))
        if cameras.aim:
            pitch = abs(pitch)
            along = distance * math.cos(pitch)
            height = 0.9 + distance * math.sin(pitch)
        else:
            along = distance
            height = rng.uniform(*cameras.height_m)
        position = (-along * math.sin(bearing), height, -along * math.cos(bearing))
        # A positive pitch looks down (camera_pose: the optical axis turns towards -Y).
        world_from_camera = camera_pose(position, pitch_rad=pitch, roll_rad=roll)
        camera_from_world = invert_rigid(world_from_camera)
        renderer.clear()
        renderer.draw(floor_vertices, floor_faces, camera_from_mesh=camera_from_world, object_id=FLOOR_OBJECT_ID)
        renderer.draw(np.ascontiguousarray(vertices, np.float32), body.faces, labels=body.part_labels,
                      camera_from_mesh=camera_from_world, object_id=PERSON_OBJECT_ID, cull_back_faces=True)
        ideal = renderer.read()
        depth = noise.apply(ideal.depth_m, K, rng)
        person = (ideal.object_ids == PERSON_OBJECT_ID) & (depth > 0)
        if person.sum() < 200:
            continue
        labels_image, segments = segmenter.segment(depth)
        if not segments:
            continue
        # The segment that holds most of the person.
        ids = labels_image[person]
        best = int(np.bincount(ids, minlength=256)[1:].argmax()) + 1
        if not (ids == best).any():
            continue
        mask = labels_image == best
        part_labels = np.where(mask & person, ideal.labels, 0).astype(np.uint8)
        cut = np.where(mask, depth, 0.0).astype(np.float32)
        joints_camera = transform_points(camera_from_world, joints)
        visible, _ = joint_visibility(joints_camera, K, part_labels)
        full = depth
        if rng.uniform() < mirror_share:
            cut, part_labels, joints_camera, visible = _mirror(cut, part_labels, joints_camera, visible, K)
            full = np.ascontiguousarray(depth[:, ::-1])
        out.append(LabelledImage(cut, part_labels, joints_camera, visible, what, full if keep_full else None))
        if progress is not None:
            progress(1)
    return out


def joint_visibility(joints_camera: np.ndarray, K: Intrinsics, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(seen, on_body), each (15,) bool, for joints in the camera frame over an image's part
    labels. on_body: the joint projects onto one of the person's pixels (within 2 px). seen: the
    pixels there (within 2 px) include a part that meets at the joint
    (:data:`~mutualmocap.parts.JOINT_SURFACE_PARTS`), so the joint's own surface is what the
    camera sees; a joint on the body but not seen is hidden behind the body (a hand behind the
    back projects onto the torso)."""
    seen = np.zeros(len(joints_camera), bool)
    on_body = np.zeros(len(joints_camera), bool)
    for j, point in enumerate(joints_camera):
        if point[2] <= 0.05:
            continue
        u, v = K.project(point[None])[0]
        x, y = int(round(u)), int(round(v))
        x0, x1, y0, y1 = max(x - 2, 0), min(x + 3, K.width), max(y - 2, 0), min(y + 3, K.height)
        if x0 >= x1 or y0 >= y1:
            continue
        window = labels[y0:y1, x0:x1]
        on_body[j] = bool((window > 0).any())
        seen[j] = bool(_SURFACE_OF_JOINT[j][window].any())
    return seen, on_body


def _mirror(depth, labels, joints, visible, K: Intrinsics):
    """The image flipped left to right: the image of the mirrored person (for a principal point
    off the centre the pixel columns shift by 2cx - (W - 1), which the joints absorb)."""
    flipped_depth = np.ascontiguousarray(depth[:, ::-1])
    flipped_labels = np.ascontiguousarray(MIRRORED_PARTS[labels[:, ::-1]].astype(np.uint8))
    mirrored = joints[MIRRORED_JOINTS].copy()
    # pixel u -> W - 1 - u; x = (u - cx) z / fx, so x' = (W - 1 - u - cx) z / fx
    mirrored[:, 0] = ((K.width - 1 - 2 * K.cx) * mirrored[:, 2] / K.fx) - mirrored[:, 0]
    return flipped_depth, flipped_labels, mirrored, visible[MIRRORED_JOINTS]


def load_clips(mocap_dirs: Sequence[Path | str], rate_hz: float = 30.0,
               exclude: Sequence[str] = ()) -> dict[str, Motion]:
    """The BVH clips in the folders (their file stems not in ``exclude``), resampled to
    ``rate_hz``, by stem."""
    from ..synth.bvh import load_bvh

    clips = {}
    for folder in mocap_dirs:
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(f"mocap: expected a folder of BVH clips, {folder} is not a folder")
        for path in sorted(folder.glob("*.bvh")):
            if path.stem not in exclude:
                clips[path.stem] = load_bvh(path, skip_reference_frame=True).resample(rate_hz)
    return clips
