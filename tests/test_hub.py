"""The hub and node connections over ZeroMQ on loopback (mutualmocap.session.hub)."""

from __future__ import annotations

import math
import threading
from pathlib import Path
import time

import numpy as np
import pytest

from mutualmocap.session.fusion import _standing_body, head_from_headset
from mutualmocap.session.hub import MAX_CATCH_UP_TICKS, Hub, NodeClient, NodeMessages, due_ticks, free_port_pair
from mutualmocap.session.protocol import Heartbeat, encode


class Person:
    def __init__(self, track_id, joints):
        self.track_id, self.joints_in_world = track_id, joints
        self.confidence, self.supported = np.full(15, 0.8), np.ones(15, bool)


def hmd_at(x, z, heading):
    c, s = math.cos(heading), math.sin(heading)
    pose = np.eye(4)
    pose[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    pose[:3, 3] = [x, 1.65, z]
    return pose


def body_of(pose):
    heading = math.atan2(pose[0, 2], pose[2, 2])
    c, s = math.cos(heading), math.sin(heading)
    return head_from_headset(pose) + _standing_body() @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]).T


@pytest.fixture
def hub():
    hub = Hub(rate_hz=100.0)
    thread = threading.Thread(target=hub.run, daemon=True)
    thread.start()
    yield hub
    hub.stop()
    thread.join(timeout=5)
    hub.close()


def until(condition, seconds=5.0, step=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if step is not None:
            step()
        if condition():
            return True
        time.sleep(0.01)
    return False


def test_two_headsets_see_each_other_through_the_hub(hub):
    a = NodeClient("headset1", hub.inbound_endpoint, hub.outbound_endpoint)
    b = NodeClient("headset2", hub.inbound_endpoint, hub.outbound_endpoint)
    pose_a, pose_b = hmd_at(0.0, 0.0, 0.0), hmd_at(0.2, 2.0, math.pi)

    def step():
        for node, mine, other in ((a, pose_a, pose_b), (b, pose_b, pose_a)):
            node.hello() if node.state is None else None
            node.ping()
            now = time.monotonic_ns()
            node.send_pose(mine, now)
            node.send_skeletons([Person(1, body_of(other))], now)
            node.poll(5)

    try:
        def both_seen():
            state = a.state
            return state is not None and {p.user for p in state.people} == {"headset1", "headset2"} and \
                all(p.seen.all() for p in state.people)
        assert until(both_seen, step=step), a.state
        # one clock: the offset is within the round trip
        assert a.clock.samples > 0 and abs(a.clock.offset_ns) <= a.clock.delay_ns
        person = next(p for p in a.state.people if p.user == "headset2")
        assert np.allclose(person.joints, body_of(pose_b), atol=1e-5)
        assert hub.states_sent > 0 and hub.refused["malformed"] == 0
    finally:
        a.close()
        b.close()


def test_the_hub_survives_garbage_duplicates_and_a_rejoin(hub):
    sender = NodeClient("headset1", hub.inbound_endpoint, hub.outbound_endpoint)
    try:
        def flood():
            sender._out.send(b"\x00garbage")
            sender._out.send(encode(Heartbeat("headset1", 0, 0)))  # seq 0 after a hello of seq >= 1
            sender.hello()
        assert until(lambda: hub.refused["malformed"] > 0 and hub.refused["duplicate or out of order"] > 0, step=flood)
        # a node that crashed comes back with its counter from 1: its hello is accepted
        for _ in range(30):
            sender.heartbeat()
        assert until(lambda: hub.nodes["headset1"]["seq"] >= 30)
        before = hub.nodes["headset1"]["seq"]
        again = NodeClient("headset1", hub.inbound_endpoint, hub.outbound_endpoint)
        try:
            assert until(lambda: hub.nodes["headset1"]["seq"] < before, step=again.hello)
        finally:
            again.close()
        # the hub still publishes
        sent = hub.states_sent
        assert until(lambda: hub.states_sent > sent + 5)
    finally:
        sender.close()


def test_after_a_stall_every_overdue_tick_gets_a_state_on_the_grid():
    period = 16_666_667
    assert due_ticks(1000, 999, period) == ([], 0, 1000)            # not yet
    assert due_ticks(1000, 1000, period) == ([1000], 0, 1000 + period)
    # a 40 ms stall: three ticks overdue, all published, the grid kept
    ticks, skipped, after = due_ticks(1000, 1000 + 40_000_000, period)
    assert ticks == [1000, 1000 + period, 1000 + 2 * period] and skipped == 0 and after == 1000 + 3 * period
    # a long stall: only the newest MAX_CATCH_UP_TICKS, the older ones skipped and counted
    ticks, skipped, after = due_ticks(0, 10 * period + 5, period)
    assert skipped == 11 - MAX_CATCH_UP_TICKS and len(ticks) == MAX_CATCH_UP_TICKS
    assert ticks[-1] == 10 * period and after == 11 * period


def test_bad_rate_is_named():
    with pytest.raises(ValueError, match="rate_hz: expected"):
        Hub(rate_hz=0)


def run_cli(*args, **kwargs):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "mutualmocap.cli", *args], capture_output=True, text=True, **kwargs)


def test_hub_and_two_nodes_from_the_command_line(tmp_path):
    import subprocess
    import sys

    synth = run_cli("synth", "face-to-face", "--out", str(tmp_path), "--seconds", "1.5", "--rate", "15")
    assert synth.returncode == 0, synth.stderr
    port = free_port_pair()
    hub = subprocess.Popen([sys.executable, "-m", "mutualmocap.cli", "hub", "--port", str(port), "--seconds", "8"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)
        view = ["--rrd", str(tmp_path / "headset1.rrd")]  # one node also logs its view to rerun
        nodes = [subprocess.Popen([sys.executable, "-m", "mutualmocap.cli", "node", "--source", str(tmp_path / f"headset{k}.mcap"),
                                   "--hub", f"tcp://127.0.0.1:{port}", "--realtime", *(view if k == 1 else [])],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k in (1, 2)]
        outputs = [n.communicate(timeout=60) for n in nodes]
        for node, (out, err) in zip(nodes, outputs):
            assert node.returncode == 0, err
            assert "23 frames" in out and "clock offset unknown" not in out, out
        out, err = hub.communicate(timeout=30)
    finally:
        hub.kill()
    assert hub.returncode == 0, err
    assert "nodes: headset1, headset2" in out and "refused: none" in out, out
    rerun = Path(sys.executable).parent / "rerun"
    if rerun.exists():  # read back by rerun itself
        printed = subprocess.run([str(rerun), "rrd", "print", str(tmp_path / "headset1.rrd")], capture_output=True,
                                 text=True, check=True).stdout
        assert "/world/headset1/camera/depth" in printed and "/world/headset1/base/depth" in printed


def test_hub_and_node_bad_arguments(tmp_path):
    result = run_cli("hub", "--host", "0.0.0.0", "--seconds", "1")
    assert result.returncode == 2 and "--host: expected a loopback address (127.0.0.1) without --keys" in result.stderr
    result = run_cli("hub", "--port", "70000", "--seconds", "1")
    assert result.returncode == 2 and "--port: expected a port in [1, 65534]" in result.stderr
    result = run_cli("node", "--source", str(tmp_path / "none.mcap"))
    assert result.returncode == 2 and "--source: " in result.stderr and "does not exist" in result.stderr
    (tmp_path / "x.mcap").write_bytes(b"")
    result = run_cli("node", "--source", str(tmp_path / "x.mcap"), "--hub", "udp://somewhere")
    assert result.returncode == 2 and "--hub: expected tcp://HOST:PORT" in result.stderr


def test_with_keys_only_the_sessions_nodes_get_in(tmp_path):
    from mutualmocap.session.security import make_keys

    keys, other = tmp_path / "keys", tmp_path / "other"
    assert sorted(p.name for p in make_keys(keys)) == ["hub.key", "hub.key_secret", "node.key", "node.key_secret"]
    make_keys(other)
    assert (keys / "node.key_secret").stat().st_mode & 0o077 == 0
    with pytest.raises(FileExistsError, match="never overwritten"):
        make_keys(keys)
    hub = Hub(rate_hz=50.0, keys=keys)
    thread = threading.Thread(target=hub.run, daemon=True)
    thread.start()
    member = NodeClient("headset1", hub.inbound_endpoint, hub.outbound_endpoint, keys=keys)
    stranger = NodeClient("headset2", hub.inbound_endpoint, hub.outbound_endpoint)
    impostor = NodeClient("headset3", hub.inbound_endpoint, hub.outbound_endpoint, keys=other)
    try:
        def step():
            for node in (member, stranger, impostor):
                node.hello()
                node.ping()
                node.poll(5)
        assert until(lambda: member.clock.samples > 0 and member.state is not None, step=step)
        assert until(lambda: hub.refused["unauthenticated"] > 0, step=step)
        assert set(hub.nodes) == {"headset1"}
        assert stranger.state is None and impostor.state is None and impostor.clock.samples == 0
    finally:
        for node in (member, stranger, impostor):
            node.close()
        hub.stop()
        thread.join(timeout=5)
        hub.close()


def test_keys_from_the_command_line(tmp_path):
    result = run_cli("keys", "--out", str(tmp_path / "k"))
    assert result.returncode == 0 and "wrote 4 key files" in result.stdout, result.stderr
    result = run_cli("keys", "--out", str(tmp_path / "k"))
    assert result.returncode == 2 and "never overwritten" in result.stderr
    result = run_cli("hub", "--host", "0.0.0.0", "--seconds", "1")
    assert result.returncode == 2 and "needs the session's keys" in result.stderr
    result = run_cli("hub", "--keys", str(tmp_path / "missing"), "--seconds", "1")
    assert result.returncode == 2 and "--keys: expected a folder of session keys" in result.stderr


def test_a_node_with_a_skewed_clock_is_fused_on_the_hubs_time(hub):
    # the node's clock is 50 ms behind the hub's: its ping/pong estimate finds that, and its
    # skeletons, stamped on the hub's clock, are fused rather than refused as late
    for skew_ns in (-50_000_000, 50_000_000):
        hub.refused.clear()
        user = f"headset{'a' if skew_ns < 0 else 'b'}"
        node = NodeClient(user, hub.inbound_endpoint, hub.outbound_endpoint, clock_ns=lambda: time.monotonic_ns() + skew_ns)
        pose = hmd_at(0.0, 0.0, 0.0)
        try:
            def step():
                node.hello()
                node.ping()
                node.poll(5)
            assert until(lambda: node.clock.samples >= 20, step=step)
            # within half the quickest round trip (the pong may wait in the queue), and 10 ms (on a
            # loaded 2-core machine the quickest of 20 round trips was once 10 ms)
            error = abs(node.clock.offset_ns + skew_ns)
            assert error <= node.clock.delay_ns / 2 + 100_000 and error < 10_000_000, (error, node.clock.delay_ns)
            node.send_pose(pose, node._clock_ns())
            node.send_skeletons([Person(1, body_of(hmd_at(0.0, 2.0, math.pi)))], node._clock_ns())
            assert until(lambda: user in hub.skeletons)
            assert hub.refused["late"] == 0
        finally:
            node.close()


def test_late_skeletons_are_counted_not_fused(hub):
    node = NodeClient("headset9", hub.inbound_endpoint, hub.outbound_endpoint)
    try:
        old = time.monotonic_ns() - 2_000_000_000
        assert until(lambda: hub.refused["late"] > 0,
                     step=lambda: node.send_skeletons([Person(1, body_of(hmd_at(0, 2, 0)))], old))
        assert "headset9" not in hub.skeletons
    finally:
        node.close()


def test_a_subscriber_that_never_reads_does_not_slow_the_hub(hub):
    import zmq

    lazy = zmq.Context.instance().socket(zmq.SUB)
    lazy.setsockopt(zmq.RCVHWM, 5)
    lazy.setsockopt(zmq.SUBSCRIBE, b"")
    lazy.connect(hub.outbound_endpoint)
    try:
        time.sleep(0.3)
        before, start = hub.states_sent, time.monotonic()
        time.sleep(2.0)
        rate = (hub.states_sent - before) / (time.monotonic() - start)
        assert rate > 80, rate  # the fixture's hub runs at 100 states/s
    finally:
        lazy.close()


def test_a_node_killed_mid_stream_comes_back(tmp_path):
    # a node process killed with SIGKILL while it streams, then started again on the same
    # recording: the hub keeps publishing throughout and takes the new process's messages
    import signal
    import subprocess
    import sys

    synth = run_cli("synth", "face-to-face", "--out", str(tmp_path), "--seconds", "3", "--rate", "15")
    assert synth.returncode == 0, synth.stderr
    port = free_port_pair()
    hub = Hub(f"tcp://127.0.0.1:{port}", f"tcp://127.0.0.1:{port + 1}", rate_hz=50.0)
    thread = threading.Thread(target=hub.run, daemon=True)
    thread.start()
    command = [sys.executable, "-m", "mutualmocap.cli", "node", "--source", str(tmp_path / "headset1.mcap"), "--hub",
               f"tcp://127.0.0.1:{port}", "--realtime"]
    try:
        first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert until(lambda: hub.nodes.get("headset1", {}).get("seq", -1) > 20, seconds=20)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
        seq_before = hub.nodes["headset1"]["seq"]
        sent = hub.states_sent
        second = subprocess.run(command, capture_output=True, text=True, timeout=60)
        assert second.returncode == 0, second.stderr
        assert "46 frames" in second.stdout
        assert hub.states_sent > sent + 50
        assert hub.nodes["headset1"]["seq"] > 20 and hub.nodes["headset1"]["seq"] != seq_before
        assert hub.refused["malformed"] == 0
    finally:
        hub.stop()
        thread.join(timeout=5)
        hub.close()


def test_the_in_process_hub_fuses_and_records_on_its_own_clock(tmp_path):
    # the demo's mode: no sockets, the caller's clock, the same bytes, checks and recording
    clock = [0]
    record = tmp_path / "session.mmsess"
    hub = Hub(None, None, rate_hz=30.0, record=record, clock_ns=lambda: clock[0])
    a, b = hmd_at(0.0, -1.0, 0.0), hmd_at(0.0, 1.0, math.pi)
    senders = {"a": NodeMessages("a", clock_ns=lambda: clock[0]), "b": NodeMessages("b", clock_ns=lambda: clock[0])}
    for sender in senders.values():
        hub.receive(sender.hello(), 0)
    for k in range(5):
        clock[0] = t = k * 33_333_333
        hub.receive(senders["a"].pose(a, t), t)
        hub.receive(senders["b"].pose(b, t), t)
        hub.receive(senders["a"].skeletons([Person(1, body_of(b))], t), t)  # a sees b
        hub.receive(senders["b"].skeletons([Person(1, body_of(a))], t), t)
        state = hub.tick(t)
        assert state.state_t_ns == t and state.t_ns == t
    hub.receive(senders["a"].heartbeat(), t)
    hub.receive(senders["a"].heartbeat()[:5], t)  # garbage is counted, as over ZeroMQ
    hub.close()
    assert sorted(p.user for p in state.people) == ["a", "b"]
    b_state = next(p for p in state.people if p.user == "b")
    assert np.allclose(b_state.joints[0], head_from_headset(b), atol=1e-6)
    assert b_state.seen[1:].all()
    assert hub.states_sent == 5 and dict(hub.refused) == {"malformed": 1}
    from mutualmocap.session.recorder import read_session

    times = [t for t, _, _ in read_session(record)]
    assert times == sorted(times) and times[-1] == t  # every record on the hub's own clock


def test_the_in_process_hub_refuses_what_needs_sockets(tmp_path):
    with pytest.raises(ValueError, match="both None"):
        Hub(None, "tcp://127.0.0.1:*")
    with pytest.raises(ValueError, match="keys: the in-process mode"):
        Hub(None, None, keys=tmp_path)
    hub = Hub(None, None)
    with pytest.raises(RuntimeError, match="in-process"):
        hub.run()
    hub.close()


def test_co_location_places_a_headset_that_tracks_in_its_own_space():
    # headset b's tracking has its own origin and heading; the hub finds b's session_from_local
    # from the two headsets watching each other, then fuses b's data in the session's frame
    from mutualmocap.geometry import invert_rigid, rotation_y

    clock = [0]
    hub = Hub(None, None, rate_hz=30.0, clock_ns=lambda: clock[0], colocate=True)
    local_from_world = np.eye(4)
    local_from_world[:3, :3] = rotation_y(math.radians(70.0))
    local_from_world[:3, 3] = (1.5, 0.0, -2.0)
    senders = {n: NodeMessages(n, clock_ns=lambda: clock[0]) for n in ("a", "b")}
    rng = np.random.default_rng(0)
    placed_at = None
    for k in range(12 * 30):
        clock[0] = t = k * 33_333_333
        sway = 0.15 * math.sin(2 * math.pi * 0.2 * k / 30)
        a = hmd_at(sway, -1.0, 0.0)
        b = hmd_at(-sway, 1.0, math.pi)
        if k == 0:
            for sender in senders.values():
                hub.receive(sender.hello(), t)
        hub.receive(senders["a"].pose(a, t), t)
        hub.receive(senders["b"].pose(local_from_world @ b, t), t)
        seen_by_a = body_of(b) + rng.normal(0, 0.02, (15, 3))        # in the session (a's space)
        seen_by_b = body_of(a) + rng.normal(0, 0.02, (15, 3))        # in the world, then b's space
        hub.receive(senders["a"].skeletons([Person(1, seen_by_a)], t), t)
        hub.receive(senders["b"].skeletons([Person(1, seen_by_b @ local_from_world[:3, :3].T + local_from_world[:3, 3])], t), t)
        state = hub.tick(t)
        if placed_at is None and hub.colocator.placed("b"):
            placed_at = t / 1e9
        if placed_at is None:  # b's data stays out of the fusion until b is placed
            assert "b" not in {p.user for p in state.people}
    hub.close()
    assert hub.colocator.reference == "a" and placed_at is not None and placed_at <= 6.0
    estimate, truth = hub.colocator.session_from_local["b"], invert_rigid(local_from_world)
    yaw_error = math.degrees(math.acos(np.clip((np.trace(estimate[:3, :3].T @ truth[:3, :3]) - 1) / 2, -1, 1)))
    head_local = (local_from_world @ b)[:3, 3]
    position_error = np.linalg.norm(estimate[:3, :3] @ head_local + estimate[:3, 3] - b[:3, 3])
    assert yaw_error < 1.0 and position_error < 0.03, (yaw_error, position_error)
    b_person = next(p for p in state.people if p.user == "b")
    assert np.linalg.norm(b_person.joints[0] - head_from_headset(b)[...]) < 0.03  # b's head, in the session
    assert np.linalg.norm(b_person.joints[1:] - seen_by_a[1:], axis=1).mean() < 0.06  # a's view of b's body


def test_a_restarted_headset_is_placed_again():
    from mutualmocap.session.colocation import Colocator

    colocator = Colocator()
    colocator.reference, colocator.session_from_local = "a", {"a": np.eye(4), "b": np.eye(4)}
    colocator.restart("b")
    colocator.restart("a")  # the reference's space is the session's: it stays
    assert not colocator.placed("b") and colocator.placed("a")
