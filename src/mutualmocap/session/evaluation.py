"""Association, fusion and co-location measured on a synthetic scenario, end to end (issue 6's
targets; docs/fusion.md): every headset's recording goes through the node (transform+fill, level Base),
its skeletons (in the world, by the pose the headset believes) and the believed headset poses
go to :class:`~.fusion.SessionFusion` frame by frame, and the result is scored against the
truth.

- Association: an observed skeleton is right when the user it was given to is the person whose
  true torso is nearest its torso (or "" when that person wears no headset).
- Errors: per person and frame, the mean distance in mm over the joints other than the head that
  at least one of its observers' cameras saw (the table hides the legs), of the fused skeleton
  and of each single observer's, for headset users two or more observers saw (the fused head is
  the headset's, which no single observer has, so it is left out).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ..geometry import invert_rigid
from ..skeleton import JOINTS
from .fusion import Observation, SessionFusion

__all__ = ["evaluate_fusion", "evaluate_colocation"]

TORSO = JOINTS.index("torso")
BODY = np.array([j != "head" for j in JOINTS])


def _streams(scenario: str, seed: int, seconds: float, frame_rate_hz: float, body_assets) -> list:
    """Every headset's recording through the node: [(user, wearer, [(frame, NodeFrame,
    world_from_hmd believed)])]."""
    from ..io.recording import open_recording
    from ..node import Node
    from ..synth.headset import camera_mount
    from ..synth.scenarios import build_scenario, write_scenario

    built = build_scenario(scenario, seed=seed, seconds=seconds, frame_rate_hz=frame_rate_hz, body_assets=body_assets)
    camera_from_hmd = invert_rigid(camera_mount())
    streams = []
    with tempfile.TemporaryDirectory(prefix="mutualmocap-session-") as scratch:
        for path in write_scenario(built, Path(scratch)):
            recording = open_recording(path)
            node = Node(recording.intrinsics, condition="transform+fill")
            frames = []
            for frame in recording.frames():
                result = node.process(frame.depth_m, frame.world_from_camera, frame.timestamp_ns)
                frames.append((frame, result, frame.world_from_camera @ camera_from_hmd))
            streams.append((recording.node_id, recording.metadata["wearer"], frames))
    return streams


def evaluate_fusion(scenario: str = "group", *, seed: int = 0, seconds: float = 3.0, frame_rate_hz: float = 15.0,
                    body_assets=None) -> dict:
    """Runs ``scenario`` (``face-to-face`` or ``group``) and returns {frames, observations,
    association_correct, association_share, fused_mm, best_single_mm (per frame, the observer
    that was best in that frame: an oracle), mean_single_mm, best_observer_mm (per person, the
    one observer best over the run) with fused_on_best_observer_frames_mm (the fused skeleton
    over that observer's frames), multi_view_frames, fused_better_share}."""
    streams = _streams(scenario, seed, seconds, frame_rate_hz, body_assets)
    fusion = SessionFusion()
    wearer_of = {user: wearer for user, wearer, _ in streams}
    user_of = {wearer: user for user, wearer in wearer_of.items()}
    correct = total = 0
    fused_errors, best_single, mean_single, better = [], [], [], []
    by_observer: dict = {}  # (person, observer) -> [(fused mm, that observer's mm)] per multi-view frame
    for k in range(len(streams[0][2])):
        truth = streams[0][2][k][0].joints_in_world  # {person id: (15, 3)}, the same for every camera
        headsets = {user: frames[k][2] for user, _, frames in streams}
        visible_of = {user: frames[k][0].joints_visible for user, _, frames in streams}
        observations, true_person = [], []
        for user, _, frames in streams:
            frame, result, _ = frames[k]
            for p in result.people:
                observations.append(Observation(user, p.track_id, frame.timestamp_ns, p.joints_in_world,
                                                p.confidence, p.supported))
                true_person.append(min(truth, key=lambda pid: np.linalg.norm(truth[pid][TORSO] - p.joints_in_world[TORSO])))
        people = fusion.update(int(streams[0][2][k][0].timestamp_ns), observations, headsets)
        owners = fusion.last_owners  # the association the fusion used
        for owner, pid in zip(owners, true_person):
            total += 1
            correct += owner == user_of.get(pid, "")
        for person in people:
            if not person.user:
                continue
            pid = wearer_of[person.user]
            mine = [o for o, owner in zip(observations, owners) if owner == person.user]
            if len(mine) < 2:
                continue
            visible = np.zeros(len(JOINTS), bool)
            for o in mine:
                visible |= np.asarray(visible_of[o.observer].get(pid, np.zeros(len(JOINTS), bool)), bool)
            joints = visible & BODY
            if not joints.any():
                continue
            fused = float(np.linalg.norm(person.joints - truth[pid], axis=1)[joints].mean() * 1e3)
            singles = [float(np.linalg.norm(o.joints - truth[pid], axis=1)[joints].mean() * 1e3) for o in mine]
            fused_errors.append(fused)
            best_single.append(min(singles))
            mean_single.append(float(np.mean(singles)))
            better.append(fused < float(np.mean(singles)))
            for o, single in zip(mine, singles):
                by_observer.setdefault((pid, o.observer), []).append((fused, single))
    # the best single observer of each person: the one with the lowest mean error over the
    # multi-view frames it saw them in (at least 3); the fused skeleton over those same frames
    best_observer, fused_on_best = [], []
    for pid in {pid for pid, _ in by_observer}:
        candidates = [rows for (who, _), rows in by_observer.items() if who == pid and len(rows) >= 3]
        if candidates:
            rows = min(candidates, key=lambda r: np.mean([single for _, single in r]))
            best_observer.extend(single for _, single in rows)
            fused_on_best.extend(fused for fused, _ in rows)
    return {"scenario": scenario, "seed": seed, "frames": len(streams[0][2]), "observations": total,
            "best_observer_mm": round(float(np.mean(best_observer)), 1) if best_observer else None,
            "fused_on_best_observer_frames_mm": round(float(np.mean(fused_on_best)), 1) if fused_on_best else None,
            "association_correct": correct, "association_share": round(correct / total, 4) if total else None,
            "multi_view_frames": len(fused_errors),
            "fused_mm": round(float(np.mean(fused_errors)), 1) if fused_errors else None,
            "best_single_mm": round(float(np.mean(best_single)), 1) if best_single else None,
            "mean_single_mm": round(float(np.mean(mean_single)), 1) if mean_single else None,
            "fused_better_share": round(float(np.mean(better)), 3) if better else None}


def evaluate_colocation(*, seed: int = 0, seconds: float = 10.0, frame_rate_hz: float = 15.0, body_assets=None,
                        offset_yaw_deg: float = 70.0, offset_m=(1.5, 0.0, -2.0)) -> dict:
    """Face to face, headset 2 tracking in a space of its own (``local_from_world``: a turn of
    ``offset_yaw_deg`` about +Y and a shift of ``offset_m``), through the hub's own co-location
    (an in-process ``Hub(colocate=True)``: headset 1's space is the session's): headset 2's
    ``session_from_local`` after ``seconds`` against the truth: {pairs, kept, rms_m (of the last
    fit), placed_after_s, yaw_error_deg, position_error_m (at the users' heads)}."""
    from .fusion import head_from_headset
    from .hub import Hub, NodeMessages

    streams = _streams("face-to-face", seed, seconds, frame_rate_hz, body_assets)
    (user_a, _, frames_a), (user_b, _, frames_b) = streams
    angle = np.radians(offset_yaw_deg)
    local_from_world = np.eye(4)
    local_from_world[:3, :3] = [[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]]
    local_from_world[:3, 3] = offset_m

    class _Local:  # a NodePerson seen by headset 2, in its own space
        def __init__(self, p):
            self.track_id, self.confidence, self.supported = p.track_id, p.confidence, p.supported
            self.joints_in_world = p.joints_in_world @ local_from_world[:3, :3].T + local_from_world[:3, 3]

    clock = [0]
    hub = Hub(None, None, rate_hz=frame_rate_hz, clock_ns=lambda: clock[0], colocate=True)
    senders = {u: NodeMessages(u, clock_ns=lambda: clock[0]) for u in (user_a, user_b)}
    placed_after = None
    try:
        for sender in senders.values():
            hub.receive(sender.hello(), 0)
        for (frame_a, seen_a, hmd_a), (frame_b, seen_b, hmd_b) in zip(frames_a, frames_b):
            clock[0] = t = int(frame_a.timestamp_ns)
            hub.receive(senders[user_a].pose(hmd_a, t), t)
            hub.receive(senders[user_b].pose(local_from_world @ hmd_b, t), t)
            hub.receive(senders[user_a].skeletons(seen_a.people, t), t)
            hub.receive(senders[user_b].skeletons([_Local(p) for p in seen_b.people], t), t)
            hub.tick(t)
            if placed_after is None and hub.colocator.placed(user_b):
                placed_after = t * 1e-9
    finally:
        hub.close()
    if hub.colocator.reference != user_a or not hub.colocator.placed(user_b):
        return {"seed": seed, "seconds": seconds, "placed_after_s": None, "pairs": 0, "kept": 0, "rms_m": None,
                "yaw_error_deg": None, "position_error_m": None}
    transform, fit = hub.colocator.session_from_local[user_b], hub.colocator.fits[user_b]
    truth = invert_rigid(local_from_world)
    heads = np.array([head_from_headset(local_from_world @ h) for h in (frames_a[-1][2], frames_b[-1][2])])
    error = np.linalg.norm(heads @ transform[:3, :3].T + transform[:3, 3] - (heads @ truth[:3, :3].T + truth[:3, 3]),
                           axis=1)
    yaw_error = np.degrees(np.arccos(np.clip((np.trace(transform[:3, :3].T @ truth[:3, :3]) - 1) / 2, -1, 1)))
    return {"seed": seed, "seconds": seconds, "placed_after_s": round(placed_after, 2), "pairs": fit["pairs"],
            "kept": fit["kept"], "rms_m": fit["rms_m"], "yaw_error_deg": round(float(yaw_error), 3),
            "position_error_m": round(float(error.max()), 4)}
