"""The hub under load (issue 6): N simulated nodes at HZ for S seconds on loopback; JSON out.

The hub runs as its own process (`mutualmocap hub`), as it would in a session. This process
plays N headset nodes: each sends its headset pose and one skeleton (the next user's, seen
across a circle) every 1/HZ s, and pings once a second. One subscriber reads every state.

- ``p50_ms``, ``p99_ms``: the hub's added latency per state, from the state's scheduled time
  (``state_t_ns``, the hub's clock; the same monotonic clock as ours on one machine) to its
  arrival here: fusing and sending, not the wait for the next tick.
- ``capture_to_state_p50_ms``, ``_p99_ms``: from the freshest skeletons a state can hold (the
  last round sent before its tick, stamped as captured when sent) to the state's arrival here:
  the end-to-end latency on loopback, the wait for the tick included.
- ``hub_p50_ms``, ``hub_p99_ms``: the same measured inside the hub, from the tick to the send:
  the hub's own part, without the transport and this process.
- ``states``, ``states_lost``: states received, and ticks of the hub's clock with no state
  (lost on the way, or skipped by a hub that fell behind).
- ``people_min``: the fewest people a state held after the first second (N expected).
- ``rss_mb_start``, ``rss_mb_end``: the hub's resident memory after the first second and at
  the end (growth would show here).
- ``platform_wake_p50_ms``, ``_p99_ms``, ``_max_ms``: how late this machine wakes an idle
  thread from a 5 ms ZeroMQ poll, measured before the hub starts: the floor under every figure
  above (on this project's 2-vCPU virtual machine the p99 is 1–7 ms and the maximum tens of ms).

No open peer ships a multi-view skeleton hub to time against; the issue's targets are p99 ≤ 5
ms, no memory growth and no lost state update for 16 nodes at 60 Hz for 60 s.

    python benchmarks/bench_hub.py [--nodes 16] [--rate 60] [--seconds 60] [--out bench.json]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time

import numpy as np

from mutualmocap.session.fusion import _standing_body, head_from_headset
from mutualmocap.session.hub import NodeClient, free_port_pair
from mutualmocap.session.protocol import ProtocolError, SessionState, decode


def _wake_lateness_ms(zmq, seconds: float = 3.0, timeout_ms: int = 5) -> tuple[float, float, float]:
    """p50, p99 and max of how much later than asked an idle ZeroMQ poll returns, ms."""
    context = zmq.Context()
    socket = context.socket(zmq.SUB)
    socket.bind("tcp://127.0.0.1:*")
    poller = zmq.Poller()
    poller.register(socket, zmq.POLLIN)
    late = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        before = time.monotonic_ns()
        poller.poll(timeout_ms)
        late.append((time.monotonic_ns() - before) / 1e6 - timeout_ms)
    socket.close()
    context.term()
    p50, p99 = np.percentile(late, [50, 99])
    return round(float(p50), 3), round(float(p99), 3), round(float(np.max(late)), 3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nodes", type=int, default=16)
    parser.add_argument("--rate", type=float, default=60.0)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--out", help="also write the JSON here")
    args = parser.parse_args()
    if not 1 <= args.nodes <= 64 or not 0 < args.rate <= 240 or not 0 < args.seconds <= 3600:
        parser.error("--nodes in [1, 64], --rate in (0, 240], --seconds in (0, 3600]")
    import zmq

    wake = _wake_lateness_ms(zmq)
    port = free_port_pair()
    hub = subprocess.Popen([sys.executable, "-m", "mutualmocap.cli", "hub", "--port", str(port), "--rate",
                            str(args.rate), "--seconds", str(args.seconds + 3)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)
        inbound, outbound = f"tcp://127.0.0.1:{port}", f"tcp://127.0.0.1:{port + 1}"
        poses = [_hmd_on_circle(k, args.nodes) for k in range(args.nodes)]
        bodies = [head_from_headset(p) + _standing_body() @ p[:3, :3].T for p in poses]
        nodes = [NodeClient(f"headset{k + 1}", inbound, outbound) for k in range(args.nodes)]
        listener = zmq.Context.instance().socket(zmq.SUB)
        listener.setsockopt(zmq.SUBSCRIBE, b"")
        listener.connect(outbound)
        time.sleep(0.5)
        for node in nodes:
            node.hello()
        latencies, ticks, people, rss = [], [], [], {}
        sends, end_to_end = [], []  # when each round of skeletons went out; capture -> state
        start = time.monotonic_ns()
        period = int(1e9 / args.rate)
        next_send = start
        last_ping = 0
        while (now := time.monotonic_ns()) - start < args.seconds * 1e9:
            if now >= next_send:
                sends.append(now)
                for k, node in enumerate(nodes):
                    node.send_pose(poses[k], now)
                    seen = (k + 1) % args.nodes
                    node.send_skeletons([_Person(1, bodies[seen])], now)
                    if now - last_ping > 1e9:
                        node.ping()
                if now - last_ping > 1e9:
                    last_ping = now
                next_send += period
            if now - start > 1e9 and "start" not in rss:
                rss["start"] = _rss_mb(hub.pid)
            # wait for states until the next send is due (the nodes do not read theirs: a
            # simulated node decoding every state would load this process, not the hub)
            wait_ms = max(0, (next_send - time.monotonic_ns()) // 1_000_000)
            while listener.poll(wait_ms):
                wait_ms = 0
                data = listener.recv()
                arrived = time.monotonic_ns()
                try:
                    message = decode(data)
                except ProtocolError:
                    continue
                if isinstance(message, SessionState):
                    ticks.append(message.state_t_ns)
                    if arrived - start > 1e9:
                        latencies.append((arrived - message.state_t_ns) / 1e6)
                        people.append(len(message.people))
                        # the freshest capture this state can hold: the last round sent before its tick
                        k = np.searchsorted(sends, message.state_t_ns, side="right") - 1
                        if k >= 0:
                            end_to_end.append((arrived - sends[k]) / 1e6)
        rss["end"] = _rss_mb(hub.pid)
        for node in nodes:
            node.close()
        listener.close()
        summary, _ = hub.communicate(timeout=30)  # the hub stops by itself, with its own figures
    finally:
        hub.kill()
    import re

    inside = re.search(r"([\d.]+) ms after the tick \(p50\), ([\d.]+) ms \(p99\)", summary or "")
    # the hub ticks every period on its clock: a missing tick is a state lost on the way or
    # skipped by a hub that fell behind
    gaps = np.diff(np.array(ticks, np.int64)) / period if len(ticks) > 1 else np.array([])
    lost = int(np.sum(np.maximum(np.rint(gaps) - 1, 0)))
    result = {"nodes": args.nodes, "rate_hz": args.rate, "seconds": args.seconds, "states": len(ticks),
              "states_lost": lost,
              "p50_ms": round(float(np.percentile(latencies, 50)), 3) if latencies else None,
              "p99_ms": round(float(np.percentile(latencies, 99)), 3) if latencies else None,
              "capture_to_state_p50_ms": round(float(np.percentile(end_to_end, 50)), 3) if end_to_end else None,
              "capture_to_state_p99_ms": round(float(np.percentile(end_to_end, 99)), 3) if end_to_end else None,
              "hub_p50_ms": float(inside.group(1)) if inside else None,
              "hub_p99_ms": float(inside.group(2)) if inside else None,
              "people_min": min(people) if people else None,
              "rss_mb_start": rss.get("start"), "rss_mb_end": rss.get("end"),
              "platform_wake_p50_ms": wake[0], "platform_wake_p99_ms": wake[1], "platform_wake_max_ms": wake[2]}
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0


class _Person:
    def __init__(self, track_id, joints):
        self.track_id, self.joints_in_world = track_id, joints
        self.confidence, self.supported = np.full(15, 0.9), np.ones(15, bool)


def _hmd_on_circle(k: int, n: int) -> np.ndarray:
    """Headset k of n on a circle around the origin, level, facing its centre."""
    radius = max(1.0, 0.5 * n / math.pi)
    angle = 2 * math.pi * k / n
    position = np.array([radius * math.sin(angle), 1.65, -radius * math.cos(angle)])
    heading = math.atan2(-position[0], -position[2])
    c, s = math.cos(heading), math.sin(heading)
    pose = np.eye(4)
    pose[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    pose[:3, 3] = position
    return pose


def _rss_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        return None
    return None


if __name__ == "__main__":
    raise SystemExit(main())
