"""The report of ``mutualmocap eval paper``: one self-contained HTML file (``report.html``, the
figures embedded as data URIs, no scripts, no external files), written for a reader who has
not read the paper: what the problem is, what was run, whether the targets were met, the
figures, and every table of ``results.json``."""

from __future__ import annotations

import html
from pathlib import Path

from .html_report import embedded_figure, page_head
from .io.atomic import atomic_file

__all__ = ["write_report"]

FIGURE_CAPTIONS = {
    "example_frames.png": "Example frames with the camera turned 30°. Left: the raw depth frame the camera took. "
    "Then the image each condition gives the body tracker: naive tracks the raw frame; transform and "
    "transform+fill re-render it from a level camera at the same place. White dashed: the true skeleton; "
    "coloured: the tracked one. Nearer is darker.",
    "frames_over_threshold.png": "Share of frames where the tracked joint is more than the threshold away from "
    "the true one in the image (the paper's Fig. 12), per body part, condition, axis and amplitude. "
    "The grey tick is the same share with a still, level camera: what the tracker misses anyway.",
    "mean_error.png": "Mean image error of each body part (the paper's Fig. 11), in pixels; the dashed line is the "
    "threshold, the grey tick the level camera's.",
    "head_error_over_time.png": "The head's image error through the paper's Table 1 rotation (the paper's Fig. 10), "
    "per condition; the thin black line is the camera's angle.",
    "timing.png": "Milliseconds per frame for each stage, on one thread, measured in this run (the paper's Fig. 7).",
}
CONDITION_WORDS = {
    "naive": "the depth frame goes to the body tracker as the camera took it (the paper's baseline)",
    "transform": "the frame's points are moved into a level virtual camera at the same place and splatted "
    "into a new depth image (the paper's coordinate transformation)",
    "transform+fill": "as transform, but neighbouring pixels are meshed into triangles unless their depths "
    "differ by more than 10 cm, so that the re-rendered image has no cracks (the paper's hole filling)",
    "augmented": "as naive, but tracked by a model trained on images from rolled and pitched cameras: does "
    "training replace the correction?",
}


def write_report(results: dict, out: Path) -> Path:
    """Writes ``out``/report.html from ``results`` and the figures listed in it; returns its path."""
    out = Path(out)
    protocol = results["protocol"]
    conditions = protocol["conditions"]
    threshold = protocol["threshold_px"]
    parts = [page_head("mutualmocap: the paper's experiment"), "<h1>Motion capture from a moving camera: the paper's experiment, reproduced</h1>"]
    parts.append(
        "<p>A depth-camera body tracker works when the camera is level and still. A camera on a headset "
        "rolls and pitches with the head. The method under test (Nakamura et al., 'A Mutual Motion Capture System for Face-to-face Collaboration', 2017) re-renders every depth "
        "frame from a level virtual camera, using the headset's pose, tracks the body there, and moves the "
        "joints back to the world. This report repeats the paper's experiment on synthetic data: a standing "
        "person 2.5 m from a depth camera on a tripod, the tripod turned by the paper's Table 1 sequence (hold 1 s, "
        "+A in 1 s, hold 1 s, &minus;2A in 2 s, hold 1 s, +A in 1 s, hold 3 s) about one axis at a time.</p>")
    parts.append("<h2>What was compared</h2><ul>")
    for condition in conditions:
        parts.append(f"<li><b>{html.escape(condition)}</b>: {html.escape(CONDITION_WORDS[condition])}.</li>")
    parts.append("</ul>")
    parts.append(
        f"<p><b>The error</b> (the paper's Eq. 7) is, for the head, hands and feet, the distance in the camera's "
        f"image between where the true joint is and where the tracked joint is. A frame counts as a failure for a "
        f"body part when that distance is over {threshold:g} pixels (about a forearm's width at 2.5 m), or when "
        f"the person was not found at all. Only frames where the body part is in the camera's view count. "
        f"The 3-D error is the distance in millimetres; AP is the share of frames, ranked by the tracker's "
        f"confidence, with the joint within {protocol['ap_distance_m'] * 100:g} cm (average precision).</p>")
    parts.append(
        f"<p>Subjects: {len(protocol['subjects'])} (seeds {', '.join(map(str, protocol['subjects']))}), "
        f"{html.escape(protocol['body'])} bodies, {html.escape(protocol['motion'])} motion"
        f"{', a quick run at 15 frames/s' if protocol['quick'] else ', 60 frames/s as the sensor'}.</p>")
    parts.append(_targets(results))
    for name in results.get("figures", []):
        path = out / name
        if not path.is_file():
            continue
        parts.append(embedded_figure(path, FIGURE_CAPTIONS.get(name, name)))
    parts.append("<h2>Frames over the threshold</h2><p>Per body part: frames over the threshold / frames in "
                 "view, per condition. <i>level</i> is the still, level camera.</p>")
    parts.append(_cells_table(results, conditions, lambda e: f"{e['frames_over_threshold']}/{e['frames']}"))
    parts.append("<h2>Mean 3-D error (mm) and AP at 10 cm</h2>")
    parts.append(_cells_table(results, conditions, lambda e: "&ndash;" if e["mean_error_mm"] is None
                              else f"{e['mean_error_mm']:.0f} mm, AP {e['ap_10cm']:.2f}"))
    parts.append(_t_table(results))
    parts.append("<h2>Speed</h2><table><tr><th>condition</th><th>frames/s</th>"
                 + "".join(f"<th>{html.escape(s)} (ms)</th>" for s in next(iter(results["conditions"].values()))
                           ["ms_per_stage"]) + "</tr>")
    for condition, timing in results["conditions"].items():
        parts.append(f"<tr><td>{html.escape(condition)}</td><td>{timing['fps']}</td>"
                     + "".join(f"<td>{v:.3f}</td>" for v in timing["ms_per_stage"].values()) + "</tr>")
    parts.append("</table><p>Produced by <code>mutualmocap eval paper</code>; every number above is in "
                 "results.json beside this file (docs/paper-experiment.md lists its keys).</p></body></html>")
    path = out / "report.html"
    with atomic_file(path, "w") as f:
        f.write("\n".join(parts) + "\n")
    return path


def _targets(results: dict) -> str:
    targets = results.get("targets")
    if not targets:
        return ""
    goal = targets["targets"]
    rows = ["<h2>The targets</h2><table><tr><th>target</th><th>measured</th><th>met</th></tr>"]

    def row(what, measured, met):
        mark = '<span class="yes">yes</span>' if met else '<span class="no">no</span>'
        rows.append(f"<tr><td>{what}</td><td>{measured}</td><td>{mark}</td></tr>")

    for axis, by_amplitude in targets["over_threshold_cut"].items():
        for amplitude, by_joint in by_amplitude.items():
            for joint, entry in by_joint.items():
                cut = "&ndash;" if entry["cut"] is None else f"{entry['cut']:.0%}"
                excess = "&ndash;" if entry["cut_of_excess"] is None else f"{entry['cut_of_excess']:.0%}"
                row(f"{axis} {amplitude}°, {joint.replace('_', ' ')}: transform+fill cuts frames over the "
                    f"threshold by &ge; {goal['cut']:.0%} against naive",
                    f"{entry['naive']} &rarr; {entry['transform+fill']} ({cut}; of what the rotation added: {excess})",
                    entry["met"])
    for axis, by_amplitude in targets["error_ratio"].items():
        for amplitude, entry in by_amplitude.items():
            row(f"{axis} {amplitude}°: transform+fill's mean 3-D error within "
                f"{goal['error_ratio'] - 1:.0%} of the level camera's",
                f"{entry['transform+fill_mm']} mm vs {entry['level_mm']} mm (&times;{entry['ratio']})", entry["met"])
    row(f"transform+fill at &ge; {goal['fps_ratio']:.0%} of naive's frame rate",
        f"{targets['fps_ratio']['value']:.0%}" if targets["fps_ratio"]["value"] is not None else "&ndash;",
        targets["fps_ratio"]["met"])
    row(f"the node (transform+fill) at &ge; {goal['node_fps']:g} frames/s", f"{targets['node_fps']['value']}",
        targets["node_fps"]["met"])
    rows.append("</table><p>The cut is given twice: against all of naive's frames over the threshold, as the "
                "target states it, and against only those the rotation added over the level camera's share "
                "(the frames the tracker misses with a level camera too are not the correction's to remove).</p>")
    return "\n".join(rows)


def _cells(results: dict):
    if results.get("level"):
        yield "level", results["level"]
    for axis, by_amplitude in results["axes"].items():
        for amplitude, cell in by_amplitude.items():
            yield f"{axis} {amplitude}°", cell
    for name, cell in results.get("extensions", {}).items():
        yield name, cell


def _cells_table(results: dict, conditions, show) -> str:
    joints = results["protocol"]["joints"]
    rows = ["<table><tr><th>case</th><th>condition</th>"
            + "".join(f"<th>{html.escape(j.replace('_', ' '))}</th>" for j in joints)
            + "<th>subject not found</th></tr>"]
    for name, cell in _cells(results):
        for k, condition in enumerate(conditions):
            first = f'<td rowspan="{len(conditions)}">{html.escape(name)}</td>' if k == 0 else ""
            rows.append(f"<tr>{first}<td>{html.escape(condition)}</td>"
                        + "".join(f"<td>{show(cell[condition][j])}</td>" for j in joints)
                        + f"<td>{cell[condition][joints[0]]['frames_missed']}</td></tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _t_table(results: dict) -> str:
    joints = results["protocol"]["joints"]
    rows = ["<h2>Paired t-tests of the image error</h2><p>Over the frames where both conditions tracked the body "
            "part; t &gt; 0 means the second condition's error is lower. p below 0.01 is the paper's bar.</p>",
            "<table><tr><th>case</th><th>comparison</th>"
            + "".join(f"<th>{html.escape(j.replace('_', ' '))}</th>" for j in joints) + "</tr>"]
    for case, by_amplitude in results["t_tests"].items():
        entries = ([(case, by_amplitude)] if case in ("level",) or case in results.get("extensions", {})
                   else [(f"{case} {a}°", tests) for a, tests in by_amplitude.items()])
        for name, tests in entries:
            for k, (pair, by_joint) in enumerate(tests.items()):
                first = f'<td rowspan="{len(tests)}">{html.escape(name)}</td>' if k == 0 else ""
                cells = []
                for j in joints:
                    e = by_joint[j]
                    cells.append("&ndash;" if e["t"] is None else f"t = {e['t']:.1f}, p = {e['p']:.2g}")
                rows.append(f"<tr>{first}<td>{html.escape(pair)}</td>" + "".join(f"<td>{c}</td>" for c in cells)
                            + "</tr>")
    rows.append("</table>")
    return "\n".join(rows)
