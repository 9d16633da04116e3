"""The session's wire format (mutualmocap.session.protocol) and clock sync (session.clock)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.session import (MAX_MESSAGE_BYTES, ClockPing, ClockPong, ClockSync, HeadsetPose, Heartbeat, Hello,
                                 ObservedPerson, PersonState, ProtocolError, SessionState, Skeletons, decode, encode)

RNG = np.random.default_rng(7)


def person(track=3):
    joints = RNG.normal(size=(15, 3)) + [0.0, 1.2, 2.0]
    return ObservedPerson(track, joints, RNG.uniform(0, 1, 15), RNG.uniform(size=15) > 0.3)


def examples():
    pose = mm.camera_pose((0.2, 1.7, -1.0), roll_rad=0.3, pitch_rad=-0.2, yaw_rad=1.0)
    yield Hello("headset1", 0, 10, sensor="xtion-pro-live", has_headset=True, software="mutualmocap 0.1")
    yield Heartbeat("tripod", 5, -3)
    yield HeadsetPose("headset1", 2, 1_000_000_000, pose_t_ns=999_000_000, world_from_hmd=pose)
    yield Skeletons("headset2", 9, 2 ** 62, capture_t_ns=2 ** 62 - 5, people=(person(1), person(2)))
    yield Skeletons("headset2", 10, 0, capture_t_ns=0, people=())
    yield ClockPing("node-7.a_b", 1, 123)
    yield ClockPong("hub", 4, 130, ping_node="node-7.a_b", ping_seq=1, t0_ns=123, t1_ns=129)
    p = person(0)
    yield SessionState("hub", 77, 5, state_t_ns=4, people=(PersonState(1, "headset1", p.joints, p.confidence,
                                                                        p.supported),
                                                            PersonState(2, "", p.joints, p.confidence, ~p.supported)))


def same(a, b) -> bool:
    if type(a) is not type(b):
        return False
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, tuple):
            if len(x) != len(y) or not all(same(u, v) for u, v in zip(x, y)):
                return False
        elif isinstance(x, np.ndarray):
            tolerance = 1e-6 * max(1.0, float(np.abs(x).max())) if x.dtype != bool else 0
            if x.shape != y.shape or not np.allclose(x, y, atol=tolerance, rtol=0):
                return False
        elif x != y:
            return False
    return True


def test_every_kind_round_trips():
    for message in examples():
        data = encode(message)
        assert isinstance(data, bytes) and len(data) <= MAX_MESSAGE_BYTES
        back = decode(data)
        assert same(message, back), type(message).__name__
    # poses travel as float64: exactly
    pose = next(m for m in examples() if isinstance(m, HeadsetPose))
    assert np.array_equal(decode(encode(pose)).world_from_hmd, pose.world_from_hmd)


def test_a_state_of_many_people_fits():
    p = person()
    many = SessionState("hub", 1, 1, state_t_ns=1,
                        people=tuple(PersonState(k, "", p.joints, p.confidence, p.supported) for k in range(64)))
    assert len(encode(many)) < MAX_MESSAGE_BYTES / 2
    with pytest.raises(ProtocolError, match="people: expected at most 64 people, got 65"):
        encode(SessionState("hub", 1, 1, people=many.people + many.people[:1]))


@pytest.mark.parametrize("message, match", [
    (Hello("bad id!", 0, 0), "node: expected a node id"),
    (Hello("n", -1, 0), r"seq: expected an integer in \[0"),
    (Hello("n", 0, 2 ** 63), "t_ns: expected an integer"),
    (Hello("n", 0, 0, has_headset="yes"), "has_headset: expected true or false"),
    (HeadsetPose("n", 0, 0, world_from_hmd=np.diag([1.0, 1.0, -1.0, 1.0])), "world_from_hmd: expected a rotation"),
    (HeadsetPose("n", 0, 0, world_from_hmd=np.full((4, 4), np.nan)), "world_from_hmd: expected a finite"),
    (Skeletons("n", 0, 0, people=(ObservedPerson(1, np.zeros((14, 3)), np.zeros(15), np.ones(15, bool)),)),
     r"people\[0\].joints: expected shape \(15, 3\)"),
    (Skeletons("n", 0, 0, people=(ObservedPerson(1, np.full((15, 3), np.inf), np.zeros(15), np.ones(15, bool)),)),
     r"people\[0\].joints: expected finite"),
    (Skeletons("n", 0, 0, people=(ObservedPerson(1, np.zeros((15, 3)), np.full(15, 2.0), np.ones(15, bool)),)),
     r"people\[0\].confidence: expected values in \[0, 1\]"),
    (Skeletons("n", 0, 0, people=(ObservedPerson(1, np.zeros((15, 3)), np.zeros(15), np.ones(15)),)),
     "expected \\(15,\\) bool flags"),
    (Skeletons("n", 0, 0, people=("someone",)), r"people\[0\]: expected a ObservedPerson"),
])
def test_nothing_invalid_is_sent(message, match):
    with pytest.raises(ProtocolError, match=match):
        encode(message)


def test_the_first_bad_person_is_named():
    """People are checked all at once for speed, but an error still names the first bad person
    and field, as a person-by-person check would: here person 0's user, before person 1's
    joints or id."""
    good, bad = person(), person()
    nan_joints = np.full((15, 3), np.nan)
    cases = [
        (PersonState(1, "bad user!", good.joints, good.confidence, good.supported),
         PersonState(2, "", nan_joints, good.confidence, good.supported)),
        (PersonState(1, "bad user!", good.joints, good.confidence, good.supported),
         PersonState(-1, "", bad.joints, bad.confidence, bad.supported)),
    ]
    for people in cases:
        with pytest.raises(ProtocolError, match=r"people\[0\]\.user: expected a node id"):
            encode(SessionState("hub", 1, 1, state_t_ns=1, people=people))
    entries = [{"person": 1, "joints": good.joints.astype("<f4").tobytes(),
                "confidence": good.confidence.astype("<f4").tobytes(),
                "flags": np.packbits(good.supported).tobytes()}]  # no user
    entries.append({**entries[0], "person": -1, "user": ""})
    with pytest.raises(ProtocolError, match=r"people\[0\]\.user: missing"):
        decode(_packed(kind="state", state_t_ns=1, people=entries))
    # huge numbers in a later person: still the earlier person's error, not an OverflowError
    huge = [[10 ** 400] * 3] * 15
    with pytest.raises(ProtocolError, match=r"people\[0\]\.confidence: expected values in \[0, 1\]"):
        encode(Skeletons("n", 0, 0, people=(ObservedPerson(1, good.joints, np.full(15, 2.0), good.supported),
                                            ObservedPerson(2, huge, good.confidence, good.supported))))


def test_encode_refuses_what_is_not_a_message():
    with pytest.raises(TypeError, match="message: expected one of Hello"):
        encode({"kind": "hello"})


def _packed(**body):
    base = {"v": 1, "kind": "heartbeat", "node": "n", "seq": 0, "t_ns": 0}
    base.update(body)
    return msgpack.packb({k: v for k, v in base.items() if v is not ...}, use_bin_type=True)


@pytest.mark.parametrize("data, match", [
    (b"", "data: expected one msgpack map"),
    (b"\xc1", "data: expected one msgpack map"),
    (msgpack.packb([1, 2]), "data: expected a msgpack map, got list"),
    (_packed(v=2), "v: expected schema version 1, got 2"),
    (_packed(v=...), "v: expected schema version 1, got None"),
    (_packed(kind="teleport"), "kind: expected one of hello"),
    (_packed(node=...), "node: missing"),
    (_packed(seq="1"), "seq: expected an integer"),
    (_packed(t_ns=1.5), "t_ns: expected an integer"),
    (_packed(kind="pose", pose_t_ns=0, world_from_hmd=b"\0" * 127), r"world_from_hmd: expected 128 bytes"),
    (_packed(kind="pose", pose_t_ns=0, world_from_hmd=np.eye(4).tobytes()[:-8] + np.float64(np.nan).tobytes()),
     "world_from_hmd: expected finite"),
    (_packed(kind="skeletons", capture_t_ns=0, people={}), "people: expected a list"),
    (_packed(kind="skeletons", capture_t_ns=0, people=[{"track": 1}]), r"people\[0\].joints: missing"),
    (_packed(kind="skeletons", capture_t_ns=0, people=[7]), r"people\[0\]: expected a map"),
    (b"\0" * (MAX_MESSAGE_BYTES + 1), "data: expected at most 65536 bytes"),
    ("text", "data: expected bytes, got str"),
])
def test_bad_input_is_named(data, match):
    with pytest.raises(ProtocolError, match=match):
        decode(data)


def test_truncated_and_extended_messages_are_refused():
    for message in examples():
        data = encode(message)
        for cut in range(len(data)):
            with pytest.raises(ProtocolError):
                decode(data[:cut])
        with pytest.raises(ProtocolError):
            decode(data + b"\x00")


def test_fuzzed_bytes_raise_protocol_errors_only():
    # random bytes, and valid messages with random bytes flipped: decode either returns a
    # message or raises ProtocolError, nothing else, and never hangs
    rng = np.random.default_rng(11)
    valid = [encode(m) for m in examples()]
    decoded = 0
    for trial in range(4000):
        if trial % 2:
            data = bytes(rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8))
        else:
            data = bytearray(valid[trial // 2 % len(valid)])
            for _ in range(int(rng.integers(1, 4))):
                data[int(rng.integers(len(data)))] = int(rng.integers(256))
            data = bytes(data)
        try:
            decode(data)
            decoded += 1
        except ProtocolError:
            pass
    assert decoded > 0  # some flips land in values and still decode


def test_clock_sync_finds_the_offset_through_lopsided_delays():
    # the hub's clock is 50 ms ahead; each leg takes 0.2-5 ms, unequal; the hub answers in
    # 0-0.5 ms: the estimate is within half the quickest round trip of the truth
    rng = np.random.default_rng(3)
    for skew_ns in (50_000_000, -50_000_000, 0):
        sync = ClockSync(window=32)
        assert sync.offset_ns is None
        for _ in range(40):
            t0 = int(rng.integers(0, 10 ** 12))
            up, down, hold = (int(x) for x in rng.uniform([2e5, 2e5, 0], [5e6, 5e6, 5e5]))
            t1 = t0 + up + skew_ns
            t2 = t1 + hold
            t3 = t2 - skew_ns + down
            sync.add(t0, t1, t2, t3)
        assert abs(sync.offset_ns - skew_ns) <= sync.delay_ns / 2 + 1
        assert abs(sync.offset_ns - skew_ns) < 1_000_000
        assert sync.to_hub(1000) == 1000 + sync.offset_ns
        assert sync.samples == 32


def test_clock_sync_bad_samples():
    sync = ClockSync()
    with pytest.raises(RuntimeError, match="no clock sample yet"):
        sync.to_hub(0)
    with pytest.raises(ValueError, match="expected t0 <= t3"):
        sync.add(10, 0, 1, 5)
    with pytest.raises(ValueError, match="held the ping longer"):
        sync.add(0, 0, 100, 50)
    with pytest.raises(ValueError, match="window: expected a positive integer"):
        ClockSync(window=0)
