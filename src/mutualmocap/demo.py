"""``mutualmocap demo``: the paper's three conditions on a synthetic tilted-headset frame.

What it shows today (body tracking and the session are later issues): a headset camera with the
paper's roll and pitch sees a room with a standing person; the frame is corrected to a level Base
camera as ``naive`` (no correction), ``transform`` (splatting) and ``transform+fill`` (mesh hole
filling); each result is compared with the true view of a level camera at the Base pose, ray cast
from the same scene, and timed.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from .camera import sensor_profile
from .correction import DepthCorrector, base_pose
from .geometry import camera_pose
from .io import colourise_depth, write_rgb_png
from .synth import render, room_scene

__all__ = ["run_demo", "AGREEMENT_TOLERANCE_M"]

#: A pixel agrees with the true level view if both have depth within this distance.
AGREEMENT_TOLERANCE_M = 0.02

CONDITIONS = ("naive", "transform", "transform+fill")


def run_demo(out: Path, sensor: str = "xtion-pro-live", roll_deg: float = 20.0, pitch_deg: float = 10.0,
             frames: int = 100) -> dict:
    """Run the demo, write ``out``/{conditions.png, summary.json}, print a table; return the summary."""
    if frames < 1:
        raise ValueError(f"--frames: expected at least 1, got {frames}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    K = sensor_profile(sensor).intrinsics
    _progress("rendering the scene")
    scene = room_scene(person_distance_m=2.5)
    world_from_camera = camera_pose((0.0, 1.6, 0.0), pitch_rad=math.radians(pitch_deg), roll_rad=math.radians(roll_deg))
    world_from_base = base_pose("level", world_from_camera)
    raw_depth, raw_rgb = render(scene, K, world_from_camera)
    true_depth, _ = render(scene, K, world_from_base)

    results = {}
    images = {"naive": raw_depth}
    correctors = {"transform": DepthCorrector(K, fill="splat"), "transform+fill": DepthCorrector(K, fill="mesh")}
    for condition in CONDITIONS:
        _progress(f"timing {condition}")
        if condition == "naive":
            elapsed = [0.0]
            image = raw_depth
        else:
            corrector = correctors[condition]
            buffer = np.empty(K.shape, np.float32)
            for _ in range(5):
                corrector.correct(raw_depth, world_from_camera, world_from_base, out=buffer)
            elapsed = []
            for _ in range(frames):
                start = time.perf_counter_ns()
                corrector.correct(raw_depth, world_from_camera, world_from_base, out=buffer)
                elapsed.append((time.perf_counter_ns() - start) / 1e6)
            image = buffer.copy()
            images[condition] = image
        results[condition] = _compare(image, true_depth) | {"median_ms": round(float(np.median(elapsed)), 4)}

    strip = np.concatenate([colourise_depth(images[c]) for c in CONDITIONS] + [colourise_depth(true_depth)], axis=1)
    write_rgb_png(out / "conditions.png", strip)
    write_rgb_png(out / "camera_rgb.png", raw_rgb)
    summary = {
        "sensor": sensor, "width": K.width, "height": K.height, "roll_deg": roll_deg, "pitch_deg": pitch_deg,
        "agreement_tolerance_m": AGREEMENT_TOLERANCE_M, "conditions": results,
        "images": {"conditions.png": "left to right: naive (raw), transform, transform+fill, true level view",
                   "camera_rgb.png": "the headset camera's colour view"},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _progress("done")
    print(f"mutualmocap demo: {sensor} {K.width}x{K.height}, camera roll {roll_deg:g} deg, pitch {pitch_deg:g} deg")
    print(f"{'condition':<16}{'agrees with level view':>24}{'has depth':>12}{'ms/frame':>10}")
    for condition in CONDITIONS:
        r = results[condition]
        ms = "-" if condition == "naive" else f"{r['median_ms']:.3f}"
        print(f"{condition:<16}{r['agreement']:>24.1%}{r['coverage']:>12.1%}{ms:>10}")
    print(f"wrote {out / 'conditions.png'}, {out / 'camera_rgb.png'}, {out / 'summary.json'}")
    return summary


def _compare(depth_m: np.ndarray, true_depth_m: np.ndarray) -> dict:
    seen = true_depth_m > 0
    agree = seen & (depth_m > 0) & (np.abs(depth_m - true_depth_m) <= AGREEMENT_TOLERANCE_M)
    return {"agreement": round(float(agree.sum() / max(seen.sum(), 1)), 4),
            "coverage": round(float((depth_m > 0).mean()), 4)}


def _progress(message: str) -> None:
    print(f"[demo] {message}", file=sys.stderr, flush=True)
