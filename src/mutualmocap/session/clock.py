"""Clock synchronisation between a node and the hub (issue 6; docs/protocol.md), NTP-style.

A node sends a ping at t0 (its clock); the hub receives it at t1 and answers at t2 (the hub's
clock); the node receives the answer at t3. Then, if the two legs take equally long,

    offset = ((t1 - t0) + (t2 - t3)) / 2      (hub clock minus node clock)
    delay  = (t3 - t0) - (t2 - t1)            (the round trip, without the hub's own time)

and the error of the offset is at most delay / 2. Queueing makes some round trips slow and
lopsided, so the estimate is the offset of the sample with the smallest delay among the last
``window`` (NTP's clock filter): the quickest exchange is the one whose legs were most alike.
"""

from __future__ import annotations

from collections import deque

__all__ = ["ClockSync"]


class ClockSync:
    """The offset of the hub's clock from one node's, from ping/pong samples.

    window: how many recent samples the estimate chooses from (a clock drifts, so old samples
    age out).
    """

    def __init__(self, window: int = 32):
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"window: expected a positive integer of samples, got {window!r}")
        self._samples: deque[tuple[int, int]] = deque(maxlen=window)  # (delay, offset), ns

    def add(self, t0_ns: int, t1_ns: int, t2_ns: int, t3_ns: int) -> None:
        """One exchange: t0 ping sent and t3 pong received (node clock), t1 ping received and
        t2 pong sent (hub clock). Exchanges whose times cannot be (t3 < t0, t2 < t1, or a
        negative delay) raise ValueError."""
        t0, t1, t2, t3 = (int(t) for t in (t0_ns, t1_ns, t2_ns, t3_ns))
        if t3 < t0 or t2 < t1:
            raise ValueError(f"times: expected t0 <= t3 (node) and t1 <= t2 (hub), got t0={t0}, t1={t1}, "
                             f"t2={t2}, t3={t3}")
        delay = (t3 - t0) - (t2 - t1)
        if delay < 0:
            raise ValueError(f"times: the hub held the ping longer ({t2 - t1} ns) than the round trip took "
                             f"({t3 - t0} ns)")
        self._samples.append((delay, ((t1 - t0) + (t2 - t3)) // 2))

    @property
    def samples(self) -> int:
        return len(self._samples)

    @property
    def offset_ns(self) -> int | None:
        """Hub clock minus node clock, ns (None before the first sample)."""
        return min(self._samples)[1] if self._samples else None

    @property
    def delay_ns(self) -> int | None:
        """The chosen sample's round trip, ns: the offset is within half of it."""
        return min(self._samples)[0] if self._samples else None

    def to_hub(self, node_t_ns: int) -> int:
        """A node timestamp on the hub's clock."""
        if not self._samples:
            raise RuntimeError("ClockSync.to_hub: no clock sample yet; add() a ping/pong exchange first")
        return int(node_t_ns) + self.offset_ns
