"""The paper's experiment (§5) on the synthetic world, and beyond: ``mutualmocap eval paper``
(issue 5; docs/paper-experiment.md).

Cases: the ``paper-table1`` scenario (a standing subject 2.5 m from a tripod camera turned by
Table 1's sequence; docs/synthetic-world.md) about each axis at each amplitude; the same with a
still, level camera (``level``, the reference); and, beyond the paper (``extensions``), the still
tripod shaken by a real head trace (``head-trace``), roll at 30° with the camera sliding as well
(``translation``), and two headset users face to face in the built-in conversation
(``face-to-face``, each headset watching the other). Each case is rendered for several subjects (bodies, heights and motions drawn from
``seed``, ``seed + 1``, …) into recordings, and the node (docs/node.md) tracks every frame under
each condition: the paper's three, and ``augmented`` (naive, tracked by the model trained with
full roll and pitch augmentation) when that model is given.

Per body part of the paper (head, hands, feet) and frame:

- ``error_px``, the paper's Eq. 7: the distance in the original depth image between the true
  joint (the marker) and the tracked joint, both in the world and projected with the camera's
  true pose; only frames where the true joint is in the camera's view and not hidden by
  something else count, and one where the subject is not found counts as over the threshold;
- the threshold: 17 px at 320 pixels wide (the paper's), scaled with the image width;
- ``error_mm``: the 3-D distance between the tracked and the true joint in the world;
- the joint's average precision at 10 cm over the frames (Shotton et al.'s measure, the
  tracker's confidence ranking the frames).

The t-tests between conditions are paired over the frames where both tracked the joint. The
frame rates are measured on the paper's cases (level and axes), as its Fig. 7.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .geometry import invert_rigid, transform_points
from .io.atomic import atomic_file
from .node import CONDITIONS, STAGES, Node
from .skeleton import JOINTS
from .tracking.evaluation import average_precision

__all__ = ["PAPER_JOINTS", "THRESHOLD_PX_AT_320", "EXTENSIONS", "TARGETS", "run_paper_experiment",
           "check_targets"]

PAPER_JOINTS = ("head", "left_hand", "right_hand", "left_foot", "right_foot")
THRESHOLD_PX_AT_320 = 17.0
AP_DISTANCE_M = 0.10
AUGMENTED = "augmented"  # the fourth condition: naive, tracked by the rotation-augmented model
EXTENSIONS = ("head-trace", "translation", "face-to-face")
QUICK = {"axes": ("roll", "pitch"), "amplitudes": (10.0, 30.0), "frame_rate_hz": 15.0, "subjects": 1,
         "extensions": ()}
FULL = {"axes": ("pitch", "yaw", "roll"), "amplitudes": (10.0, 30.0, 60.0, 90.0), "frame_rate_hz": None,
        "subjects": 3, "extensions": EXTENSIONS}
# The targets (checked by check_targets): at these axes and amplitudes transform+fill
# cuts the frames over the threshold by CUT against naive for every body part, and its mean 3-D
# error stays within ERROR_RATIO of the level camera's; it runs at FPS_RATIO of naive's frame
# rate, and the node at NODE_FPS.
TARGETS = {"axes": ("roll", "pitch"), "amplitudes": ("10", "30"), "cut": 0.90, "error_ratio": 1.15,
           "fps_ratio": 0.90, "node_fps": 200.0}
TRANSLATION_M = 0.3
# The target Base's heights (face to face): the camera heights the tracker was trained on
# (tracking.labelled_images.CameraRange).
TARGET_BASE_HEIGHTS_M = (0.9, 1.8)
TRANSLATION_ROLL_DEG = 30.0
# The frame shown in the report for each axis at 30°: in Table 1's second hold, at −A (5-6 s),
# where a pitched camera looks up at the subject's upper body (at +A it sees only the legs).
EXAMPLE_TIMES_S = (5.5,)


@dataclass
class _Tracked:
    """One recording under one condition: per frame and paper joint, the Eq. 7 error (px, inf
    where the subject was not found, NaN where the joint is out of view), the 3-D error (mm),
    the tracker's confidence; the frames missed; the frames' times."""

    px: np.ndarray
    mm: np.ndarray
    confidence: np.ndarray
    missed: int
    times_s: np.ndarray


def run_paper_experiment(out, *, body_assets=None, mocap=None, head_traces=None, axes=None, amplitudes=None,
                         subjects: int | None = None, extensions=None, quick: bool = False, seed: int = 0,
                         tracker_model=None, augmented_model=None, progress=None) -> dict:
    """Runs the experiment, writes ``out``/results.json (atomically), the figures and
    report.html beside it, and returns the results.

    axes, amplitudes, subjects, extensions: default the quick or the full set (:data:`QUICK`,
    :data:`FULL`); quick also renders at 15 frames/s instead of the sensor's 60. ``head-trace``
    needs ``head_traces`` (it is left out of the default without). augmented_model: the
    rotation-augmented model file, for the fourth condition. progress(done, total): after each
    recording."""
    from .tracking import BodyTracker

    plan = QUICK if quick else FULL
    axes = tuple(axes) if axes is not None else plan["axes"]
    amplitudes = tuple(float(a) for a in amplitudes) if amplitudes is not None else plan["amplitudes"]
    subjects = plan["subjects"] if subjects is None else subjects
    if extensions is None:
        extensions = tuple(e for e in plan["extensions"] if e != "head-trace" or head_traces is not None)
    for axis in axes:
        if axis not in ("pitch", "yaw", "roll"):
            raise ValueError(f"axes: expected pitch, yaw or roll, got {axis!r}")
    for amplitude in amplitudes:
        if not (math.isfinite(amplitude) and 0 < amplitude <= 90):
            raise ValueError(f"amplitudes: expected degrees in (0, 90], got {amplitude}")
    if isinstance(subjects, bool) or not isinstance(subjects, int) or not 1 <= subjects <= 20:
        raise ValueError(f"subjects: expected an integer in [1, 20], got {subjects!r}")
    for extension in extensions:
        if extension not in EXTENSIONS:
            raise ValueError(f"extensions: expected some of {', '.join(EXTENSIONS)}, got {extension!r}")
    if "head-trace" in extensions and head_traces is None:
        raise ValueError("extensions: head-trace needs head_traces, a folder of head traces, and none was given")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
    trackers = {c: BodyTracker(tracker_model) for c in CONDITIONS}
    if augmented_model is not None:
        trackers[AUGMENTED] = BodyTracker(augmented_model)
    conditions = tuple(trackers)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    # (section, key, scenario name, scenario arguments)
    cases = [("level", None, "paper-table1", {"axis": "roll", "amplitude_deg": 0.0})]
    cases += [("axes", (axis, f"{a:g}"), "paper-table1", {"axis": axis, "amplitude_deg": a})
              for axis in axes for a in amplitudes]
    extension_cases = {
        "head-trace": ("paper-table1", {"axis": "roll", "amplitude_deg": 0.0, "head_traces": head_traces}),
        "translation": ("paper-table1", {"axis": "roll", "amplitude_deg": TRANSLATION_ROLL_DEG,
                                         "translation_m": TRANSLATION_M}),
        # the built-in conversation: the CMU clips are not conversations, and with them (or the
        # 360° video head traces) the headsets look away from each other most of the time
        "face-to-face": ("face-to-face", {"mocap": None}),
    }
    # the Base: at the camera (the paper's), but face to face the partner is 1.5-2.5 m away and
    # a level camera at the headset sees only their head and shoulders, so the Base stands back
    # 2-3 m from them, aimed at them (the paper's Eq. 3-4 with its suggested constraints), at
    # their chest height
    bases = {"face-to-face": "target"}
    cases += [("extensions", name) + extension_cases[name] for name in extensions]
    results: dict = {
        "protocol": {"scenario": "paper-table1", "joints": list(PAPER_JOINTS), "quick": quick,
                     "body": "makehuman" if body_assets is not None else "capsule",
                     "motion": "cmu" if mocap is not None else "procedural", "seed": seed,
                     "subjects": list(range(seed, seed + subjects)), "conditions": list(conditions),
                     "ap_distance_m": AP_DISTANCE_M, "translation_m": TRANSLATION_M,
                     "translation_roll_deg": TRANSLATION_ROLL_DEG, "bases": {"default": "level", **bases}},
        "level": {}, "axes": {}, "extensions": {}, "t_tests": {}, "conditions": {}}
    timings = {c: {s: [] for s in STAGES + ("total",)} for c in conditions}
    series: dict = {}    # the head's error per frame of the first subject, for the figures
    examples: list = []  # frames shown in the report
    # one progress step per recording; face-to-face has two
    total = (len(cases) + ("face-to-face" in extensions)) * subjects
    done = 0
    with tempfile.TemporaryDirectory(prefix="mutualmocap-paper-") as scratch:
        for number, (section, key, scenario_name, arguments) in enumerate(cases):
            tracked = {c: [] for c in conditions}
            for subject in range(seed, seed + subjects):
                rendered = {"body_assets": body_assets, "mocap": mocap, "frame_rate_hz": plan["frame_rate_hz"],
                            **arguments}
                recordings = _render(scenario_name, rendered, subject, Path(scratch) / f"case{number}-{subject}")
                for recording in recordings:
                    threshold = THRESHOLD_PX_AT_320 * recording.intrinsics.width / 320.0
                    results["protocol"]["threshold_px"] = threshold
                    K = recording.intrinsics
                    results["protocol"]["intrinsics"] = {"width": K.width, "height": K.height, "fx": K.fx,
                                                         "fy": K.fy, "cx": K.cx, "cy": K.cy}
                    frames = _frames(recording)
                    shown = _example_indices(frames) if (section == "axes" and subject == seed
                                                         and key[1] == "30") else ()
                    # timed on the paper's cases only, as its Fig. 7 on the standing subject
                    runs, example = _track(frames, K, trackers, timings if section != "extensions" else None,
                                           shown, bases.get(key, "level"))
                    for condition in conditions:
                        tracked[condition].append(runs[condition])
                    done += 1
                    if progress is not None:
                        progress(done, total)
                    for index in shown:
                        examples.append(_example(key, frames[index], {c: example[c][index] for c in conditions}))
            cell = {c: _statistics(tracked[c], threshold) for c in conditions}
            tests = _t_tests(tracked, conditions)
            first = {c: tracked[c][0] for c in conditions}
            if section == "level":
                results["level"] = cell
                results["t_tests"]["level"] = tests
            elif section == "axes":
                axis, amplitude = key
                results["axes"].setdefault(axis, {})[amplitude] = cell
                results["t_tests"].setdefault(axis, {})[amplitude] = tests
                series.setdefault(axis, {})[amplitude] = {c: (r.times_s, r.px[:, 0]) for c, r in first.items()}
            else:
                results["extensions"][key] = cell
                results["t_tests"][key] = tests
    for condition, stages in timings.items():
        mean = {stage: round(float(np.mean(v)), 4) for stage, v in stages.items() if v}
        results["conditions"][condition] = {"ms_per_stage": mean,
                                            "fps": round(1e3 / mean["total"], 1) if mean else None}
    results["targets"] = check_targets(results)
    from .paper_figures import write_figures
    from .paper_report import write_report

    results["figures"] = [p.name for p in write_figures(results, series, examples, out)]
    results["report"] = write_report(results, out).name
    _write_json(out / "results.json", results)
    return results


def _render(scenario_name: str, arguments: dict, subject: int, folder: Path) -> list:
    """The scenario for one subject (its seed), rendered into recordings in ``folder``."""
    from .io.recording import open_recording
    from .synth.scenarios import build_scenario, write_scenario

    scenario = build_scenario(scenario_name, seed=subject, **arguments)
    return [open_recording(path) for path in write_scenario(scenario, folder)]


@dataclass
class _Frame:
    timestamp_ns: int
    depth_m: np.ndarray
    world_from_camera: np.ndarray       # believed
    world_from_camera_true: np.ndarray
    subject_joints: np.ndarray          # (15, 3) world
    subject_visible: np.ndarray | None  # (15,) bool: in view and not hidden by others, if recorded


def _frames(recording) -> list[_Frame]:
    """The recording's frames, decoded once for all conditions; the subject is the one person
    who does not wear the camera."""
    wearer = recording.metadata.get("wearer")
    frames = []
    for frame in recording.frames():
        subject = next(pid for pid in sorted(frame.joints_in_world) if pid != wearer)
        visible = frame.joints_visible.get(subject)
        frames.append(_Frame(frame.timestamp_ns, frame.depth_m, frame.world_from_camera,
                             frame.world_from_camera_true, frame.joints_in_world[subject],
                             None if visible is None else np.asarray(visible, bool)))
    return frames


def _example_indices(frames: list[_Frame]) -> tuple[int, ...]:
    times = np.array([f.timestamp_ns for f in frames]) * 1e-9
    return tuple(int(np.argmin(np.abs(times - t))) for t in EXAMPLE_TIMES_S if times[-1] >= t)


def _track(frames: list[_Frame], K, trackers: dict, timings: dict | None, shown, base: str = "level") \
        -> tuple[dict, dict]:
    """Every frame under every condition, the conditions in turn on each frame, so that the
    machine's load varies alike for all of them; returns {condition: _Tracked} and
    {condition: {frame index: the example's images and joints}} for the frames ``shown``.
    timings: {condition: {stage: [ms]}} to add to, or None. base: the Base policy; ``target``
    aims at the subject's head each frame (in a session the subject's own headset gives it)."""
    index = [JOINTS.index(name) for name in PAPER_JOINTS]
    torso = JOINTS.index("torso")
    nodes = {}
    for condition, tracker in trackers.items():
        tracker.reset()
        nodes[condition] = Node(K, condition="naive" if condition == AUGMENTED else condition, tracker=tracker,
                                base=base)
    rows = {c: ([], [], []) for c in trackers}  # px, mm, confidence per frame
    missed = dict.fromkeys(trackers, 0)
    examples: dict = {c: {} for c in trackers}
    for k, frame in enumerate(frames):
        truth = frame.subject_joints[index]
        camera_from_world = invert_rigid(frame.world_from_camera_true)
        true_in_camera = transform_points(camera_from_world, truth)
        true_px = K.project_ahead(true_in_camera)
        # only joints the camera sees count (the paper's markers were in view): in the image,
        # and not hidden by the table or someone else (the subject's own body may cover them)
        in_view = ((true_in_camera[:, 2] > 0) & (true_px[:, 0] >= 0) & (true_px[:, 0] < K.width)
                   & (true_px[:, 1] >= 0) & (true_px[:, 1] < K.height))
        if frame.subject_visible is not None:
            in_view &= frame.subject_visible[index]
        out_of_view = np.where(in_view, 0.0, np.nan)
        target = height = None
        if base == "target":
            # aimed at the subject, at their chest height within the tracker's trained camera heights
            target = frame.subject_joints[JOINTS.index("head")]
            height = float(np.clip(frame.subject_joints[JOINTS.index("torso")][1] + 0.2, *TARGET_BASE_HEIGHTS_M))
        for condition, node in nodes.items():
            result = node.process(frame.depth_m, frame.world_from_camera, frame.timestamp_ns, target_in_world=target,
                                  base_height_m=height)
            if timings is not None:
                for stage, ms in result.timings_ms.items():
                    timings[condition][stage].append(ms)
            px, mm, confidence = rows[condition]
            person = None
            if result.people:
                # the subject: the person whose torso is nearest the true one
                person = min(result.people, key=lambda p: np.linalg.norm(p.joints_in_world[torso]
                                                                         - frame.subject_joints[torso]))
            if k in shown:
                examples[condition][k] = {"depth_m": result.depth_m, "world_from_image": result.world_from_base,
                                          "tracked": None if person is None else person.joints_in_world}
            if person is None:
                missed[condition] += 1
                px.append(np.full(len(index), np.inf) + out_of_view)
                mm.append(np.full(len(index), np.nan))
                confidence.append(np.zeros(len(index)))
                continue
            tracked = person.joints_in_world[index]
            tracked_px = K.project_ahead(transform_points(camera_from_world, tracked))
            error_px = np.linalg.norm(tracked_px - true_px, axis=1)
            error_px[~np.isfinite(error_px)] = np.inf  # tracked behind the camera: a miss
            px.append(error_px + out_of_view)
            mm.append(np.linalg.norm(tracked - truth, axis=1) * 1e3 + out_of_view)
            confidence.append(np.asarray(person.confidence, np.float64)[index])
    times = np.array([f.timestamp_ns for f in frames]) * 1e-9
    runs = {c: _Tracked(np.array(px), np.array(mm), np.array(confidence), missed[c], times)
            for c, (px, mm, confidence) in rows.items()}
    return runs, examples


def _example(key, frame: _Frame, per_condition: dict) -> dict:
    return {"axis": key[0], "amplitude": key[1], "time_s": round(frame.timestamp_ns * 1e-9, 3),
            "raw_depth_m": frame.depth_m, "world_from_camera": frame.world_from_camera_true,
            "truth": frame.subject_joints, "conditions": per_condition}


def _statistics(runs: list[_Tracked], threshold: float) -> dict:
    px = np.concatenate([r.px for r in runs])
    mm = np.concatenate([r.mm for r in runs])
    confidence = np.concatenate([r.confidence for r in runs])
    missed = sum(r.missed for r in runs)
    counted = ~np.isnan(px)  # in view; inf: subject not found
    cell = {}
    for j, name in enumerate(PAPER_JOINTS):
        within = counted[:, j] & (mm[:, j] <= AP_DISTANCE_M * 1e3)  # NaN compares False
        tracked = counted[:, j] & np.isfinite(px[:, j])
        # a frame's proposal: correct when in view and within 10 cm; frames not tracked propose
        # nothing, frames out of view propose a false positive when tracked
        proposed = np.isfinite(mm[:, j]) | (~counted[:, j] & (confidence[:, j] > 0))
        ap = average_precision(confidence[proposed, j], within[proposed], int(counted[:, j].sum()))
        cell[name] = {"frames": int(counted[:, j].sum()), "frames_missed": missed,
                      "frames_over_threshold": int((px[counted[:, j], j] > threshold).sum()),
                      "mean_error_px": _finite_mean(px[:, j]), "mean_error_mm": _finite_mean(mm[:, j]),
                      "median_error_mm": _finite_median(mm[:, j]), "frames_tracked": int(tracked.sum()),
                      "ap_10cm": round(ap, 4)}
    return cell


def _t_tests(tracked: dict, conditions) -> dict:
    """Paired t-tests of the Eq. 7 error per body part over the frames where both conditions
    tracked it: the paper's naive → transform and transform → transform+fill, and naive →
    transform+fill (and naive → augmented, augmented → transform+fill with the fourth model).
    t > 0: the second condition's error is lower."""
    from scipy import stats

    pairs = [("naive", "transform"), ("transform", "transform+fill"), ("naive", "transform+fill")]
    if AUGMENTED in conditions:
        pairs += [("naive", AUGMENTED), (AUGMENTED, "transform+fill")]
    tests = {}
    for first, second in pairs:
        a = np.concatenate([r.px for r in tracked[first]])
        b = np.concatenate([r.px for r in tracked[second]])
        by_joint = {}
        for j, name in enumerate(PAPER_JOINTS):
            both = np.isfinite(a[:, j]) & np.isfinite(b[:, j])
            difference = a[both, j] - b[both, j]
            if both.sum() < 2 or not np.any(difference != difference[0]):
                by_joint[name] = {"frames": int(both.sum()), "t": None, "p": None,
                                  "mean_difference_px": _finite_mean(difference)}
                continue
            t, p = stats.ttest_rel(a[both, j], b[both, j])
            by_joint[name] = {"frames": int(both.sum()), "t": round(float(t), 3), "p": float(f"{p:.3g}"),
                              "mean_difference_px": _finite_mean(difference)}
        tests[f"{first} -> {second}"] = by_joint
    return tests


def check_targets(results: dict) -> dict:
    """The issue's targets (:data:`TARGETS`) against ``results``: per axis and amplitude run and
    body part the cut in frames over the threshold, both as the issue states it (against all of
    naive's) and against naive's excess over the level camera (what the rotation added: the
    tracker's own misses with a level camera are not the rotation's to remove); per axis and
    amplitude the ratio of transform+fill's mean 3-D error to the level camera's; the frame
    rates. Each with ``met``."""
    checks: dict = {"over_threshold_cut": {}, "error_ratio": {}}
    level = results["level"].get("transform+fill")
    for axis in TARGETS["axes"]:
        for amplitude in TARGETS["amplitudes"]:
            cell = results["axes"].get(axis, {}).get(amplitude)
            if cell is None:
                continue
            cuts = {}
            for joint in PAPER_JOINTS:
                naive = cell["naive"][joint]["frames_over_threshold"]
                fill = cell["transform+fill"][joint]["frames_over_threshold"]
                entry = {"naive": naive, "transform+fill": fill, "cut": None, "cut_of_excess": None}
                if naive:
                    entry["cut"] = round(1 - fill / naive, 4)
                if level is not None and level[joint]["frames"]:
                    # the level camera's share of frames over, on as many frames as this cell has
                    expected = level[joint]["frames_over_threshold"] / level[joint]["frames"] * cell["naive"][joint]["frames"]
                    entry["level_expected"] = round(expected, 1)
                    if naive - expected > 0:
                        entry["cut_of_excess"] = round(min(1.0, (naive - fill) / (naive - expected)), 4)
                entry["met"] = entry["cut"] is None or entry["cut"] >= TARGETS["cut"]
                entry["met_on_excess"] = (entry["cut_of_excess"] is None or entry["cut_of_excess"] >= TARGETS["cut"]
                                          or fill <= entry.get("level_expected", -1))
                cuts[joint] = entry
            checks["over_threshold_cut"].setdefault(axis, {})[amplitude] = cuts
            if level is not None:
                ratio = _ratio(_joint_mean_mm(cell["transform+fill"]), _joint_mean_mm(level))
                checks["error_ratio"].setdefault(axis, {})[amplitude] = {
                    "transform+fill_mm": _joint_mean_mm(cell["transform+fill"]), "level_mm": _joint_mean_mm(level),
                    "ratio": ratio, "met": ratio is not None and ratio <= TARGETS["error_ratio"]}
    conditions = results["conditions"]
    naive_fps = conditions.get("naive", {}).get("fps")
    fill_fps = conditions.get("transform+fill", {}).get("fps")
    fps_ratio = _ratio(fill_fps, naive_fps)
    checks["fps_ratio"] = {"value": fps_ratio, "met": fps_ratio is not None and fps_ratio >= TARGETS["fps_ratio"]}
    checks["node_fps"] = {"value": fill_fps, "met": fill_fps is not None and fill_fps >= TARGETS["node_fps"]}
    checks["targets"] = {k: list(v) if isinstance(v, tuple) else v for k, v in TARGETS.items()}
    return checks


def _joint_mean_mm(cell: dict) -> float | None:
    """The mean 3-D error over the paper's joints, weighted by the frames each was tracked."""
    pairs = [(c["mean_error_mm"], c["frames_tracked"]) for c in cell.values() if c["mean_error_mm"] is not None]
    weight = sum(w for _, w in pairs)
    return round(sum(m * w for m, w in pairs) / weight, 2) if weight else None


def _ratio(a, b):
    return round(a / b, 4) if a is not None and b else None


def _finite_mean(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return round(float(finite.mean()), 2) if finite.size else None


def _finite_median(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return round(float(np.median(finite)), 2) if finite.size else None


def _write_json(path: Path, obj) -> None:
    with atomic_file(path, "w") as f:
        f.write(json.dumps(obj, indent=2, allow_nan=False) + "\n")
