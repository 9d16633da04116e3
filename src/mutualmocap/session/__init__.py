"""The session (issue 6): what the nodes and the hub say to each other (``protocol``), how their
clocks are compared (``clock``), whose body a skeleton is and one skeleton per person from
several observers (``fusion``), each headset's space from mutual observation
(``colocation``), all measured end to end by ``evaluation``; the ZeroMQ hub and a node's
connection (``hub``), its session files (``recorder``) and keys (``security``). The sinks are
not built yet."""

from .clock import ClockSync
from .colocation import colocate, fit_yaw_translation
from .fusion import FusedPerson, Observation, SessionFusion, associate, fuse_joints
from .protocol import (MAX_MESSAGE_BYTES, VERSION, ClockPing, ClockPong, HeadsetPose, Heartbeat, Hello,
                       ObservedPerson, PersonState, ProtocolError, SessionState, Skeletons, decode, encode)

__all__ = ["colocate", "fit_yaw_translation", "FusedPerson", "Observation", "SessionFusion", "associate", "fuse_joints", "ClockSync", "MAX_MESSAGE_BYTES", "VERSION", "ClockPing", "ClockPong", "HeadsetPose", "Heartbeat",
           "Hello", "ObservedPerson", "PersonState", "ProtocolError", "SessionState", "Skeletons", "decode",
           "encode"]
