"""``mutualmocap demo``: the whole system on a synthetic face-to-face session, in one process
(issue 7; docs/demo.md).

Two people with headsets talk across a table; each headset's depth camera sees the other. The
demo renders both cameras (built-in capsule bodies and conversation motion, with their own head
motion, or the real CMU motion and MakeHuman bodies when given), runs each headset's node under
the paper's three conditions (``naive``, ``transform``, ``transform+fill``) frame by frame,
sends the ``transform+fill`` node's skeletons and the headset poses to an in-process hub (the
same messages, checks, fusion and session recording as over ZeroMQ), and writes, at the top of
``out``:

- ``report.html``: one self-contained page, pictures (raw and corrected depth with the true and
  tracked skeletons, the conditions' errors and frame rates, the session seen from above);
- ``person<id>_<user>.bvh``: each user's fused skeleton over the session;
- ``session.rrd``: the session in rerun (``rerun session.rrd`` opens it; docs/view.md);
- ``session.mmsess``: every hub message (``mutualmocap replay`` reads it);
- ``summary.json``: every figure of the terminal's table, and ``recordings/``: one recording
  per headset (``mutualmocap run`` reads them).

The errors are the paper's (Eq. 7): the pixel distance in the original depth image between the
true and the tracked joint, for the head, hands and feet, counted over the threshold of
``THRESHOLD_PX_AT_320`` px at 320 pixels wide; and the 3-D error of every joint the camera saw.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .geometry import invert_rigid, transform_points
from .node import CONDITIONS, Node
from .paper_experiment import PAPER_JOINTS, THRESHOLD_PX_AT_320
from .skeleton import JOINTS

__all__ = ["run_demo", "DEMO_OUTPUTS"]

#: What the demo writes at the top of its folder, besides one BVH per user.
DEMO_OUTPUTS = ("report.html", "demo-frames.png", "demo-conditions.png", "demo-session.png", "session.rrd",
                "session.mmsess", "summary.json", "recordings")

#: The corrected conditions' Base: this far below the partner's headset, within these heights (m).
BASE_BELOW_HEAD_M = 0.45
BASE_HEIGHTS_M = (0.9, 1.8)

_PAPER_INDEX = [JOINTS.index(name) for name in PAPER_JOINTS]
_TORSO = JOINTS.index("torso")
_HEAD = JOINTS.index("head")
_COLOURS = {"naive": "#c0392b", "transform": "#2980b9", "transform+fill": "#27ae60"}


def run_demo(out, *, seconds: float = 6.0, frame_rate_hz: float = 30.0, seed: int = 0, mocap=None,
             body_assets=None, head_traces=None, progress=None) -> dict:
    """Runs the demo into the folder ``out`` (created) and returns the summary (also written to
    ``summary.json``). mocap, body_assets, head_traces: the real data's folders (None: the
    built-in motion and bodies). progress(stage, done, total): after each step of each stage."""
    from .session.hub import Hub, NodeMessages
    from .session.view import RerunView
    from .synth.headset import camera_mount
    from .synth.scenarios import build_scenario, write_scenario

    seconds, frame_rate_hz = float(seconds), float(frame_rate_hz)
    if not (math.isfinite(seconds) and 1.0 <= seconds <= 60.0):
        raise ValueError(f"--seconds: expected a session of 1 to 60 seconds, got {seconds}")
    if not (math.isfinite(frame_rate_hz) and 5.0 <= frame_rate_hz <= 60.0):
        raise ValueError(f"--frame-rate: expected 5 to 60 frames per second, got {frame_rate_hz}")
    for name, folder in (("--mocap", mocap), ("--body-assets", body_assets), ("--head-traces", head_traces)):
        if folder is not None and not Path(folder).is_dir():
            raise FileNotFoundError(f"{name}: expected a folder, {folder} is not one")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out: expected a folder, {out} is a file")
    out.mkdir(parents=True, exist_ok=True)
    report = progress or (lambda stage, done, total: None)

    scenario = build_scenario("face-to-face", seconds=seconds, frame_rate_hz=frame_rate_hz, seed=seed,
                              body_assets=body_assets, mocap=mocap, head_traces=head_traces)
    paths = write_scenario(scenario, out / "recordings",
                           progress=lambda done, total: report("render", done, total))
    from .io.recording import open_recording

    recordings = [open_recording(p) for p in paths]
    K = recordings[0].intrinsics
    threshold_px = THRESHOLD_PX_AT_320 * K.width / 320.0
    camera_from_hmd = invert_rigid(camera_mount())
    frame_count = len(recordings[0])

    clock = [0]  # the hub's clock in the in-process mode: the session's own time
    hub = Hub(None, None, rate_hz=frame_rate_hz, record=out / "session.mmsess", clock_ns=lambda: clock[0])
    view = RerunView(save=out / "session.rrd")
    try:
        senders = {r.node_id: NodeMessages(r.node_id, sensor=str(r.metadata.get("sensor", "")),
                                           software="mutualmocap demo", clock_ns=lambda: clock[0])
                   for r in recordings}
        for sender in senders.values():
            hub.receive(sender.hello(), clock[0])
        # the corrected conditions aim a level Base at the partner (the paper's future work, the
        # ``target`` policy): at the headset's eye height a level view holds only the partner's
        # head and shoulders; the partner's own headset says where they are
        nodes = {r.node_id: {c: Node(r.intrinsics, condition=c, base="target") for c in CONDITIONS}
                 for r in recordings}
        wearer_of = {r.node_id: r.metadata["wearer"] for r in recordings}
        scores = {c: {"px": [], "mm": [], "ms": []} for c in CONDITIONS}
        session = {"states": [], "fused_mm": [], "associated": 0, "people_states": 0,
                   "heads": {}, "true_heads": {}}
        example_at = frame_count // 2
        examples = {}
        streams = [r.frames() for r in recordings]
        for k in range(frame_count):
            frames = {r.node_id: next(s) for r, s in zip(recordings, streams)}
            t_ns = next(iter(frames.values())).timestamp_ns
            clock[0] = t_ns
            view.set_time(t_ns)
            heads = {node_id: (frame.world_from_camera @ camera_from_hmd)[:3, 3] for node_id, frame in frames.items()}
            for node_id, frame in frames.items():
                partner = next(head for other, head in heads.items() if other != node_id)
                # the Base at the partner's chest, within the tracker's trained camera heights
                chest_m = float(np.clip(partner[1] - BASE_BELOW_HEAD_M, *BASE_HEIGHTS_M))
                results = {}
                for condition, node in nodes[node_id].items():
                    result = node.process(frame.depth_m, frame.world_from_camera, frame.timestamp_ns,
                                          target_in_world=partner, base_height_m=chest_m)
                    results[condition] = result
                    _score(scores[condition], result, frame, wearer_of[node_id], K)
                tracked = results["transform+fill"]
                world_from_hmd = frame.world_from_camera @ camera_from_hmd  # as the headset believes
                hub.receive(senders[node_id].pose(world_from_hmd, t_ns), t_ns)
                hub.receive(senders[node_id].skeletons(tracked.people, t_ns), t_ns)
                view.camera(node_id, "camera", K, frame.world_from_camera, frame.depth_m)
                view.camera(node_id, "base", K, tracked.world_from_base, tracked.depth_m)
                view.headset(node_id, world_from_hmd)
                if k == example_at:
                    examples[node_id] = (frame, results)
            state = hub.tick(t_ns)
            view.people(state.people)
            _score_session(session, state, next(iter(frames.values())), frames, wearer_of)
            report("track", k + 1, frame_count)
        rrd = view.close()
    except BaseException:
        view.abort()
        raise
    finally:
        hub.close()

    from .io.bvh_writer import write_session_bvh

    # one BVH per user (headset wearer): a person without a headset here is a false track (a
    # cabinet taken for someone); it is counted in the summary instead
    users_only = [(t, {pid: entry for pid, entry in present.items() if entry[0]}) for t, present in session["states"]]
    bvh = write_session_bvh(users_only, out)
    summary = _summary(scenario, scores, session, threshold_px, frame_count, hub)
    summary["outputs"] = sorted([p.name for p in bvh] + list(DEMO_OUTPUTS))
    figures = _figures(out, examples, summary, session, K)
    _write_report(out, summary, figures)
    report("report", 1, 1)
    from .io.atomic import atomic_file

    with atomic_file(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2)
        f.write("\n")
    assert rrd is not None
    return summary


def _score(score: dict, result, frame, wearer, K) -> None:
    """Adds one node's frame under one condition to ``score``: per person the camera sees (the
    wearer is behind it), the paper joints' pixel errors (NaN: out of view; inf: not found) and
    every visible joint's 3-D error."""
    score["ms"].append(result.timings_ms["total"])
    camera_from_world = invert_rigid(frame.world_from_camera_true)
    for pid, truth in frame.joints_in_world.items():
        if pid == wearer:
            continue
        visible = frame.joints_visible.get(pid, np.ones(len(JOINTS), bool))
        if not visible[_TORSO]:
            continue
        true_in_camera = transform_points(camera_from_world, truth)
        true_px = _pixels(K, true_in_camera)
        in_view = visible[_PAPER_INDEX] & np.isfinite(true_px[_PAPER_INDEX]).all(axis=1)
        people = result.people
        person = min(people, key=lambda p: np.linalg.norm(p.joints_in_world[_TORSO] - truth[_TORSO])) if people else None
        if person is None or np.linalg.norm(person.joints_in_world[_TORSO] - truth[_TORSO]) > 0.5:
            score["px"].append(np.where(in_view, np.inf, np.nan))
            continue
        tracked_px = _pixels(K, transform_points(camera_from_world, person.joints_in_world))
        error = np.linalg.norm(tracked_px[_PAPER_INDEX] - true_px[_PAPER_INDEX], axis=1)
        error[~np.isfinite(error)] = np.inf
        score["px"].append(np.where(in_view, error, np.nan))
        seen = visible & person.supported
        score["mm"].extend(np.linalg.norm(person.joints_in_world[seen] - truth[seen], axis=1) * 1e3)


def _score_session(session: dict, state, frame, frames: dict, wearer_of: dict) -> None:
    """The hub's state against the truth: is each user's person the wearer, and how far are
    the fused joints some camera saw from the true ones (the head is the headset's)."""
    session["states"].append((state.state_t_ns, {p.person: (p.user, p.joints) for p in state.people}))
    truth = frame.joints_in_world
    for p in state.people:
        session["heads"].setdefault(p.person, []).append(p.joints[_HEAD, [0, 2]])
        if not p.user:
            continue
        wearer = wearer_of.get(p.user)
        session["people_states"] += 1
        if wearer not in truth:
            continue
        nearest = min(truth, key=lambda pid: np.linalg.norm(truth[pid][_TORSO] - p.joints[_TORSO]))
        session["associated"] += int(nearest == wearer)
        session["true_heads"].setdefault(p.person, []).append(truth[wearer][_HEAD, [0, 2]])
        seen_by_some = np.zeros(len(JOINTS), bool)  # only joints some camera saw count
        for other in frames.values():
            seen_by_some |= other.joints_visible.get(wearer, np.zeros(len(JOINTS), bool))
        body = p.seen & seen_by_some
        body[_HEAD] = False
        if body.any():
            session["fused_mm"].append(float(np.mean(np.linalg.norm(p.joints[body] - truth[wearer][body], axis=1)) * 1e3))


def _pixels(K, points_in_camera: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of camera points; NaN where a point is not in front of the camera or off
    the image."""
    uv = K.project_ahead(points_in_camera)
    with np.errstate(invalid="ignore"):  # NaN compares False: off the image too
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < K.width) & (uv[:, 1] >= 0) & (uv[:, 1] < K.height)
    return np.where(inside[:, None], uv, np.nan)


def _summary(scenario, scores: dict, session: dict, threshold_px: float, frames: int, hub) -> dict:
    conditions = {}
    for condition, score in scores.items():
        px = np.array(score["px"]) if score["px"] else np.empty((0, len(PAPER_JOINTS)))
        joints = {}
        for j, name in enumerate(PAPER_JOINTS):
            counted = ~np.isnan(px[:, j])
            over = int(np.sum(px[counted, j] > threshold_px))
            joints[name] = {"frames": int(counted.sum()), "frames_over_threshold": over,
                            "share_over_threshold": round(over / counted.sum(), 4) if counted.any() else None}
        ms = float(np.mean(score["ms"]))
        conditions[condition] = {"joints": joints,
                                 "mean_error_mm": round(float(np.mean(score["mm"])), 1) if score["mm"] else None,
                                 "ms_per_frame": round(ms, 3), "fps": round(1e3 / ms, 1)}
    associated = session["associated"] / session["people_states"] if session["people_states"] else None
    return {
        "scenario": {"name": scenario.name, **{k: v for k, v in scenario.parameters.items()}},
        "frames": frames, "threshold_px": threshold_px, "conditions": conditions,
        "session": {"states": hub.states_sent, "association_share": None if associated is None else round(associated, 4),
                    "people_without_headset": len({pid for _, present in session["states"]
                                                   for pid, (user, _) in present.items() if not user}),
                    "fused_error_mm": round(float(np.mean(session["fused_mm"])), 1) if session["fused_mm"] else None,
                    "refused_messages": dict(hub.refused)},
    }


def format_summary(summary: dict) -> str:
    """The terminal's table of a demo's summary."""
    names = {"head": "head", "left_hand": "l.hand", "right_hand": "r.hand", "left_foot": "l.foot",
             "right_foot": "r.foot"}
    lines = [f"face-to-face session: 2 headsets, {summary['frames']} frames each; frames over "
             f"{summary['threshold_px']:g} px (the paper's error), 3-D error, speed:",
             f"  {'condition':16s}" + "".join(f"{names[j]:>8s}" for j in PAPER_JOINTS)
             + f"{'mean mm':>9s}{'frames/s':>10s}"]
    for condition, c in summary["conditions"].items():
        cells = ["      --" if c["joints"][j]["share_over_threshold"] is None
                 else f"{100 * c['joints'][j]['share_over_threshold']:7.0f}%" for j in PAPER_JOINTS]
        mm = "--" if c["mean_error_mm"] is None else f"{c['mean_error_mm']:.0f}"
        lines.append(f"  {condition:16s}" + "".join(cells) + f"{mm:>9s}{c['fps']:>10.0f}")
    s = summary["session"]
    share = "--" if s["association_share"] is None else f"{100 * s['association_share']:.1f}%"
    fused = "--" if s["fused_error_mm"] is None else f"{s['fused_error_mm']:.0f} mm"
    lines.append(f"hub: {s['states']} states; each headset's user found in {share} of them; fused body error {fused} "
                 "(joints some camera saw, the head from the headset)")
    if s["people_without_headset"]:
        lines.append(f"hub: {s['people_without_headset']} other people tracked for a while (nobody without a headset is "
                     "in this scene: false tracks, furniture taken for a person); no BVH is written for them")
    if s["refused_messages"]:
        lines.append("hub refused: " + ", ".join(f"{k} {v}" for k, v in s["refused_messages"].items()))
    return "\n".join(lines)


def _figures(out: Path, examples: dict, summary: dict, session: dict, K) -> list[tuple[Path, str]]:
    """The report's PNGs, written beside it (the report embeds them too)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .paper_figures import draw_skeleton
    from .session.view import person_colour

    figures = []
    # 1. each headset's frame: raw depth (naive tracks it) and the level Base image
    rows = len(examples)
    figure, grid = plt.subplots(rows, 2, figsize=(8.0, 3.0 * rows), squeeze=False)
    for row, (node_id, (frame, results)) in enumerate(sorted(examples.items())):
        truth = {pid: j for pid, j in frame.joints_in_world.items()}
        for column, (condition, title) in enumerate((("naive", "raw depth: what the tracker sees without correction"),
                                                     ("transform+fill", "corrected to a level camera (transform+fill)"))):
            result = results[condition]
            panel = grid[row][column]
            depth = result.depth_m
            valid = depth[depth > 0]
            low, high = np.percentile(valid, [1, 99]) if valid.size else (0.0, 1.0)
            panel.imshow(np.where(depth > 0, depth, np.nan), cmap="viridis", vmin=low, vmax=high)
            camera_from_world = invert_rigid(frame.world_from_camera_true if condition == "naive"
                                             else result.world_from_base)
            K_dict = {"fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy}
            for joints in truth.values():
                draw_skeleton(panel, K_dict, transform_points(camera_from_world, joints), "white", "--")
            for person in result.people:
                draw_skeleton(panel, K_dict, transform_points(camera_from_world, person.joints_in_world),
                              _COLOURS[condition], "-")
            panel.set_xlim(0, K.width)
            panel.set_ylim(K.height, 0)
            panel.set_xticks([])
            panel.set_yticks([])
            panel.set_title(f"{node_id}: {title}", fontsize=8)
    figure.tight_layout()
    figures.append((_save(figure, out / "demo-frames.png"),
                    "One moment of the session from each headset. Left: the raw depth frame of the tilted head-mounted "
                    "camera, tracked as it is (naive). Right: the same frame re-rendered from a level virtual camera with "
                    "hole filling, then tracked. White dashed: the true skeletons; coloured: the tracked ones."))
    # 2. errors and speed per condition
    conditions = list(summary["conditions"])
    figure, (left, middle, right) = plt.subplots(1, 3, figsize=(12.0, 3.4))
    width = 0.8 / len(conditions)
    for i, condition in enumerate(conditions):
        c = summary["conditions"][condition]
        shares = [100 * (c["joints"][j]["share_over_threshold"] or 0.0) for j in PAPER_JOINTS]
        left.bar(np.arange(len(PAPER_JOINTS)) + (i - (len(conditions) - 1) / 2) * width, shares, width,
                 color=_COLOURS[condition], label=condition)
    left.set_xticks(np.arange(len(PAPER_JOINTS)), [j.replace("_", " ") for j in PAPER_JOINTS], fontsize=7)
    left.set_ylabel(f"% of frames over {summary['threshold_px']:g} px")
    left.legend(fontsize=7)
    left.set_title("the paper's error: frames over the threshold", fontsize=9)
    middle.bar(conditions, [summary["conditions"][c]["mean_error_mm"] or 0.0 for c in conditions],
               color=[_COLOURS[c] for c in conditions])
    middle.set_ylabel("mm")
    middle.set_title("mean 3-D error of the joints in view", fontsize=9)
    right.bar(conditions, [summary["conditions"][c]["fps"] for c in conditions], color=[_COLOURS[c] for c in conditions])
    right.set_ylabel("frames/s (one thread)")
    right.set_title("the node's speed (correction + tracking)", fontsize=9)
    for panel in (middle, right):
        panel.tick_params(axis="x", labelsize=7)
    figure.tight_layout()
    figures.append((_save(figure, out / "demo-conditions.png"),
                    "The paper's three conditions over the whole session, both headsets. Left: how often the head, hands "
                    "and feet are tracked more than the threshold away from the truth in the camera's image (feet behind "
                    "the table are not counted). Middle: the 3-D error. Right: frames per second."))
    # 3. the session from above
    figure, panel = plt.subplots(figsize=(5.0, 5.0))
    for person, heads in sorted(session["heads"].items()):
        track = np.array(heads)
        colour = "#%02x%02x%02x" % person_colour(person)
        panel.plot(track[:, 0], track[:, 1], color=colour, label=f"person {person}: fused head")
        if person in session["true_heads"]:
            true = np.array(session["true_heads"][person])
            panel.plot(true[:, 0], true[:, 1], color=colour, linestyle=":", label=f"person {person}: true head")
    last = session["states"][-1][1]
    for person, (user, joints) in sorted(last.items()):
        colour = "#%02x%02x%02x" % person_colour(person)
        panel.scatter(joints[:, 0], joints[:, 2], s=8, color=colour)
    panel.add_patch(matplotlib.patches.Rectangle((-0.4, -0.35), 0.8, 0.7, color="#b08850", alpha=0.4, label="table"))
    panel.set_aspect("equal")
    panel.set_xlabel("x (m)")
    panel.set_ylabel("z (m)")
    panel.legend(fontsize=7)
    panel.set_title("the session from above (the hub's fused state)", fontsize=9)
    figure.tight_layout()
    figures.append((_save(figure, out / "demo-session.png"),
                    "The hub's view: each person's fused head over the session (solid) against the truth (dotted), and "
                    "everyone's joints at the end, from above."))
    return figures


def _save(figure, path: Path) -> Path:
    import matplotlib.pyplot as plt

    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path


def _write_report(out: Path, summary: dict, figures: list[tuple[Path, str]]) -> Path:
    import html

    from .html_report import embedded_figure, page_head
    from .io.atomic import atomic_file

    parts = [page_head("mutualmocap demo"), "<h1>mutualmocap: a face-to-face session, captured by the headsets</h1>",
             "<p>Two people wearing headsets talk across a table. Each headset carries a depth camera that looks at "
             "the other person. A depth body tracker needs a level, still camera, and a head-mounted camera is "
             "neither: it rolls, pitches and moves with the head. Each headset's node therefore re-renders every "
             "depth frame from a level virtual camera at the headset, using the headset's pose, fills the cracks by "
             "meshing neighbouring depth pixels, tracks the body there and moves the joints back to the world "
             "(Nakamura et al., 'A Mutual Motion Capture System for Face-to-face Collaboration', 2017). The hub "
             "gathers what every headset saw, works out whose body each skeleton is from where the headsets are, "
             "and fuses it into one skeleton per person.</p>",
             f"<p>This session is synthetic: {summary['frames']} frames per headset at "
             f"{summary['scenario']['frame_rate_hz']:g} frames/s, rendered with a structured-light sensor model "
             f"(bodies: {html.escape(summary['scenario']['body_assets'] or 'built-in capsules')}; motion: "
             f"{html.escape(summary['scenario']['mocap'] or 'built-in conversation motion')}; head motion: "
             f"{html.escape(summary['scenario']['head_traces'] or 'the motion’s own')}).</p>",
             "<h2>The three conditions</h2><table><tr><th>condition</th>"
             + "".join(f"<th>{html.escape(j.replace('_', ' '))} over {summary['threshold_px']:g} px</th>" for j in PAPER_JOINTS)
             + "<th>mean 3-D error</th><th>frames/s</th></tr>"]
    for condition, c in summary["conditions"].items():
        cells = []
        for j in PAPER_JOINTS:
            e = c["joints"][j]
            cells.append("&ndash; (not in view)" if e["frames"] == 0
                         else f"{e['frames_over_threshold']}/{e['frames']}")
        mm = "&ndash;" if c["mean_error_mm"] is None else f"{c['mean_error_mm']:.0f} mm"
        parts.append(f"<tr><td>{html.escape(condition)}</td>" + "".join(f"<td>{x}</td>" for x in cells)
                     + f"<td>{mm}</td><td>{c['fps']:.0f}</td></tr>")
    parts.append("</table>")
    s = summary["session"]
    found = "&ndash;" if s["association_share"] is None else f"{100 * s['association_share']:.1f} %"
    fused = "&ndash;" if s["fused_error_mm"] is None else f"{s['fused_error_mm']:.0f} mm"
    parts.append(f"<h2>The session</h2><p>The hub published {s['states']} states. Each headset's user was found "
                 f"(the right body given to the right headset) in {found} of them; the fused body joints some "
                 f"camera saw are {fused} from the truth on average (the head comes from the person's own "
                 "headset).</p>")
    for path, caption in figures:
        parts.append(embedded_figure(path, caption))
    parts.append("<h2>Files</h2><ul>"
                 "<li><code>person&lt;id&gt;_&lt;user&gt;.bvh</code>: each user's fused motion (Blender: File, Import, "
                 "Motion Capture).</li>"
                 "<li><code>session.rrd</code>: the session in 3-D, with both cameras' raw and corrected depth "
                 "(<code>rerun session.rrd</code>).</li>"
                 "<li><code>session.mmsess</code>: every message the hub received and sent "
                 "(<code>mutualmocap replay session.mmsess</code>).</li>"
                 "<li><code>recordings/</code>: each headset's depth frames and poses "
                 "(<code>mutualmocap run recordings/headset1.mcap --out skeletons.jsonl</code>).</li>"
                 "<li><code>summary.json</code>: every number on this page.</li></ul></body></html>")
    path = out / "report.html"
    with atomic_file(path, "w") as f:
        f.write("\n".join(parts) + "\n")
    return path
