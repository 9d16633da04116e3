"""The figures of ``mutualmocap eval paper`` (docs/paper-experiment.md), as PNG files.

- ``frames_over_threshold.png``: per axis (rows) and amplitude (columns), the share of frames
  whose Eq. 7 error exceeds the threshold, per body part and condition (the paper's Fig. 10–12
  give these as counts; shares let amplitudes with different frames in view be compared);
- ``head_error_over_time.png``: the head's Eq. 7 error over the 10 s of Table 1, per condition,
  with the camera's rotation and the threshold, for each amplitude of roll (else the first axis);
- ``timing.png``: milliseconds per stage and frames/s of each condition (the paper's Fig. 7).

Frames where the subject was not found are drawn at the top of the error plot.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .io.atomic import atomic_file
from .node import CONDITIONS, STAGES

__all__ = ["write_figures"]

COLOURS = {"naive": "#c0392b", "transform": "#2980b9", "transform+fill": "#27ae60"}


def write_figures(results: dict, series: dict, out: Path) -> list[Path]:
    """Writes the three figures into ``out``; returns their paths. series[axis][amplitude]
    [condition] = (times_s, head_error_px) arrays, inf where the subject was not found and NaN
    where the head was out of view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    joints = results["protocol"]["joints"]
    threshold = results["protocol"]["threshold_px"]
    paths = []

    axes_names = list(results["axes"])
    amplitudes = list(results["axes"][axes_names[0]])
    figure, grid = plt.subplots(len(axes_names), len(amplitudes), figsize=(3.2 * len(amplitudes),
                                2.6 * len(axes_names)), squeeze=False, sharey=True)
    width = 0.27
    for row, axis in enumerate(axes_names):
        for column, amplitude in enumerate(amplitudes):
            panel = grid[row][column]
            cell = results["axes"][axis].get(amplitude)
            if cell is None:
                panel.set_visible(False)
                continue
            for k, condition in enumerate(CONDITIONS):
                shares = [cell[condition][j]["frames_over_threshold"] / cell[condition][j]["frames"]
                          if cell[condition][j]["frames"] else np.nan for j in joints]
                panel.bar(np.arange(len(joints)) + (k - 1) * width, shares, width, color=COLOURS[condition],
                          label=condition)
            panel.set_title(f"{axis} {amplitude}°", fontsize=9)
            panel.set_xticks(np.arange(len(joints)), [j.replace("_", " ") for j in joints], rotation=40,
                             fontsize=7, ha="right")
            panel.set_ylim(0, 1)
            if column == 0:
                panel.set_ylabel(f"frames over {threshold:g} px", fontsize=8)
    grid[0][0].legend(fontsize=7, loc="upper left")
    figure.tight_layout()
    paths.append(out / "frames_over_threshold.png")
    _save(figure, paths[-1])
    plt.close(figure)

    from .synth.scenarios import table1_angles_rad

    axis = "roll" if "roll" in axes_names else axes_names[0]  # the paper's main case
    amplitudes = list(results["axes"][axis])
    figure, panels = plt.subplots(len(amplitudes), 1, figsize=(8, 2.2 * len(amplitudes)), squeeze=False,
                                  sharex=True)
    for row, amplitude in enumerate(amplitudes):
        panel = panels[row][0]
        cap = 4 * threshold
        for condition in CONDITIONS:
            times, error = series[axis][amplitude][condition]
            shown = np.where(np.isinf(error), cap, np.minimum(error, cap))
            panel.plot(times, shown, color=COLOURS[condition], linewidth=1, label=condition)
        panel.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
        panel.set_ylim(0, cap * 1.05)
        panel.set_ylabel("head error (px)", fontsize=8)
        turn = panel.twinx()
        times = series[axis][amplitude][CONDITIONS[0]][0]
        turn.plot(times, np.degrees(table1_angles_rad(times, float(amplitude))), color="black", linewidth=0.6,
                  alpha=0.5)
        turn.set_ylabel(f"{axis} (°)", fontsize=8)
        panel.set_title(f"{axis} ±{amplitude}° (Table 1); errors above {cap:g} px, and frames without the "
                        "subject, at the top", fontsize=8)
    panels[-1][0].set_xlabel("time (s)")
    panels[0][0].legend(fontsize=7, loc="upper right")
    figure.tight_layout()
    paths.append(out / "head_error_over_time.png")
    _save(figure, paths[-1])
    plt.close(figure)

    figure, panel = plt.subplots(figsize=(7, 2.4))
    shades = dict(zip(STAGES, ("#95a5a6", "#2980b9", "#e67e22", "#8e44ad")))
    for k, condition in enumerate(CONDITIONS):
        left = 0.0
        stages = results["conditions"][condition]["ms_per_stage"]
        for stage in STAGES:
            value = stages.get(stage, 0.0)
            panel.barh(k, value, left=left, color=shades[stage], label=stage if k == 0 else None)
            left += value
        fps = results["conditions"][condition]["fps"]
        panel.text(left + 0.05, k, f"{fps:.0f} frames/s", va="center", fontsize=8)
    panel.set_yticks(range(len(CONDITIONS)), CONDITIONS)
    panel.set_xlabel("milliseconds per frame, one thread")
    panel.set_xlim(0, max(results["conditions"][c]["ms_per_stage"]["total"] for c in CONDITIONS) * 1.6)
    panel.legend(fontsize=7, loc="center right")
    figure.tight_layout()
    paths.append(out / "timing.png")
    _save(figure, paths[-1])
    plt.close(figure)
    return paths


def _save(figure, path: Path) -> None:
    with atomic_file(path) as f:
        figure.savefig(f, dpi=110, format="png")
