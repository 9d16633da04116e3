"""The figures of ``mutualmocap eval paper`` (docs/paper-experiment.md), as PNG files.

- ``frames_over_threshold.png`` (the paper's Fig. 12): per axis (rows) and amplitude (columns),
  the share of frames whose Eq. 7 error exceeds the threshold, per body part and condition, with
  the level camera's share as a grey tick (shares, not counts, so that cells with different
  frames in view compare);
- ``mean_error.png`` (Fig. 11): the same grid, the mean Eq. 7 error in pixels;
- ``head_error_over_time.png`` (Fig. 10): the head's Eq. 7 error over the 10 s of Table 1, per
  condition, with the camera's rotation and the threshold, for each amplitude of roll (else the
  first axis); frames where the subject was not found are drawn at the top;
- ``timing.png`` (Fig. 7): milliseconds per stage and frames/s of each condition;
- ``example_frames.png``: for each axis at 30° (at −30°, Table 1's second hold), the raw depth frame and each condition's tracked
  image, with the true skeleton (white) and the tracked one (the condition's colour) drawn on it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .geometry import invert_rigid, transform_points
from .io.atomic import atomic_file
from .node import STAGES
from .skeleton import BONES, JOINTS

__all__ = ["write_figures", "COLOURS"]

COLOURS = {"naive": "#c0392b", "transform": "#2980b9", "transform+fill": "#27ae60", "augmented": "#8e44ad"}


def write_figures(results: dict, series: dict, examples: list, out: Path) -> list[Path]:
    """Writes the figures into ``out``; returns their paths. series[axis][amplitude][condition]
    = (times_s, head_error_px), inf where the subject was not found and NaN where the head was
    out of view; examples: the frames for ``example_frames.png`` (paper_experiment._example)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    paths = []

    def save(figure, name):
        figure.tight_layout()
        paths.append(out / name)
        with atomic_file(paths[-1]) as f:
            figure.savefig(f, dpi=110, format="png")
        plt.close(figure)

    if results["axes"]:
        save(_grid(plt, results, "share"), "frames_over_threshold.png")
        save(_grid(plt, results, "mean_error_px"), "mean_error.png")
        save(_head_over_time(plt, results, series), "head_error_over_time.png")
    save(_timing(plt, results), "timing.png")
    if examples:
        save(_examples(plt, results, examples), "example_frames.png")
    return paths


def _grid(plt, results: dict, quantity: str):
    joints = results["protocol"]["joints"]
    conditions = results["protocol"]["conditions"]
    threshold = results["protocol"]["threshold_px"]
    axes_names = list(results["axes"])
    amplitudes = list(results["axes"][axes_names[0]])
    figure, grid = plt.subplots(len(axes_names), len(amplitudes), figsize=(3.2 * len(amplitudes),
                                2.6 * len(axes_names)), squeeze=False, sharey=True)
    width = 0.8 / len(conditions)

    def value(cell, condition, joint):
        entry = cell[condition][joint]
        if quantity == "share":
            return entry["frames_over_threshold"] / entry["frames"] if entry["frames"] else np.nan
        return np.nan if entry[quantity] is None else entry[quantity]

    top = 1.0 if quantity == "share" else 4 * threshold
    level = results.get("level")
    for row, axis in enumerate(axes_names):
        for column, amplitude in enumerate(amplitudes):
            panel = grid[row][column]
            cell = results["axes"][axis].get(amplitude)
            if cell is None:
                panel.set_visible(False)
                continue
            for k, condition in enumerate(conditions):
                heights = [min(value(cell, condition, j), top) for j in joints]
                offset = (k - (len(conditions) - 1) / 2) * width
                panel.bar(np.arange(len(joints)) + offset, heights, width, color=COLOURS[condition], label=condition)
            if level:
                panel.scatter(np.arange(len(joints)), [value(level, "transform+fill", j) for j in joints],
                              marker="_", s=300, color="grey", label="level camera", zorder=3)
            if quantity != "share":
                panel.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
            panel.set_title(f"{axis} {amplitude}°", fontsize=9)
            panel.set_xticks(np.arange(len(joints)), [j.replace("_", " ") for j in joints], rotation=40,
                             fontsize=7, ha="right")
            panel.set_ylim(0, top)
            if column == 0:
                panel.set_ylabel(f"frames over {threshold:g} px" if quantity == "share"
                                 else "mean error (px)", fontsize=8)
    grid[0][0].legend(fontsize=6, loc="upper left")
    return figure


def _head_over_time(plt, results: dict, series: dict):
    from .synth.scenarios import table1_angles_rad

    conditions = results["protocol"]["conditions"]
    threshold = results["protocol"]["threshold_px"]
    axes_names = list(results["axes"])
    axis = "roll" if "roll" in axes_names else axes_names[0]  # the paper's main case
    amplitudes = list(results["axes"][axis])
    figure, panels = plt.subplots(len(amplitudes), 1, figsize=(8, 2.2 * len(amplitudes)), squeeze=False,
                                  sharex=True)
    for row, amplitude in enumerate(amplitudes):
        panel = panels[row][0]
        cap = 4 * threshold
        for condition in conditions:
            times, error = series[axis][amplitude][condition]
            shown = np.where(np.isinf(error), cap, np.minimum(error, cap))
            panel.plot(times, shown, color=COLOURS[condition], linewidth=1, label=condition)
        panel.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
        panel.set_ylim(0, cap * 1.05)
        panel.set_ylabel("head error (px)", fontsize=8)
        turn = panel.twinx()
        times = series[axis][amplitude][conditions[0]][0]
        turn.plot(times, np.degrees(table1_angles_rad(times, float(amplitude))), color="black", linewidth=0.6,
                  alpha=0.5)
        turn.set_ylabel(f"{axis} (°)", fontsize=8)
        panel.set_title(f"{axis} ±{amplitude}° (Table 1); errors above {cap:g} px, and frames without the "
                        "subject, at the top", fontsize=8)
    panels[-1][0].set_xlabel("time (s)")
    panels[0][0].legend(fontsize=7, loc="upper right")
    return figure


def _timing(plt, results: dict):
    conditions = results["protocol"]["conditions"]
    figure, panel = plt.subplots(figsize=(7, 0.8 + 0.55 * len(conditions)))
    shades = dict(zip(STAGES, ("#95a5a6", "#2980b9", "#e67e22", "#8e44ad")))
    for k, condition in enumerate(conditions):
        left = 0.0
        stages = results["conditions"][condition]["ms_per_stage"]
        for stage in STAGES:
            value = stages.get(stage, 0.0)
            panel.barh(k, value, left=left, color=shades[stage], label=stage if k == 0 else None)
            left += value
        fps = results["conditions"][condition]["fps"]
        panel.text(left + 0.05, k, f"{fps:.0f} frames/s", va="center", fontsize=8)
    panel.set_yticks(range(len(conditions)), conditions)
    panel.set_xlabel("milliseconds per frame, one thread")
    panel.set_xlim(0, max(results["conditions"][c]["ms_per_stage"]["total"] for c in conditions) * 1.6)
    panel.legend(fontsize=7, loc="center right")
    return figure


def _examples(plt, results: dict, examples: list):
    conditions = results["protocol"]["conditions"]
    K = results["protocol"]["intrinsics"]
    columns = 1 + len(conditions)
    figure, grid = plt.subplots(len(examples), columns, figsize=(2.6 * columns, 2.3 * len(examples)),
                                squeeze=False)
    for row, example in enumerate(examples):
        panels = [("raw depth", example["raw_depth_m"], example["world_from_camera"], None, None)]
        for condition in conditions:
            shown = example["conditions"][condition]
            title = condition if condition != "naive" else "naive (tracks the raw frame)"
            panels.append((title, shown["depth_m"], shown["world_from_image"], shown["tracked"], condition))
        for column, (title, depth, world_from_image, tracked, condition) in enumerate(panels):
            panel = grid[row][column]
            valid = depth[depth > 0]
            low, high = (np.percentile(valid, [1, 99]) if valid.size else (0.0, 1.0))
            panel.imshow(np.where(depth > 0, depth, np.nan), cmap="viridis", vmin=low, vmax=high)
            camera_from_world = invert_rigid(world_from_image)
            draw_skeleton(panel, K, transform_points(camera_from_world, example["truth"]), "white", "--")
            if tracked is not None:
                draw_skeleton(panel, K, transform_points(camera_from_world, tracked), COLOURS[condition], "-")
            elif condition is not None:
                panel.text(0.5, 0.5, "subject not found", transform=panel.transAxes, ha="center", color="white")
            panel.set_xlim(0, K["width"])
            panel.set_ylim(K["height"], 0)
            panel.set_xticks([])
            panel.set_yticks([])
            panel.set_title(title, fontsize=7)
            if column == 0:
                panel.set_ylabel(f"{example['axis']} {example['amplitude']}°, {example['time_s']:g} s", fontsize=8)
    return figure


def draw_skeleton(panel, K: dict, joints_in_camera: np.ndarray, colour: str, style: str) -> None:
    z = joints_in_camera[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(z > 1e-6, K["fx"] * joints_in_camera[:, 0] / z + K["cx"], np.nan)
        v = np.where(z > 1e-6, K["fy"] * joints_in_camera[:, 1] / z + K["cy"], np.nan)
    for a, b in BONES:
        i, j = JOINTS.index(a), JOINTS.index(b)
        panel.plot([u[i], u[j]], [v[i], v[j]], color=colour, linestyle=style, linewidth=1.2)
    panel.scatter(u, v, s=6, color=colour)
