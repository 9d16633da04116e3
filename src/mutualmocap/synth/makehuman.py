"""The MakeHuman body (CC0 "hm08" base mesh) for the synthetic world, posed by skeletal motion.

:func:`load_makehuman` reads a MakeHuman asset folder (``--body-assets DIR``; the project's
copy is ``../shared/data/bodymodel/makehuman/``, never shipped) and returns a
:class:`BodyModel`: the body's triangle mesh in its rest pose, its 31-bone CMU rig, linear
blend skinning weights and a body-part label per vertex (:mod:`mutualmocap.parts`).
:meth:`BodyModel.pose` poses it from any :class:`~mutualmocap.synth.motion.Motion` (CMU BVH
clips, the procedural skeleton) and :meth:`BodyModel.tracker_joints` gives the 15 tracker
joints of that pose, taken from the same posed rig, so they lie inside the posed mesh.
docs/body.md has the whole story; in short:

- Units and axes: MakeHuman's mesh is in decimetres, Y up, the person facing +Z and their own
  left at +X. The body is scaled by 0.1 to metres and moved so that its lowest vertex (the
  soles) is on the floor y = 0 and its pelvis (the ``Hips`` head) is above x = z = 0. No
  rotation is needed: MakeHuman's axes already are the world's.
- Shape: :class:`BodyShape` blends MakeHuman's macro targets (gender, age, muscle, weight,
  height, proportions, ethnicity) as ``targets/macrodetails/macro.json`` describes, relative to
  ``base.obj``: the default shape *is* base.obj. The joints are placed after the blending, so
  the rig follows the shape. Optional clothing (inflation along the normals) and hair (a
  bump on the scalp).
- Posing: retargeting (rest-pose alignment of every bone onto the motion's bone direction,
  least twist), forward kinematics with the body's own bone lengths, linear blend skinning.

Example (the asset part runs where the folder exists):

>>> from mutualmocap.synth.makehuman import BodyShape, macro_weights
>>> BodyShape(gender=1.0, height_m=1.8).gender
1.0
>>> sorted(macro_weights("muscle", 0.75).items())
[('averagemuscle', 0.5), ('maxmuscle', 0.5)]
>>> body = load_makehuman("../shared/data/bodymodel/makehuman")      # doctest: +SKIP
>>> body.rest_vertices_m.shape, body.faces.shape                      # doctest: +SKIP
((13380, 3), (26756, 3))
>>> vertices_in_world = body.pose(motion, frame=0)                    # doctest: +SKIP
"""

from __future__ import annotations

import gzip
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import _core

from ..parts import PART_INDEX, PARTS
from ..skeleton import JOINT_SOURCES, JOINTS
from .motion import Motion, Skeleton

__all__ = [
    "BodyModel",
    "BodyShape",
    "HEIGHT_RANGE_M",
    "MAKEHUMAN_FILES",
    "load_makehuman",
    "macro_weights",
    "rotation_between",
]

#: The files of an asset folder that every body needs (targets are read only when used).
MAKEHUMAN_FILES: tuple[str, ...] = (
    "3dobjs/base.obj",
    "mesh_metadata/basemesh_vertex_groups.json",
    "rigs/rig.cmu_mb.json",
    "rigs/weights.cmu_mb.json",
)
MACRO_JSON = "targets/macrodetails/macro.json"

#: Allowed ``BodyShape.height_m`` (adults the synthetic world shows), metres.
HEIGHT_RANGE_M = (1.5, 1.95)
CLOTHING_RANGE_M = (0.0, 0.02)
HAIR_RANGE_M = (0.0, 0.05)

METRES_PER_UNIT = 0.1  # MakeHuman's mesh unit is the decimetre
ETHNICITIES = ("african", "asian", "caucasian")

# Target files per macro.json combination (paths under targets/macrodetails/, the values'
# category names joined by "-"). "genderagemuscleweightcupsizefirmness" has no files in the
# asset folder and is left out.
_COMBINATION_FILES = {
    "racegenderage": "{}.target.gz",
    "genderagemuscleweight": "universal-{}.target.gz",
    "genderagemuscleweightheight": "height/{}.target.gz",
    "genderagemuscleweightproportions": "proportions/{}.target.gz",
}

# Motion joint names for the rig's bones where they are not the bone's own name: the rig uses
# CMU MotionBuilder names except for the index finger; the 3ds Max conversion renames most.
_ALIASES = {
    "cmu_motionbuilder": {"LeftHandFinger1": "LeftHandIndex1", "RightHandFinger1": "RightHandIndex1"},
    "cmu_3dsmax": {
        "LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee", "LeftFoot": "LeftAnkle", "LeftToeBase": "LeftToe",
        "RightUpLeg": "RightHip", "RightLeg": "RightKnee", "RightFoot": "RightAnkle",
        "RightToeBase": "RightToe", "LowerBack": "lowerback", "Spine": "Chest", "Spine1": "Chest2",
        "Neck": "lowerneck", "Neck1": "Neck", "LeftShoulder": "LeftCollar", "LeftArm": "LeftShoulder",
        "LeftForeArm": "LeftElbow", "LeftHand": "LeftWrist", "LeftFingerBase": "lhand",
        "LeftHandFinger1": "LFingers", "RightShoulder": "RightCollar", "RightArm": "RightShoulder",
        "RightForeArm": "RightElbow", "RightHand": "RightWrist", "RightFingerBase": "rhand",
        "RightHandFinger1": "RFingers",
    },
}


# ----------------------------------------------------------------------------------- shape


@dataclass(frozen=True)
class BodyShape:
    """The parameters of one body, MakeHuman's macro sliders plus clothing and hair.

    gender: 0 female … 1 male. age: MakeHuman's scale, 0.5 = 25 years … 1 = 90 years (younger
        needs the child/baby targets, which the asset folder lacks). muscle, weight,
        proportions, height: 0 … 1, 0.5 the average. ethnicity: weights of (african, asian,
        caucasian), normalised to sum 1. All in [0, 1].
    height_m: if given (1.5 … 1.95 m), the height slider is set to come closest to it and the
        body is then scaled uniformly about the floor point below its pelvis to exactly this
        height (soles to the top of the head); ``height`` is then ignored.
    skirt: add MakeHuman's skirt helper (waist to above the knees) to the body, skinned and
        labelled like the body parts it covers.
    clothing_m: every vertex moves this far along its normal (0 … 0.02 m), tapering to zero on
        the face and hands (by their skinning weight on Head/Neck1 and the hand bones).
    hair_m: the scalp moves up to this far along its normals (0 … 0.05 m), a smooth bump that
        is full above the hairline and fades out over 4 cm below it.
    absolute: False (default) blends relative to base.obj (BodyShape() gives base.obj);
        True applies the targets as MakeHuman does (its default human is base.obj plus the
        three ethnic targets at a third each, about 4 cm rms away from base.obj).
    """

    gender: float = 0.5
    age: float = 0.5
    muscle: float = 0.5
    weight: float = 0.5
    height_m: float | None = None
    proportions: float = 0.5
    height: float = 0.5
    ethnicity: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)
    clothing_m: float = 0.0
    skirt: bool = False
    hair_m: float = 0.0
    absolute: bool = False

    def __post_init__(self) -> None:
        for name in ("gender", "muscle", "weight", "proportions", "height"):
            value = float(getattr(self, name))
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}: expected a value in [0, 1], got {getattr(self, name)}")
            object.__setattr__(self, name, value)
        age = float(self.age)
        if not 0.5 <= age <= 1.0:
            raise ValueError(
                f"age: expected 0.5 (25 years) to 1.0 (90 years), got {self.age}; younger bodies "
                "need MakeHuman's child/baby targets, which the asset folder does not have")
        object.__setattr__(self, "age", age)
        mix = np.array(self.ethnicity, dtype=np.float64)
        if mix.shape != (3,) or not np.all(np.isfinite(mix)) or np.any(mix < 0) or mix.sum() <= 0:
            raise ValueError(f"ethnicity: expected 3 non-negative weights (african, asian, caucasian) "
                             f"with a positive sum, got {self.ethnicity}")
        object.__setattr__(self, "ethnicity", tuple(float(v) for v in mix / mix.sum()))
        if self.height_m is not None:
            height_m = float(self.height_m)
            low, high = HEIGHT_RANGE_M
            if not low <= height_m <= high:
                raise ValueError(f"height_m: expected {low} to {high} m, got {self.height_m}")
            object.__setattr__(self, "height_m", height_m)
        for name, (low, high) in (("clothing_m", CLOTHING_RANGE_M), ("hair_m", HAIR_RANGE_M)):
            value = float(getattr(self, name))
            if not low <= value <= high:
                raise ValueError(f"{name}: expected {low} to {high} m, got {getattr(self, name)}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "absolute", bool(self.absolute))


def _macro_breakpoints(parts: list) -> list[float]:
    """The slider values where macro.json's parts meet: [0, …, 1] (its lowest/highest carry
    small paddings; the true boundary is the midpoint, rounded to 4 decimals)."""
    points = [0.0]
    for left, right in zip(parts[:-1], parts[1:]):
        points.append(round(0.5 * (float(left["highest"]) + float(right["lowest"])), 4))
    points.append(1.0)
    return points


_DEFAULT_MACRO = {  # macro.json's content for the variables used here (tests, no assets)
    "gender": [{"lowest": -0.01, "highest": 1.01, "low": "female", "high": "male"}],
    "age": [{"lowest": -0.01, "highest": 0.1874998, "low": "baby", "high": "child"},
            {"lowest": 0.1874999, "highest": 0.49998, "low": "child", "high": "young"},
            {"lowest": 0.49999, "highest": 1.01, "low": "young", "high": "old"}],
    "muscle": [{"lowest": -0.01, "highest": 0.49998, "low": "minmuscle", "high": "averagemuscle"},
               {"lowest": 0.49999, "highest": 1.01, "low": "averagemuscle", "high": "maxmuscle"}],
    "weight": [{"lowest": -0.01, "highest": 0.49998, "low": "minweight", "high": "averageweight"},
               {"lowest": 0.49999, "highest": 1.01, "low": "averageweight", "high": "maxweight"}],
    "height": [{"lowest": -0.01, "highest": 0.49, "low": "minheight", "high": ""},
               {"lowest": 0.51, "highest": 1.01, "low": "", "high": "maxheight"}],
    "proportions": [{"lowest": -0.01, "highest": 0.4999, "low": "uncommonproportions", "high": ""},
                    {"lowest": 0.50, "highest": 1.01, "low": "", "high": "idealproportions"}],
}


def macro_weights(variable: str, value: float, macro: dict | None = None) -> dict[str, float]:
    """The weight of each category of one macro variable at slider ``value``.

    The parts of ``macro["macrotargets"][variable]["parts"]`` split [0, 1] into intervals,
    each from a ``low`` category to a ``high`` one; in the interval holding ``value`` at
    fraction t, ``low`` weighs 1 − t and ``high`` t (a tent function per category). The
    category "" is the neutral body (no target). Only non-zero weights are returned.

    >>> macro_weights("age", 0.75)
    {'young': 0.5, 'old': 0.5}
    >>> macro_weights("height", 0.25)
    {'minheight': 0.5, '': 0.5}
    """
    if macro is None:
        parts = _DEFAULT_MACRO[variable]
    else:
        try:
            parts = macro["macrotargets"][variable]["parts"]
        except (KeyError, TypeError):
            raise ValueError(f"macro.json: expected macrotargets.{variable}.parts, not found") from None
    points = _macro_breakpoints(parts)
    value = min(max(float(value), 0.0), 1.0)
    for k, part in enumerate(parts):
        start, stop = points[k], points[k + 1]
        if value <= stop or k == len(parts) - 1:
            t = 0.0 if stop <= start else (value - start) / (stop - start)
            weights: dict[str, float] = {}
            for name, w in ((part["low"], 1.0 - t), (part["high"], t)):
                if w > 0:
                    weights[name] = weights.get(name, 0.0) + w
            return weights
    raise AssertionError("unreachable")


def _combination_weights(shape: BodyShape, macro: dict) -> dict[str, float]:
    """Target file (relative to targets/macrodetails/) → weight, for every combination."""
    values = {"gender": shape.gender, "age": shape.age, "muscle": shape.muscle,
              "weight": shape.weight, "height": shape.height, "proportions": shape.proportions}
    combinations = macro.get("combinations")
    if not isinstance(combinations, dict):
        raise ValueError("macro.json: expected a 'combinations' object, not found")
    result: dict[str, float] = {}
    for combination, pattern in _COMBINATION_FILES.items():
        variables = combinations.get(combination)
        if variables is None:
            continue
        terms = [("", 1.0)]
        for variable in variables:
            if variable == "race":
                options = list(zip(ETHNICITIES, shape.ethnicity))
            else:
                options = list(macro_weights(variable, values[variable], macro).items())
            terms = [(f"{a}-{b}" if a else b, wa * wb) for a, wa in terms for b, wb in options if wb > 0]
        for name, weight in terms:
            if any(piece == "" for piece in name.split("-")) or weight <= 0:
                continue  # a neutral category: no target
            path = pattern.format(name)
            result[path] = result.get(path, 0.0) + weight
    return result


def _read_target(path: Path, vertex_count: int) -> np.ndarray:
    """(vertex_count, 3) displacements of one gzipped target (lines ``index dx dy dz``)."""
    if not path.is_file():
        raise ValueError(f"body_assets: expected the target {path}, not found")
    with gzip.open(path, "rt") as handle:
        text = handle.read()
    values = np.array(text.split(), dtype=np.float64)
    if values.size % 4:
        raise ValueError(f"{path}: expected lines of 'vertex dx dy dz', got {values.size} numbers")
    rows = values.reshape(-1, 4)
    index = rows[:, 0].astype(np.int64)
    if rows.size and (index.min() < 0 or index.max() >= vertex_count):
        raise ValueError(f"{path}: vertex index out of range 0..{vertex_count - 1}")
    delta = np.zeros((vertex_count, 3))
    delta[index] = rows[:, 1:]
    return delta


# ------------------------------------------------------------------------------ the assets


@dataclass(frozen=True)
class _Assets:
    vertices: np.ndarray  # (N, 3) all of base.obj, decimetres
    body_vertex_ids: np.ndarray  # (V,) base.obj indices of the body's vertices, ascending
    faces: np.ndarray  # (T, 3) into the body's vertices
    groups: dict  # vertex group name -> (n,) base.obj indices
    bone_names: tuple[str, ...]
    bone_parents: tuple[int, ...]
    bone_ends: tuple  # per bone (head spec, tail spec): ("group", ids) or ("mean", ids)
    weights: np.ndarray  # (V, B) skinning weights, rows sum to 1
    macro: dict | None
    root: Path


_ASSET_CACHE: dict[tuple, _Assets] = {}


def _require(root: Path, relative: str) -> Path:
    path = root / relative
    if not path.is_file():
        raise ValueError(f"body_assets: expected {path}, not found")
    return path


def _read_json(path: Path) -> dict:
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: expected JSON, got a parse error ({error})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def _read_obj(path: Path, groups: tuple[str, ...] = ("body",)) -> tuple[np.ndarray, list]:
    """All vertices and the faces of ``groups`` (1-based base.obj indices, any arity)."""
    vertices: list = []
    body_faces: list = []
    group = None
    with open(path, encoding="utf-8", errors="replace") as handle:
        for number, line in enumerate(handle, start=1):
            if line.startswith("v "):
                parts = line.split()
                if len(parts) < 4:
                    raise ValueError(f"{path}:{number}: expected 'v x y z', got {line.strip()!r}")
                vertices.append(parts[1:4])
            elif line.startswith("g "):
                group = line.split(maxsplit=1)[1].strip() if len(line.split()) > 1 else ""
            elif line.startswith("f ") and group in groups:
                corners = [int(token.split("/")[0]) for token in line.split()[1:]]
                if len(corners) < 3:
                    raise ValueError(f"{path}:{number}: expected a face of 3 or more corners")
                body_faces.append(corners)
    if not vertices:
        raise ValueError(f"{path}: expected 'v' lines, found none")
    if not body_faces:
        raise ValueError(f"{path}: expected faces in a group 'body', found none")
    return np.array(vertices, dtype=np.float64), body_faces


def _load_assets(assets_dir, skirt: bool = False) -> _Assets:
    """The parsed assets; ``skirt`` adds the ``helper-skirt`` geometry (a skirt from the waist to
    above the knees, skinned by its own weights) to the body."""
    root = Path(assets_dir).expanduser()
    if not root.is_dir():
        raise ValueError(f"body_assets: expected a MakeHuman asset folder, {root} is not a directory")
    paths = [_require(root, relative) for relative in MAKEHUMAN_FILES]
    macro_path = root / MACRO_JSON
    key = (str(root.resolve()), skirt) + tuple(p.stat().st_mtime_ns for p in paths)
    if key in _ASSET_CACHE:
        return _ASSET_CACHE[key]
    obj_path, groups_path, rig_path, weights_path = paths

    all_vertices, polygons = _read_obj(obj_path, ("body", "helper-skirt") if skirt else ("body",))
    count = len(all_vertices)
    used = np.unique(np.concatenate([np.asarray(p) for p in polygons])) - 1
    if used.min() < 0 or used.max() >= count:
        raise ValueError(f"{obj_path}: a body face refers to a vertex outside 1..{count}")
    body_of = np.full(count, -1, dtype=np.int64)  # base.obj index -> body index
    body_of[used] = np.arange(len(used))
    triangles = []
    for polygon in polygons:  # fan triangulation, orientation kept
        ids = body_of[np.asarray(polygon) - 1]
        for k in range(1, len(ids) - 1):
            triangles.append((ids[0], ids[k], ids[k + 1]))
    faces = np.array(triangles, dtype=np.int32)

    raw_groups = _read_json(groups_path)
    groups = {}
    for name, ranges in raw_groups.items():
        try:
            ids = np.concatenate([np.arange(int(a), int(b) + 1) for a, b in ranges]) if ranges else \
                np.zeros(0, dtype=np.int64)
        except (TypeError, ValueError):
            raise ValueError(f"{groups_path}: group {name!r}: expected [[first, last], ...] ranges") from None
        groups[name] = ids

    rig = _read_json(rig_path)
    names = tuple(rig)
    if not names:
        raise ValueError(f"{rig_path}: expected bones, found none")
    parents = []
    ends = []
    for name in names:
        bone = rig[name]
        if not isinstance(bone, dict) or "head" not in bone or "tail" not in bone:
            raise ValueError(f"{rig_path}: bone {name!r}: expected 'head' and 'tail', not found")
        parent = bone.get("parent") or ""
        if parent and parent not in rig:
            raise ValueError(f"{rig_path}: bone {name!r}: parent {parent!r} is not a bone")
        parents.append(parent)
        specs = []
        for end in ("head", "tail"):
            spec = bone[end]
            strategy = spec.get("strategy")
            if strategy == "CUBE":
                cube = spec.get("cube_name")
                if cube not in groups or len(groups[cube]) == 0:
                    raise ValueError(f"{rig_path}: bone {name!r} {end}: cube {cube!r} is not a vertex "
                                     f"group of {groups_path.name}")
                ids = groups[cube]
            elif strategy == "MEAN":
                ids = np.asarray(spec.get("vertex_indices", []), dtype=np.int64)
                if ids.size == 0:
                    raise ValueError(f"{rig_path}: bone {name!r} {end}: MEAN without vertex_indices")
            else:
                raise ValueError(f"{rig_path}: bone {name!r} {end}: expected strategy CUBE or MEAN, "
                                 f"got {strategy!r}")
            if ids.min() < 0 or ids.max() >= count:
                raise ValueError(f"{rig_path}: bone {name!r} {end}: vertex index out of range")
            specs.append(ids)
        ends.append(tuple(specs))
    # Parents before children (the rig file lists bones alphabetically).
    order: list[int] = []
    placed: set[str] = set()
    while len(order) < len(names):
        progress = False
        for i, name in enumerate(names):
            if name not in placed and (parents[i] == "" or parents[i] in placed):
                order.append(i)
                placed.add(name)
                progress = True
        if not progress:
            raise ValueError(f"{rig_path}: expected a tree of bones, found a cycle")
    names = tuple(names[i] for i in order)
    ends = [ends[i] for i in order]
    parent_index = tuple(names.index(parents[i]) if parents[i] else -1 for i in order)
    if sum(p == -1 for p in parent_index) != 1:
        raise ValueError(f"{rig_path}: expected exactly one root bone, got "
                         f"{[n for n, p in zip(names, parent_index) if p == -1]}")

    weights_json = _read_json(weights_path).get("weights")
    if not isinstance(weights_json, dict):
        raise ValueError(f"{weights_path}: expected a 'weights' object (bone -> [[vertex, weight], ...])")
    weights = np.zeros((len(used), len(names)))
    for bone, pairs in weights_json.items():
        if bone not in names:
            raise ValueError(f"{weights_path}: bone {bone!r} is not in {rig_path.name}")
        table = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
        ids = table[:, 0].astype(np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= count):
            raise ValueError(f"{weights_path}: bone {bone!r}: vertex index out of range 0..{count - 1}")
        body = body_of[ids]
        keep = body >= 0  # weights of helper geometry are dropped
        np.add.at(weights[:, names.index(bone)], body[keep], table[keep, 1])
    totals = weights.sum(axis=1)
    if np.any(totals <= 0):
        raise ValueError(f"{weights_path}: {int(np.sum(totals <= 0))} body vertices have no weight")
    weights /= totals[:, None]

    macro = _read_json(macro_path) if macro_path.is_file() else None
    assets = _Assets(all_vertices, used, faces, groups, names, parent_index, tuple(ends), weights,
                     macro, root)
    _ASSET_CACHE.clear()  # one folder at a time is plenty
    _ASSET_CACHE[key] = assets
    return assets


def _shape_key(shape: BodyShape) -> tuple:
    return (shape.gender, shape.age, shape.muscle, shape.weight, shape.height, shape.proportions,
            shape.ethnicity)


def _blend(assets: _Assets, shape: BodyShape) -> np.ndarray:
    """(N, 3) all base.obj vertices with the shape's macro targets, decimetres."""
    vertices = assets.vertices.copy()
    neutral = BodyShape()
    if assets.macro is None:
        if shape.absolute or _shape_key(shape) != _shape_key(neutral):
            raise ValueError(f"body_assets: expected {assets.root / MACRO_JSON} for a body shape, not found")
        return vertices
    weights = _combination_weights(shape, assets.macro)
    if not shape.absolute:  # relative to base.obj: subtract the default shape's blend
        for path, w in _combination_weights(neutral, assets.macro).items():
            weights[path] = weights.get(path, 0.0) - w
    weights = {p: w for p, w in weights.items() if abs(w) > 1e-12}
    folder = assets.root / "targets" / "macrodetails"
    for path, w in sorted(weights.items()):
        vertices += w * _read_target(folder / path, len(vertices))
    return vertices


# ------------------------------------------------------------------------------- rotations


def rotation_between(a, b) -> np.ndarray:
    """(3, 3) the least rotation (no twist about either vector) turning direction ``a`` onto
    direction ``b``: about the axis a × b by the angle between them (Rodrigues). Antiparallel
    vectors turn by π about an axis perpendicular to ``a``.

    >>> np.round(rotation_between([1, 0, 0], [0, 1, 0]) @ [1, 0, 0], 6) + 0.0
    array([0., 1., 0.])
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        raise ValueError("a, b: expected non-zero vectors")
    a, b = a / na, b / nb
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        helper = np.eye(3)[int(np.argmin(np.abs(a)))]
        axis = np.cross(a, helper)
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = axis / s
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * cross + (1 - c) * (cross @ cross)


# ---------------------------------------------------------------------------- the body


@dataclass
class _Retarget:
    skeleton: Skeleton
    joint_of_bone: np.ndarray  # (B,) motion joint index per bone, -1 if none
    alignment: np.ndarray  # (B, 3, 3) A_b
    root_scale: float


@dataclass(frozen=True, eq=False)
class BodyModel:
    """A skinned MakeHuman body in its rest pose (metres, world axes: Y up, facing +Z, soles on
    y = 0, pelvis above x = z = 0; the person's left is +X).

    rest_vertices_m: (V, 3) float64 body vertices (V = 13,380 for hm08).
    faces: (T, 3) int32 triangles into the vertices, counter-clockwise seen from outside
        (MakeHuman's quads split into two).
    part_labels: (V,) uint8 index into :data:`mutualmocap.parts.PARTS` (never 0, background).
    joint_names: (B,) the rig's bone names (CMU MotionBuilder names), parents first.
    joint_parents: (B,) index of each bone's parent, -1 for the root (``Hips``).
    joint_heads_m, joint_tails_m: (B, 3) float64 each bone's head (its joint) and tail at rest.
    skin_weights: (V, B) float64 linear blend skinning weights, each row sums to 1.
    source_vertex_ids: (V,) int64 each body vertex's index in base.obj (and in the targets).
    shape: the :class:`BodyShape` it was made with.

    The rest frame of every bone is the world's axes, so its rest rotation is the identity.
    """

    rest_vertices_m: np.ndarray
    faces: np.ndarray
    part_labels: np.ndarray
    joint_names: tuple[str, ...]
    joint_parents: tuple[int, ...]
    joint_heads_m: np.ndarray
    joint_tails_m: np.ndarray
    skin_weights: np.ndarray
    source_vertex_ids: np.ndarray
    shape: BodyShape = field(default_factory=BodyShape)
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        for name in ("rest_vertices_m", "faces", "part_labels", "joint_heads_m", "joint_tails_m",
                     "skin_weights", "source_vertex_ids"):
            getattr(self, name).setflags(write=False)
        heads = self.joint_heads_m
        parents = np.array(self.joint_parents)
        offsets = heads - np.where(parents[:, None] >= 0, heads[np.maximum(parents, 0)], 0.0)
        object.__setattr__(self, "_offsets", offsets)  # head - parent's head, (B, 3)
        # Sparse skinning for the core's kernel: per vertex its bones, strongest first (at most
        # 7, 1 for most vertices), and their weights; unused slots weigh 0.
        weights = self.skin_weights
        count = (weights > 0).sum(axis=1)
        dense = np.argsort(-weights, axis=1, kind="stable")[:, :int(count.max())]
        object.__setattr__(self, "_skin_bones", np.ascontiguousarray(dense, dtype=np.int32))
        object.__setattr__(self, "_skin_weights", np.ascontiguousarray(
            np.take_along_axis(weights, dense, axis=1), dtype=np.float32))
        object.__setattr__(self, "_rest32", np.ascontiguousarray(self.rest_vertices_m, dtype=np.float32))

    # ------------------------------------------------------------------ simple properties

    @property
    def vertex_count(self) -> int:
        return len(self.rest_vertices_m)

    @property
    def height_m(self) -> float:
        """Soles to the top of the head at rest, metres."""
        y = self.rest_vertices_m[:, 1]
        return float(y.max() - y.min())

    def bone(self, name: str) -> int:
        """The index of bone ``name``; ``KeyError`` naming the bones there are."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"bone {name!r} is not in the rig; it has {list(self.joint_names)}") from None

    def rest_skeleton(self) -> Skeleton:
        """The rig as a :class:`Skeleton` (bone heads as joints, tails as end sites where a bone
        has no child at its tail): posing the body with it at zero rotations, root at the
        pelvis, gives back the rest mesh."""
        ends = np.full((len(self.joint_names), 3), np.nan)
        for b in range(len(self.joint_names)):
            if not self._tail_children(b):
                ends[b] = self.joint_tails_m[b] - self.joint_heads_m[b]
        return Skeleton(self.joint_names, self.joint_parents, self._offsets, ends)

    def _tail_children(self, b: int) -> list[int]:
        tail = self.joint_tails_m[b]
        return [c for c, p in enumerate(self.joint_parents)
                if p == b and np.linalg.norm(self.joint_heads_m[c] - tail) < 1e-4]

    # ------------------------------------------------------------------------ retargeting

    def _retarget(self, skeleton: Skeleton) -> _Retarget:
        cached = self._cache.get("retarget")
        if cached is not None and cached.skeleton is skeleton:
            return cached
        try:
            aliases = _ALIASES[skeleton.naming()]
        except ValueError:
            aliases = {}
        bones = len(self.joint_names)
        joint_of_bone = np.full(bones, -1, dtype=np.int64)
        for b, name in enumerate(self.joint_names):
            motion_name = aliases.get(name, name)
            if motion_name in skeleton.names:
                joint_of_bone[b] = skeleton.names.index(motion_name)
        joint_of_bone[0] = 0  # the roots always correspond
        rest = _rest_positions(skeleton)
        alignment = np.tile(np.eye(3), (bones, 1, 1))
        for b in range(bones):
            j = joint_of_bone[b]
            if j < 0:
                continue
            direction = self._motion_direction(b, j, skeleton, rest, joint_of_bone)
            if direction is not None:
                alignment[b] = rotation_between(self.joint_tails_m[b] - self.joint_heads_m[b], direction)
        # Leg-length ratio: the root's height above the lowest joint or bone tip (the toe
        # tips), body over motion, both at rest (1 for the body's own rest_skeleton()).
        tips = rest + np.where(np.isfinite(skeleton.end_sites_m), skeleton.end_sites_m, 0.0)
        motion_leg = rest[0, 1] - min(rest[:, 1].min(), tips[:, 1].min())
        body_leg = self.joint_heads_m[0, 1] - min(self.joint_heads_m[:, 1].min(), self.joint_tails_m[:, 1].min())
        root_scale = float(body_leg / motion_leg) if motion_leg > 1e-6 and body_leg > 0 else 1.0
        result = _Retarget(skeleton, joint_of_bone, alignment, root_scale)
        self._cache["retarget"] = result
        return result

    def _motion_direction(self, b, j, skeleton, rest, joint_of_bone):
        """The motion's rest direction of the bone at joint j (None: keep A_b = I)."""
        chain = b
        for _ in range(len(self.joint_names)):
            children = [c for c in self._tail_children(chain) if joint_of_bone[c] >= 0]
            if not children:
                break
            direction = rest[joint_of_bone[children[0]]] - rest[j]
            if np.linalg.norm(direction) > 1e-6:
                return direction
            chain = children[0]  # coincident joints (CMU's zero offsets): look further down
        tip = skeleton.end_sites_m[j]
        if np.all(np.isfinite(tip)) and np.linalg.norm(tip) > 1e-6:
            return tip
        kids = [c for c, p in enumerate(skeleton.parents) if p == j
                and np.linalg.norm(skeleton.offsets_m[c]) > 1e-6]
        if len(kids) == 1:
            return skeleton.offsets_m[kids[0]]
        return None

    def posed_bones(self, motion: Motion, frame: int, *, scale_root: bool = True,
                    floor_m: float | None = None):
        """The posed rig for one frame: (heads (B, 3) metres, rotations (B, 3, 3)) in the world.

        Retargeting: for a bone b with a motion joint j, its posed rotation is
        ``R_b = world_from_joint_j[:3, :3] @ A_b``, where A_b (fixed per skeleton) is the least
        rotation turning the body's rest bone direction (tail − head) onto the motion
        skeleton's rest bone direction (the offset of the child at the bone's tail, looking
        past CMU's zero-length joints; else the end site). A bone without a motion joint keeps
        its parent's rotation. Heads follow by forward kinematics with the body's own bone
        lengths, ``head_c = head_p + R_p @ (rest_head_c − rest_head_p)``; the root (pelvis)
        goes to the motion root's position, scaled by s = (body's pelvis height above its
        lowest bone tip) / (motion root's height above its lowest rest point), both the toe
        tips, when
        ``scale_root``: y' = s·y and, horizontally, about frame 0's
        root (x' = x₀ + s·(x − x₀)), so strides fit the body's legs and feet stay near the floor.
        ``floor_m``: if given, the whole body is also lifted (or lowered) by one amount per
        motion so that its lowest vertex in frame 0 is at height ``floor_m`` (for clips whose
        first frame stands on the floor; CMU clips otherwise put the soles 0-5 cm low).
        """
        if not isinstance(motion, Motion):
            raise ValueError(f"motion: expected a Motion, got {type(motion).__name__}")
        frame = int(frame)
        if not 0 <= frame < motion.frame_count:
            raise IndexError(f"frame: expected 0 <= frame < {motion.frame_count}, got {frame}")
        plan = self._retarget(motion.skeleton)
        world_rotations = _frame_rotations(motion, frame)
        bones = len(self.joint_names)
        rotations = np.empty((bones, 3, 3))
        heads = np.empty((bones, 3))
        root = motion.root_positions_m[frame]
        if scale_root:
            first = motion.root_positions_m[0]
            s = plan.root_scale
            root = np.array([first[0] + s * (root[0] - first[0]), s * root[1], first[2] + s * (root[2] - first[2])])
        if floor_m is not None:
            root = root + np.array([0.0, self._floor_lift(motion, scale_root, float(floor_m)), 0.0])
        for b, parent in enumerate(self.joint_parents):
            j = plan.joint_of_bone[b]
            if parent < 0:
                heads[b] = root
            else:
                heads[b] = heads[parent] + rotations[parent] @ self._offsets[b]
            rotations[b] = world_rotations[j] @ plan.alignment[b] if j >= 0 else rotations[parent]
        return heads, rotations

    def _floor_lift(self, motion: Motion, scale_root: bool, floor_m: float) -> float:
        key = ("floor", scale_root, floor_m)
        cached = self._cache.get(key)
        if cached is not None and cached[0] is motion:
            return cached[1]
        lowest = float(self.pose(motion, 0, scale_root=scale_root)[:, 1].min())
        self._cache[key] = (motion, floor_m - lowest)
        return floor_m - lowest

    def skinning_matrices(self, motion: Motion, frame: int, *, scale_root: bool = True,
                          floor_m: float | None = None) -> np.ndarray:
        """(B, 3, 4) M_b = T(posed head) R_b R_rest_bᵀ T(−rest head) (R_rest_b = I), top rows."""
        heads, rotations = self.posed_bones(motion, frame, scale_root=scale_root, floor_m=floor_m)
        matrices = np.empty((len(heads), 3, 4))
        matrices[:, :, :3] = rotations
        matrices[:, :, 3] = heads - np.einsum("bij,bj->bi", rotations, self.joint_heads_m)
        return matrices

    def pose(self, motion: Motion, frame: int, *, scale_root: bool = True,
             floor_m: float | None = None) -> np.ndarray:
        """(V, 3) float32 vertices in the world, metres: linear blend skinning,
        v' = Σ_b w_vb M_b [v; 1] with :meth:`skinning_matrices`. The weights are sparse (at most
        7 bones a vertex, 1 for most), so the blended 3×4 matrices are summed over each
        vertex's own bones only, in the C++ core (``cpp/mutualmocap/skinning.cpp``)."""
        matrices = self.skinning_matrices(motion, frame, scale_root=scale_root, floor_m=floor_m)
        rows = np.ascontiguousarray(matrices.reshape(-1, 12), dtype=np.float32)  # [R | t] per bone
        posed = np.empty((self.vertex_count, 3), np.float32)
        _core.blend_skin(self._rest32, self._skin_bones, self._skin_weights, rows, posed)
        return posed

    def tracker_joints(self, motion: Motion, frame: int, *, scale_root: bool = True,
                       floor_m: float | None = None) -> np.ndarray:
        """(15, 3) float64 the tracker's joints (``skeleton.JOINTS`` order) on the posed rig,
        placed as :mod:`mutualmocap.skeleton` documents: ``head`` the middle of the Head bone,
        ``neck`` its head, ``torso`` halfway between the neck and the middle of the two hips,
        the others the head of the bone of that name (LeftArm, LeftForeArm, LeftHand,
        LeftUpLeg, LeftLeg, LeftFoot …). Pass the same keywords as to :meth:`pose`."""
        heads, rotations = self.posed_bones(motion, frame, scale_root=scale_root, floor_m=floor_m)
        out = np.empty((len(JOINTS), 3))
        for k, joint in enumerate(JOINTS):
            name = JOINT_SOURCES[joint].cmu_motionbuilder
            if name is not None:
                out[k] = heads[self.bone(name)]
        h = self.bone("Head")
        out[JOINTS.index("head")] = heads[h] + 0.5 * rotations[h] @ (self.joint_tails_m[h] - self.joint_heads_m[h])
        hips = 0.5 * (out[JOINTS.index("left_hip")] + out[JOINTS.index("right_hip")])
        out[JOINTS.index("torso")] = 0.5 * (out[JOINTS.index("neck")] + hips)
        return out


def _rest_positions(skeleton: Skeleton) -> np.ndarray:
    positions = np.zeros((skeleton.joint_count, 3))
    for j, p in enumerate(skeleton.parents):
        if p >= 0:
            positions[j] = positions[p] + skeleton.offsets_m[j]
    return positions


def _frame_rotations(motion: Motion, frame: int) -> np.ndarray:
    """(J, 3, 3) every joint's world rotation in one frame (as Motion.world_from_joints)."""
    local = motion.local_rotations[frame]
    world = np.empty_like(local)
    for j, p in enumerate(motion.skeleton.parents):
        world[j] = local[j] if p < 0 else world[p] @ local[j]
    return world


# ---------------------------------------------------------------------------- building


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals (outward for counter-clockwise faces)."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    face_normals = np.cross(b - a, c - a)
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normals)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.maximum(length, 1e-12)


def _labels(vertices, weights, names, heads, tails, eye_y, height_m) -> np.ndarray:
    """(V,) uint8 part labels; see docs/body.md for the rules."""
    dominant = np.asarray(names)[np.argmax(weights, axis=1)]
    x, y = vertices[:, 0], vertices[:, 1]
    side = np.where(x >= 0, "left", "right")  # the person's own left is +X
    labels = np.zeros(len(vertices), dtype=np.int64)
    head_of = {n: heads[i] for i, n in enumerate(names)}
    neck = head_of["Head"]
    hips_mid = 0.5 * (head_of["LeftUpLeg"] + head_of["RightUpLeg"])
    torso_y = 0.5 * (neck[1] + hips_mid[1])
    scale = height_m / 1.7
    hip_y = hips_mid[1]

    def put(mask, part):
        labels[mask] = PART_INDEX[part]

    for s in ("left", "right"):
        limb = s.capitalize()
        short = "L" if s == "left" else "R"
        groups = {
            "shoulder": [f"{limb}Shoulder"],
            "upper_arm": [f"{limb}Arm"],
            "forearm": [f"{limb}ForeArm"],
            "hand": [f"{limb}Hand", f"{limb}FingerBase", f"{limb}HandFinger1", f"{short}Thumb"],
            "hip": [f"{short}HipJoint"],
            "thigh": [f"{limb}UpLeg"],
            "shin": [f"{limb}Leg"],
            "foot": [f"{limb}Foot", f"{limb}ToeBase"],
        }
        for part, bones in groups.items():
            put(np.isin(dominant, bones), f"{s}_{part}")
        # The top of the thigh (and buttock) near the hip joint is the hip.
        put((dominant == f"{limb}UpLeg") & (y > hip_y - 0.06 * scale), f"{s}_hip")
        # Joint regions: spheres about the joint over the two bones that meet there.
        spheres = (
            ("shoulder", f"{limb}Arm", [f"{limb}Arm"], 0.07),
            ("elbow", f"{limb}ForeArm", [f"{limb}Arm", f"{limb}ForeArm"], 0.055),
            ("wrist", f"{limb}Hand", [f"{limb}ForeArm", f"{limb}Hand"], 0.04),
            ("knee", f"{limb}Leg", [f"{limb}UpLeg", f"{limb}Leg"], 0.07),
            ("ankle", f"{limb}Foot", [f"{limb}Leg", f"{limb}Foot"], 0.06),
        )
        for part, joint_bone, bones, radius in spheres:
            near = np.linalg.norm(vertices - head_of[joint_bone], axis=1) < radius * scale
            put(near & np.isin(dominant, bones), f"{s}_{part}")
    centre = np.array([not (n.startswith(("Left", "Right")) or n in ("LHipJoint", "RHipJoint", "LThumb",
                                                                      "RThumb")) for n in dominant])
    is_head = centre & (dominant == "Head")
    is_neck = centre & np.isin(dominant, ["Neck", "Neck1"])
    is_pelvis = centre & (dominant == "Hips")
    is_torso = centre & ~is_head & ~is_neck & ~is_pelvis
    for s in ("left", "right"):
        on = side == s
        put(is_head & on & (y >= eye_y), f"head_upper_{s}")
        put(is_head & on & (y < eye_y), f"head_lower_{s}")
        put(is_torso & on & (y >= torso_y), f"torso_upper_{s}")
        put(is_torso & on & (y < torso_y), f"torso_lower_{s}")
        put(is_pelvis & on & (y >= hip_y), f"torso_lower_{s}")
        put(is_pelvis & on & (y < hip_y), f"{s}_hip")
    put(is_neck, "neck")
    if np.any(labels == 0):
        raise RuntimeError(f"{int(np.sum(labels == 0))} vertices left unlabelled")
    return labels.astype(np.uint8)


def _hair_profile(vertices, labels, eye_y, head_top_y, front_z, back_z) -> np.ndarray:
    """(V,) 0 … 1: how much of the hair bump each vertex gets (the scalp above a hairline that
    rises from 2 cm above the eyes at the back to 7 cm above them at the forehead)."""
    head = np.isin(labels, [PART_INDEX[p] for p in PARTS if p.startswith("head_")])
    x, y, z = vertices.T
    frontness = np.clip((z - back_z) / max(front_z - back_z, 1e-6), 0.0, 1.0)
    hairline = eye_y + 0.02 + 0.05 * frontness ** 2
    t = np.clip((y - hairline) / 0.04, 0.0, 1.0)
    bump = t * t * (3 - 2 * t)
    return np.where(head & (y <= head_top_y + 1e-9), bump, 0.0)


def load_makehuman(assets_dir, *, shape: BodyShape | None = None) -> BodyModel:
    """The MakeHuman body from an asset folder, in metres and world axes, shaped by ``shape``.

    assets_dir: a MakeHuman folder with 3dobjs/base.obj, mesh_metadata/basemesh_vertex_groups.json,
        rigs/rig.cmu_mb.json, rigs/weights.cmu_mb.json and, for shapes other than the default,
        targets/macrodetails/ (macro.json and the target files). A missing file or bad content
        raises ``ValueError`` naming it.
    shape: a :class:`BodyShape`; None is ``BodyShape()``, which is base.obj as it is.

    Steps: blend the targets onto all base.obj vertices (decimetres), place every bone's head
    and tail at the mean of its joint cube (or of its listed vertices, strategy MEAN) of the
    blended mesh, keep the ``body`` group (its faces, fan-triangulated, and the vertices they
    use), scale by 0.1 to metres, move the soles to y = 0 and the pelvis above x = z = 0, scale
    to ``height_m`` if given, label the parts, then add clothing and hair along the normals
    (and lift everything so the soles are back on y = 0).
    """
    shape = BodyShape() if shape is None else shape
    if not isinstance(shape, BodyShape):
        raise ValueError(f"shape: expected a BodyShape or None, got {type(shape).__name__}")
    assets = _load_assets(assets_dir, skirt=shape.skirt)
    ids = assets.body_vertex_ids

    def build(current: BodyShape):
        blended = _blend(assets, current)
        heads = np.array([blended[h].mean(axis=0) for h, _ in assets.bone_ends])
        tails = np.array([blended[t].mean(axis=0) for _, t in assets.bone_ends])
        vertices = blended[ids] * METRES_PER_UNIT
        heads, tails = heads * METRES_PER_UNIT, tails * METRES_PER_UNIT
        shift = np.array([heads[0, 0], vertices[:, 1].min(), heads[0, 2]])
        eyes = [blended[assets.groups[g]].mean(axis=0) * METRES_PER_UNIT - shift
                for g in ("joint-l-eye", "joint-r-eye") if g in assets.groups]
        return vertices - shift, heads - shift, tails - shift, eyes

    if shape.height_m is not None:
        # The height slider that comes closest (height is near-linear on each side of 0.5).
        probes = {h: build(replace(shape, height=h))[0] for h in (0.0, 0.5, 1.0)}
        tall = {h: float(v[:, 1].max() - v[:, 1].min()) for h, v in probes.items()}
        target = shape.height_m
        if target >= tall[0.5]:
            slider = 0.5 + 0.5 * (target - tall[0.5]) / max(tall[1.0] - tall[0.5], 1e-9)
        else:
            slider = 0.5 - 0.5 * (tall[0.5] - target) / max(tall[0.5] - tall[0.0], 1e-9)
        shape = replace(shape, height=float(np.clip(slider, 0.0, 1.0)))
    vertices, heads, tails, eyes = build(shape)
    if shape.height_m is not None:
        factor = shape.height_m / float(vertices[:, 1].max() - vertices[:, 1].min())
        vertices, heads, tails = vertices * factor, heads * factor, tails * factor
        eyes = [e * factor for e in eyes]
    height_m = float(vertices[:, 1].max() - vertices[:, 1].min())
    names = assets.bone_names
    head_bone = names.index("Head") if "Head" in names else None
    if head_bone is None or not {"LeftUpLeg", "RightUpLeg"} <= set(names):
        raise ValueError(f"{assets.root / 'rigs/rig.cmu_mb.json'}: expected the CMU bones Head, "
                         "LeftUpLeg and RightUpLeg")
    eye_y = float(np.mean([e[1] for e in eyes])) if eyes else \
        float(heads[head_bone, 1] + 0.4 * (tails[head_bone, 1] - heads[head_bone, 1]))
    labels = _labels(vertices, assets.weights, names, heads, tails, eye_y, height_m)

    if shape.clothing_m > 0 or shape.hair_m > 0:
        normals = _vertex_normals(vertices, assets.faces)
        offset = np.zeros(len(vertices))
        if shape.clothing_m > 0:
            bare = [names.index(n) for n in ("Head", "Neck1", "LeftHand", "RightHand", "LeftFingerBase",
                                             "RightFingerBase", "LeftHandFinger1", "RightHandFinger1",
                                             "LThumb", "RThumb") if n in names]
            offset += shape.clothing_m * np.clip(1.0 - assets.weights[:, bare].sum(axis=1), 0.0, 1.0)
        if shape.hair_m > 0:
            head_vertices = vertices[assets.weights[:, head_bone] > 0.5]
            profile = _hair_profile(vertices, labels, eye_y, head_vertices[:, 1].max(),
                                    head_vertices[:, 2].max(), head_vertices[:, 2].min())
            offset += shape.hair_m * profile
        vertices = vertices + normals * offset[:, None]
        lift = np.array([0.0, vertices[:, 1].min(), 0.0])
        vertices, heads, tails = vertices - lift, heads - lift, tails - lift

    return BodyModel(
        rest_vertices_m=vertices,
        faces=assets.faces.copy(),
        part_labels=labels,
        joint_names=names,
        joint_parents=assets.bone_parents,
        joint_heads_m=heads,
        joint_tails_m=tails,
        skin_weights=assets.weights.copy(),
        source_vertex_ids=ids.copy(),
        shape=shape,
    )
