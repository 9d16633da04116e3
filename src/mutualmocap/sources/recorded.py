"""Our own recordings (``.mcap``, docs/recording-format.md) as a :class:`~.base.Source`: the
poses are the ones the recording's node believed; synthetic recordings also carry the truth."""

from __future__ import annotations

from typing import Iterator

from .base import Source, SourceFrame

__all__ = ["RecordingSource"]


class RecordingSource(Source):
    def __init__(self, path):
        from ..io.recording import open_recording

        self.recording = open_recording(path)
        self.intrinsics = self.recording.intrinsics
        self.node_id = self.recording.node_id
        self.metadata = self.recording.metadata
        self.description = f"recording {path}: {len(self.recording)} frames"

    def __len__(self) -> int:
        return len(self.recording)

    def frames(self) -> Iterator[SourceFrame]:
        for f in self.recording.frames():
            yield SourceFrame(f.index, f.timestamp_ns, f.depth_m, f.world_from_camera, rgb=f.rgb,
                              world_from_camera_true=f.world_from_camera_true, joints_in_world=f.joints_in_world,
                              joints_visible=f.joints_visible)
