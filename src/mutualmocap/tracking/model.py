"""The body tracker's model file: the body-part forest plus what the tracker needs around it.

Layout (docs/forest-format.md, "Tracker model"): the 8 bytes ``MMTRACK1``, a little-endian
uint32 n, n bytes of UTF-8 JSON (the metadata below), then the forest in its own checksummed
format. The metadata: ``parts`` and ``joints`` (the label and joint names, which must match
this package's), ``push_back_m``, ``bandwidth_m`` and ``vertical_offset_m`` (per joint,
learned; a file without the last reads as zeros), ``proposal`` (the other joint-proposal
parameters) and ``training`` (what made it: data, seeds, hyper-parameters). Writing goes to a
temporary file that is renamed into place, so a failed write leaves no half-written model.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

from .. import _core
from ..parts import PARTS
from ..skeleton import BONES, JOINTS

__all__ = ["TrackerModel", "MAGIC", "DEFAULT_BANDWIDTH_M", "DEFAULT_PROPOSAL", "shipped_model_path"]

MAGIC = b"MMTRACK1"

DEFAULT_BANDWIDTH_M = 0.06

DEFAULT_PROPOSAL = {
    "stride": 2,
    "min_probability": 0.1,
    "max_points": 300,
    "seeds": 4,
    "iterations": 12,
    "full_confidence_area_m2": 0.0015,
    "smoothing_radius": 2,
    "smoothing_depth_gate_m": 0.05,
}


def shipped_model_path() -> Path:
    """The model that ships in the package (docs/model-card.md)."""
    return Path(__file__).with_name("models") / "body_tracker.mmtrack"


@dataclass
class TrackerModel:
    forest: object                       # mutualmocap._core.BodyPartForest
    push_back_m: list[float]              # per joint (JOINT_NAMES order), metres along the ray
    bandwidth_m: list[float] = field(default_factory=lambda: [DEFAULT_BANDWIDTH_M] * len(JOINTS))
    proposal: dict = field(default_factory=lambda: dict(DEFAULT_PROPOSAL))
    training: dict = field(default_factory=dict)
    # per joint, metres added to the joint's y (down, in a level image) after the push-back
    vertical_offset_m: list[float] = field(default_factory=lambda: [0.0] * len(JOINTS))
    # metres the head is pushed further along its ray per unit of the person's facing (cosine of
    # the angle from the camera, from the shoulders: 1 facing it, -1 the back to it)
    head_facing_push_m: float = 0.0
    # per bone (skeleton.BONES order), its typical length over the trunk's (neck to the middle of
    # the hips); empty: no bone-length confidence (a model from before it existed)
    bone_ratios: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        if len(self.push_back_m) != len(JOINTS):
            raise ValueError(f"push_back_m: expected {len(JOINTS)} values, got {len(self.push_back_m)}")
        if self.forest.classes != len(PARTS):
            raise ValueError(f"forest: expected {len(PARTS)} classes (mutualmocap.parts.PARTS), "
                             f"got {self.forest.classes}")
        if not all(isinstance(v, float) and math.isfinite(v) and abs(v) <= 0.5 for v in self.push_back_m):
            raise ValueError(f"push_back_m: expected finite distances within 0.5 m, got {self.push_back_m}")
        if len(self.vertical_offset_m) != len(JOINTS) or not all(
                isinstance(v, float) and math.isfinite(v) and abs(v) <= 0.5 for v in self.vertical_offset_m):
            raise ValueError(f"vertical_offset_m: expected {len(JOINTS)} finite distances within 0.5 m, got "
                             f"{self.vertical_offset_m}")
        if len(self.bandwidth_m) != len(JOINTS) or not all(
                isinstance(v, float) and 0.005 <= v <= 1.0 for v in self.bandwidth_m):
            raise ValueError(f"bandwidth_m: expected {len(JOINTS)} kernel widths in [0.005, 1] m, got "
                             f"{self.bandwidth_m}")
        if not (isinstance(self.head_facing_push_m, float) and math.isfinite(self.head_facing_push_m)
                and abs(self.head_facing_push_m) <= 0.2):
            raise ValueError(f"head_facing_push_m: expected a finite distance within 0.2 m, got {self.head_facing_push_m!r}")
        if self.bone_ratios and (len(self.bone_ratios) != len(BONES) or not all(
                isinstance(v, float) and 0.02 <= v <= 3.0 for v in self.bone_ratios)):
            raise ValueError(f"bone_ratios: expected {len(BONES)} ratios in [0.02, 3], got {self.bone_ratios}")
        unknown = set(self.proposal) - set(DEFAULT_PROPOSAL)
        if unknown:
            raise ValueError(f"proposal: unknown parameters {sorted(unknown)}")
        for name, value in self.proposal.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"proposal: expected {name} a finite number >= 0, got {value!r}")

    def to_bytes(self) -> bytes:
        meta = json.dumps({"parts": list(PARTS), "joints": list(JOINTS), "push_back_m": list(self.push_back_m),
                           "bandwidth_m": list(self.bandwidth_m), "vertical_offset_m": list(self.vertical_offset_m),
                           "head_facing_push_m": self.head_facing_push_m, "bone_ratios": list(self.bone_ratios),
                           "proposal": self.proposal, "training": self.training}, sort_keys=True).encode()
        return MAGIC + struct.pack("<I", len(meta)) + meta + self.forest.serialize()

    def save(self, path) -> None:
        from ..io.atomic import atomic_file

        with atomic_file(path) as f:
            f.write(self.to_bytes())

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "<bytes>") -> "TrackerModel":
        if len(data) < 12 or data[:8] != MAGIC:
            raise ValueError(f"{source}: not a mutualmocap tracker model (expected it to start with {MAGIC!r})")
        (n,) = struct.unpack("<I", data[8:12])
        if 12 + n > len(data):
            raise ValueError(f"{source}: truncated tracker model (metadata of {n} bytes, file of {len(data)})")
        try:
            meta = json.loads(data[12:12 + n].decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ValueError(f"{source}: damaged tracker model metadata ({error})") from None
        if not isinstance(meta, dict) or meta.get("parts") != list(PARTS) or meta.get("joints") != list(JOINTS):
            raise ValueError(f"{source}: the model's part or joint names differ from this mutualmocap version's")
        forest = _core.BodyPartForest.deserialize(data[12 + n:], source)
        try:
            proposal = dict(DEFAULT_PROPOSAL)
            proposal.update(meta.get("proposal", {}))
            return cls(forest, [float(v) for v in meta["push_back_m"]], [float(v) for v in meta["bandwidth_m"]],
                       proposal, dict(meta.get("training", {})),
                       [float(v) for v in meta.get("vertical_offset_m", [0.0] * len(JOINTS))],
                       float(meta.get("head_facing_push_m", 0.0)), [float(v) for v in meta.get("bone_ratios", [])])
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{source}: damaged tracker model metadata ({error})") from None

    @classmethod
    def load(cls, path) -> "TrackerModel":
        path = Path(path)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise FileNotFoundError(f"model: no tracker model at {path}") from None
        return cls.from_bytes(data, str(path))
