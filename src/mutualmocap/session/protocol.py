"""The session's wire format (issue 6; docs/protocol.md): what nodes and the hub send each
other, as msgpack maps with a schema version.

Every message is one msgpack map with the keys ``v`` (:data:`VERSION`), ``kind``, ``node`` (the
sender's id), ``seq`` (the sender's message counter, for duplicates and reordering) and ``t_ns``
(when it was sent, the sender's clock), and the kind's own keys. Arrays travel as little-endian
binary (float64 poses, float32 joints), so that a message's size is known from its people
and nothing is lost for a pose.

:func:`encode` and :func:`decode` are the only ways in and out. ``decode`` trusts nothing: any
input that is not a valid message raises :class:`ProtocolError`, a ``ValueError`` that names the
field, what was expected and what came, and never anything else.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

__all__ = ["VERSION", "MAX_MESSAGE_BYTES", "MAX_PEOPLE", "ProtocolError", "Hello", "Heartbeat", "HeadsetPose",
           "ObservedPerson", "Skeletons", "ClockPing", "ClockPong", "PersonState", "SessionState", "encode",
           "decode"]

VERSION = 1
# Larger messages are refused unread: a state of MAX_PEOPLE people is about 19 KB.
MAX_MESSAGE_BYTES = 65536
MAX_PEOPLE = 64
JOINT_COUNT = 15
_NODE_ID = re.compile(r"[A-Za-z0-9_.\-]{1,64}")
_INT64 = (-(2 ** 63), 2 ** 63 - 1)


class ProtocolError(ValueError):
    """A message that is not valid under this schema (the text says which field and why)."""


@dataclass(frozen=True)
class _Header:
    node: str
    seq: int
    t_ns: int


@dataclass(frozen=True)
class Hello(_Header):
    """A node joins: its sensor, whether it wears a headset (its pose messages give the user's
    head), and its software version."""

    sensor: str = ""
    has_headset: bool = True
    software: str = ""


@dataclass(frozen=True)
class Heartbeat(_Header):
    """A node is alive (sent when it has nothing else to say for a while)."""


@dataclass(frozen=True)
class HeadsetPose(_Header):
    """The node's own headset: ``world_from_hmd`` (4, 4) float64 rigid at ``pose_t_ns`` (the
    sender's clock; the capture time, which may precede ``t_ns``)."""

    pose_t_ns: int = 0
    world_from_hmd: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class ObservedPerson:
    """One person an observer sees: its track id on that observer, joints (15, 3) metres in the
    world (JOINT_NAMES order), confidence (15,) in [0, 1], supported (15,) bool."""

    track_id: int
    joints: np.ndarray
    confidence: np.ndarray
    supported: np.ndarray


@dataclass(frozen=True)
class Skeletons(_Header):
    """The people a node saw in one depth frame captured at ``capture_t_ns`` (sender's clock)."""

    capture_t_ns: int = 0
    people: tuple[ObservedPerson, ...] = ()


@dataclass(frozen=True)
class ClockPing(_Header):
    """NTP-style clock probe from a node; ``t_ns`` is its send time (t0)."""


@dataclass(frozen=True)
class ClockPong(_Header):
    """The hub's answer to ``ping_node``'s ping ``ping_seq``: the ping's send time t0 (node clock),
    when the hub received it (t1) and when it answered (t2, also ``t_ns``), hub clock."""

    ping_node: str = ""
    ping_seq: int = 0
    t0_ns: int = 0
    t1_ns: int = 0


@dataclass(frozen=True)
class PersonState:
    """One person of the session: ``person`` (the session's id), ``user`` (the node id of their
    headset, or "" for someone without one), joints (15, 3) metres in the session's world,
    confidence (15,), seen (15,) bool (False: from the headset alone, or held)."""

    person: int
    user: str
    joints: np.ndarray
    confidence: np.ndarray
    seen: np.ndarray


@dataclass(frozen=True)
class SessionState(_Header):
    """The hub's fused state of every person at ``state_t_ns`` (hub clock)."""

    state_t_ns: int = 0
    people: tuple[PersonState, ...] = ()


_KINDS = {"hello": Hello, "heartbeat": Heartbeat, "pose": HeadsetPose, "skeletons": Skeletons,
          "ping": ClockPing, "pong": ClockPong, "state": SessionState}
_KIND_OF = {cls: kind for kind, cls in _KINDS.items()}


def encode(message) -> bytes:
    """The msgpack bytes of ``message`` (one of the message classes), checked first, so that
    nothing invalid is ever sent; raises ProtocolError (TypeError for a non-message)."""
    import msgpack

    kind = _KIND_OF.get(type(message))
    if kind is None:
        raise TypeError(f"message: expected one of {', '.join(c.__name__ for c in _KINDS.values())}, "
                        f"got {type(message).__name__}")
    body = {"v": VERSION, "kind": kind, "node": _node_id(message.node, "node"),
            "seq": _integer(message.seq, "seq", 0), "t_ns": _integer(message.t_ns, "t_ns")}
    if kind == "hello":
        body.update(sensor=_text(message.sensor, "sensor"), has_headset=_flag(message.has_headset, "has_headset"),
                    software=_text(message.software, "software"))
    elif kind == "pose":
        body.update(pose_t_ns=_integer(message.pose_t_ns, "pose_t_ns"),
                    world_from_hmd=_rigid(message.world_from_hmd, "world_from_hmd").astype("<f8").tobytes())
    elif kind == "skeletons":
        people = _people(message.people, ObservedPerson, "people")
        out = _people_out(people, "track", [p.track_id for p in people], [p.supported for p in people])
        if out is None:  # something is wrong: person by person, so that the error names it
            out = [_person_out(p, f"people[{k}]", "track", p.track_id, p.supported) for k, p in enumerate(people)]
        body.update(capture_t_ns=_integer(message.capture_t_ns, "capture_t_ns"), people=out)
    elif kind == "pong":
        body.update(ping_node=_node_id(message.ping_node, "ping_node"),
                    ping_seq=_integer(message.ping_seq, "ping_seq", 0), t0_ns=_integer(message.t0_ns, "t0_ns"),
                    t1_ns=_integer(message.t1_ns, "t1_ns"))
    elif kind == "state":
        people = _people(message.people, PersonState, "people")
        fast = _people_out(people, "person", [p.person for p in people], [p.seen for p in people])
        out = []
        for k, p in enumerate(people):
            # when something is wrong, person by person, each one's fields before its user, so
            # that the error names the first bad field
            entry = fast[k] if fast is not None else _person_out(p, f"people[{k}]", "person", p.person, p.seen)
            entry["user"] = "" if p.user == "" else _node_id(p.user, f"people[{k}].user")
            out.append(entry)
        body.update(state_t_ns=_integer(message.state_t_ns, "state_t_ns"), people=out)
    data = msgpack.packb(body, use_bin_type=True)
    if len(data) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"message: expected at most {MAX_MESSAGE_BYTES} bytes encoded, got {len(data)}")
    return data


def decode(data) -> object:
    """The message in ``data`` (bytes from :func:`encode`, possibly another version's, possibly
    garbage). Raises ProtocolError for anything that is not a valid version-1 message."""
    import msgpack

    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"data: expected bytes, got {type(data).__name__}")
    if len(data) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"data: expected at most {MAX_MESSAGE_BYTES} bytes, got {len(data)}")
    try:
        body = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception as error:  # msgpack raises several unrelated types on garbage
        raise ProtocolError(f"data: expected one msgpack map, could not read it ({type(error).__name__}: "
                            f"{str(error)[:120]})") from None
    if not isinstance(body, dict):
        raise ProtocolError(f"data: expected a msgpack map, got {type(body).__name__}")
    version = body.get("v")
    if version != VERSION:
        raise ProtocolError(f"v: expected schema version {VERSION}, got {version!r:.40}")
    kind = body.get("kind")
    if not isinstance(kind, str) or kind not in _KINDS:
        raise ProtocolError(f"kind: expected one of {', '.join(_KINDS)}, got {kind!r:.40}")
    header = {"node": _node_id(_field(body, "node"), "node"), "seq": _integer(_field(body, "seq"), "seq", 0),
              "t_ns": _integer(_field(body, "t_ns"), "t_ns")}
    if kind == "hello":
        return Hello(**header, sensor=_text(_field(body, "sensor"), "sensor"),
                     has_headset=_flag(_field(body, "has_headset"), "has_headset"),
                     software=_text(_field(body, "software"), "software"))
    if kind == "heartbeat":
        return Heartbeat(**header)
    if kind == "ping":
        return ClockPing(**header)
    if kind == "pose":
        pose = _array_in(_field(body, "world_from_hmd"), "<f8", (4, 4), "world_from_hmd")
        return HeadsetPose(**header, pose_t_ns=_integer(_field(body, "pose_t_ns"), "pose_t_ns"),
                           world_from_hmd=_rigid(pose, "world_from_hmd"))
    if kind == "pong":
        return ClockPong(**header, ping_node=_node_id(_field(body, "ping_node"), "ping_node"),
                         ping_seq=_integer(_field(body, "ping_seq"), "ping_seq", 0),
                         t0_ns=_integer(_field(body, "t0_ns"), "t0_ns"), t1_ns=_integer(_field(body, "t1_ns"), "t1_ns"))
    people = _field(body, "people")
    if not isinstance(people, list) or len(people) > MAX_PEOPLE:
        raise ProtocolError(f"people: expected a list of at most {MAX_PEOPLE} people, got "
                            f"{len(people) if isinstance(people, list) else type(people).__name__}")
    if kind == "skeletons":
        fields = _people_in(people, "track")
        if fields is None:  # something is wrong: entry by entry, so that the error names it
            fields = [_person_in(entry, f"people[{k}]", "track") for k, entry in enumerate(people)]
        return Skeletons(**header, capture_t_ns=_integer(_field(body, "capture_t_ns"), "capture_t_ns"),
                         people=tuple(ObservedPerson(*f) for f in fields))

    fast = _people_in(people, "person")
    state = []
    for k, entry in enumerate(people):
        # when something is wrong, entry by entry, each one's fields before its user, so that
        # the error names the first bad field
        person, joints, confidence, flags = fast[k] if fast is not None else _person_in(entry, f"people[{k}]",
                                                                                          "person")
        user = _field(entry, "user", f"people[{k}]")
        state.append(PersonState(person, "" if user == "" else _node_id(user, f"people[{k}].user"), joints,
                                 confidence, flags))
    return SessionState(**header, state_t_ns=_integer(_field(body, "state_t_ns"), "state_t_ns"), people=tuple(state))


def _field(body: dict, key: str, where: str = ""):
    if not isinstance(body, dict):
        raise ProtocolError(f"{where}: expected a map, got {type(body).__name__}")
    if key not in body:
        raise ProtocolError(f"{where + '.' if where else ''}{key}: missing")
    return body[key]


def _people(people, cls, name: str) -> tuple:
    people = tuple(people)
    if len(people) > MAX_PEOPLE:
        raise ProtocolError(f"{name}: expected at most {MAX_PEOPLE} people, got {len(people)}")
    for k, p in enumerate(people):
        if not isinstance(p, cls):
            raise ProtocolError(f"{name}[{k}]: expected a {cls.__name__}, got {type(p).__name__}")
    return people


def _person_out(p, where: str, id_key: str, identity, flags) -> dict:
    joints = _array(p.joints, (JOINT_COUNT, 3), f"{where}.joints")
    confidence = _array(p.confidence, (JOINT_COUNT,), f"{where}.confidence")
    if np.any((confidence < 0) | (confidence > 1)):
        raise ProtocolError(f"{where}.confidence: expected values in [0, 1], got {confidence.min()}..{confidence.max()}")
    flags = np.asarray(flags)
    if flags.shape != (JOINT_COUNT,) or flags.dtype != bool:
        raise ProtocolError(f"{where}: expected ({JOINT_COUNT},) bool flags, got {flags.dtype} {flags.shape}")
    return {id_key: _integer(identity, f"{where}.{id_key}", 0), "joints": joints.astype("<f4").tobytes(),
            "confidence": confidence.astype("<f4").tobytes(), "flags": np.packbits(flags).tobytes()}


def _people_out(people, id_key: str, identities, flags) -> list[dict] | None:
    """Every person's encoded entry, the arrays of all people checked and converted at once (a
    state of 16 people: 0.45 -> 0.08 ms), the bytes _person_out's; None if anything is wrong
    (the caller then goes person by person, so that the error names the first bad person and
    field)."""
    count = len(people)
    if count == 0:
        return []
    try:
        joints = np.asarray([p.joints for p in people], dtype=np.float64)
        confidence = np.asarray([p.confidence for p in people], dtype=np.float64)
        bits = np.asarray(flags)
        ids = [_integer(identity, id_key, 0) for identity in identities]
    except Exception:  # noqa: BLE001 - ragged, not numbers, too large, a bad id: the per-person path says which
        return None
    if (joints.shape != (count, JOINT_COUNT, 3) or confidence.shape != (count, JOINT_COUNT)
            or bits.shape != (count, JOINT_COUNT) or bits.dtype != bool or not np.isfinite(joints).all()
            or not ((confidence >= 0) & (confidence <= 1)).all()):  # NaN fails this too
        return None
    joints32 = joints.astype("<f4")
    confidence32 = confidence.astype("<f4")
    packed = np.packbits(bits, axis=1)
    return [{id_key: ids[k], "joints": joints32[k].tobytes(), "confidence": confidence32[k].tobytes(),
             "flags": packed[k].tobytes()} for k in range(count)]


def _people_in(entries: list, id_key: str) -> list[tuple] | None:
    """(identity, joints, confidence, flags) of every entry, the arrays of all decoded and
    checked at once (a state of 16 people: 0.82 -> 0.12 ms); None if anything is wrong (the
    caller then goes entry by entry, so that the error names the first bad entry and field)."""
    joint_bytes, confidence_bytes = JOINT_COUNT * 3 * 4, JOINT_COUNT * 4
    flag_bytes = (JOINT_COUNT + 7) // 8
    if not all(isinstance(e, dict) and isinstance(e.get("joints"), bytes) and len(e["joints"]) == joint_bytes
               and isinstance(e.get("confidence"), bytes) and len(e["confidence"]) == confidence_bytes
               and isinstance(e.get("flags"), bytes) and len(e["flags"]) == flag_bytes and id_key in e
               for e in entries):
        return None
    if not entries:
        return []
    try:
        ids = [_integer(e[id_key], id_key, 0) for e in entries]
    except ProtocolError:
        return None
    count = len(entries)
    with np.errstate(invalid="ignore"):  # a signalling NaN warns in the cast; refused below
        joints = np.frombuffer(b"".join(e["joints"] for e in entries), "<f4").reshape(
            count, JOINT_COUNT, 3).astype(np.float64)
        confidence = np.frombuffer(b"".join(e["confidence"] for e in entries), "<f4").reshape(
            count, JOINT_COUNT).astype(np.float64)
    if not (np.isfinite(joints).all() and ((confidence >= 0) & (confidence <= 1)).all()):
        return None
    packed = np.frombuffer(b"".join(e["flags"] for e in entries), np.uint8).reshape(count, flag_bytes)
    flags = np.unpackbits(packed, axis=1)[:, :JOINT_COUNT].astype(bool)
    return [(ids[k], joints[k], confidence[k], flags[k]) for k in range(count)]


def _person_in(entry, where: str, id_key: str):
    identity = _integer(_field(entry, id_key, where), f"{where}.{id_key}", 0)
    joints = _array_in(_field(entry, "joints", where), "<f4", (JOINT_COUNT, 3), f"{where}.joints")
    confidence = _array_in(_field(entry, "confidence", where), "<f4", (JOINT_COUNT,), f"{where}.confidence")
    if np.any((confidence < 0) | (confidence > 1)):
        raise ProtocolError(f"{where}.confidence: expected values in [0, 1], got {confidence.min()}..{confidence.max()}")
    packed = _field(entry, "flags", where)
    size = (JOINT_COUNT + 7) // 8
    if not isinstance(packed, bytes) or len(packed) != size:
        raise ProtocolError(f"{where}.flags: expected {size} bytes of packed bits, got "
                            f"{len(packed) if isinstance(packed, bytes) else type(packed).__name__}")
    flags = np.unpackbits(np.frombuffer(packed, np.uint8))[:JOINT_COUNT].astype(bool)
    return identity, joints, confidence, flags


def _array(value, shape, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape:
        raise ProtocolError(f"{name}: expected shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ProtocolError(f"{name}: expected finite values, got NaN or infinity")
    return array


def _array_in(raw, dtype: str, shape, name: str) -> np.ndarray:
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if not isinstance(raw, bytes) or len(raw) != size:
        raise ProtocolError(f"{name}: expected {size} bytes ({dtype} {shape}), got "
                            f"{len(raw) if isinstance(raw, bytes) else type(raw).__name__}"
                            f"{' bytes' if isinstance(raw, bytes) else ''}")
    with np.errstate(invalid="ignore"):  # a signalling NaN warns in the cast; refused below
        array = np.frombuffer(raw, dtype).reshape(shape).astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise ProtocolError(f"{name}: expected finite values, got NaN or infinity")
    return array


def _rigid(value, name: str) -> np.ndarray:
    from ..geometry import validate_rigid

    try:
        return validate_rigid(value, name)
    except (TypeError, ValueError) as error:
        raise ProtocolError(str(error)) from None


def _node_id(value, name: str) -> str:
    if not isinstance(value, str) or not _NODE_ID.fullmatch(value):
        raise ProtocolError(f"{name}: expected a node id of 1-64 letters, digits, '_', '.' or '-', got {value!r:.80}")
    return value


def _text(value, name: str) -> str:
    if not isinstance(value, str) or len(value) > 256:
        raise ProtocolError(f"{name}: expected a string of at most 256 characters, got {value!r:.80}")
    return value


def _flag(value, name: str) -> bool:
    if not isinstance(value, bool):
        raise ProtocolError(f"{name}: expected true or false, got {value!r:.40}")
    return value


def _integer(value, name: str, low: int = _INT64[0]) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= int(value) <= _INT64[1]:
        raise ProtocolError(f"{name}: expected an integer in [{low}, 2^63 - 1], got {value!r:.40}")
    return int(value)
