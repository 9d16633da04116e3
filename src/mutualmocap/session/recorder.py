"""The session recorder (issue 6; docs/protocol.md): every message the hub receives or sends, to
one append-only file, replayable by ``mutualmocap replay``.

Format: the 8 bytes ``MMSESS1\\n``, then records of ``<q t_ns><B direction><I length>`` (little
endian: when the hub received or sent it, on its clock; 0 inbound, 1 outbound; the payload's
length) followed by the message bytes as they travelled. Append-only and self-delimiting, so a
hub killed mid-write (SIGKILL) leaves a file whose every complete record reads back: the reader
stops at a torn last record. The writer hands its buffer to the operating system at least every
``flush_s`` (1 s), so a kill loses at most that much.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Iterator

__all__ = ["SessionRecorder", "read_session", "MAGIC", "INBOUND", "OUTBOUND"]

MAGIC = b"MMSESS1\n"
INBOUND, OUTBOUND = 0, 1
_RECORD = struct.Struct("<qBI")
MAX_RECORD_BYTES = 1 << 20


class SessionRecorder:
    """Appends records to ``path`` (created, or refused if it exists, so that nothing is
    overwritten)."""

    def __init__(self, path, *, flush_s: float = 1.0):
        self.path = Path(path)
        self._file = open(self.path, "xb")  # "x": an existing recording is never overwritten
        self._file.write(MAGIC)
        self._file.flush()
        self.flush_s = flush_s
        self._flushed = time.monotonic()
        self.records = 0

    def write(self, t_ns: int, direction: int, data: bytes) -> None:
        if direction not in (INBOUND, OUTBOUND):
            raise ValueError(f"direction: expected {INBOUND} (inbound) or {OUTBOUND} (outbound), got {direction!r}")
        if len(data) > MAX_RECORD_BYTES:
            raise ValueError(f"data: expected at most {MAX_RECORD_BYTES} bytes, got {len(data)}")
        self._file.write(_RECORD.pack(int(t_ns), direction, len(data)) + bytes(data))
        self.records += 1
        if time.monotonic() - self._flushed >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        self._file.flush()
        self._flushed = time.monotonic()

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()

    def __enter__(self) -> "SessionRecorder":
        return self

    def __exit__(self, *_) -> None:
        self.close()


def read_session(path) -> Iterator[tuple[int, int, bytes]]:
    """The records of a session file: (t_ns, direction, message bytes), in order. A torn last
    record (the hub was killed while writing it) ends the file quietly; anything else that is
    not this format raises ValueError."""
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise ValueError(f"session: expected a mutualmocap session recording (it starts with {MAGIC!r}), "
                             f"{path} is not one")
        while True:
            head = f.read(_RECORD.size)
            if len(head) < _RECORD.size:
                return
            t_ns, direction, length = _RECORD.unpack(head)
            if direction not in (INBOUND, OUTBOUND) or length > MAX_RECORD_BYTES:
                raise ValueError(f"session: a corrupt record in {path} (direction {direction}, length {length})")
            data = f.read(length)
            if len(data) < length:
                return
            yield t_ns, direction, data
