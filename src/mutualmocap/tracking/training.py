"""Training the body tracker's model (``mutualmocap train``; docs/model-card.md).

1. Bodies: varied MakeHuman bodies (``body_assets``; gender, age, muscle, weight, height
   1.5–1.95 m, clothing, hair, some skirts) and one procedural capsule body; capsules only
   without MakeHuman.
2. Poses (:class:`~.labelled_images.PoseSource`): the CMU clips in ``mocap_dirs`` except the
   held-out test clips (:data:`TEST_CLIPS`), blends of two clip frames, random poses within
   the joint limits and conversation motion; every facing direction; half mirrored.
3. Images: :func:`~.labelled_images.render_labelled_images` at the sensor's resolution, with
   its noise model, cut out by the tracker's segmenter.
4. The forest (C++, multi-threaded, deterministic for the seed), then per joint the mean-shift
   bandwidth, the push-back (how far the true joint lies behind the mean-shift mode along
   the viewing ray) and the vertical offset (how far below it, the image being level), learned
   on separate validation images (:func:`learn_proposal`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .. import _core
from ..parts import PARTS
from ..skeleton import BONES, JOINTS
from .labelled_images import CameraRange, LabelledImage, PoseSource, load_clips, render_labelled_images
from .model import DEFAULT_PROPOSAL, TrackerModel

__all__ = ["TEST_CLIPS", "BANDWIDTHS_M", "ForestSettings", "learn_bone_ratios", "learn_head_facing", "learn_proposal",
           "learn_proposal_for", "make_bodies", "held_out_images", "train_model"]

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
    min_samples: int = 60
    max_offset_px_m: float = 100.0
    balance_classes: bool = True     # each image's pixels drawn evenly across its parts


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


BANDWIDTHS_M = (0.04, 0.06, 0.1, 0.15, 0.25)


def learn_proposal(forest, images: Sequence[LabelledImage], intrinsics, proposal: dict,
                   bandwidths_m: Sequence[float] = BANDWIDTHS_M) -> tuple[list[float], list[float], list[float]]:
    """Per joint, the mean-shift bandwidth, the push-back and the vertical offset, learned on
    validation images.

    For each candidate bandwidth the proposals are made without push-back; a joint's push-back
    for that bandwidth is the median distance along the viewing ray from the mode to the true
    joint, over visible joints whose mode is within 0.3 m, and its vertical offset the median
    of the true joint's y less the pushed-back mode's over the same joints (the image is level,
    so y is the vertical: a joint whose part region's surface centre lies above or below it,
    such as the neck, is moved by this). The bandwidth kept is the one whose moved proposals
    have the lowest mean error (each error capped at 0.3 m, so that a left/right swap counts as
    a miss, not as its size). Returns (bandwidth_m, push_back_m, vertical_offset_m)."""
    from .body_tracker import BodyTracker  # the proposer set-up lives there

    joints_n = len(JOINTS)
    best_error = np.full(joints_n, np.inf)
    bandwidth = [float(bandwidths_m[0])] * joints_n
    push_back = [0.0] * joints_n
    vertical = [0.0] * joints_n
    for b in bandwidths_m:
        model = TrackerModel(forest, [0.0] * joints_n, [float(b)] * joints_n, proposal)
        tracker = BodyTracker(model, smoothing=False)
        modes: list[list[np.ndarray]] = [[] for _ in JOINTS]
        truths: list[list[np.ndarray]] = [[] for _ in JOINTS]
        for image in images:
            _, found = tracker.propose(image.depth_m, intrinsics)
            if len(found) != 1:
                continue
            _, joints, _ = found[0]
            for j in range(joints_n):
                if image.visible[j] and np.isfinite(joints[j]).all():
                    modes[j].append(joints[j])
                    truths[j].append(image.joints[j])
        for j in range(joints_n):
            if not modes[j]:
                continue
            mode, truth = np.array(modes[j]), np.array(truths[j])
            near = np.linalg.norm(mode - truth, axis=1) <= 0.3
            behind = np.linalg.norm(truth, axis=1) - np.linalg.norm(mode, axis=1)
            push = float(np.clip(np.median(behind[near]), -0.5, 0.5)) if near.any() else 0.0
            pushed = mode * (1.0 + push / np.linalg.norm(mode, axis=1))[:, None]
            drop = float(np.clip(np.median((truth - pushed)[near, 1]), -0.5, 0.5)) if near.any() else 0.0
            pushed[:, 1] += drop
            error = float(np.minimum(np.linalg.norm(pushed - truth, axis=1), 0.3).mean())
            if error < best_error[j]:
                best_error[j] = error
                bandwidth[j] = float(b)
                push_back[j] = round(push, 4)
                vertical[j] = round(drop, 4)
    return bandwidth, push_back, vertical


def learn_head_facing(model: TrackerModel, images: Sequence[LabelledImage], intrinsics) -> float:
    """The head's push along its ray per unit of facing (``TrackerModel.head_facing_push_m``):
    on validation images, with the model's proposals (its own head facing push left out), the
    slope of the head's remaining depth error along its ray against the person's facing cosine
    from the proposed shoulders (least squares), over heads whose proposal is within 0.3 m of
    the truth. Metres, within ±0.1."""
    from dataclasses import replace

    from .body_tracker import BodyTracker, facing_cosine

    tracker = BodyTracker(replace(model, head_facing_push_m=0.0), smoothing=False)
    head = JOINTS.index("head")
    cosines, errors = [], []
    for image in images:
        _, found = tracker.propose(image.depth_m, intrinsics)
        if len(found) != 1 or not image.visible[head]:
            continue
        _, joints, _ = found[0]
        cosine = facing_cosine(joints)
        if cosine is None or not np.isfinite(joints[head]).all():
            continue
        miss = image.joints[head] - joints[head]
        if np.linalg.norm(miss) > 0.3:
            continue
        cosines.append(cosine)
        errors.append(float(miss @ joints[head]) / float(np.linalg.norm(joints[head])))  # > 0: the truth is beyond
    if len(cosines) < 20:
        return 0.0
    c, e = np.array(cosines), np.array(errors)
    spread = float(np.sum((c - c.mean()) ** 2))
    slope = float(np.sum((c - c.mean()) * (e - e.mean())) / spread) if spread > 0 else 0.0
    return round(float(np.clip(slope, -0.1, 0.1)), 4)


def learn_bone_ratios(images: Sequence[LabelledImage]) -> list[float]:
    """Each bone's typical length over the trunk's (neck to the middle of the hips): the median
    over the validation images' true skeletons (``TrackerModel.bone_ratios``)."""
    from .body_tracker import trunk_length

    ratios = []
    for image in images:
        trunk = trunk_length(image.joints)
        if trunk is None or trunk < 0.1:
            continue
        ratios.append([np.linalg.norm(image.joints[JOINTS.index(b)] - image.joints[JOINTS.index(a)]) / trunk
                       for a, b in BONES])
    if not ratios:
        return []
    return [round(float(np.clip(v, 0.02, 3.0)), 4) for v in np.median(np.array(ratios), axis=0)]


def learn_proposal_for(forest, *, mocap_dirs: Sequence[Path], body_assets: Path | None, seed: int,
                       cameras: CameraRange = CameraRange(), sensor: str = "xtion-pro-live",
                       validation_images: int = 300, progress=None) -> TrackerModel:
    """The model of ``forest`` with its joint proposals learned (:func:`learn_proposal`, then
    :func:`learn_head_facing` and :func:`learn_bone_ratios`) on the validation images that :func:`train_model` renders for
    ``seed`` (the same clips and bodies, another image seed)."""
    from ..camera import sensor_profile

    clips = load_clips(mocap_dirs, exclude=TEST_CLIPS)
    poses = PoseSource(list(clips.values()), seed=seed)
    bodies = make_bodies(body_assets, seed)
    validation = render_labelled_images(validation_images, seed=seed + 1_000_003, poses=poses, bodies=bodies,
                                        sensor=sensor, cameras=cameras, progress=progress)
    K = sensor_profile(sensor).intrinsics
    bandwidth, push_back, vertical = learn_proposal(forest, validation, K, dict(DEFAULT_PROPOSAL))
    model = TrackerModel(forest, push_back, bandwidth, dict(DEFAULT_PROPOSAL), {}, vertical)
    model.head_facing_push_m = learn_head_facing(model, validation, K)
    model.bone_ratios = learn_bone_ratios(validation)
    return model


def train_model(*, mocap_dirs: Sequence[Path], body_assets: Path | None, images: int, seed: int,
                settings: ForestSettings = ForestSettings(), cameras: CameraRange = CameraRange(),
                sensor: str = "xtion-pro-live", threads: int = 2, validation_images: int = 300,
                progress: Callable[[str, int, int], None] | None = None,
                log: Callable[[str], None] = lambda line: None, checkpoint: Path | None = None) -> TrackerModel:
    """A tracker model trained as the module docstring says; ``progress(stage, done, total)``.
    checkpoint: where to write the forest (its own format) as soon as it is trained, so that a
    failure in the last stage does not lose the long part."""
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
        settings.min_samples, settings.max_offset_px_m, seed, threads, settings.balance_classes)
    trained = time.perf_counter()
    del train
    log(f"trained in {trained - rendered:.0f} s: {forest.node_count} nodes")
    if checkpoint is not None:
        from ..io.atomic import atomic_file

        with atomic_file(checkpoint) as f:
            f.write(forest.serialize())
        log(f"forest saved to {checkpoint}")
    model = learn_proposal_for(
        forest, mocap_dirs=mocap_dirs, body_assets=body_assets, seed=seed, cameras=cameras, sensor=sensor,
        validation_images=validation_images, progress=bar("learning the joint proposals", validation_images))
    log("bandwidth per joint (m): " + ", ".join(f"{j} {b}" for j, b in zip(JOINTS, model.bandwidth_m)))
    log("push-back per joint (m): " + ", ".join(f"{j} {p}" for j, p in zip(JOINTS, model.push_back_m)))
    log("vertical offset per joint (m): " + ", ".join(f"{j} {v}" for j, v in zip(JOINTS, model.vertical_offset_m)))
    log(f"head push per unit of facing (m): {model.head_facing_push_m}")
    log("bone length over the trunk's: " + ", ".join(f"{a}-{b} {r}" for (a, b), r in zip(BONES, model.bone_ratios)))
    training = {
        "images": images, "validation_images": validation_images, "seed": seed, "sensor": sensor,
        "threads": threads, "forest": asdict(settings), "cameras": asdict(cameras),
        "mocap_clips": sorted(clips),
        "mocap_dirs": [Path(d).name for d in mocap_dirs], "held_out_clips": list(TEST_CLIPS),
        "body_assets": Path(body_assets).name if body_assets is not None else None,
        "bodies": len(bodies), "seconds": round(time.perf_counter() - start, 1),
    }
    model.training = training
    return model


def held_out_images(count: int, *, mocap_dirs: Sequence[Path], body_assets: Path | None, seed: int = 7,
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
