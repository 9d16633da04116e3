"""The hub and a node's connection to it, over ZeroMQ (issue 6; docs/protocol.md).

Nodes PUBlish their messages to the hub's SUB socket (``inbound``); the hub PUBlishes pongs and
the session state on its PUB socket (``outbound``), to which every node SUBscribes. PUB never
blocks a sender: a slow subscriber loses messages (ZeroMQ's high-water mark), the sender never
waits.

Times: a node stamps ``t_ns`` with its own clock, and stamps ``pose_t_ns`` and
``capture_t_ns`` with the hub's once it has a clock estimate (:class:`NodeClient` converts with
its :class:`~.clock.ClockSync`), so that the hub compares every node's data on one clock.

:class:`Hub` keeps, per node, the last headset pose and the last skeletons, drops duplicates and
messages older than the last one from that node (by ``seq``), counts every refused message by
kind and logs each kind once (a node's hello restarts its counter, so a crashed node rejoins),
and publishes the fused state (:class:`~.fusion.SessionFusion`)
at ``rate_hz``, recording every message when asked (:mod:`.recorder`), encrypted and authenticated with the
session's keys when given (:mod:`.security`), and handing every state to its sinks (VMC, a view).

In-process mode (``Hub(None, None)``), for tests and the demo: no sockets; the caller hands
every message to :meth:`Hub.receive` and asks for each state with :meth:`Hub.tick`, on a clock
of its own (``clock_ns``), and nodes build their messages with :class:`NodeMessages`. The bytes,
the checks, the fusion and the recording are the same as over ZeroMQ.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, deque

import numpy as np

from .clock import ClockSync
from .colocation import Colocator
from .fusion import HEAD, Observation, SessionFusion, head_from_headset
from .recorder import INBOUND, OUTBOUND
from .protocol import (ClockPing, ClockPong, HeadsetPose, Heartbeat, Hello, ObservedPerson, PersonState,
                       ProtocolError, SessionState, Skeletons, decode, encode)

__all__ = ["Hub", "NodeClient", "NodeMessages", "free_port_pair"]

log = logging.getLogger("mutualmocap.hub")
HUB_ID = "hub"


# After a stall, at most this many overdue ticks are published at once (each its own state on
# the tick grid); older ones are skipped and counted. 4 ticks is 67 ms at 60 Hz.
MAX_CATCH_UP_TICKS = 4


def due_ticks(next_tick_ns: int, now_ns: int, period_ns: int) -> tuple[list[int], int, int]:
    """(the ticks to publish now, how many are skipped, the next tick) for a hub whose next tick
    is ``next_tick_ns`` at ``now_ns``. The ticks stay on their grid: after a stall the overdue
    ticks all get a state (a subscriber sees no gap), except the oldest beyond
    :data:`MAX_CATCH_UP_TICKS`."""
    if now_ns < next_tick_ns:
        return [], 0, next_tick_ns
    due = (now_ns - next_tick_ns) // period_ns + 1
    skipped = max(0, due - MAX_CATCH_UP_TICKS)
    first = next_tick_ns + skipped * period_ns
    ticks = [first + k * period_ns for k in range(due - skipped)]
    return ticks, skipped, ticks[-1] + period_ns


def _now_ns() -> int:
    return time.monotonic_ns()


def free_port_pair(host: str = "127.0.0.1") -> int:
    """A port P on ``host`` with P and P + 1 both free now (``mutualmocap hub --port`` takes
    two): for tests and benchmarks; another program may still take them before the hub does."""
    import socket

    for _ in range(50):
        with socket.socket() as a, socket.socket() as b:
            a.bind((host, 0))
            port = a.getsockname()[1]
            try:
                b.bind((host, port + 1))
            except OSError:
                continue
            return port
    raise RuntimeError(f"free_port_pair: found no two consecutive free ports on {host} in 50 tries")


class Hub:
    """The session's hub. inbound, outbound: ZeroMQ endpoints to bind (``tcp://127.0.0.1:*``
    picks free ports; see ``inbound_endpoint``). rate_hz: state messages per second.
    fresh_ns: observations older than this (hub clock) are not fused."""

    def __init__(self, inbound: str | None = "tcp://127.0.0.1:*", outbound: str | None = "tcp://127.0.0.1:*", *,
                 rate_hz: float = 60.0, fresh_ns: int = 200_000_000, record=None, keys=None, sinks=(),
                 clock_ns=None, colocate: bool = False):
        """inbound, outbound: both None for the in-process mode. clock_ns: the hub's clock, ns
        (default: this machine's monotonic clock). colocate: every headset tracks in a space of
        its own, placed in the session's by :class:`~.colocation.Colocator`."""
        from .recorder import SessionRecorder

        if not (isinstance(rate_hz, (int, float)) and 0 < rate_hz <= 1000):
            raise ValueError(f"rate_hz: expected (0, 1000] states per second, got {rate_hz!r}")
        if (inbound is None) != (outbound is None):
            raise ValueError("inbound, outbound: expected two endpoints, or both None for the in-process mode")
        if inbound is None and keys is not None:
            raise ValueError("keys: the in-process mode has no sockets to encrypt")
        self.refused: Counter = Counter()      # kind of problem -> count
        self._now_ns = _now_ns if clock_ns is None else clock_ns
        self.period_ns = int(1e9 / rate_hz)
        self.fresh_ns = int(fresh_ns)
        self.fusion = SessionFusion()
        self.colocator = Colocator() if colocate else None
        self._colocated_seq: dict[str, int] = {}  # node -> the last skeletons' seq used for co-location
        self.nodes: dict[str, dict] = {}       # node -> {hello, last_seen_ns, seq}
        self.headsets: dict[str, tuple[int, np.ndarray]] = {}
        self.skeletons: dict[str, Skeletons] = {}
        self.states_sent = 0
        self.last_state: SessionState | None = None
        # per state, how long after its tick it was sent: the hub's own added latency
        self.lateness_ns: deque[int] = deque(maxlen=1_000_000)
        self.skipped_ticks = 0  # ticks that got no state: a stall longer than MAX_CATCH_UP_TICKS
        self._seq = 0
        self._stop = threading.Event()
        # outputs that take every state (``send(state)``), e.g. the VMC sink (:mod:`.vmc`)
        self.sinks = list(sinks)
        self._in = self._out = self._auth = None
        self._monitors: list = []
        self.inbound_endpoint = self.outbound_endpoint = None
        if inbound is not None:
            self._open_sockets(inbound, outbound, keys)
        # every message in and out, to a session file (docs/protocol.md), when asked; opened
        # last, so that a hub that cannot bind leaves no file
        self.recorder = SessionRecorder(record) if record is not None else None
        self._recorder_flushed_ns = self._now_ns()

    def _open_sockets(self, inbound: str, outbound: str, keys) -> None:
        import zmq

        from .recorder import MAX_RECORD_BYTES

        self._zmq = zmq
        self._context = zmq.Context()  # its own: a context has at most one authenticator
        self._in = self._context.socket(zmq.SUB)
        self._in.setsockopt(zmq.SUBSCRIBE, b"")
        self._in.setsockopt(zmq.LINGER, 0)
        # ZeroMQ drops (and disconnects) a peer sending more than this at once, so no message can
        # exhaust the hub's memory; decode refuses anything over MAX_MESSAGE_BYTES anyway
        self._in.setsockopt(zmq.MAXMSGSIZE, MAX_RECORD_BYTES)
        self._out = self._context.socket(zmq.PUB)
        self._out.setsockopt(zmq.LINGER, 0)
        self._auth = None
        if keys is not None:
            # CurveZMQ: both sockets encrypted with the hub's key; only the session's node key
            # gets in (docs/protocol.md); refusals are counted and logged once
            from zmq.auth.thread import ThreadAuthenticator

            from .security import AuthLog, hub_keys

            public, secret = hub_keys(keys)
            self._auth = ThreadAuthenticator(self._context, log=AuthLog(
                lambda text: self._refuse("unauthenticated", text), log))
            self._auth.start()
            self._auth.configure_curve(domain="*", location=str(keys))
            for sock in (self._in, self._out):
                sock.curve_secretkey = secret
                sock.curve_publickey = public
                sock.curve_server = True
        # failed handshakes (no key, another session's key) never reach the authenticator:
        # the sockets' monitors report them
        failed = (zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
                  | zmq.EVENT_HANDSHAKE_FAILED_AUTH)
        self._monitors = [sock.get_monitor_socket(failed) for sock in (self._in, self._out)] if keys else []
        self._in.bind(inbound)
        self._out.bind(outbound)
        self.inbound_endpoint = self._in.getsockopt(zmq.LAST_ENDPOINT).decode()
        self.outbound_endpoint = self._out.getsockopt(zmq.LAST_ENDPOINT).decode()

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        if self._in is not None:
            for sock, monitor in zip((self._in, self._out), self._monitors):
                sock.disable_monitor()
                monitor.close()
            self._in.close()
            self._out.close()
            if self._auth is not None:
                self._auth.stop()
            self._context.term()
        if self.recorder is not None:
            self.recorder.close()

    def run(self) -> None:
        """Receives and publishes until :meth:`stop` (call it from another thread)."""
        if self._in is None:
            raise RuntimeError("Hub.run: the in-process hub has no sockets; call receive() and tick()")
        _now_ns = self._now_ns
        poller = self._zmq.Poller()
        poller.register(self._in, self._zmq.POLLIN)
        for monitor in self._monitors:
            poller.register(monitor, self._zmq.POLLIN)
        next_state = _now_ns() + self.period_ns
        while not self._stop.is_set():
            wait_ms = max(0, (next_state - _now_ns()) // 1_000_000)
            if poller.poll(min(wait_ms, 50)):
                self._read_monitors()
                # drain, but never past a due tick: a burst of messages must not delay a state
                while _now_ns() < next_state:
                    try:
                        data = self._in.recv(self._zmq.NOBLOCK)
                    except self._zmq.Again:
                        break
                    self.receive(data, _now_ns())
            if self.recorder is not None and _now_ns() - self._recorder_flushed_ns >= 1_000_000_000:
                self.recorder.flush()  # at least each second, even when nothing arrives
                self._recorder_flushed_ns = _now_ns()
            ticks, skipped, next_state = due_ticks(next_state, _now_ns(), self.period_ns)
            self.skipped_ticks += skipped
            for t in ticks:
                self.tick(t)

    def _read_monitors(self) -> None:
        from zmq.utils.monitor import recv_monitor_message

        for monitor in self._monitors:
            while monitor.poll(0):
                event = recv_monitor_message(monitor)
                self._refuse("unauthenticated", f"a handshake failed (event {event['event']}, "
                                                f"{event['endpoint'].decode(errors='replace')}): no key, or another "
                                                "session's")

    def receive(self, data: bytes, received_ns: int) -> None:
        """One inbound message; anything wrong is counted and logged once per kind, never raised."""
        if self.recorder is not None:
            self.recorder.write(received_ns, INBOUND, data)
        try:
            message = decode(data)
        except ProtocolError as error:
            self._refuse("malformed", str(error))
            return
        node = self.nodes.setdefault(message.node, {"hello": None, "last_seen_ns": 0, "seq": -1})
        if isinstance(message, Hello):  # a node (re)joins: its counter starts again
            node["seq"] = message.seq - 1
        if message.seq <= node["seq"]:
            self._refuse("duplicate or out of order", f"{message.node} seq {message.seq} after {node['seq']}")
            return
        node["seq"] = message.seq
        node["last_seen_ns"] = received_ns
        if isinstance(message, Hello):
            node["hello"] = message
            if self.colocator is not None:
                self.colocator.restart(message.node)
        elif isinstance(message, ClockPing):
            self._send(ClockPong(HUB_ID, self._next_seq(), self._now_ns(), ping_node=message.node, ping_seq=message.seq,
                                 t0_ns=message.t_ns, t1_ns=received_ns))
        elif isinstance(message, HeadsetPose):
            self.headsets[message.node] = (message.pose_t_ns, message.world_from_hmd)
        elif isinstance(message, Skeletons):
            if received_ns - message.capture_t_ns > self.fresh_ns:
                # too old to fuse (a stalled node, or its clock not yet synchronised)
                self._refuse("late", f"{message.node} captured {(received_ns - message.capture_t_ns) / 1e6:.0f} ms ago")
            else:
                self.skeletons[message.node] = message
        elif not isinstance(message, Heartbeat):
            self._refuse("unexpected kind", f"{message.node} sent a {type(message).__name__}")

    def tick(self, t_ns: int) -> SessionState:
        """The state at ``t_ns`` (hub clock), published, recorded and handed to the sinks."""
        self.last_state = self.state(t_ns)
        self._send(self.last_state)
        self.lateness_ns.append(self._now_ns() - t_ns)
        for sink in self.sinks:
            sink.send(self.last_state)
        self.states_sent += 1
        return self.last_state

    def state(self, t_ns: int) -> SessionState:
        """The fused state at ``t_ns`` (hub clock) from what is fresh."""
        skeletons = {node: s for node, s in self.skeletons.items() if t_ns - s.capture_t_ns <= self.fresh_ns}
        headsets = {node: pose for node, (when, pose) in self.headsets.items()
                    if t_ns - when <= 5 * self.fresh_ns and self._has_headset(node)}
        placed = None  # with co-location: {node: session_from_local}, the others' data left out
        if self.colocator is not None:
            self._colocate(t_ns, skeletons, headsets)
            placed = self.colocator.session_from_local
            headsets = {node: placed[node] @ pose for node, pose in headsets.items() if node in placed}
        observations = []
        for node, s in skeletons.items():
            if placed is not None and node not in placed:
                continue
            move = None if placed is None else placed[node]
            for p in s.people:
                joints = p.joints if move is None else p.joints @ move[:3, :3].T + move[:3, 3]
                observations.append(Observation(node, p.track_id, s.capture_t_ns, joints, p.confidence, p.supported))
        people = self.fusion.update(t_ns, observations, headsets)
        return SessionState(HUB_ID, self._next_seq(), self._now_ns(), state_t_ns=t_ns,
                            people=tuple(PersonState(p.person, p.user, p.joints, p.confidence, p.seen) for p in people))

    def _colocate(self, t_ns: int, skeletons: dict, headsets: dict) -> None:
        """Co-location: the skeletons new since the last state, and the headsets in their own
        spaces, feed the colocator, which may place or refit nodes."""
        new = {node: s for node, s in skeletons.items() if self._colocated_seq.get(node) != s.seq}
        if not new:
            return
        for node, s in new.items():
            self._colocated_seq[node] = s.seq
        heads = {node: head_from_headset(pose) for node, pose in headsets.items()}
        seen = {node: [p.joints[HEAD] for p in s.people] for node, s in new.items()}
        for node in self.colocator.observe(t_ns, heads, seen):
            fit = self.colocator.fits[node]
            log.info("hub: %s placed in the session from %d of %d pairs (rms %.1f cm)", node, fit["kept"],
                     fit["pairs"], fit["rms_m"] * 100)

    def lateness_ms(self, percentile: float) -> float | None:
        """A percentile of how late states went out after their ticks, ms (None before any)."""
        if not self.lateness_ns:
            return None
        return float(np.percentile(np.fromiter(self.lateness_ns, np.int64), percentile)) / 1e6

    def _has_headset(self, node: str) -> bool:
        hello = self.nodes.get(node, {}).get("hello")
        return hello is None or hello.has_headset

    def _send(self, message) -> None:
        data = encode(message)
        if self.recorder is not None:
            self.recorder.write(self._now_ns(), OUTBOUND, data)
        if self._out is None:  # in-process: nobody to publish to
            return
        try:
            self._out.send(data, self._zmq.NOBLOCK)
        except self._zmq.Again:  # no subscriber keeps up: the state is dropped, never queued
            self._refuse("send dropped", "a subscriber is too slow")

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def _refuse(self, kind: str, detail: str) -> None:
        self.refused[kind] += 1
        if self.refused[kind] == 1:
            log.warning("hub: refused a message (%s): %s; further ones are counted, not logged", kind, detail)


class NodeMessages:
    """A node's messages, encoded: the node id, its ``seq`` counter and its clock (``clock_ns``,
    default this machine's monotonic clock). :class:`NodeClient` sends them over ZeroMQ; the
    in-process mode hands them to :meth:`Hub.receive`."""

    def __init__(self, node: str, *, has_headset: bool = True, sensor: str = "", software: str = "",
                 clock_ns=None):
        self.node = node
        self.clock_ns = _now_ns if clock_ns is None else clock_ns
        self._seq = 0
        self._hello = (sensor, has_headset, software)

    def _next(self) -> tuple[int, int]:
        self._seq += 1
        return self._seq, self.clock_ns()

    def hello(self) -> bytes:
        sensor, has_headset, software = self._hello
        return encode(Hello(self.node, *self._next(), sensor=sensor, has_headset=has_headset, software=software))

    def heartbeat(self) -> bytes:
        return encode(Heartbeat(self.node, *self._next()))

    def ping(self) -> bytes:
        return encode(ClockPing(self.node, *self._next()))

    def pose(self, world_from_hmd, pose_t_ns: int) -> bytes:
        """The headset's pose captured at ``pose_t_ns`` (the hub's clock)."""
        return encode(HeadsetPose(self.node, *self._next(), pose_t_ns=int(pose_t_ns), world_from_hmd=world_from_hmd))

    def skeletons(self, people, capture_t_ns: int) -> bytes:
        """People (``NodePerson``s or anything with track_id, joints_in_world, confidence,
        supported) seen in the frame captured at ``capture_t_ns`` (the hub's clock)."""
        observed = tuple(ObservedPerson(p.track_id, p.joints_in_world, p.confidence, p.supported) for p in people)
        return encode(Skeletons(self.node, *self._next(), capture_t_ns=int(capture_t_ns), people=observed))


class NodeClient:
    """A node's connection to a hub: ``hub_inbound`` (where the hub receives) and
    ``hub_outbound`` (where it publishes). Keeps a :class:`ClockSync` from ping/pong and the
    latest state."""

    def __init__(self, node: str, hub_inbound: str, hub_outbound: str, *, has_headset: bool = True,
                 sensor: str = "", software: str = "", keys=None, clock_ns=None):
        """clock_ns: the node's clock (default: this machine's monotonic clock), ns."""
        import zmq

        self._zmq = zmq
        context = zmq.Context.instance()
        self._out = context.socket(zmq.PUB)
        self._out.setsockopt(zmq.LINGER, 0)
        self._in = context.socket(zmq.SUB)
        self._in.setsockopt(zmq.SUBSCRIBE, b"")
        self._in.setsockopt(zmq.LINGER, 0)
        if keys is not None:  # CurveZMQ with the session's node key (docs/protocol.md)
            from .security import node_keys

            public, secret, hub_public = node_keys(keys)
            for sock in (self._out, self._in):
                sock.curve_publickey = public
                sock.curve_secretkey = secret
                sock.curve_serverkey = hub_public
        self._out.connect(hub_inbound)
        self._in.connect(hub_outbound)
        self.node = node
        self.messages = NodeMessages(node, has_headset=has_headset, sensor=sensor, software=software,
                                     clock_ns=clock_ns)
        self._clock_ns = self.messages.clock_ns
        self.clock = ClockSync()
        self.state: SessionState | None = None

    def close(self) -> None:
        self._in.close()
        self._out.close()

    def _send(self, data: bytes) -> None:
        self._out.send(data, self._zmq.NOBLOCK)

    def _hub_time(self, node_t_ns: int) -> int:
        return self.clock.to_hub(node_t_ns) if self.clock.samples else int(node_t_ns)

    def hello(self) -> None:
        self._send(self.messages.hello())

    def heartbeat(self) -> None:
        self._send(self.messages.heartbeat())

    def ping(self) -> None:
        self._send(self.messages.ping())

    def send_pose(self, world_from_hmd, pose_t_ns: int) -> None:
        """The headset's pose captured at ``pose_t_ns`` (this node's clock)."""
        self._send(self.messages.pose(world_from_hmd, self._hub_time(pose_t_ns)))

    def send_skeletons(self, people, capture_t_ns: int) -> None:
        """People seen in the frame captured at ``capture_t_ns`` (this node's clock); see
        :meth:`NodeMessages.skeletons`."""
        self._send(self.messages.skeletons(people, self._hub_time(capture_t_ns)))

    def poll(self, timeout_ms: int = 0) -> int:
        """Reads what the hub sent (pongs update the clock, states replace ``state``); returns
        how many messages were read. Malformed ones are skipped."""
        count = 0
        if not self._in.poll(timeout_ms):
            return 0
        while True:
            try:
                data = self._in.recv(self._zmq.NOBLOCK)
            except self._zmq.Again:
                return count
            received = self._clock_ns()
            count += 1
            try:
                message = decode(data)
            except ProtocolError:
                continue
            if isinstance(message, ClockPong) and message.ping_node == self.node:
                try:
                    self.clock.add(message.t0_ns, message.t1_ns, message.t_ns, received)
                except ValueError:
                    continue
            elif isinstance(message, SessionState):
                self.state = message
