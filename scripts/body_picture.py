"""Draws docs/images/body-depth-labels-noise.png: what the body tracker will learn from.

A MakeHuman body posed by a CMU clip (or by the built-in conversation motion), standing in the
analytic room 2.4 m from an Xtion-like camera, rendered by the mesh renderer: the ideal depth,
the body-part labels, and the depth after the structured-light sensor model, side by side.

    python scripts/body_picture.py --body-assets ../shared/data/bodymodel/makehuman \\
        [--mocap ../shared/data/mocap/cmu/16_23.bvh] [--frame 120] [--out docs/images/...png]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import mutualmocap as mm
from mutualmocap.io.images import colourise_depth, write_rgb_png
from mutualmocap.parts import PARTS
from mutualmocap.synth import analytic
from mutualmocap.synth.bvh import load_bvh
from mutualmocap.synth.makehuman import load_makehuman
from mutualmocap.synth.mesh_renderer import STATIC_SCENE_ID, MeshRenderer
from mutualmocap.synth.procedural import conversation_motion
from mutualmocap.synth.room import scene_boxes_mesh
from mutualmocap.synth.sensor_noise import sensor_model


def label_colours() -> np.ndarray:
    """A fixed, distinct colour per part (golden-angle hues), black for the background."""
    colours = np.zeros((256, 3), np.uint8)
    for index in range(1, len(PARTS)):
        hue = (index * 0.618034) % 1.0
        r, g, b = (0.5 + 0.5 * np.cos(2 * np.pi * (hue + k / 3.0)) for k in range(3))
        colours[index] = np.round(255 * np.array([r, g, b]) * 0.85 + 25).astype(np.uint8)
    return colours


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--body-assets", required=True, type=Path, help="MakeHuman assets folder")
    parser.add_argument("--mocap", type=Path, help="a CMU BVH clip (default: built-in conversation)")
    parser.add_argument("--frame", type=int, default=120, help="frame of the clip (default 120)")
    parser.add_argument("--out", type=Path, default=Path("docs/images/body-depth-labels-noise.png"))
    parser.add_argument("--seed", type=int, default=0, help="sensor noise seed")
    args = parser.parse_args(argv)

    body = load_makehuman(args.body_assets)
    motion = load_bvh(args.mocap) if args.mocap else conversation_motion(6.0, seed=args.seed)
    frame = min(max(args.frame, 0), motion.frame_count - 1)
    vertices = body.pose(motion, frame, floor_m=0.0)
    # stand the body 2.4 m in front of the camera, facing it, wherever the clip walked to
    hips = vertices.mean(axis=0)
    vertices = vertices - np.array([hips[0], 0.0, hips[2]]) + np.array([0.0, 0.0, 2.4])

    profile = mm.sensor_profile("xtion-pro-live")
    K = profile.intrinsics
    world_from_camera = analytic.level_camera((0.0, 1.5, 0.0), pitch_rad=math.radians(13.0))
    camera_from_world = mm.invert_rigid(world_from_camera)
    room_vertices, room_triangles = scene_boxes_mesh(analytic.Scene().add(
        *[b for b in analytic.room_scene(3.0, seed=2).boxes]))
    renderer = MeshRenderer(K)
    renderer.draw(room_vertices, room_triangles, camera_from_mesh=camera_from_world,
                  object_id=STATIC_SCENE_ID)
    renderer.draw(vertices, body.faces, labels=body.part_labels,
                  camera_from_mesh=camera_from_world, object_id=1, cull_back_faces=True)
    rendered = renderer.read()
    noisy = sensor_model(profile.name).apply(rendered.depth_m, K, np.random.default_rng(args.seed))

    labels = label_colours()[np.where(rendered.object_ids == 1, rendered.labels, 0)]
    picture = np.concatenate([colourise_depth(rendered.depth_m, 0.5, 4.0), labels,
                              colourise_depth(noisy, 0.5, 4.0)], axis=1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_rgb_png(args.out, picture)
    print(f"wrote {args.out} ({picture.shape[1]}x{picture.shape[0]}): depth, part labels, "
          f"{profile.name} sensor model; {len(np.unique(rendered.labels[rendered.object_ids == 1]))} "
          "parts visible")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
