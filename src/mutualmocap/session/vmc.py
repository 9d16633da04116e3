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


def _arc(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    from ..io.bvh_writer import _shortest_arc

    return _shortest_arc(u, v)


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
        g[bone] = _arc(g[parent] @ rest, d) @ g[parent]
        out[bone] = (g[parent].T @ (start[bone] - start[parent]), g[parent].T @ g[bone])
    return out


def _quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (w >= 0)."""
    m = R
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax([m[0, 0], m[1, 1], m[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-12))
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (m[j, i] + m[i, j]) / s
        v[k] = (m[k, i] + m[i, k]) / s
        q = (*v, (m[k, j] - m[j, k]) / s)
    q = np.array(q, np.float64)
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return tuple(float(x) for x in q)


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
        q = _quaternion(_MIRROR @ rotation @ _MIRROR)
        messages.append(osc_message("/VMC/Ext/Bone/Pos", bone, *p, *q))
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
