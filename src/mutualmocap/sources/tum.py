"""TUM RGB-D sequences (issue 7; docs/sources.md): read, and written from our recordings.

A sequence folder (as TUM distributes it, e.g. ``rgbd_dataset_freiburg3_sitting_xyz``) holds:

- ``depth.txt`` and ``rgb.txt``: lines ``timestamp filename`` (seconds; ``#`` comments);
- ``depth/*.png``: 16-bit depth, 5000 units per metre, 0 = no measurement, registered to the
  colour camera; ``rgb/*.png``: 8-bit colour, 640×480;
- ``groundtruth.txt``: the colour camera's pose from motion capture, TUM trajectory lines
  (:mod:`.trajectory`), at a higher rate than the frames.

Each depth frame is paired with the colour frame nearest in time (within ``max_rgb_gap_s``,
TUM's own association tolerance of 0.02 s) and with the ground-truth pose interpolated to its
time. Intrinsics are TUM's published ones for the sensor the folder's name says
(``freiburg1``/``2``/``3``), or ``camera.txt`` (``fx fy cx cy width height``, written by
:func:`write_tum`), or the ``intrinsics`` given.

TUM's world is the motion-capture system's, whose "up" is not ours (Y). ``up`` names it (an
axis such as ``+z``) or, ``auto``, finds it: the floor (:mod:`.floor`) in frames spread over the
sequence, seen through the ground-truth poses; the world is then turned so that up is +Y. The
frames' poses are ``world_from_camera`` in that levelled world.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Iterator

import numpy as np

from ..camera import Intrinsics
from ..geometry import rigid, rotation_between
from .base import Source, SourceError, SourceFrame
from .trajectory import Trajectory, format_seconds, parse_seconds_ns

__all__ = ["TumSource", "write_tum", "TUM_INTRINSICS", "TUM_DEPTH_UNITS_PER_M"]

TUM_DEPTH_UNITS_PER_M = 5000.0
#: TUM RGB-D's published colour-camera intrinsics (fx, fy, cx, cy) per sensor, 640×480.
TUM_INTRINSICS = {
    "freiburg1": (517.3, 516.5, 318.6, 255.3),
    "freiburg2": (520.9, 521.0, 325.1, 249.7),
    "freiburg3": (535.4, 539.2, 320.1, 247.6),
}
_AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}


def _read_list(path: Path) -> list[tuple[int, str, int]]:
    """(t_ns, file name, line number) of a ``timestamp filename`` list, in time order."""
    entries = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for number, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            fields = line.split()
            if len(fields) != 2:
                raise SourceError(f"{path}:{number}: expected 'timestamp filename', got {line[:60]!r}")
            try:
                t_ns = parse_seconds_ns(fields[0])
            except ValueError as error:
                raise SourceError(f"{path}:{number}: {error}") from None
            entries.append((t_ns, fields[1], number))
    entries.sort()
    for (t0, _, n0), (t1, _, n1) in zip(entries, entries[1:]):
        if t1 == t0:
            raise SourceError(f"{path}: lines {n0} and {n1} have the same time {t0 / 1e9:.6f} s")
    return entries


class TumSource(Source):
    """A TUM RGB-D sequence folder. up: ``auto`` or an axis (``+x`` ... ``-z``) of TUM's world
    that points up. intrinsics: overrides the folder's. max_rgb_gap_s: colour frames further
    than this from a depth frame are not paired. max_pose_gap_s: ground-truth gaps longer than
    this leave the frames inside them without a pose."""

    def __init__(self, folder, *, up: str = "auto", intrinsics: Intrinsics | None = None, node_id: str | None = None,
                 max_rgb_gap_s: float = 0.02, max_pose_gap_s: float = 0.1, with_rgb: bool = True):
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(f"tum: expected a TUM RGB-D sequence folder, {folder} is not a folder")
        depth_list = folder / "depth.txt"
        if not depth_list.is_file():
            raise SourceError(f"tum: {folder} has no depth.txt; a TUM RGB-D sequence has depth.txt, rgb.txt, "
                              "depth/, rgb/ and groundtruth.txt")
        if up != "auto" and up not in _AXES:
            raise ValueError(f"up: expected 'auto' or one of {', '.join(_AXES)}, got {up!r}")
        self.folder = folder
        self.node_id = node_id or re.sub(r"[^A-Za-z0-9_.\-]", "_", folder.name)[:64] or "tum"
        self.intrinsics = intrinsics or self._intrinsics(folder)
        self._depth = _read_list(depth_list)
        if not self._depth:
            raise SourceError(f"tum: {depth_list} lists no frames")
        self._rgb = _read_list(folder / "rgb.txt") if with_rgb and (folder / "rgb.txt").is_file() else []
        self._rgb_times = np.array([t for t, _, _ in self._rgb], np.int64)  # for pairing each depth frame
        self._max_rgb_gap_ns = int(max_rgb_gap_s * 1e9)
        truth = folder / "groundtruth.txt"
        self.trajectory = Trajectory.read_tum(truth, max_gap_s=max_pose_gap_s) if truth.is_file() else None
        self.description = (f"TUM RGB-D {folder.name}: {len(self._depth)} depth frames, "
                            f"{'with' if self.trajectory is not None else 'without'} ground truth")
        self.up = up
        self._level_from_tum: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self._depth)

    @staticmethod
    def _intrinsics(folder: Path) -> Intrinsics:
        camera = folder / "camera.txt"
        if camera.is_file():
            fields = camera.read_text().split()
            try:
                fx, fy, cx, cy = (float(v) for v in fields[:4])
                width, height = int(fields[4]), int(fields[5])
            except (ValueError, IndexError):
                raise SourceError(f"{camera}: expected 'fx fy cx cy width height', got {' '.join(fields)[:60]!r}") from None
            return Intrinsics(fx, fy, cx, cy, width, height)
        for sensor, (fx, fy, cx, cy) in TUM_INTRINSICS.items():
            if sensor in folder.name:
                return Intrinsics(fx, fy, cx, cy, 640, 480)
        raise SourceError(f"tum: the folder name {folder.name!r} does not say the sensor (freiburg1, 2 or 3) and "
                          "there is no camera.txt; give the intrinsics (--intrinsics fx,fy,cx,cy)")

    def _read_depth(self, name: str, number: int) -> np.ndarray:
        from ..io.images import read_depth_png

        path = self.folder / name
        try:
            depth = read_depth_png(path, 1.0 / TUM_DEPTH_UNITS_PER_M)
        except (FileNotFoundError, ValueError) as error:
            raise SourceError(f"tum: depth.txt line {number}: {error}") from None
        if depth.shape != self.intrinsics.shape:
            raise SourceError(f"tum: {path} is {depth.shape[1]}x{depth.shape[0]}, the camera is "
                              f"{self.intrinsics.width}x{self.intrinsics.height}")
        return depth

    def _read_rgb(self, t_ns: int):
        from PIL import Image, UnidentifiedImageError

        if not self._rgb:
            return None
        times = self._rgb_times
        k = int(np.searchsorted(times, t_ns))
        best = min((i for i in (k - 1, k) if 0 <= i < len(times)), key=lambda i: abs(times[i] - t_ns))
        if abs(times[best] - t_ns) > self._max_rgb_gap_ns:
            return None
        _, name, number = self._rgb[best]
        path = self.folder / name
        try:
            with Image.open(path) as image:
                rgb = np.array(image.convert("RGB"))
        except (FileNotFoundError, UnidentifiedImageError, OSError, ValueError) as error:
            raise SourceError(f"tum: rgb.txt line {number}: {path} is not a readable image ({error})") from None
        return rgb if rgb.shape[:2] == self.intrinsics.shape else None

    def level_from_tum(self) -> np.ndarray:
        """The rotation (4, 4) that turns TUM's world so that its up is +Y."""
        if self._level_from_tum is None:
            up = np.array(_AXES[self.up], np.float64) if self.up != "auto" else self._find_up()
            self._level_from_tum = rigid(rotation_between(up, np.array([0.0, 1.0, 0.0])), np.zeros(3))
        return self._level_from_tum

    def _find_up(self, samples: int = 24) -> np.ndarray:
        from .floor import find_floor

        if self.trajectory is None:
            raise SourceError(f"tum: {self.folder} has no groundtruth.txt, so its world has no up to find; "
                              "use a pose source (--pose floor or --pose imu)")
        ups = []
        for k in np.linspace(0, len(self._depth) - 1, min(samples, len(self._depth))).astype(int):
            t_ns, name, number = self._depth[k]
            pose = self.trajectory.at(t_ns)
            if pose is None:
                continue
            floor = find_floor(self._read_depth(name, number), self.intrinsics)
            if floor is not None and floor.share > 0.05:
                ups.append(pose[:3, :3] @ -floor.gravity_in_camera)
        if len(ups) >= 3:
            ups = np.array(ups)
            mean = ups.mean(axis=0)
            mean /= np.linalg.norm(mean)
            agree = ups[ups @ mean > math.cos(math.radians(5.0))]
            if len(agree) >= max(3, len(ups) // 2):
                up = agree.mean(axis=0)
                return up / np.linalg.norm(up)
        raise SourceError(f"tum: found the floor in {len(ups)} of {min(samples, len(self._depth))} sampled frames of "
                          f"{self.folder.name}, too few to tell which way is up; give it (--up +z, for example)")

    def frames(self) -> Iterator[SourceFrame]:
        level = self.level_from_tum() if self.trajectory is not None else None
        for index, (t_ns, name, number) in enumerate(self._depth):
            pose = None
            if self.trajectory is not None:
                tum_pose = self.trajectory.at(t_ns)
                pose = None if tum_pose is None else level @ tum_pose
            yield SourceFrame(index, t_ns, self._read_depth(name, number), pose, rgb=self._read_rgb(t_ns))


def write_tum(source: Source, out_dir, *, true_poses: bool = True, progress=None) -> Path:
    """Writes ``source`` (a recording, any :class:`Source`) as a TUM RGB-D sequence folder
    ``out_dir`` (created; it must be empty or absent): depth PNGs at 5000 units per metre,
    colour PNGs where the frames have them, ``depth.txt``, ``rgb.txt``, ``groundtruth.txt`` (for a
    synthetic recording the true camera poses, as motion capture would give, unless
    ``true_poses`` is False; else the poses the source gives) and ``camera.txt`` (the intrinsics, our addition: TUM's readers take them from the
    sensor's name). The folder appears whole: it is written beside and renamed at the end."""
    import os
    import shutil
    import uuid

    from PIL import Image

    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"out_dir: expected a new or empty folder, {out} is not")
    if not out.parent.is_dir():
        raise FileNotFoundError(f"out_dir: the folder {out.parent} does not exist")
    scratch = out.with_name(f".{out.name}.{uuid.uuid4().hex}.partial")
    try:
        (scratch / "depth").mkdir(parents=True)
        (scratch / "rgb").mkdir()
        depth_lines = ["# depth maps (mutualmocap)", "# timestamp filename"]
        rgb_lines = ["# color images (mutualmocap)", "# timestamp filename"]
        times, poses = [], []
        total = len(source)
        for frame in source.frames():
            stamp = format_seconds(frame.timestamp_ns)
            units = np.round(np.clip(frame.depth_m, 0.0, 65535 / TUM_DEPTH_UNITS_PER_M) * TUM_DEPTH_UNITS_PER_M)
            Image.fromarray(units.astype(np.uint16)).save(scratch / "depth" / f"{stamp}.png")
            depth_lines.append(f"{stamp} depth/{stamp}.png")
            if frame.rgb is not None:
                Image.fromarray(frame.rgb, "RGB").save(scratch / "rgb" / f"{stamp}.png")
                rgb_lines.append(f"{stamp} rgb/{stamp}.png")
            pose = frame.world_from_camera_true if true_poses else None
            pose = frame.world_from_camera if pose is None else pose
            if pose is not None:
                times.append(frame.timestamp_ns)
                poses.append(pose)
            if progress is not None:
                progress(frame.index + 1, total)
        (scratch / "depth.txt").write_text("\n".join(depth_lines) + "\n")
        (scratch / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
        if poses:
            Trajectory(times, poses).write_tum(scratch / "groundtruth.txt")
        K = source.intrinsics
        (scratch / "camera.txt").write_text(f"{K.fx!r} {K.fy!r} {K.cx!r} {K.cy!r} {K.width} {K.height}\n")
        if out.exists():
            out.rmdir()
        os.replace(scratch, out)
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
    return out
