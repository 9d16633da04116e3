"""The session (issue 6): what the nodes and the hub say to each other (``protocol``) and how
their clocks are compared (``clock``). The hub, the transport and the sinks are not built yet."""

from .clock import ClockSync
from .protocol import (MAX_MESSAGE_BYTES, VERSION, ClockPing, ClockPong, HeadsetPose, Heartbeat, Hello,
                       ObservedPerson, PersonState, ProtocolError, SessionState, Skeletons, decode, encode)

__all__ = ["ClockSync", "MAX_MESSAGE_BYTES", "VERSION", "ClockPing", "ClockPong", "HeadsetPose", "Heartbeat",
           "Hello", "ObservedPerson", "PersonState", "ProtocolError", "SessionState", "Skeletons", "decode",
           "encode"]
