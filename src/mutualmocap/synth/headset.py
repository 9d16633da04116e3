"""The camera on the headset: where the HMD is, where its camera is, and what the node believes.

Frames (DESIGN.md conventions; the full story is in docs/headset.md):

- **World**: right-handed, Y up, metres.
- **HMD** (``hmd``): origin between the wearer's eyes; **x to the wearer's left, y up, z forward**.
  This is right-handed (x = y × z) and is the frame of every CMU BVH joint at rest, so a level
  HMD facing world +Z has ``world_from_hmd[:3, :3] = I``. (x *right*, y up, z forward would be
  left-handed, as Unity's is; OpenXR's view space is x right, y up, **−z** forward, and
  :data:`HMD_FROM_OPENXR_VIEW` converts.)
- **Camera** (``camera``): OpenCV axes, x right, y down, z along the optical axis. The camera sits
  on top of the visor and looks forward, tilted down by ``pitch_down_deg``:
  ``hmd_from_camera[:3, :3] = Rx(pitch_down) @ LEVEL_CAMERA_AXES``. So a level HMD facing +Z
  with no tilt gives ``world_from_camera[:3, :3] = LEVEL_CAMERA_AXES``, as
  :func:`mutualmocap.geometry.camera_pose` does, and a tilt of φ gives ``camera_pose(pitch_rad=φ)``.

Chains: ``world_from_camera = world_from_hmd @ hmd_from_camera`` and
``world_from_hmd = world_from_head @ head_from_hmd`` (``head``: the BVH ``Head`` joint).

Quaternions are (w, x, y, z), Hamilton, and a quaternion ``q`` "of a frame" is the rotation
``world_from_frame``.

>>> import numpy as np
>>> from mutualmocap.geometry import LEVEL_CAMERA_AXES, camera_angles
>>> level = np.eye(4)                                   # an HMD at the origin facing +Z
>>> np.allclose(world_from_camera(level, camera_mount(0.0, 0.0, 0.0))[:3, :3], LEVEL_CAMERA_AXES)
True
>>> round(float(np.degrees(camera_angles(world_from_camera(level, camera_mount()))[0])), 6)
10.0
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geometry import (
    LEVEL_CAMERA_AXES,
    RIGID_TOLERANCE,
    quaternion_from_rotation,
    rotation_from_quaternion,
    rotation_x,
    rotation_y,
    slerp,
)
from .motion import Motion

__all__ = [
    "HMD_FROM_OPENXR_VIEW",
    "DEFAULT_EYE_OFFSET_M",
    "DEFAULT_GYRO_NOISE_DPS",
    "DEFAULT_GYRO_BIAS_WALK",
    "DEFAULT_POSITION_NOISE_M",
    "DEFAULT_LATENCY_MS",
    "DEFAULT_DRIFT_HEADING_DEG_PER_MIN",
    "DEFAULT_TILT_CORRECTION_S",
    "HeadTrace",
    "camera_mount",
    "world_from_camera",
    "world_from_hmd_from_motion",
    "quaternion_from_unity",
    "quaternion_from_corbillon",
    "load_head_trace",
    "apply_head_trace",
    "believed_poses",
    "heading_rad",
]

#: Rotation from OpenXR's view space (x right, y up, z backward) to our HMD frame (x left, y up,
#: z forward): a half turn about y. ``hmd_from_view = HMD_FROM_OPENXR_VIEW``.
HMD_FROM_OPENXR_VIEW = np.diag([-1.0, 1.0, -1.0])
HMD_FROM_OPENXR_VIEW.setflags(write=False)

#: The eyes in the BVH ``Head`` joint's frame (x left, y up, z forward), metres. The Head joint is
#: the top of the neck (atlanto-occipital joint). Up: Drillis & Contini's eye height, 0.936 of
#: standing height (Winter 2009, Fig. 4.1), less the built-in skeleton's Head joint at 0.900 H,
#: is 0.063 m for a 1.75 m person. Forward: the eyes lie about 8-9 cm in front of the upper
#: cervical spine in an adult head; 0.085 m is a representative choice, not a measurement.
DEFAULT_EYE_OFFSET_M = (0.0, 0.065, 0.085)

#: Gyroscope white-noise density, °/s/√Hz: consumer MEMS gyros' data sheets give 0.014
#: (Bosch BMI088) and 0.015 (TDK InvenSense ICM-20948); we take 0.015.
DEFAULT_GYRO_NOISE_DPS = 0.015
#: Gyroscope bias random walk (rate random walk), °/s per √s. Data sheets rarely state it; 0.001
#: (about 0.06 °/s after an hour) is a representative choice for a consumer MEMS gyro.
DEFAULT_GYRO_BIAS_WALK = 0.001
#: Position jitter, metres (standard deviation per axis per sample). Published evaluations of
#: HTC Vive (Lighthouse) and Meta Quest (inside-out) tracking report sub-millimetre to
#: millimetre jitter; 1 mm is a representative, slightly pessimistic, choice.
DEFAULT_POSITION_NOISE_M = 0.001
#: Pose latency, milliseconds: how old the pose a depth frame is paired with is. ~20 ms
#: motion-to-photon is the usual VR target; runtimes predict most of it away, while camera and
#: pose timestamps still disagree by part of a frame. 15 ms is a representative choice.
DEFAULT_LATENCY_MS = 15.0
#: Residual heading drift, °/min (positive: counter-clockwise seen from above, about +Y). Set 0
#: for a headset whose inside-out tracking removes drift; 0.5 is a representative choice for
#: a gyro-driven heading that gravity cannot correct.
DEFAULT_DRIFT_HEADING_DEG_PER_MIN = 0.5
#: Time constant, seconds, with which gravity (the accelerometer) pulls pitch and roll errors
#: back to zero, as a complementary filter does. Representative choice.
DEFAULT_TILT_CORRECTION_S = 2.0

_HEAD_JOINT = "Head"
_NS = 1_000_000_000


# --------------------------------------------------------------------------------------------
# Mount and chains
# --------------------------------------------------------------------------------------------

def camera_mount(forward_m: float = 0.09, up_m: float = 0.07, pitch_down_deg: float = 10.0) -> np.ndarray:
    """``hmd_from_camera`` (4, 4) float64: a camera on top of the visor, looking forward.

    The camera's centre is at (0, up_m, forward_m) in the HMD frame (x left, y up, z forward;
    origin between the eyes) and its optical axis is the HMD's forward axis turned down by
    ``pitch_down_deg`` about the HMD's x axis:
    ``rotation = Rx(radians(pitch_down_deg)) @ LEVEL_CAMERA_AXES``, so the optical axis in the HMD
    frame is (0, −sin φ, cos φ).

    forward_m, up_m: metres, finite; pitch_down_deg: degrees in [−90, 90] (negative tilts up).

    >>> m = camera_mount(0.09, 0.07, 30.0)
    >>> np.round(m[:3, 2], 4).tolist(), m[:3, 3].tolist()     # optical axis; position
    ([0.0, -0.5, 0.866], [0.0, 0.07, 0.09])
    """
    forward = _finite(forward_m, "forward_m")
    up = _finite(up_m, "up_m")
    pitch = _finite(pitch_down_deg, "pitch_down_deg")
    if not -90.0 <= pitch <= 90.0:
        raise ValueError(f"pitch_down_deg: expected an angle in [-90, 90] degrees, got {pitch_down_deg!r}")
    m = np.eye(4)
    m[:3, :3] = rotation_x(math.radians(pitch)) @ LEVEL_CAMERA_AXES
    m[:3, 3] = (0.0, up, forward)
    return m


def world_from_camera(world_from_hmd, hmd_from_camera) -> np.ndarray:
    """``world_from_camera = world_from_hmd @ hmd_from_camera``: (4, 4) or (F, 4, 4) float64.

    world_from_hmd: (4, 4) or (F, 4, 4) rigid; hmd_from_camera: (4, 4) rigid (or (F, 4, 4)).
    """
    a = _rigid_stack(world_from_hmd, "world_from_hmd")
    b = _rigid_stack(hmd_from_camera, "hmd_from_camera")
    if a.ndim == 3 and b.ndim == 3 and a.shape[0] != b.shape[0]:
        raise ValueError(f"hmd_from_camera: expected (4, 4) or ({a.shape[0]}, 4, 4) to match "
                         f"world_from_hmd, got {b.shape}")
    return a @ b


def world_from_hmd_from_motion(motion: Motion, frame_or_all: int | str | None = None, *,
                               eye_offset_m=DEFAULT_EYE_OFFSET_M) -> np.ndarray:
    """The HMD pose that follows the performer's head: (F, 4, 4), or (4, 4) for one frame.

    ``world_from_hmd = world_from_head @ head_from_hmd``, where ``world_from_head`` is the BVH
    ``Head`` joint's frame from :meth:`Motion.world_from_joints` and ``head_from_hmd`` is a pure
    translation by ``eye_offset_m``: at rest the Head joint's frame is aligned with the world
    (the person faces +Z, left toward +X), which is already the HMD frame's orientation (x left,
    y up, z forward), so the HMD turns exactly as the head does.

    motion: a :class:`Motion` whose skeleton has a ``Head`` joint (both CMU namings do).
    frame_or_all: a frame index (negative counts from the end) for one (4, 4) pose; ``None`` or
        ``"all"`` for all frames.
    eye_offset_m: (3,) the eyes in the Head joint's frame, metres (default
        :data:`DEFAULT_EYE_OFFSET_M`: 6.5 cm up, 8.5 cm forward).

    >>> from mutualmocap.synth.procedural import conversation_motion
    >>> poses = world_from_hmd_from_motion(conversation_motion(1.0, frame_rate_hz=10.0))
    >>> poses.shape, bool(1.6 < poses[0, 1, 3] < 1.7)          # eye height of a 1.75 m person
    ((11, 4, 4), True)
    """
    if not isinstance(motion, Motion):
        raise TypeError(f"motion: expected a mutualmocap.synth.motion.Motion, got {type(motion).__name__}")
    try:
        head = motion.skeleton.index(_HEAD_JOINT)
    except KeyError:
        raise ValueError(f"motion: its skeleton has no {_HEAD_JOINT!r} joint to carry the HMD; "
                         f"it has {list(motion.skeleton.names)}") from None
    offset = _vector3(eye_offset_m, "eye_offset_m")
    head_from_hmd = np.eye(4)
    head_from_hmd[:3, 3] = offset
    if frame_or_all is None or (isinstance(frame_or_all, str) and frame_or_all == "all"):
        return motion.world_from_joints()[:, head] @ head_from_hmd
    if isinstance(frame_or_all, (bool, np.bool_)) or not isinstance(frame_or_all, (int, np.integer)):
        raise ValueError(f"frame_or_all: expected a frame index, None or 'all', got {frame_or_all!r}")
    count = motion.frame_count
    if not -count <= int(frame_or_all) < count:
        raise IndexError(f"frame_or_all: expected a frame index in [{-count}, {count}), got {frame_or_all}")
    one = motion.frames(int(frame_or_all) % count, int(frame_or_all) % count + 1)
    return one.world_from_joints()[0, head] @ head_from_hmd


def heading_rad(world_from_hmd) -> np.ndarray:
    """Heading of HMD poses (..., 4, 4) or rotations (..., 3, 3): the angle about +Y from +Z to
    the forward axis (z column) projected on the floor, in (−π, π]. Facing +X is +π/2."""
    r = np.asarray(world_from_hmd, dtype=np.float64)
    if r.shape[-2:] not in ((4, 4), (3, 3)):
        raise ValueError(f"world_from_hmd: expected (..., 4, 4) or (..., 3, 3), got {r.shape}")
    forward = r[..., :3, 2]
    return np.arctan2(forward[..., 0], forward[..., 2])


# --------------------------------------------------------------------------------------------
# Quaternion conventions
# --------------------------------------------------------------------------------------------

def quaternion_from_unity(quaternion) -> np.ndarray:
    """A Unity rotation (w, x, y, z) (..., 4) as our quaternion (w, x, −y, −z).

    Unity is left-handed: X right, Y up, Z forward. Our frame for the same head (facing +Z, Y
    up) has the wearer's right at −X, so a vector moves as ``v_ours = M v_unity`` with the
    mirror ``M = diag(−1, 1, 1)``. A rotation matrix moves as ``R_ours = M R_unity M`` (Unity
    builds its matrices from quaternions with the same formula as ours). For a mirror
    (det M = −1) the quaternion's vector part, an axial vector, picks up ``det M``:
    ``(w, v) -> (w, det(M) M v) = (w, x, −y, −z)``.

    Check: Unity's +90° about Y, (cos 45°, 0, sin 45°, 0), turns Unity's forward (0, 0, 1) to
    (1, 0, 0), Unity's right: seen from above the head turns clockwise, to its right. Ours is
    (cos 45°, 0, −sin 45°, 0), −90° about +Y, which turns +Z to −X: the wearer's right.

    >>> from mutualmocap.geometry import rotation_from_quaternion
    >>> q = quaternion_from_unity([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])
    >>> np.round(rotation_from_quaternion(q) @ [0.0, 0.0, 1.0], 6) + 0.0
    array([-1.,  0.,  0.])
    """
    q = _quaternion_array(quaternion, "quaternion")
    return q * np.array([1.0, 1.0, -1.0, -1.0])


def quaternion_from_corbillon(quaternion) -> np.ndarray:
    """A rotation in Corbillon et al.'s head-trace convention (w, x, y, z) (..., 4) as ours.

    Their frame (the 360° head movement datasets, MMSys'17 and MMSys'18) is right-handed with
    x the reference viewing direction (their tools rotate (1, 0, 0) to get the gaze), z up and
    so y to the left. Ours for the same head: forward +Z, up +Y, left +X, so
    ``v_ours = M v_theirs`` with the cyclic permutation M: (x, y, z) -> (y, z, x), a proper
    rotation (det +1), and the vector part moves the same way: ``(w, x, y, z) -> (w, y, z, x)``.

    >>> from mutualmocap.geometry import rotation_from_quaternion
    >>> yaw_left = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]   # +90° about their up
    >>> np.round(rotation_from_quaternion(quaternion_from_corbillon(yaw_left)) @ [0.0, 0.0, 1.0], 6) + 0.0
    array([1., 0., 0.])
    """
    q = _quaternion_array(quaternion, "quaternion")
    return q[..., [0, 2, 3, 1]]


_CONVERSIONS = {"corbillon": quaternion_from_corbillon, "unity": quaternion_from_unity}


# --------------------------------------------------------------------------------------------
# Head traces
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HeadTrace:
    """A recorded head orientation over time, in our world (right-handed, Y up).

    timestamps_ns: (N,) int64, strictly increasing, the first 0.
    quaternions: (N, 4) float64 unit (w, x, y, z): ``world_from_hmd`` rotations of an HMD frame
        (x left, y up, z forward); signs chosen so neighbours are on the same hemisphere.
    viewpoints: (N,) int64, the file's viewpoint column (which 360° camera was shown).
    source: where it came from (a path), for messages.
    """

    timestamps_ns: np.ndarray
    quaternions: np.ndarray
    viewpoints: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        t = np.array(self.timestamps_ns, dtype=np.int64)
        q = np.array(self.quaternions, dtype=np.float64)
        v = np.array(self.viewpoints, dtype=np.int64)
        if t.ndim != 1 or t.shape[0] < 2:
            raise ValueError(f"timestamps_ns: expected (N,) with N >= 2, got shape {t.shape}")
        if t[0] != 0 or np.any(np.diff(t) <= 0):
            raise ValueError("timestamps_ns: expected strictly increasing times starting at 0")
        if q.shape != (t.shape[0], 4) or not np.all(np.isfinite(q)):
            raise ValueError(f"quaternions: expected finite ({t.shape[0]}, 4), got shape {q.shape}")
        if np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0)) > 1e-6:
            raise ValueError("quaternions: expected unit quaternions")
        if v.shape != t.shape:
            raise ValueError(f"viewpoints: expected ({t.shape[0]},), got shape {v.shape}")
        for a in (t, q, v):
            a.setflags(write=False)
        object.__setattr__(self, "timestamps_ns", t)
        object.__setattr__(self, "quaternions", q)
        object.__setattr__(self, "viewpoints", v)

    @property
    def duration_ns(self) -> int:
        return int(self.timestamps_ns[-1])

    @property
    def rate_hz(self) -> float:
        """The median sampling rate."""
        return float(_NS / np.median(np.diff(self.timestamps_ns)))

    def orientation_at(self, t_ns) -> np.ndarray:
        """Unit quaternions (..., 4) at times ``t_ns`` (scalar or array, ns, in [0, duration_ns]),
        by slerp between the two samples around each time."""
        t = np.asarray(t_ns)
        if t.dtype.kind not in "iuf" or not np.all(np.isfinite(t)):
            raise ValueError("t_ns: expected finite times in nanoseconds")
        t = t.astype(np.float64) if t.dtype.kind == "f" else t.astype(np.int64)
        if np.any(t < 0) or np.any(t > self.duration_ns):
            raise ValueError(f"t_ns: expected times in [0, {self.duration_ns}] ns (the trace's span), "
                             f"got [{np.min(t)}, {np.max(t)}]")
        stamps = self.timestamps_ns
        upper = np.clip(np.searchsorted(stamps, t, side="right"), 1, len(stamps) - 1)
        lower = upper - 1
        fraction = (t - stamps[lower]) / (stamps[upper] - stamps[lower])
        return slerp(self.quaternions[lower], self.quaternions[upper], fraction)

    def rotation_at(self, t_ns) -> np.ndarray:
        """``world_from_hmd`` rotations (..., 3, 3) at times ``t_ns`` (see :meth:`orientation_at`)."""
        return rotation_from_quaternion(self.orientation_at(t_ns))


_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def load_head_trace(path, *, convention: str = "corbillon") -> HeadTrace:
    """Read a head-orientation trace (``timestamp viewpoint w x y z``) into a :class:`HeadTrace`.

    One sample a line, space separated: time in seconds, an integer viewpoint, a unit quaternion
    (w, x, y, z). An optional first line names the columns. Timestamps are made int64 ns from
    the first sample; quaternions are converted to our world (``convention``) and their signs
    made continuous.

    convention: the file's quaternion frame. ``"corbillon"`` (default; the MMSys'18
        multi-viewpoint traces in ``../shared/data/headtraces/``: right-handed, x forward, z up,
        see :func:`quaternion_from_corbillon` and docs/headset.md for the evidence) or
        ``"unity"`` (left-handed, Y up, Z forward: :func:`quaternion_from_unity`).

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` naming the line for a
    malformed one (wrong column count, not a number, not finite, not a unit quaternion, time not
    increasing).
    """
    if convention not in _CONVERSIONS:
        raise ValueError(f"convention: expected one of {sorted(_CONVERSIONS)}, got {convention!r}")
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"path: no head trace at {str(file)!r}")
    rows: list[tuple[float, int, float, float, float, float]] = []
    with file.open("r", encoding="utf-8") as handle:
        for number, line in enumerate(handle, start=1):
            fields = line.split()
            if not fields:
                continue
            if not rows and number == 1 and not _NUMBER.match(fields[0]):
                if [f.lower() for f in fields] != ["timestamp", "viewpoint", "w", "x", "y", "z"]:
                    raise ValueError(f"{file}:{number}: expected the header 'timestamp viewpoint w x y z' "
                                     f"or a sample, got {line.strip()!r}")
                continue
            if len(fields) != 6:
                raise ValueError(f"{file}:{number}: expected 6 columns (timestamp viewpoint w x y z), "
                                 f"got {len(fields)}: {line.strip()!r}")
            bad = [f for f in fields if not _NUMBER.match(f)]
            if bad:
                raise ValueError(f"{file}:{number}: expected numbers, got {bad[0]!r}")
            values = [float(f) for f in fields]
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"{file}:{number}: expected finite numbers, got {line.strip()!r}")
            if values[1] != int(values[1]):
                raise ValueError(f"{file}:{number}: expected an integer viewpoint, got {fields[1]!r}")
            norm = math.sqrt(sum(v * v for v in values[2:]))
            if abs(norm - 1.0) > 1e-3:
                raise ValueError(f"{file}:{number}: expected a unit quaternion, got norm {norm:.6g}")
            if rows and values[0] <= rows[-1][0]:
                raise ValueError(f"{file}:{number}: expected the timestamp to increase, got "
                                 f"{fields[0]} after {rows[-1][0]!r}")
            rows.append((values[0], int(values[1]), *values[2:]))
    if len(rows) < 2:
        raise ValueError(f"{file}: expected at least 2 samples, got {len(rows)}")
    data = np.array([r[:1] + r[2:] for r in rows], dtype=np.float64)
    seconds = data[:, 0] - data[0, 0]
    stamps = np.round(seconds * _NS).astype(np.int64)
    if np.any(np.diff(stamps) <= 0):
        raise ValueError(f"{file}: two timestamps fall in the same nanosecond")
    q = _CONVERSIONS[convention](data[:, 1:])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q = _continuous(q)
    return HeadTrace(stamps, q, np.array([r[1] for r in rows], dtype=np.int64), str(file))


def apply_head_trace(world_from_hmd, trace: HeadTrace, times_ns, mode: str = "replace",
                     strength: float = 1.0, *, start_ns: int = 0) -> np.ndarray:
    """HMD poses (F, 4, 4) whose orientation comes from (or is disturbed by) a real head trace.

    The trace is read at ``start_ns + (times_ns - times_ns[0])``. Positions are kept.

    - ``mode="replace"``: the orientation becomes the trace's, turned about +Y so that the
      trace's first heading is the first pose's heading:
      ``R(t) = Ry(heading(R_hmd(t0)) − heading(R_trace(t0))) @ R_trace(t)``.
    - ``mode="perturb"``: the trace's deviation from its own mean orientation over the read
      window, ``D(t) = R̄ᵀ R_trace(t)`` (a head-frame rotation; R̄ is the quaternion average of
      Markley et al. 2007), scaled by ``strength`` along its axis and applied in the HMD frame:
      ``R(t) = R_hmd(t) @ D(t)^strength``. Note that 360° video traces look all around, so their
      yaw deviations are large; ``strength`` < 1 tames them.

    world_from_hmd: (F, 4, 4) rigid; times_ns: (F,) int64 strictly increasing;
    strength: finite, >= 0 (used by "perturb"; "replace" requires 1.0);
    start_ns: where in the trace to start, ns.
    """
    poses = _rigid_stack(world_from_hmd, "world_from_hmd")
    if poses.ndim != 3:
        raise ValueError(f"world_from_hmd: expected (F, 4, 4), got {poses.shape}")
    if not isinstance(trace, HeadTrace):
        raise TypeError(f"trace: expected a HeadTrace, got {type(trace).__name__}")
    times = _times(times_ns, poses.shape[0])
    if mode not in ("replace", "perturb"):
        raise ValueError(f"mode: expected 'replace' or 'perturb', got {mode!r}")
    gain = _finite(strength, "strength")
    if gain < 0:
        raise ValueError(f"strength: expected a non-negative factor, got {strength!r}")
    if mode == "replace" and gain != 1.0:
        raise ValueError(f"strength: 'replace' uses the trace as it is (strength 1.0), got {strength!r}")
    if isinstance(start_ns, (bool, np.bool_)) or not isinstance(start_ns, (int, np.integer)):
        raise ValueError(f"start_ns: expected an integer time in ns, got {start_ns!r}")
    local = int(start_ns) + (times - times[0])
    if start_ns < 0 or local[-1] > trace.duration_ns:
        raise ValueError(f"times_ns, start_ns: the trace spans [0, {trace.duration_ns}] ns, the poses "
                         f"need [{int(start_ns)}, {int(local[-1])}] ns")
    q = trace.orientation_at(local)
    out = poses.copy()
    if mode == "replace":
        r_trace = rotation_from_quaternion(q)
        turn = rotation_y(float(heading_rad(poses[0]) - heading_rad(r_trace[0])))
        out[:, :3, :3] = turn @ r_trace
        return out
    mean = _quaternion_mean(q)
    deviation = rotation_from_quaternion(_quat_multiply(_quat_conjugate(mean), q))
    out[:, :3, :3] = poses[:, :3, :3] @ _rotation_from_rotvec(gain * _rotvec_from_rotation(deviation))
    return out


# --------------------------------------------------------------------------------------------
# The pose the node believes
# --------------------------------------------------------------------------------------------

def believed_poses(world_from_hmd_true, times_ns, *, seed: int,
                   gyro_noise_dps: float = DEFAULT_GYRO_NOISE_DPS,
                   gyro_bias_walk: float = DEFAULT_GYRO_BIAS_WALK,
                   position_noise_m: float = DEFAULT_POSITION_NOISE_M,
                   latency_ms: float = DEFAULT_LATENCY_MS,
                   drift_heading_deg_per_min: float = DEFAULT_DRIFT_HEADING_DEG_PER_MIN,
                   tilt_correction_s: float = DEFAULT_TILT_CORRECTION_S) -> np.ndarray:
    """The HMD poses a node believes, (F, 4, 4), from the true ones: late, noisy and drifting.

    Kept apart from the truth so that evaluation can score against ``world_from_hmd_true``.
    With ``t_k = times_ns[k]`` and ``dt_k = t_k − t_{k−1}`` in seconds:

    1. **Latency**: the pose at ``t`` is the true pose at ``t − latency`` (positions linearly,
       rotations by slerp, between the two true poses around it; before the first pose, the
       first pose).
    2. **Orientation error** ``E_k`` (a world-frame rotation, ``R_believed = E_k @ R_late``) from a
       gyroscope integrated per world axis: white rate noise of density N = ``gyro_noise_dps``
       (°/s/√Hz, an angle increment of std N √dt), plus a bias doing a random walk of
       ``gyro_bias_walk`` (°/s/√s: ``b_k = b_{k−1} + K √dt ξ``), integrated, plus, in heading
       only, a constant rate ``drift_heading_deg_per_min``. Gravity corrects pitch and roll: their
       errors (about world X and Z) decay as ``exp(−dt / tilt_correction_s)`` each step, so they
       stay bounded; the heading error (about world Y) is never corrected and grows. E starts at
       the identity.
    3. **Position jitter**: independent Gaussian noise of std ``position_noise_m`` per axis per
       sample.

    The defaults are representative (sources in the module's constants and docs/headset.md).
    The same ``seed`` and inputs give identical output.

    world_from_hmd_true: (F, 4, 4) rigid; times_ns: (F,) int64 strictly increasing;
    seed: a non-negative integer; the noise parameters: finite, >= 0 (drift: any finite sign);
    tilt_correction_s: > 0.

    >>> t = np.arange(5) * 10_000_000                      # 100 Hz
    >>> truth = np.broadcast_to(np.eye(4), (5, 4, 4))
    >>> b = believed_poses(truth, t, seed=0)
    >>> b.shape, bool(np.array_equal(b, believed_poses(truth, t, seed=0)))
    ((5, 4, 4), True)
    """
    poses = _rigid_stack(world_from_hmd_true, "world_from_hmd_true")
    if poses.ndim != 3:
        raise ValueError(f"world_from_hmd_true: expected (F, 4, 4), got {poses.shape}")
    count = poses.shape[0]
    times = _times(times_ns, count)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    noise = _non_negative(gyro_noise_dps, "gyro_noise_dps")
    walk = _non_negative(gyro_bias_walk, "gyro_bias_walk")
    jitter = _non_negative(position_noise_m, "position_noise_m")
    latency = _non_negative(latency_ms, "latency_ms")
    drift = _finite(drift_heading_deg_per_min, "drift_heading_deg_per_min")
    tau = _finite(tilt_correction_s, "tilt_correction_s")
    if tau <= 0:
        raise ValueError(f"tilt_correction_s: expected a positive time constant, got {tilt_correction_s!r}")

    late = _interpolate_poses(poses, times, times - latency * 1e6)

    rng = np.random.default_rng(int(seed))
    dt = np.diff(times).astype(np.float64) / _NS                       # (F-1,) seconds
    white = rng.standard_normal((count - 1, 3)) * (noise * np.sqrt(dt))[:, None]   # degrees
    bias_steps = rng.standard_normal((count - 1, 3)) * (walk * np.sqrt(dt))[:, None]
    bias = np.cumsum(bias_steps, axis=0)                               # °/s after each step
    increments = white + bias * dt[:, None]
    increments[:, 1] += drift / 60.0 * dt
    error_deg = np.zeros((count, 3))
    decay = np.exp(-dt / tau)
    for k in range(1, count):  # pitch/roll relax toward 0 (gravity); heading accumulates
        previous = error_deg[k - 1]
        error_deg[k, 0] = previous[0] * decay[k - 1] + increments[k - 1, 0]
        error_deg[k, 1] = previous[1] + increments[k - 1, 1]
        error_deg[k, 2] = previous[2] * decay[k - 1] + increments[k - 1, 2]
    error = _rotation_from_rotvec(np.radians(error_deg))
    position_noise = rng.standard_normal((count, 3)) * jitter

    out = late.copy()
    out[:, :3, :3] = error @ late[:, :3, :3]
    out[:, :3, 3] = late[:, :3, 3] + position_noise
    return out


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------

def _finite(value, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a finite number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return number


def _non_negative(value, name: str) -> float:
    number = _finite(value, name)
    if number < 0:
        raise ValueError(f"{name}: expected a non-negative value, got {value!r}")
    return number


def _vector3(value, name: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a finite (3,) vector in metres, got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: expected a finite (3,) vector in metres, got {value!r}")
    return v


def _rigid_stack(value, name: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected (4, 4) or (F, 4, 4) rigid matrices, got {type(value).__name__}") from None
    if m.shape[-2:] != (4, 4) or m.ndim not in (2, 3) or (m.ndim == 3 and m.shape[0] == 0):
        raise ValueError(f"{name}: expected (4, 4) or (F, 4, 4) rigid matrices, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name}: expected finite values")
    r = m[..., :3, :3]
    orthogonality = np.max(np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)))
    last = np.max(np.abs(m[..., 3, :] - (0.0, 0.0, 0.0, 1.0)))
    if orthogonality > RIGID_TOLERANCE or last > RIGID_TOLERANCE or np.any(np.linalg.det(r) < 0):
        raise ValueError(f"{name}: expected rigid matrices (rotation block orthonormal with det +1, last "
                         f"row 0 0 0 1), got |R^T R - I| = {orthogonality:.3g}, last-row error {last:.3g}")
    return m


def _times(times_ns, count: int) -> np.ndarray:
    t = np.asarray(times_ns)
    if t.dtype.kind not in "iu":
        raise ValueError(f"times_ns: expected int64 nanoseconds, got dtype {t.dtype}")
    if t.shape != (count,):
        raise ValueError(f"times_ns: expected shape ({count},) (one per pose), got {t.shape}")
    t = t.astype(np.int64)
    if count > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("times_ns: expected strictly increasing timestamps")
    return t


def _quaternion_array(quaternion, name: str) -> np.ndarray:
    try:
        q = np.asarray(quaternion, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected (..., 4) quaternions (w, x, y, z), got {quaternion!r}") from None
    if q.shape[-1:] != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"{name}: expected finite (..., 4) quaternions (w, x, y, z), got shape {q.shape}")
    return q


def _continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs so that each quaternion is on its predecessor's hemisphere."""
    out = q.copy()
    flips = np.sum(out[1:] * out[:-1], axis=1) < 0
    sign = np.cumprod(np.where(flips, -1.0, 1.0))
    out[1:] *= sign[:, None]
    return out


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b (the rotation b, then a), broadcast over (..., 4)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def _quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def _quaternion_mean(q: np.ndarray) -> np.ndarray:
    """The average rotation of unit quaternions (N, 4): the principal eigenvector of Σ q qᵀ
    (Markley, Cheng, Crassidis & Oshman 2007, "Averaging quaternions"); sign-independent."""
    values, vectors = np.linalg.eigh(q.T @ q)
    mean = vectors[:, np.argmax(values)]
    return mean if mean[0] >= 0 else -mean


def _rotation_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation matrices (..., 3, 3) of rotation vectors (..., 3) (axis · angle, rad)."""
    v = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1)
    half = 0.5 * angle
    # sin(θ/2)/θ, with its limit 1/2 near zero
    scale = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    q = np.concatenate([np.cos(half)[..., None], v * scale[..., None]], axis=-1)
    return rotation_from_quaternion(q)


def _rotvec_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3), angle in [0, π], of rotation matrices (..., 3, 3)."""
    q = quaternion_from_rotation(rotation)  # w >= 0
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return q[..., 1:] * scale[..., None]


def _interpolate_poses(poses: np.ndarray, times: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Poses at ``query`` times (float ns), clamped to the first and last pose."""
    count = poses.shape[0]
    if count == 1:
        return np.repeat(poses, len(query), axis=0)
    q = np.clip(query, times[0], times[-1])
    upper = np.clip(np.searchsorted(times, q, side="right"), 1, count - 1)
    lower = upper - 1
    fraction = (q - times[lower]) / (times[upper] - times[lower])
    quats = _continuous(quaternion_from_rotation(poses[:, :3, :3]))
    out = np.zeros((len(query), 4, 4))
    out[:, 3, 3] = 1.0
    out[:, :3, :3] = rotation_from_quaternion(slerp(quats[lower], quats[upper], fraction))
    out[:, :3, 3] = (1.0 - fraction)[:, None] * poses[lower, :3, 3] + fraction[:, None] * poses[upper, :3, 3]
    return out
