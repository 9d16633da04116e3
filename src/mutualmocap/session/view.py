"""The session in rerun (issue 6, docs/view.md): every person's skeleton in the world, every
camera's pose with its raw and corrected depth, every headset, on one ``session`` timeline.

Entity paths (the world is the project's: right-handed, Y up, metres):

- ``world/people/person<id>``: the 15 joints (``points``) and the bones (``bones``), in the
  person's colour where some observer saw the joint, grey where it comes from the headset alone
  or is held; labelled with the user (the headset's node id) when there is one.
- ``world/<node>/camera``: the depth camera's pose (``world_from_camera``), a pinhole with the
  intrinsics (OpenCV axes: x right, y down, z forward) and the raw depth image under it.
- ``world/<node>/base``: the level Base camera the node corrected to, with the corrected depth.
- ``world/<node>/headset``: the headset's pose (``world_from_hmd``).

:class:`RerunView` streams to an ``.rrd`` file (written under a temporary name and moved into
place by :meth:`RerunView.close`, so a failed run leaves no half-written file), to a viewer it
spawns, or both.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np

from ..camera import Intrinsics
from ..skeleton import BONES, JOINT_INDEX

__all__ = ["RerunView", "NodeTrack", "log_message", "log_node_frame", "person_colour", "view_session", "view_recording",
           "view_hub"]

_BONE_PAIRS = np.array([(JOINT_INDEX[a], JOINT_INDEX[b]) for a, b in BONES])
_UNSEEN = (150, 150, 150)
_PALETTE = ((230, 85, 13), (49, 130, 189), (49, 163, 84), (117, 107, 177), (214, 39, 40), (140, 86, 75),
            (227, 119, 194), (188, 189, 34))


def person_colour(person: int) -> tuple[int, int, int]:
    """A person's colour in every view: one of eight, by session id."""
    return _PALETTE[int(person) % len(_PALETTE)]


class RerunView:
    """A rerun recording of a session. save: an ``.rrd`` path to write (its folder must exist);
    spawn: also start a rerun viewer (needs a display). At least one of the two."""

    def __init__(self, *, save: str | os.PathLike | None = None, spawn: bool = False,
                 application_id: str = "mutualmocap"):
        import rerun as rr

        if save is None and not spawn:
            raise ValueError("RerunView: expected save=PATH.rrd, spawn=True or both")
        self._rr = rr
        self.path = None if save is None else Path(save)
        self._partial = None
        self._present: set[str] = set()  # the people's entity paths logged last
        self.rec = rr.RecordingStream(application_id)
        if self.path is not None:
            if self.path.suffix != ".rrd":
                raise ValueError(f"save: expected a path ending in .rrd, got {str(self.path)!r}")
            if not self.path.parent.is_dir():
                raise FileNotFoundError(f"save: the folder {self.path.parent} does not exist")
            # rerun makes the file (with the user's umask); it gets its name only when complete
            self._partial = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex}.partial")
            self.rec.save(str(self._partial))
        if spawn:
            self.rec.spawn(connect=True)
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)

    def set_time(self, t_ns: int) -> None:
        """What is logged next belongs to ``t_ns`` on the ``session`` timeline."""
        self.rec.set_time("session", duration=np.timedelta64(int(t_ns), "ns"))

    def camera(self, node: str, name: str, intrinsics: Intrinsics, world_from_camera, depth_m=None) -> None:
        """A camera of ``node`` (``name``: ``camera`` for the raw one, ``base`` for the level
        Base) at ``world_from_camera``, with its depth image (H, W) float32 metres, 0 = none."""
        rr = self._rr
        pose = np.asarray(world_from_camera, dtype=np.float64)
        path = f"world/{node}/{name}"
        self.rec.log(path, rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
        K = intrinsics
        self.rec.log(path, rr.Pinhole(image_from_camera=[[K.fx, 0.0, K.cx], [0.0, K.fy, K.cy], [0.0, 0.0, 1.0]],
                                      resolution=[K.width, K.height], camera_xyz=rr.ViewCoordinates.RDF))
        if depth_m is not None:
            # millimetres in 16 bits: half the file of float metres, finer than any depth sensor
            depth_mm = np.round(np.clip(np.asarray(depth_m, dtype=np.float32), 0.0, 65.535) * 1000.0).astype(np.uint16)
            self.rec.log(f"{path}/depth", rr.DepthImage(depth_mm, meter=1000.0))

    def headset(self, node: str, world_from_hmd) -> None:
        """The headset of ``node`` at ``world_from_hmd``, drawn as its axes."""
        rr = self._rr
        pose = np.asarray(world_from_hmd, dtype=np.float64)
        self.rec.log(f"world/{node}/headset", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]),
                     rr.TransformAxes3D(0.15))

    def people(self, people) -> None:
        """The session's people now: anything with ``person``, ``user``, ``joints`` (15, 3) and
        ``seen`` (15,) (a ``PersonState`` or a ``FusedPerson``). People missing from the list are
        cleared, so that someone who left does not linger."""
        rr = self._rr
        present = set()
        for p in people:
            path = f"world/people/person{p.person}"
            present.add(path)
            joints = np.asarray(p.joints, dtype=np.float32)
            seen = np.asarray(p.seen, dtype=bool)
            colour = person_colour(p.person)
            colours = np.where(seen[:, None], np.array(colour), np.array(_UNSEEN)).astype(np.uint8)
            bone_seen = seen[_BONE_PAIRS].all(axis=1)
            bone_colours = np.where(bone_seen[:, None], np.array(colour), np.array(_UNSEEN)).astype(np.uint8)
            label = p.user or "no headset"
            self.rec.log(f"{path}/points", rr.Points3D(joints, colors=colours, radii=0.025))
            self.rec.log(f"{path}/bones", rr.LineStrips3D(joints[_BONE_PAIRS], colors=bone_colours, radii=0.012,
                                                          labels=[label] + [""] * (len(_BONE_PAIRS) - 1)))
        for path in self._present - present:
            self.rec.log(path, rr.Clear(recursive=True))
        self._present = present

    def truth(self, joints_in_world: dict) -> None:
        """The true skeletons of a synthetic recording, {person id: (15, 3)}, white, under
        ``world/truth``."""
        rr = self._rr
        for pid, joints in joints_in_world.items():
            joints = np.asarray(joints, dtype=np.float32)
            self.rec.log(f"world/truth/person{pid}", rr.LineStrips3D(joints[_BONE_PAIRS], colors=(255, 255, 255),
                                                                     radii=0.006))

    def close(self) -> Path | None:
        """Finishes the recording; returns the ``.rrd`` path (None when only spawned)."""
        self.rec.flush()
        self.rec.disconnect()
        if self._partial is None:
            return None
        os.replace(self._partial, self.path)
        self._partial = None
        return self.path

    def abort(self) -> None:
        """Drops the recording (a failed run): no file is left."""
        self.rec.disconnect()
        if self._partial is not None:
            self._partial.unlink(missing_ok=True)
            self._partial = None


def log_message(view: RerunView, data: bytes, counts: dict) -> None:
    """One session message to ``view``: a state's people, or a headset's pose; the rest is
    skipped. ``counts`` gains states, poses or malformed."""
    from .protocol import HeadsetPose, ProtocolError, SessionState, decode

    try:
        message = decode(data)
    except ProtocolError:
        counts["malformed"] = counts.get("malformed", 0) + 1
        return
    if isinstance(message, SessionState):
        view.set_time(message.state_t_ns)
        view.people(message.people)
        counts["states"] = counts.get("states", 0) + 1
    elif isinstance(message, HeadsetPose):
        view.set_time(message.pose_t_ns)
        view.headset(message.node, message.world_from_hmd)
        counts["poses"] = counts.get("poses", 0) + 1


def view_session(path, view: RerunView) -> dict:
    """Logs a session file (``mutualmocap hub --record``) to ``view``: the hub's states (the
    people) and the headsets' poses, at their recorded times. Returns counts by kind; a
    malformed message is counted and skipped."""
    from .recorder import read_session

    counts = {"states": 0, "poses": 0, "malformed": 0}
    for _, _, data in read_session(path):
        log_message(view, data, counts)
    return counts


def log_node_frame(view: RerunView, node_id: str, intrinsics: Intrinsics, timestamp_ns: int, world_from_camera,
                   depth_m, result) -> None:
    """One frame of a node: the camera with its raw depth, the Base with the corrected depth
    (a ``NodeFrame``'s), and the people tracked there, labelled by track."""
    view.set_time(timestamp_ns)
    view.camera(node_id, "camera", intrinsics, world_from_camera, depth_m)
    if result.depth_m is not depth_m:  # naive tracks the raw frame: there is no Base image
        view.camera(node_id, "base", intrinsics, result.world_from_base, result.depth_m)
    view.people([NodeTrack(p.track_id, f"{node_id} track {p.track_id}", p.joints_in_world, p.supported)
                 for p in result.people])


def view_recording(path, view: RerunView, condition: str = "transform+fill", progress=None) -> dict:
    """Logs a recording (``.mcap``) to ``view``: the camera with its raw depth, the node's Base
    image under ``condition`` with the people it tracked, and the true skeletons the recording
    holds (``truth/person<id>``). progress(done, total) after each frame. Returns counts."""
    from ..io.recording import open_recording
    from ..node import Node

    recording = open_recording(path)
    node = Node(recording.intrinsics, condition=condition)
    K = recording.intrinsics
    counts = {"frames": 0, "people_tracked": 0}
    for frame in recording.frames():
        result = node.process(frame.depth_m, frame.world_from_camera, frame.timestamp_ns)
        log_node_frame(view, recording.node_id, K, frame.timestamp_ns, frame.world_from_camera, frame.depth_m, result)
        view.truth(frame.joints_in_world)
        counts["frames"] += 1
        counts["people_tracked"] += len(result.people)
        if progress is not None:
            progress(counts["frames"], len(recording))
    return counts


def view_hub(endpoint: str, view: RerunView, seconds: float | None = None, keys=None) -> dict:
    """Logs a running hub's published states (``endpoint``: its outbound, tcp://HOST:PORT+1)
    to ``view`` until ``seconds`` have passed or Ctrl-C. Returns counts."""
    import time

    import zmq

    context = zmq.Context.instance()
    sub = context.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.setsockopt(zmq.LINGER, 0)
    if keys is not None:
        from .security import node_keys

        public, secret, hub_public = node_keys(keys)
        sub.curve_publickey, sub.curve_secretkey, sub.curve_serverkey = public, secret, hub_public
    sub.connect(endpoint)
    counts = {"states": 0, "malformed": 0}
    end = None if seconds is None else time.monotonic() + seconds
    try:
        while end is None or time.monotonic() < end:
            if sub.poll(100):
                log_message(view, sub.recv(), counts)
    except KeyboardInterrupt:
        pass
    finally:
        sub.close()
    return counts


class NodeTrack:
    """A person for :meth:`RerunView.people` from a node's track (its id as the person)."""

    def __init__(self, person: int, user: str, joints, seen):
        self.person, self.user, self.joints, self.seen = person, user, joints, seen
