"""The paper's experiment (§5) on the synthetic world: ``mutualmocap eval paper`` (issue 5).

For each rotation axis and amplitude, the ``paper-table1`` scenario (a standing subject 2.5 m
from a tripod camera turned by Table 1's sequence; docs/synthetic-world.md) is rendered into a
recording, and the node (docs/node.md) tracks every frame under each condition. Per body part
of the paper (head, hands, feet) and frame:

- ``error_px``, the paper's Eq. 7: the distance in the original depth image between the true
  joint (the marker) and the tracked joint, both in the world and projected with the camera's
  true pose; only frames where the true joint is in the camera's view count, and one where the
  subject is not found counts as over the threshold;
- the threshold: 17 px at 320 pixels wide (the paper's), scaled with the image width;
- ``error_mm``: the 3-D distance between the tracked and the true joint in the world.

``results.json`` (keys in docs/paper-experiment.md): per axis, amplitude, condition and joint
``frames_over_threshold``, ``frames``, ``frames_missed``, ``mean_error_px``, ``mean_error_mm``;
per condition ``fps`` and the mean milliseconds per stage; ``figures``, the PNG files beside it
(:mod:`mutualmocap.paper_figures`). Not built yet: the HTML report, the t-tests, and the
extensions beyond the paper.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from .geometry import invert_rigid, transform_points
from .io.atomic import atomic_file
from .node import CONDITIONS, STAGES, Node
from .skeleton import JOINTS

__all__ = ["PAPER_JOINTS", "THRESHOLD_PX_AT_320", "run_paper_experiment"]

PAPER_JOINTS = ("head", "left_hand", "right_hand", "left_foot", "right_foot")
THRESHOLD_PX_AT_320 = 17.0
QUICK = {"axes": ("roll", "pitch"), "amplitudes": (10.0, 30.0), "frame_rate_hz": 15.0}
FULL = {"axes": ("pitch", "yaw", "roll"), "amplitudes": (10.0, 30.0, 60.0, 90.0), "frame_rate_hz": None}


def run_paper_experiment(out, *, body_assets=None, mocap=None, axes=None, amplitudes=None, quick: bool = False,
                         seed: int = 0, tracker_model=None, progress=None) -> dict:
    """Runs the experiment, writes ``out``/results.json (atomically) and returns the results.

    axes, amplitudes: default the quick or the full set (:data:`QUICK`, :data:`FULL`); quick
    also renders at 15 frames/s instead of the sensor's 60. progress(done, total): after each
    (axis, amplitude, condition)."""
    from .synth.scenarios import build_scenario, write_scenario
    from .io.recording import open_recording
    from .tracking import BodyTracker

    plan = QUICK if quick else FULL
    axes = tuple(axes) if axes is not None else plan["axes"]
    amplitudes = tuple(float(a) for a in amplitudes) if amplitudes is not None else plan["amplitudes"]
    for axis in axes:
        if axis not in ("pitch", "yaw", "roll"):
            raise ValueError(f"axes: expected pitch, yaw or roll, got {axis!r}")
    for amplitude in amplitudes:
        if not 0 < amplitude <= 90:
            raise ValueError(f"amplitudes: expected degrees in (0, 90], got {amplitude}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tracker = BodyTracker(tracker_model)
    index = [JOINTS.index(name) for name in PAPER_JOINTS]
    torso = JOINTS.index("torso")
    results: dict = {"protocol": {"scenario": "paper-table1", "joints": list(PAPER_JOINTS), "quick": quick,
                                  "body": "makehuman" if body_assets is not None else "capsule", "seed": seed},
                     "axes": {}, "conditions": {}}
    timings = {c: {s: [] for s in STAGES + ("total",)} for c in CONDITIONS}
    series: dict = {}  # the head's error per frame, for the figures
    total = len(axes) * len(amplitudes) * len(CONDITIONS)
    done = 0
    with tempfile.TemporaryDirectory(prefix="mutualmocap-paper-") as scratch:
        for axis in axes:
            for amplitude in amplitudes:
                scenario = build_scenario("paper-table1", seed=seed, body_assets=body_assets, mocap=mocap,
                                          axis=axis, amplitude_deg=amplitude, frame_rate_hz=plan["frame_rate_hz"])
                path, = write_scenario(scenario, Path(scratch) / f"{axis}{amplitude:g}")
                recording = open_recording(path)
                K = recording.intrinsics
                threshold = THRESHOLD_PX_AT_320 * K.width / 320.0
                results["protocol"]["threshold_px"] = threshold
                per_condition = {}
                for condition in CONDITIONS:
                    tracker.reset()
                    node = Node(K, condition=condition, tracker=tracker)
                    px, mm, missed, times = [], [], 0, []
                    for frame in recording.frames():
                        times.append(frame.timestamp_ns * 1e-9)
                        result = node.process(frame.depth_m, frame.world_from_camera, frame.timestamp_ns)
                        for stage, ms in result.timings_ms.items():
                            timings[condition][stage].append(ms)
                        subject = next(iter(frame.joints_in_world.values()))  # the scenario's one person
                        truth = subject[index]
                        camera_from_world = invert_rigid(frame.world_from_camera_true)
                        true_in_camera = transform_points(camera_from_world, truth)
                        true_px = _pixels(K, true_in_camera)
                        # only joints the camera sees count (the paper's markers were in view)
                        in_view = ((true_in_camera[:, 2] > 0) & (true_px[:, 0] >= 0) & (true_px[:, 0] < K.width)
                                   & (true_px[:, 1] >= 0) & (true_px[:, 1] < K.height))
                        out_of_view = np.where(in_view, 0.0, np.nan)
                        if not result.people:
                            missed += 1
                            px.append(np.full(len(index), np.inf) + out_of_view)
                            mm.append(np.full(len(index), np.nan))
                            continue
                        # the subject: the person whose torso is nearest the true one
                        person = min(result.people,
                                     key=lambda p: np.linalg.norm(p.joints_in_world[torso] - subject[torso]))
                        tracked = person.joints_in_world[index]
                        tracked_px = _pixels(K, transform_points(camera_from_world, tracked))
                        error_px = np.linalg.norm(tracked_px - true_px, axis=1)
                        error_px[~np.isfinite(error_px)] = np.inf  # tracked behind the camera: a miss
                        px.append(error_px + out_of_view)
                        mm.append(np.linalg.norm(tracked - truth, axis=1) * 1e3 + out_of_view)
                    px, mm = np.array(px), np.array(mm)
                    series.setdefault(axis, {}).setdefault(f"{amplitude:g}", {})[condition] = (
                        np.array(times), px[:, PAPER_JOINTS.index("head")])
                    counted = ~np.isnan(px)  # in view; inf: subject not found
                    per_condition[condition] = {
                        name: {"frames": int(counted[:, j].sum()), "frames_missed": missed,
                               "frames_over_threshold": int((px[counted[:, j], j] > threshold).sum()),
                               "mean_error_px": _finite_mean(px[:, j]), "mean_error_mm": _finite_mean(mm[:, j])}
                        for j, name in enumerate(PAPER_JOINTS)}
                    done += 1
                    if progress is not None:
                        progress(done, total)
                results["axes"].setdefault(axis, {})[f"{amplitude:g}"] = per_condition
    for condition, stages in timings.items():
        mean = {stage: round(float(np.mean(v)), 4) for stage, v in stages.items() if v}
        results["conditions"][condition] = {"ms_per_stage": mean,
                                            "fps": round(1e3 / mean["total"], 1) if mean else None}
    from .paper_figures import write_figures

    results["figures"] = [p.name for p in write_figures(results, series, out)]
    _write_json(out / "results.json", results)
    return results


def _pixels(K, points_in_camera: np.ndarray) -> np.ndarray:
    """Pixel positions (N, 2) of camera-frame points; NaN for points not in front of it (at
    large rotations joints leave the view, even behind the camera)."""
    z = points_in_camera[:, 2]
    ahead = z > 1e-6
    safe = np.where(ahead, z, 1.0)
    u = K.fx * points_in_camera[:, 0] / safe + K.cx
    v = K.fy * points_in_camera[:, 1] / safe + K.cy
    return np.where(ahead[:, None], np.stack([u, v], axis=1), np.nan)


def _finite_mean(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return round(float(finite.mean()), 2) if finite.size else None


def _write_json(path: Path, obj) -> None:
    with atomic_file(path, "w") as f:
        f.write(json.dumps(obj, indent=2) + "\n")


def over_threshold_reduction(results: dict, axis: str, amplitude: str, joint: str, condition: str) -> float | None:
    """How much ``condition`` cuts the frames over the threshold against ``naive`` (a share; None
    when naive has none)."""
    cell = results["axes"][axis][amplitude]
    naive = cell["naive"][joint]["frames_over_threshold"]
    if naive == 0:
        return None
    return 1.0 - cell[condition][joint]["frames_over_threshold"] / naive
