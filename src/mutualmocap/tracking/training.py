"""Training the body tracker's model (``mutualmocap train``; docs/model-card.md).

1. Bodies: varied MakeHuman bodies (``body_assets``; gender, age, muscle, weight, height
   1.5–1.95 m, clothing, hair, some skirts) and one procedural capsule body; capsules only
   without MakeHuman.
2. Poses (:class:`~.labelled_images.PoseSource`): the CMU clips in ``mocap_dirs`` except the
   held-out test clips (:data:`TEST_CLIPS`), blends of two clip frames, random poses within
   the joint limits and conversation motion; every facing direction; half mirrored.
3. Images: :func:`~.labelled_images.render_labelled_images` at the sensor's resolution, with
   its noise model, cut out by the tracker's segmenter.
4. The forest (C++, multi-threaded, deterministic for the seed), then the per-joint push-back:
   the median, over visible joints of separate validation images, of how far the true joint
   lies behind the mean-shift mode along the viewing ray.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .. import _core
from ..parts import PARTS
from ..skeleton import JOINTS
from .labelled_images import CameraRange, LabelledImage, PoseSource, load_clips, render_labelled_images
from .model import DEFAULT_PROPOSAL, TrackerModel

__all__ = ["TEST_CLIPS", "test_images", "ForestSettings", "make_bodies", "train_model", "learn_push_back"]

# CMU clips never used in training: the tracker's accuracy is measured on them.
TEST_CLIPS = ("16_27", "143_05", "131_03")


@dataclass(frozen=True)
class ForestSettings:
    """Forest hyper-parameters (docs/model-card.md says why these)."""

    trees: int = 3
    max_depth: int = 20
    pixels_per_image: int = 500
    candidate_features: int = 100
    candidate_thresholds: int = 10
    min_samples: int = 40
    max_offset_px_m: float = 65.0


def make_bodies(body_assets, seed: int, count: int = 8) -> list:
    """``count`` MakeHuman bodies of varied shape and a capsule body (capsules only when
    ``body_assets`` is None)."""
    from ..synth.capsule_body import CapsuleBody
    from ..synth.procedural import builtin_skeleton

    capsule = CapsuleBody(builtin_skeleton())
    if body_assets is None:
        return [capsule]
    from ..synth.makehuman import BodyShape, load_makehuman

    rng = np.random.default_rng(seed)
    bodies = []
    for _ in range(count):
        gender = float(rng.uniform())
        shape = BodyShape(gender=gender, age=float(rng.uniform(0.5, 0.75)), muscle=float(rng.uniform(0.2, 0.8)),
                          weight=float(rng.uniform(0.2, 0.8)), height_m=float(rng.uniform(1.5, 1.95)),
                          clothing_m=float(rng.uniform(0.0, 0.015)), hair_m=float(rng.uniform(0.0, 0.04)),
                          skirt=bool(gender < 0.5 and rng.uniform() < 0.4))
        bodies.append(load_makehuman(body_assets, shape=shape))
    return bodies + [capsule]


def learn_push_back(forest, images: Sequence[LabelledImage], intrinsics, proposal: dict) -> list[float]:
    """Per joint, the median distance (metres, along the viewing ray) from the mean-shift mode
    to the true joint, over visible joints whose mode is within 0.3 m (0 where none)."""
    from .body_tracker import BodyTracker  # the proposer set-up lives there

    model = TrackerModel(forest, [0.0] * len(JOINTS), proposal)
    tracker = BodyTracker(model, smoothing=False)
    behind: list[list[float]] = [[] for _ in JOINTS]
    for image in images:
        _, found = tracker.propose(image.depth_m, intrinsics)
        if len(found) != 1:
            continue
        _, joints, _ = found[0]
        for j in range(len(JOINTS)):
            if not image.visible[j] or not np.isfinite(joints[j]).all():
                continue
            if np.linalg.norm(joints[j] - image.joints[j]) > 0.3:
                continue
            behind[j].append(float(np.linalg.norm(image.joints[j]) - np.linalg.norm(joints[j])))
    return [round(float(np.median(b)), 4) if b else 0.0 for b in behind]


def train_model(*, mocap_dirs: Sequence[Path], body_assets: Path | None, images: int, seed: int,
                settings: ForestSettings = ForestSettings(), cameras: CameraRange = CameraRange(),
                sensor: str = "xtion-pro-live", threads: int = 2, validation_images: int = 300,
                progress: Callable[[str, int, int], None] | None = None,
                log: Callable[[str], None] = lambda line: None) -> TrackerModel:
    """A tracker model trained as the module docstring says; ``progress(stage, done, total)``."""
    from ..camera import sensor_profile

    start = time.perf_counter()
    clips = load_clips(mocap_dirs, exclude=TEST_CLIPS)
    bodies = make_bodies(body_assets, seed)
    poses = PoseSource(list(clips.values()), seed=seed)
    log(f"{len(clips)} training clips, {len(bodies)} bodies")

    def bar(stage, total):
        done = [0]

        def step(n):
            done[0] += n
            if progress is not None:
                progress(stage, done[0], total)
        return step

    train = render_labelled_images(images, seed=seed, poses=poses, bodies=bodies, sensor=sensor, cameras=cameras,
                                   progress=bar("rendering training images", images))
    rendered = time.perf_counter()
    log(f"rendered {images} training images in {rendered - start:.0f} s; training the forest "
        f"({settings.trees} trees, depth {settings.max_depth}, {threads} threads)")
    forest = _core.BodyPartForest.train(
        [im.depth_m for im in train], [im.labels for im in train], len(PARTS), settings.pixels_per_image,
        settings.trees, settings.max_depth, settings.candidate_features, settings.candidate_thresholds,
        settings.min_samples, settings.max_offset_px_m, seed, threads)
    trained = time.perf_counter()
    del train
    log(f"trained in {trained - rendered:.0f} s: {forest.node_count} nodes")
    validation = render_labelled_images(validation_images, seed=seed + 1_000_003, poses=poses, bodies=bodies,
                                        sensor=sensor, cameras=cameras,
                                        progress=bar("learning the push-back", validation_images))
    proposal = dict(DEFAULT_PROPOSAL)
    push_back = learn_push_back(forest, validation, sensor_profile(sensor).intrinsics, proposal)
    log(f"push-back per joint (m): {dict(zip(JOINTS, push_back))}")
    training = {
        "images": images, "validation_images": validation_images, "seed": seed, "sensor": sensor,
        "threads": threads, "forest": asdict(settings), "cameras": asdict(cameras),
        "mocap_clips": sorted(clips),
        "mocap_dirs": [Path(d).name for d in mocap_dirs], "held_out_clips": list(TEST_CLIPS),
        "body_assets": Path(body_assets).name if body_assets is not None else None,
        "bodies": len(bodies), "seconds": round(time.perf_counter() - start, 1),
    }
    return TrackerModel(forest, push_back, proposal, training)


def test_images(count: int, *, mocap_dirs: Sequence[Path], body_assets: Path | None, seed: int = 7,
                cameras: CameraRange = CameraRange(pitch_deg=0.0, roll_deg=0.0), sensor: str = "xtion-pro-live",
                keep_full: bool = False, progress=None) -> list[LabelledImage]:
    """Images of the held-out clips only (:data:`TEST_CLIPS`; procedural poses when none of
    them is found), on bodies of other shapes than training's, a level camera by default."""
    clips = load_clips(mocap_dirs)
    held_out = [clip for name, clip in clips.items() if name in TEST_CLIPS]
    poses = PoseSource(held_out, blend_share=0.0, procedural_share=0.0, seed=seed)
    bodies = make_bodies(body_assets, seed + 12345)
    if body_assets is not None:
        bodies = bodies[:-1]  # MakeHuman bodies only: CMU clips do not fit the capsule body
    return render_labelled_images(count, seed=seed, poses=poses, bodies=bodies, sensor=sensor, cameras=cameras,
                                  keep_full=keep_full, progress=progress)
