"""The per-headset node (issue 5): depth frame and camera pose in, the people's joints in the
world out, with the time each stage took.

Per frame (paper §3.2, Fig. 3):

1. the Base pose from the camera pose, by the Base policy (``base_pose``);
2. the condition: ``naive`` tracks the raw frame (the camera is its own Base), ``transform``
   re-renders it from the Base by point splatting, ``transform+fill`` by meshing with the
   paper's depth-difference threshold (``DepthCorrector``);
3. the tracker (any :class:`~mutualmocap.tracking.Tracker`; the shipped forest by default) on
   that image;
4. the joints moved to the world (Eq. 6, ``to_world``).

:class:`LatestFrame` is the hand-over for live sources: a sensor thread puts frames, the node
takes the newest, and frames it had no time for are dropped (counted), never queued.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from .camera import Intrinsics
from .correction import BASE_POLICIES, DepthCorrector, base_pose
from .geometry import to_world, validate_rigid

__all__ = ["Node", "NodeFrame", "NodePerson", "CONDITIONS", "STAGES", "LatestFrame"]

CONDITIONS = ("naive", "transform", "transform+fill")
# The stages timed for every frame, in order (milliseconds in NodeFrame.timings_ms).
STAGES = ("base", "correct", "track", "to_world")


@dataclass(frozen=True)
class NodePerson:
    """One person seen in one frame: joints_in_world (15, 3) metres in JOINT_NAMES order,
    joints_in_base the same in the tracked image's camera frame, confidence (15,) in [0, 1],
    supported (15,) found in this frame."""

    track_id: int
    joints_in_world: np.ndarray
    joints_in_base: np.ndarray
    confidence: np.ndarray
    supported: np.ndarray


@dataclass(frozen=True)
class NodeFrame:
    """The node's output for one frame. depth_m: the image that was tracked (the raw frame
    for ``naive``, else the Base image); world_from_base: its camera's pose; timings_ms: per
    stage of :data:`STAGES`, and ``total``."""

    timestamp_ns: int
    people: list[NodePerson]
    depth_m: np.ndarray
    world_from_base: np.ndarray
    timings_ms: dict


class Node:
    """One headset's node.

    intrinsics: the depth camera's. condition: one of :data:`CONDITIONS`. base: the Base policy
    (``level``, the default, needs nothing more; ``world`` needs ``world_from_base``, the fixed
    Base; ``target`` needs ``target_in_world``, here or per frame in ``process``). tracker: a
    :class:`~mutualmocap.tracking.Tracker` (default: the shipped ``BodyTracker``).
    fill_threshold_m: the paper's th for ``transform+fill``. threads: the corrector's threads.
    """

    def __init__(self, intrinsics: Intrinsics, *, condition: str = "transform+fill", base: str = "level",
                 world_from_base=None, target_in_world=None, tracker=None, fill_threshold_m: float = 0.10,
                 threads: int = 1):
        from .tracking import BodyTracker, Tracker

        if not isinstance(intrinsics, Intrinsics):
            raise TypeError(f"intrinsics: expected mutualmocap.Intrinsics, got {type(intrinsics).__name__}")
        if condition not in CONDITIONS:
            raise ValueError(f"condition: expected one of {', '.join(CONDITIONS)}, got {condition!r}")
        if base not in BASE_POLICIES:
            raise ValueError(f"base: expected one of {', '.join(BASE_POLICIES)}, got {base!r}")
        if tracker is None:
            tracker = BodyTracker()
        elif not isinstance(tracker, Tracker):
            raise TypeError(f"tracker: expected a mutualmocap.Tracker, got {type(tracker).__name__}")
        self.intrinsics = intrinsics
        self.condition = condition
        self.base = base
        self.tracker = tracker
        self._base_arguments = {"world_from_base": world_from_base, "target_in_world": target_in_world}
        self._corrector = None
        if condition != "naive":
            fill = "splat" if condition == "transform" else "mesh"
            self._corrector = DepthCorrector(intrinsics, fill=fill, fill_threshold_m=fill_threshold_m,
                                             threads=threads)

    def reset(self) -> None:
        """A new stream: the tracker forgets its tracks."""
        self.tracker.reset()

    def process(self, depth_m, world_from_camera, timestamp_ns: int, *, target_in_world=None,
                base_height_m=None) -> NodeFrame:
        """One frame: ``depth_m`` (H, W) float32 metres seen from ``world_from_camera`` (the
        pose the headset believes) at ``timestamp_ns``; frames of one stream in time order.
        target_in_world, base_height_m: for the ``target`` Base, where the tracked partner is
        now (their own headset says so) and the Base's height (``base_pose``'s ``height_m``;
        None: the camera's)."""
        clock = time.perf_counter
        start = clock()
        world_from_camera = validate_rigid(world_from_camera, "world_from_camera")
        if self.condition == "naive":
            world_from_base = world_from_camera
        else:
            arguments = self._base_arguments
            if target_in_world is not None:
                arguments = {**arguments, "target_in_world": target_in_world}
            if base_height_m is not None:
                arguments = {**arguments, "height_m": base_height_m}
            world_from_base = base_pose(self.base, world_from_camera, **arguments)
        based = clock()
        if self._corrector is None:
            image = depth_m
        else:
            # a new image each frame: the caller may keep NodeFrame.depth_m
            image = self._corrector.correct(depth_m, world_from_camera, world_from_base).depth_m
        corrected = clock()
        tracked_people = self.tracker.track(image, self.intrinsics, timestamp_ns)
        tracked = clock()
        people = [NodePerson(p.track_id, to_world(p.joints, world_from_base), p.joints, p.confidence, p.supported)
                  for p in tracked_people]
        done = clock()
        timings = {"base": based - start, "correct": corrected - based, "track": tracked - corrected,
                   "to_world": done - tracked, "total": done - start}
        return NodeFrame(int(timestamp_ns), people, image, world_from_base,
                         {k: v * 1e3 for k, v in timings.items()})


class LatestFrame:
    """A one-frame mailbox between a live source and the node: ``put`` replaces any frame not
    yet taken (latest wins; ``dropped`` counts the replaced ones), ``take`` waits for a frame
    and returns it, or None after ``timeout_s`` or once ``close`` is called and it is empty."""

    def __init__(self):
        self._frame = None
        self._closed = False
        self._ready = threading.Condition()
        self.dropped = 0

    def put(self, frame) -> None:
        with self._ready:
            if self._closed:
                raise RuntimeError("LatestFrame: put after close")
            if self._frame is not None:
                self.dropped += 1
            self._frame = frame
            self._ready.notify()

    def take(self, timeout_s: float | None = None):
        with self._ready:
            if not self._ready.wait_for(lambda: self._frame is not None or self._closed, timeout_s):
                return None
            frame, self._frame = self._frame, None
            return frame

    def close(self) -> None:
        """The source has ended: ``take`` returns the last frame, then None."""
        with self._ready:
            self._closed = True
            self._ready.notify_all()
