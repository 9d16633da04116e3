"""Speed of the synthetic world (issue 3's targets), against a peer where one exists; JSON out.

Times, on one thread, for an Xtion-like 320×240 camera 2.4 m from a person in the analytic
room (docs/synthetic-world.md):

- ``skin``: posing the body for one frame (MakeHuman linear blend skinning when the assets are
  given with ``--body-assets``, else the capsule body);
- ``render``: room + body into depth, labels and ids (ours: ``MeshRenderer``, back faces of the
  closed body culled; peer: OpenCV 5's ``cv2.triangleRasterizeDepth`` on the same triangles,
  depth only, culling off as the room needs);
- ``sensor``: the Xtion structured-light model;
- ``frame``: the three together, the figure of the issue's target (≥ 300 frames/s);
- ``scenario``: ``mutualmocap synth face-to-face`` for 10 s at 60 Hz, two users (target < 20 s).

    python benchmarks/bench_synth.py [--body-assets ../shared/data/bodymodel/makehuman]
        [--frames 200] [--out bench.json] [--skip-scenario]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # numpy's BLAS threads would take a core

import numpy as np  # noqa: E402

import mutualmocap as mm  # noqa: E402
from mutualmocap.synth import analytic  # noqa: E402
from mutualmocap.synth.capsule_body import CapsuleBody  # noqa: E402
from mutualmocap.synth.mesh_renderer import STATIC_SCENE_ID, MeshRenderer  # noqa: E402
from mutualmocap.synth.procedural import conversation_motion  # noqa: E402
from mutualmocap.synth.room import scene_boxes_mesh  # noqa: E402
from mutualmocap.synth.scenarios import build_scenario, write_scenario  # noqa: E402
from mutualmocap.synth.sensor_noise import sensor_model  # noqa: E402


def median_ms(samples: list[int]) -> dict:
    ms = np.array(samples) / 1e6
    return {"median_ms": round(float(np.median(ms)), 4), "p10_ms": round(float(np.percentile(ms, 10)), 4),
            "p90_ms": round(float(np.percentile(ms, 90)), 4), "frames": len(samples)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--body-assets", type=Path, help="MakeHuman assets (default: capsule body)")
    parser.add_argument("--frames", type=int, default=200, help="timed frames per step (default 200)")
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    parser.add_argument("--skip-scenario", action="store_true", help="do not time the 10 s scenario")
    args = parser.parse_args(argv)

    motion = conversation_motion(max(args.frames / 60.0, 2.0) + 1.0, seed=1, facing_rad=math.pi,
                                 position_m=(0.0, 0.0, 2.4))
    if args.body_assets is not None:
        from mutualmocap.synth.makehuman import load_makehuman

        body, body_name = load_makehuman(args.body_assets), "makehuman"
        pose = lambda frame: body.pose(motion, frame)  # noqa: E731
    else:
        body, body_name = CapsuleBody(motion.skeleton), "capsule"
        pose = lambda frame: body.pose(motion, frame)  # noqa: E731
    K = mm.sensor_profile("xtion-pro-live").intrinsics
    world_from_camera = analytic.level_camera((0.0, 1.5, 0.0), pitch_rad=math.radians(13.0))
    camera_from_world = mm.invert_rigid(world_from_camera)
    room_vertices, room_triangles = scene_boxes_mesh(analytic.Scene().add(*analytic.room_scene(2.4).boxes))
    renderer = MeshRenderer(K)
    model = sensor_model("xtion-pro-live")

    def render(vertices):
        renderer.clear()
        renderer.draw(room_vertices, room_triangles, camera_from_mesh=camera_from_world, object_id=STATIC_SCENE_ID)
        renderer.draw(vertices, body.faces, labels=body.part_labels, camera_from_mesh=camera_from_world, object_id=1,
                      cull_back_faces=True)
        return renderer.read()

    steps = {"skin": [], "render": [], "sensor": [], "frame": []}
    rng = np.random.default_rng(0)
    for frame in range(10):  # warm-up
        model.apply(render(pose(frame)).depth_m, K, rng)
    for frame in range(args.frames):
        t0 = time.perf_counter_ns()
        vertices = pose(frame % motion.frame_count)
        t1 = time.perf_counter_ns()
        image = render(vertices)
        t2 = time.perf_counter_ns()
        model.apply(image.depth_m, K, rng)
        t3 = time.perf_counter_ns()
        steps["skin"].append(t1 - t0)
        steps["render"].append(t2 - t1)
        steps["sensor"].append(t3 - t2)
        steps["frame"].append(t3 - t0)
    timings = {name: median_ms(samples) for name, samples in steps.items()}

    # the peer for the render step: OpenCV 5's rasteriser on the same triangles (depth only)
    peers, skipped = {}, {}
    try:
        import cv2
    except ImportError:
        cv2 = None
        skipped["cv2_triangleRasterizeDepth"] = "opencv-python-headless is not installed (pip install '.[bench]')"
    if cv2 is not None and hasattr(cv2, "triangleRasterizeDepth"):
        cv2.setNumThreads(1)
        vertices = pose(0)
        all_vertices = np.concatenate([room_vertices, vertices]).astype(np.float32)
        all_triangles = np.concatenate([room_triangles, body.faces + len(room_vertices)]).astype(np.int32)
        gl_from_cv = np.diag([1.0, -1.0, -1.0, 1.0])
        world2cam = np.ascontiguousarray(gl_from_cv @ camera_from_world)
        settings = cv2.TriangleRasterizeSettings()
        settings.setCullingMode(cv2.RASTERIZE_CULLING_NONE)
        settings.setShadingType(cv2.RASTERIZE_SHADING_FLAT)
        settings.setGlCompatibleMode(cv2.RASTERIZE_COMPAT_DISABLED)
        fov_y = 2.0 * math.atan(K.height / 2.0 / K.fy)
        zbuf = np.empty((K.height, K.width), np.float32)
        samples = []
        for i in range(args.frames + 5):
            t0 = time.perf_counter_ns()
            zbuf.fill(100.0)
            cv2.triangleRasterizeDepth(all_vertices, all_triangles, zbuf, world2cam, fov_y, 0.05, 100.0, settings)
            if i >= 5:
                samples.append(time.perf_counter_ns() - t0)
        peers["cv2_triangleRasterizeDepth"] = median_ms(samples)
        note = ("depth only; its camera needs fx == fy: the Xtion profile's differ by 0.4 %, so its "
                "image is that much off; the same triangles, room and body")
        peers["cv2_triangleRasterizeDepth"]["note"] = note

    report = {
        "benchmark": "bench_synth",
        "body": body_name,
        "vertices": int(body.vertex_count if hasattr(body, "vertex_count") else len(vertices)),
        "triangles": int(len(body.faces) + len(room_triangles)),
        "camera": "xtion-pro-live 320x240",
        "timings": timings,
        "peers": peers,
        "ratios": {name: round(peer["median_ms"] / timings["render"]["median_ms"], 2) for name, peer in peers.items()},
        "skipped": skipped,
    }
    if not args.skip_scenario:
        with tempfile.TemporaryDirectory() as folder:
            scenario = build_scenario("face-to-face", seconds=10.0, seed=0, body_assets=args.body_assets)
            t0 = time.perf_counter()
            write_scenario(scenario, folder, seed=0)
            seconds = time.perf_counter() - t0
        report["scenario_face_to_face_10s_60hz_s"] = round(seconds, 2)
    fps = 1000.0 / timings["frame"]["median_ms"]
    report["targets"] = {
        "frame_fps_one_thread": {"target": 300, "measured": round(fps, 1), "met": bool(fps >= 300),
                                 "unit": "frames/s, at least"},
    }
    if "scenario_face_to_face_10s_60hz_s" in report:
        s = report["scenario_face_to_face_10s_60hz_s"]
        report["targets"]["scenario_face_to_face_10s_60hz"] = {"target": 20, "measured": s, "met": bool(s < 20),
                                                               "unit": "s, under"}
    text = json.dumps(report, indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
