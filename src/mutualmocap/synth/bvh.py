"""BVH motion capture files read into a :class:`~mutualmocap.synth.motion.Motion`.

A BVH file has a HIERARCHY (joints, their rest OFFSETs and CHANNELS, End Sites) and a MOTION
block (one line of numbers per frame, one number per channel, joints in hierarchy order). The
loader turns it into the project's conventions: metres, world axes right-handed with Y up,
rotations as 3×3 ``parent_from_joint`` matrices (docs/bvh.md has the full rules).

- Rotations: a joint's rotation channels, in the order its CHANNELS line lists them, multiply
  in that order: ``Zrotation Yrotation Xrotation`` with angles (a, b, c) degrees gives
  ``Rz(a) @ Ry(b) @ Rx(c)``.
- Positions: a joint's position channels replace those components of its OFFSET (the others
  keep the OFFSET's). On the root they are the root's world position per frame; on any other
  joint they must stay constant over the clip (``Motion`` moves only its root), and then
  become that joint's offset.
- Units: ``unit_m`` metres per file unit, or inferred from the rest skeleton's height
  (:data:`UNIT_RULES`); ``up_axis="z"`` turns a Z-up file so that its +Z becomes world +Y.
- Errors: a malformed file raises :class:`BvhError` (a ``ValueError``) whose message reads
  ``path:line: expected ..., got ...``; nothing is returned half-filled.

Example (a root with one child, turned 90° about Z: the child's offset +X turns to +Y):

>>> text = '''HIERARCHY
... ROOT hips
... {
...   OFFSET 0 0 0
...   CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
...   JOINT spine
...   {
...     OFFSET 1 0 0
...     CHANNELS 3 Zrotation Yrotation Xrotation
...     End Site
...     {
...       OFFSET 0 1 0
...     }
...   }
... }
... MOTION
... Frames: 2
... Frame Time: 0.0333333
... 0 0 0 0 0 0 0 0 0
... 0 1 0 90 0 0 0 0 0
... '''
>>> motion = parse_bvh(text, unit_m=1.0)
>>> motion.frame_count, motion.frame_rate_hz, motion.skeleton.names
(2, 30.0, ('hips', 'spine'))
>>> np.round(motion.joint_positions()[1], 6) + 0.0     # (F, J, 3) metres
array([[0., 1., 0.],
       [0., 2., 0.]])
>>> np.round(motion.end_site_positions()[1, 1], 6) + 0.0
array([-1.,  2.,  0.])
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Optional, Union

import numpy as np

from .motion import Motion, Skeleton

__all__ = ["BvhError", "load_bvh", "parse_bvh", "CMU_UNIT_M", "UNIT_RULES", "MAX_JOINTS",
           "MAX_FRAMES", "MIN_FRAME_TIME_S"]

#: Metres per CMU skeleton unit: the CMU FAQ's scale, (1 / 0.45) × 2.54 cm.
CMU_UNIT_M = 2.54 / 0.45 / 100.0

#: How ``unit_m`` is inferred when not given: (low, high, metres per unit, name). The rest
#: skeleton's height in file units (the vertical extent of its joints and end sites at rest, in
#: world axes, i.e. root-to-head plus the legs) picks the rule with low <= height < high. The
#: ranges do not overlap; a height in none of them is an error that asks for ``unit_m``.
UNIT_RULES: tuple[tuple[float, float, float, str], ...] = (
    (1.0, 2.5, 1.0, "metres"),
    (20.0, 46.0, CMU_UNIT_M, "CMU units"),
    (46.0, 100.0, 0.0254, "inches"),
    (100.0, 250.0, 0.01, "centimetres"),
    (1000.0, 2500.0, 0.001, "millimetres"),
)

#: Largest joint count and frame count accepted (anything larger is taken as a corrupt file).
MAX_JOINTS = 1000
MAX_FRAMES = 10_000_000
#: Shortest frame time accepted, seconds (a million frames per second).
MIN_FRAME_TIME_S = 1e-6

# Braces are tokens of their own even when glued to a word ("hips{").
_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_FRAMES = re.compile(r"Frames:\s*(\S*)\s*\Z")
_FRAME_TIME = re.compile(r"Frame\s+Time:\s*(\S*)\s*\Z")
_CHANNELS = {"xposition": ("position", 0), "yposition": ("position", 1),
             "zposition": ("position", 2), "xrotation": ("rotation", 0),
             "yrotation": ("rotation", 1), "zrotation": ("rotation", 2)}

# world_from_file for a Z-up file: Rx(-90°), so file +Z is world +Y and file +Y is world -Z.
_Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


class BvhError(ValueError):
    """A malformed BVH file; the message reads ``path:line: expected ..., got ...``."""


class _Joint:
    """One joint while the hierarchy is read (file units, file axes)."""

    def __init__(self, name: str, parent: int, line: int) -> None:
        self.name, self.parent, self.line = name, parent, line
        self.offset = np.zeros(3)
        self.end_site: Optional[np.ndarray] = None
        self.channels: list[tuple[str, int]] = []  # (kind, axis) in the order listed


class _Cursor:
    """Hierarchy tokens read one at a time, each with its 1-based line number."""

    def __init__(self, lines: list[str], source: str) -> None:
        self.lines, self.source = lines, source
        self.row = 0  # index of the next line to split
        self.tokens: list[str] = []
        self.column = 0
        self.line = 0  # line number of the last token taken

    def fail(self, line: int, expected: str, got: str) -> BvhError:
        return BvhError(f"{self.source}:{line}: expected {expected}, got {got}")

    def take(self, expected: str) -> str:
        while self.column >= len(self.tokens):
            if self.row >= len(self.lines):
                raise self.fail(_last_line(self.lines), expected, "the end of the file")
            self.tokens = _TOKEN.findall(self.lines[self.row])
            self.column = 0
            self.row += 1
        token = self.tokens[self.column]
        self.column += 1
        self.line = self.row
        return token

    def expect(self, word: str, *, case_sensitive: bool = True) -> None:
        token = self.take(repr(word))
        if token != word and (case_sensitive or token.lower() != word.lower()):
            raise self.fail(self.line, repr(word), repr(_clip(token)))

    def number(self, what: str) -> float:
        token = self.take(what)
        value = _float(token)
        if value is None:
            raise self.fail(self.line, what, repr(_clip(token)))
        return value

    def rest_of_line_is_empty(self) -> bool:
        return self.column >= len(self.tokens)


def _clip(token: str, width: int = 40) -> str:
    return token if len(token) <= width else token[:width] + "..."


def _float(token: str) -> Optional[float]:
    """The finite number a token spells, or None (nan and inf are not numbers here)."""
    try:
        value = float(token)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _last_line(lines: list[str]) -> int:
    """The line number an editor shows for the end of the file."""
    count = len(lines)
    while count > 1 and not lines[count - 1].strip():
        count -= 1
    return max(count, 1)


def _read_hierarchy(cursor: _Cursor) -> list[_Joint]:
    cursor.expect("HIERARCHY")
    cursor.expect("ROOT")
    joints: list[_Joint] = []
    first_line: dict[str, int] = {}
    opened: list[tuple[int, int]] = []  # (joint index, line of its "{"), innermost last

    def open_joint(parent: int) -> None:
        name = cursor.take("a joint name")
        line = cursor.line
        if name in ("{", "}"):
            raise cursor.fail(line, "a joint name", repr(name))
        if name in first_line:
            raise cursor.fail(line, f"a new joint name ({name!r} is already the joint at line "
                              f"{first_line[name]})", repr(_clip(name)))
        if len(joints) >= MAX_JOINTS:
            raise cursor.fail(line, f"at most {MAX_JOINTS} joints", "more")
        first_line[name] = line
        joint = _Joint(name, parent, line)
        cursor.expect("{")
        opened.append((len(joints), cursor.line))
        cursor.expect("OFFSET")
        joint.offset = np.array([cursor.number(f"OFFSET's {axis} (a number)") for axis in "xyz"])
        cursor.expect("CHANNELS")
        token = cursor.take("a channel count 0..6")
        if token not in ("0", "1", "2", "3", "4", "5", "6"):
            raise cursor.fail(cursor.line, "a channel count 0..6", repr(_clip(token)))
        for k in range(int(token)):
            word = cursor.take(f"channel name {k + 1} of {token}")
            channel = _CHANNELS.get(word.lower())
            if channel is None:
                raise cursor.fail(cursor.line, f"channel name {k + 1} of {token} (Xposition, "
                                  "Yposition, Zposition, Xrotation, Yrotation or Zrotation)",
                                  repr(_clip(word)))
            if channel in joint.channels:
                raise cursor.fail(cursor.line, f"each channel once on joint {name!r}",
                                  f"{word} twice")
            joint.channels.append(channel)
        joints.append(joint)

    open_joint(-1)
    while opened:
        token = cursor.take("JOINT, End Site or '}'")
        if token == "JOINT":
            open_joint(opened[-1][0])
        elif token == "End":
            line = cursor.line
            cursor.expect("Site", case_sensitive=False)
            joint = joints[opened[-1][0]]
            if joint.end_site is not None:
                raise cursor.fail(line, f"at most one End Site in joint {joint.name!r}",
                                  "a second one")
            cursor.expect("{")
            cursor.expect("OFFSET")
            joint.end_site = np.array([cursor.number(f"End Site OFFSET's {axis} (a number)")
                                       for axis in "xyz"])
            cursor.expect("}")
        elif token == "}":
            opened.pop()
        else:
            index, line = opened[-1]
            raise cursor.fail(cursor.line, f"JOINT, End Site or '}}' (closing joint "
                              f"{joints[index].name!r} opened at line {line})",
                              repr(_clip(token)))
    token = cursor.take("'MOTION'")
    if token != "MOTION":
        what = ("'MOTION' (this loader reads one ROOT per file)" if token == "ROOT"
                else "'MOTION' after the root's closing '}'")
        raise cursor.fail(cursor.line, what, repr(_clip(token)))
    if not cursor.rest_of_line_is_empty():
        raise cursor.fail(cursor.line, "the end of the line after MOTION",
                          repr(_clip(cursor.take(""))))
    return joints


def _frame_rate(token: str, value: float) -> float:
    """Frames per second from a Frame Time; a time written as 1/n s rounded to its digits
    (".0083333" for 1/120 s) gives exactly n, so 120 Hz clips are 120.0 Hz, not 120.0005."""
    rate = 1.0 / value
    whole = round(rate)
    match = re.fullmatch(r"[+]?\d*\.(\d+)", token)
    if whole >= 1 and match is not None:
        if abs(1.0 / whole - value) <= 0.5 * 10.0 ** -len(match.group(1)):
            return float(whole)
    return rate


def _read_motion(lines: list[str], start: int, labels: list[str],
                 source: str) -> tuple[np.ndarray, list[int], float]:
    """(values (F, C) file units and degrees, line number of each frame, frame rate Hz);
    ``labels`` names each channel ("spine Zrotation") for error messages."""
    channel_count = len(labels)
    row = start

    def header(pattern: re.Pattern, expected: str) -> tuple[str, int]:
        nonlocal row
        while row < len(lines) and not lines[row].strip():
            row += 1
        if row >= len(lines):
            raise BvhError(f"{source}:{_last_line(lines)}: expected {expected}, got the end of "
                           "the file")
        row += 1
        match = pattern.match(lines[row - 1].strip())
        if match is None:
            raise BvhError(f"{source}:{row}: expected {expected}, got "
                           f"{_clip(lines[row - 1].strip())!r}")
        return match.group(1), row

    token, frames_line = header(_FRAMES, "'Frames: N'")
    if not re.fullmatch(r"[0-9]{1,12}", token, flags=re.ASCII):
        raise BvhError(f"{source}:{frames_line}: expected a whole number of frames, got "
                       f"{_clip(token)!r}")
    frame_count = int(token)
    if not 1 <= frame_count <= MAX_FRAMES:
        raise BvhError(f"{source}:{frames_line}: expected 1 to {MAX_FRAMES} frames, got "
                       f"{frame_count}")
    token, time_line = header(_FRAME_TIME, "'Frame Time: seconds'")
    frame_time = _float(token)
    if frame_time is None or not MIN_FRAME_TIME_S <= frame_time:
        raise BvhError(f"{source}:{time_line}: expected a positive finite frame time in seconds "
                       f"(at least {MIN_FRAME_TIME_S:g}), got {_clip(token)!r}")
    rate = _frame_rate(token, frame_time)

    tokens: list[str] = []
    frame_lines: list[int] = []
    for row in range(row, len(lines)):
        words = lines[row].split()
        if not words:  # blank lines carry no frame
            continue
        if len(frame_lines) == frame_count:
            raise BvhError(f"{source}:{row + 1}: expected the end of the file after the "
                           f"{frame_count} frames of 'Frames:' (line {frames_line}), got more "
                           "numbers")
        if len(words) != channel_count:
            raise BvhError(f"{source}:{row + 1}: expected {channel_count} numbers (one per "
                           f"channel), got {len(words)}")
        tokens.extend(words)
        frame_lines.append(row + 1)
    if len(frame_lines) < frame_count:
        raise BvhError(f"{source}:{_last_line(lines)}: expected {frame_count} frames ('Frames:' "
                       f"at line {frames_line}), got {len(frame_lines)}: the file ends early")
    try:
        values = np.array(list(map(float, tokens)), dtype=np.float64)
    except ValueError:
        values = None
    if values is None or not np.all(np.isfinite(values)):
        # The slow path only runs to name the first bad number's line.
        for k, token in enumerate(tokens):
            if _float(token) is None:
                channel = k % channel_count
                raise BvhError(f"{source}:{frame_lines[k // channel_count]}: expected a finite "
                               f"number for channel {channel + 1} ({labels[channel]}), got "
                               f"{_clip(token)!r}")
    return values.reshape(frame_count, channel_count), frame_lines, rate


def _elementary_rotations(axis: int, angles_deg: np.ndarray) -> np.ndarray:
    """(F, 3, 3) right-handed rotations about X, Y or Z (axis 0, 1, 2) by angles in degrees."""
    radians = np.radians(angles_deg)
    c, s = np.cos(radians), np.sin(radians)
    out = np.zeros(angles_deg.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]  # the plane turned: Y→Z, Z→X, X→Y
    out[:, axis, axis] = 1.0
    out[:, i, i] = c
    out[:, j, j] = c
    out[:, j, i] = s
    out[:, i, j] = -s
    return out


def _infer_unit(offsets: np.ndarray, parents: list[int], end_sites: np.ndarray,
                source: str) -> float:
    positions = np.zeros_like(offsets)
    with np.errstate(over="ignore", invalid="ignore"):  # absurd offsets give inf: no rule fits
        for j, parent in enumerate(parents):
            positions[j] = offsets[j] if parent < 0 else positions[parent] + offsets[j]
        tips = positions + end_sites
        heights = np.concatenate([positions[:, 1], tips[~np.isnan(end_sites[:, 1]), 1]])
        height = float(heights.max() - heights.min())
    for low, high, unit, _ in UNIT_RULES:
        if low <= height < high:
            return unit
    rules = "; ".join(f"[{low:g}, {high:g}) {name}" for low, high, _, name in UNIT_RULES)
    raise BvhError(f"{source}: expected a rest skeleton height that names its unit ({rules}), "
                   f"got {height:.6g} file units: pass unit_m (metres per file unit), and "
                   "up_axis='z' if the file is Z up")


def _check_unit(unit_m) -> Optional[float]:
    if unit_m is None:
        return None
    unit = float(unit_m)
    if not math.isfinite(unit) or unit <= 0:
        raise ValueError(f"unit_m: expected positive finite metres per file unit, got {unit_m!r}")
    return unit


def parse_bvh(text: Union[str, bytes], *, source: str = "<string>",
              unit_m: Optional[float] = None, up_axis: str = "y",
              skip_reference_frame: bool = False) -> Motion:
    """Read BVH text (``str``, or UTF-8 ``bytes``) into a :class:`Motion`.

    source: the name error messages start with (a path).
    unit_m: metres per file unit; None infers it from the rest skeleton's height
        (:data:`UNIT_RULES`; ``BvhError`` when the height fits no rule).
    up_axis: "y" (the file is Y up, as CMU's) or "z" (turned by Rx(-90°): offsets, positions
        and rotations alike, rotations conjugated as ``C @ R @ C.T``).
    skip_reference_frame: drop the first motion line (CMU conversions start with a reference
        pose that was not captured).

    Returns a Motion: ``root_positions_m`` (F, 3) metres in the world, ``local_rotations``
    (F, J, 3, 3) parent_from_joint, the Skeleton's ``offsets_m`` and ``end_sites_m`` (J, 3)
    metres; ``frame_rate_hz`` is 1 / Frame Time.

    >>> parse_bvh("HIERARCHY ROOT a { OFFSET 0 0 0 CHANNELS 0 }")
    Traceback (most recent call last):
      ...
    mutualmocap.synth.bvh.BvhError: <string>:1: expected 'MOTION', got the end of the file
    """
    unit = _check_unit(unit_m)
    axis = str(up_axis).lower()
    if axis not in ("y", "z"):
        raise ValueError(f"up_axis: expected 'y' or 'z', got {up_axis!r}")
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as error:
            line = bytes(text)[:error.start].count(b"\n") + 1
            raise BvhError(f"{source}:{line}: expected UTF-8 text, got byte "
                           f"0x{bytes(text)[error.start]:02x}") from None
    if not isinstance(text, str):
        raise TypeError(f"text: expected str or bytes, got {type(text).__name__}")
    text = text.lstrip("\ufeff")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")

    cursor = _Cursor(lines, source)
    joints = _read_hierarchy(cursor)
    columns: list[list[tuple[str, int, int]]] = []  # per joint: (kind, axis, column)
    labels: list[str] = []
    for joint in joints:
        columns.append([(kind, ax, len(labels) + k) for k, (kind, ax) in
                        enumerate(joint.channels)])
        labels.extend(f"{joint.name} {'XYZ'[ax]}{kind}" for kind, ax in joint.channels)
    if not labels:
        raise BvhError(f"{source}:{cursor.line}: expected at least one channel in the "
                       "hierarchy, got none")
    values, frame_lines, rate = _read_motion(lines, cursor.row, labels, source)
    if skip_reference_frame:
        if values.shape[0] < 2:
            raise BvhError(f"{source}:{frame_lines[0]}: expected a frame after the reference "
                           "frame (skip_reference_frame=True), got only one frame")
        values, frame_lines = values[1:], frame_lines[1:]

    frame_count, joint_count = values.shape[0], len(joints)
    parents = [joint.parent for joint in joints]
    offsets = np.array([joint.offset for joint in joints])
    end_sites = np.array([joint.end_site if joint.end_site is not None else np.full(3, np.nan)
                          for joint in joints])
    root_positions = np.repeat(offsets[:1], frame_count, axis=0)
    rotations = np.broadcast_to(np.eye(3), (frame_count, joint_count, 3, 3)).copy()
    for j, joint in enumerate(joints):
        rotation = None
        for kind, ax, column in columns[j]:
            series = values[:, column]
            if kind == "rotation":
                step = _elementary_rotations(ax, series)
                rotation = step if rotation is None else rotation @ step
            elif j == 0:
                root_positions[:, ax] = series
            else:
                # Motion moves only its root: another joint's translation must be constant.
                moved = np.flatnonzero(~np.isclose(series, series[0], rtol=1e-9, atol=1e-9))
                if moved.size:
                    raise BvhError(
                        f"{source}:{frame_lines[moved[0]]}: expected joint {joint.name!r}'s "
                        f"{'XYZ'[ax]}position to stay {series[0]:g} as in the first frame "
                        "(only the root may move), got "
                        f"{series[moved[0]]:g}")
                offsets[j, ax] = series[0]
        if rotation is not None:
            rotations[:, j] = rotation

    if axis == "z":
        world_from_file = _Z_UP_TO_Y_UP
        offsets = offsets @ world_from_file.T
        end_sites = end_sites @ world_from_file.T
        root_positions = root_positions @ world_from_file.T
        rotations = world_from_file @ rotations @ world_from_file.T
    if unit is None:
        unit = _infer_unit(offsets, parents, end_sites, source)
    with np.errstate(over="ignore", invalid="ignore"):
        offsets_m, end_sites_m = offsets * unit, end_sites * unit
        root_positions_m = root_positions * unit
    if not (np.all(np.isfinite(offsets_m)) and np.all(np.isfinite(root_positions_m))
            and np.all(np.isfinite(end_sites_m) | np.isnan(end_sites))):
        raise BvhError(f"{source}: expected lengths that stay finite in metres (unit_m={unit:g}), "
                       "got an overflow")
    skeleton = Skeleton(tuple(joint.name for joint in joints), tuple(parents), offsets_m,
                        end_sites_m)
    return Motion(skeleton, rate, root_positions_m, rotations)


def load_bvh(path: Union[str, "os.PathLike[str]"], *, unit_m: Optional[float] = None,
             up_axis: str = "y", skip_reference_frame: bool = False) -> Motion:
    """Read the BVH file at ``path`` into a :class:`Motion` (see :func:`parse_bvh`).

    skip_reference_frame: CMU's BVH conversions (``../shared/data/mocap/cmu*``) begin with
        the conversion's reference pose, not a captured frame; True drops that first motion
        line, so a clip whose header says ``Frames: 44`` gives 43 frames. False (the default)
        reads the file as written.

    Errors: ``FileNotFoundError`` and other ``OSError`` as opening the file raises them;
    ``BvhError`` (a ``ValueError``) for malformed content, its message starting ``path:line:``.
    """
    data = Path(path).read_bytes()
    return parse_bvh(data, source=str(path), unit_m=unit_m, up_axis=up_axis,
                     skip_reference_frame=skip_reference_frame)
