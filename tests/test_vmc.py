"""The VMC/OSC sink (mutualmocap.session.vmc)."""

from __future__ import annotations

import math
import socket
import struct

import numpy as np
import pytest

from mutualmocap.session.vmc import BONES, VMC_PORT, VmcSink, bone_rotations, osc_message, vmc_bundle
from mutualmocap.skeleton import JOINTS

J = {n: k for k, n in enumerate(JOINTS)}


def t_pose() -> np.ndarray:
    """A T-pose facing +Z (left at +X), hips at 1 m."""
    p = {"torso": (0, 1.2, 0), "neck": (0, 1.5, 0), "head": (0, 1.7, 0), "left_shoulder": (0.2, 1.45, 0),
         "left_elbow": (0.5, 1.45, 0), "left_hand": (0.75, 1.45, 0), "right_shoulder": (-0.2, 1.45, 0),
         "right_elbow": (-0.5, 1.45, 0), "right_hand": (-0.75, 1.45, 0), "left_hip": (0.1, 1.0, 0),
         "left_knee": (0.1, 0.55, 0), "left_foot": (0.1, 0.1, 0), "right_hip": (-0.1, 1.0, 0),
         "right_knee": (-0.1, 0.55, 0), "right_foot": (-0.1, 0.1, 0)}
    return np.array([p[n] for n in JOINTS], np.float64)


def parse_bundle(data: bytes) -> list[tuple[str, list]]:
    """A small OSC reader for the test: (address, arguments) of each message of a bundle."""
    assert data[:8] == b"#bundle\x00"
    out, at = [], 16

    def string(buf, i):
        end = buf.index(b"\x00", i)
        return buf[i:end].decode(), (end + 4) & ~3

    while at < len(data):
        size = struct.unpack(">i", data[at:at + 4])[0]
        message = data[at + 4:at + 4 + size]
        at += 4 + size
        address, i = string(message, 0)
        tags, i = string(message, i)
        arguments = []
        for tag in tags[1:]:
            if tag == "s":
                value, i = string(message, i)
            elif tag == "i":
                value, i = struct.unpack(">i", message[i:i + 4])[0], i + 4
            else:
                value, i = struct.unpack(">f", message[i:i + 4])[0], i + 4
            arguments.append(value)
        out.append((address, arguments))
    return out


def test_a_t_pose_has_no_rotations():
    for bone, (_, rotation) in bone_rotations(t_pose()).items():
        assert np.allclose(rotation, np.eye(3), atol=1e-9), bone


def test_a_raised_forearm_turns_the_lower_arm_only():
    joints = t_pose()
    joints[J["left_hand"]] = joints[J["left_elbow"]] + [0.0, 0.25, 0.0]  # forearm straight up
    rotations = bone_rotations(joints)
    assert np.allclose(rotations["LeftUpperArm"][1], np.eye(3), atol=1e-9)
    lower = rotations["LeftLowerArm"][1]
    assert np.allclose(lower @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-9)  # rest +X onto +Y
    assert np.allclose(lower.T @ lower, np.eye(3), atol=1e-9)


def test_the_bundle_holds_every_bone_in_unity_axes():
    joints = t_pose() + [0.3, 0.0, 2.0]
    messages = parse_bundle(vmc_bundle(joints, 1.5))
    addresses = [a for a, _ in messages]
    assert addresses[:3] == ["/VMC/Ext/OK", "/VMC/Ext/T", "/VMC/Ext/Root/Pos"]
    bones = {args[0]: args[1:] for a, args in messages if a == "/VMC/Ext/Bone/Pos"}
    assert set(bones) == set(BONES)
    hips = bones["Hips"]
    assert np.allclose(hips[:3], [-0.3, 1.0, 2.0], atol=1e-6)  # our +X (the left) is Unity's -X
    assert np.allclose(hips[3:], [0.0, 0.0, 0.0, 1.0], atol=1e-6)
    assert messages[1][1] == [1.5]


def test_python_osc_reads_the_bundle_as_we_wrote_it():
    # python-osc, the OSC library many VMC tools are built on, parses our bytes independently:
    # the same messages, in order, with the same arguments and types
    from pythonosc.osc_bundle import OscBundle
    from pythonosc.osc_message import OscMessage

    data = vmc_bundle(t_pose() + [0.3, 0.0, 2.0], 1.5)
    assert OscBundle.dgram_is_bundle(data)
    bundle = OscBundle(data)
    theirs = [(m.address, list(m.params)) for m in bundle]
    assert all(isinstance(m, OscMessage) for m in bundle)
    ours = parse_bundle(data)
    assert [a for a, _ in theirs] == [a for a, _ in ours]
    for (address, their_args), (_, our_args) in zip(theirs, ours):
        assert len(their_args) == len(our_args), address
        for theirs_value, ours_value in zip(their_args, our_args):
            assert type(theirs_value) is type(ours_value), address
            assert theirs_value == pytest.approx(ours_value) if isinstance(ours_value, float) else theirs_value == ours_value
    root = next(args for address, args in theirs if address == "/VMC/Ext/Root/Pos")
    assert root[0] == "root" and len(root) == 8


def test_mirroring_keeps_a_turn_about_the_vertical_a_turn_the_other_way():
    # a body turned 90 degrees to its left about +Y (right-handed) is turned the other way in
    # Unity's left-handed axes: the Hips quaternion's y flips sign
    turn = math.radians(90)
    c, s = math.cos(turn), math.sin(turn)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    joints = t_pose() @ R.T
    hips = {args[0]: args[1:] for a, args in parse_bundle(vmc_bundle(joints, 0.0)) if a == "/VMC/Ext/Bone/Pos"}["Hips"]
    qx, qy, qz, qw = hips[3:]
    assert abs(qx) < 1e-6 and abs(qz) < 1e-6 and np.isclose(qy, -math.sin(turn / 2), atol=1e-6)


def test_the_sink_sends_one_stream_per_person():
    class P:
        def __init__(self, person, joints):
            self.person, self.joints = person, joints

    class State:
        state_t_ns = 2_000_000_000
        people = [P(7, t_pose()), P(3, t_pose() + [1.0, 0.0, 0.0])]

    receivers = []
    for _ in range(2):
        r = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        r.settimeout(2.0)
        receivers.append(r)
    # two consecutive free ports
    for base in range(46000, 46100, 2):
        try:
            receivers[0].bind(("127.0.0.1", base))
            receivers[1].bind(("127.0.0.1", base + 1))
            break
        except OSError:
            for r in receivers:
                r.close()
            receivers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
            for r in receivers:
                r.settimeout(2.0)
    sink = VmcSink("127.0.0.1", base)
    try:
        sink.send(State())
        first = {a: v for a, v in parse_bundle(receivers[0].recv(65536))}
        second = {a: v for a, v in parse_bundle(receivers[1].recv(65536))}
    finally:
        sink.close()
        for r in receivers:
            r.close()
    # person 3 (the lower id) on the base port, person 7 on the next
    assert first["/VMC/Ext/T"] == [2.0]
    bones_first = [v for a, v in parse_bundle(vmc_bundle(t_pose() + [1.0, 0, 0], 2.0)) if a == "/VMC/Ext/Bone/Pos"]
    assert np.allclose(first["/VMC/Ext/Bone/Pos"][1:], bones_first[-1][1:], atol=1e-6)
    assert second["/VMC/Ext/OK"] == [1] and VMC_PORT == 39539


def test_osc_refuses_booleans():

    with pytest.raises(TypeError, match="booleans"):
        osc_message("/x", True)
    assert osc_message("/a", 1)[:4] == b"/a\x00\x00"


def test_the_hub_sends_vmc_with_its_states():
    import threading
    import time

    from mutualmocap.session.hub import Hub, NodeClient

    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.settimeout(5.0)
    port = receiver.getsockname()[1]
    hub = Hub(rate_hz=50.0, sinks=[VmcSink("127.0.0.1", port)])
    thread = threading.Thread(target=hub.run, daemon=True)
    thread.start()
    node = NodeClient("headset1", hub.inbound_endpoint, hub.outbound_endpoint)
    try:
        pose = np.eye(4)
        pose[:3, 3] = [0.0, 1.65, 0.0]
        end = time.monotonic() + 5
        data = None
        while time.monotonic() < end and data is None:
            node.hello()
            node.send_pose(pose, time.monotonic_ns())
            try:
                receiver.settimeout(0.1)
                data = receiver.recv(65536)
            except socket.timeout:
                pass
        assert data is not None, "no VMC bundle arrived"
        assert {a for a, _ in parse_bundle(data)} >= {"/VMC/Ext/Root/Pos", "/VMC/Ext/Bone/Pos"}
    finally:
        node.close()
        hub.stop()
        thread.join(timeout=5)
        hub.close()
        receiver.close()
