"""The VMC protocol sink (issue 6; docs/vmc.md): each person's skeleton as Virtual Motion
Capture messages over OSC/UDP, which VSeeFace, EVMC4U and other receivers read.

Per person and state, one OSC bundle holds ``/VMC/Ext/OK`` (1), ``/VMC/Ext/T`` (seconds),
``/VMC/Ext/Root/Pos`` (the avatar's root, at the origin) and one ``/VMC/Ext/Bone/Pos`` per bone:
Unity HumanBodyBones name, local position (metres) and local rotation (quaternion x, y, z, w)
relative to its parent bone. Coordinates are Unity's: left-handed, Y up, Z forward, X to the
right, so our X (the person's left when facing +Z) is negated, and rotations are mirrored the
same way.

Rotations are derived from the joints against a T-pose (arms out sideways, facing +Z):
- ``Hips``: from the hip line and the spine's direction; ``Spine``: from the shoulder line and
  the spine; every other bone turns its rest direction onto the bone by the shortest arc from
  its parent's frame (a bone's twist is not observed, so none is invented).
- One stream per person: person k of the state (by id order) goes to ``base_port + k``
  (39539 by default, VMC's port).
"""

from __future__ import annotations

import socket
import struct

import numpy as np

from ..geometry import quaternion_from_rotation, rotation_between
from ..skeleton import JOINTS

__all__ = ["VMC_PORT", "BONES", "bone_rotations", "osc_message", "osc_bundle", "vmc_bundle", "VmcSink"]

VMC_PORT = 39539
J = {name: k for k, name in enumerate(JOINTS)}
# (Unity bone, parent bone, from joint, to joint, rest direction in our axes) for the bones that
# one rotation of their own orients; Hips and Spine are built from two lines each.
_LIMBS = (
    ("Neck", "Spine", "neck", "head", (0.0, 1.0, 0.0)),
    ("LeftUpperArm", "Spine", "left_shoulder", "left_elbow", (1.0, 0.0, 0.0)),
    ("LeftLowerArm", "LeftUpperArm", "left_elbow", "left_hand", (1.0, 0.0, 0.0)),
    ("RightUpperArm", "Spine", "right_shoulder", "right_elbow", (-1.0, 0.0, 0.0)),
    ("RightLowerArm", "RightUpperArm", "right_elbow", "right_hand", (-1.0, 0.0, 0.0)),
    ("LeftUpperLeg", "Hips", "left_hip", "left_knee", (0.0, -1.0, 0.0)),
    ("LeftLowerLeg", "LeftUpperLeg", "left_knee", "left_foot", (0.0, -1.0, 0.0)),
    ("RightUpperLeg", "Hips", "right_hip", "right_knee", (0.0, -1.0, 0.0)),
    ("RightLowerLeg", "RightUpperLeg", "right_knee", "right_foot", (0.0, -1.0, 0.0)),
)
BONES = ("Hips", "Spine") + tuple(b[0] for b in _LIMBS)
_MIRROR = np.diag([-1.0, 1.0, 1.0])  # our right-handed axes <-> Unity's left-handed ones


def _unit(v: np.ndarray, fallback) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.asarray(fallback, np.float64)


def _frame(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The rotation whose columns are the body's left, up and forward (orthonormalised, up kept)."""
    y = _unit(up, (0.0, 1.0, 0.0))
    x = _unit(left - np.dot(left, y) * y, (1.0, 0.0, 0.0))
    return np.column_stack([x, y, np.cross(x, y)])


def bone_rotations(joints: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{Unity bone: (local position (3,), local rotation (3, 3))} in our axes, from the 15
    joints (metres): each bone starts at a joint (Hips at the hips' middle), and its local
    position is that start in its parent bone's frame (Hips': in the world)."""
    hips = 0.5 * (joints[J["left_hip"]] + joints[J["right_hip"]])
    start = {"Hips": hips, "Spine": joints[J["torso"]]}
    g = {"Hips": _frame(joints[J["left_hip"]] - joints[J["right_hip"]], joints[J["torso"]] - hips),
         "Spine": _frame(joints[J["left_shoulder"]] - joints[J["right_shoulder"]],
                         joints[J["neck"]] - joints[J["torso"]])}
    out = {"Hips": (hips, g["Hips"]), "Spine": (g["Hips"].T @ (start["Spine"] - hips), g["Hips"].T @ g["Spine"])}
    for bone, parent, a, b, rest in _LIMBS:
        rest = np.asarray(rest)
        start[bone] = joints[J[a]]
        d = _unit(joints[J[b]] - joints[J[a]], g[parent] @ rest)
        g[bone] = rotation_between(g[parent] @ rest, d) @ g[parent]
        out[bone] = (g[parent].T @ (start[bone] - start[parent]), g[parent].T @ g[bone])
    return out


def _osc_string(text: str) -> bytes:
    data = text.encode("utf-8") + b"\x00"
    return data + b"\x00" * (-len(data) % 4)


def osc_message(address: str, *arguments) -> bytes:
    """One OSC message: strings (s), ints (i) and floats (f, 32-bit), big-endian."""
    tags, payload = ",", b""
    for value in arguments:
        if isinstance(value, str):
            tags, payload = tags + "s", payload + _osc_string(value)
        elif isinstance(value, (bool, np.bool_)):
            raise TypeError("osc_message: booleans are not sent; use 0 or 1")
        elif isinstance(value, (int, np.integer)):
            tags, payload = tags + "i", payload + struct.pack(">i", int(value))
        else:
            tags, payload = tags + "f", payload + struct.pack(">f", float(value))
    return _osc_string(address) + _osc_string(tags) + payload


def osc_bundle(messages: list[bytes]) -> bytes:
    """An OSC bundle to apply immediately (time tag 1)."""
    return b"#bundle\x00" + struct.pack(">Q", 1) + b"".join(struct.pack(">i", len(m)) + m for m in messages)


def vmc_bundle(joints: np.ndarray, t_s: float) -> bytes:
    """The VMC bundle of one person's 15 joints (metres, our world) at ``t_s`` seconds."""
    messages = [osc_message("/VMC/Ext/OK", 1), osc_message("/VMC/Ext/T", float(t_s)),
                osc_message("/VMC/Ext/Root/Pos", "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)]
    for bone, (position, rotation) in bone_rotations(np.asarray(joints, np.float64)).items():
        p = _MIRROR @ position
        w, x, y, z = quaternion_from_rotation(_MIRROR @ rotation @ _MIRROR)
        messages.append(osc_message("/VMC/Ext/Bone/Pos", bone, *p, x, y, z, w))
    return osc_bundle(messages)


class VmcSink:
    """Sends each state's people as VMC over UDP: person k (in id order) to ``base_port + k``
    on ``host``. Never blocks: a datagram that cannot go is dropped."""

    def __init__(self, host: str = "127.0.0.1", base_port: int = VMC_PORT):
        if not 1 <= int(base_port) <= 65535 - 63:
            raise ValueError(f"base_port: expected a UDP port in [1, 65472], got {base_port!r}")
        self.host, self.base_port = host, int(base_port)
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.setblocking(False)
        self.dropped = 0

    def send(self, state) -> None:
        """One SessionState (or anything with people[].person and .joints, and state_t_ns)."""
        for k, person in enumerate(sorted(state.people, key=lambda p: p.person)):
            try:
                self._socket.sendto(vmc_bundle(person.joints, state.state_t_ns * 1e-9), (self.host, self.base_port + k))
            except (BlockingIOError, OSError):
                self.dropped += 1

    def close(self) -> None:
        self._socket.close()
