"""Scenarios of the synthetic world: who stands where, how they move, which cameras watch.

- ``paper-table1``: the paper's main experiment (§5). A standing subject 2.5 m from a depth camera
  on a tripod at 1.0 m that turns about its own centre around the pitch, yaw or roll axis by the
  sequence of Table 1 — hold 1 s, +A in 1 s, hold 1 s, −2A in 2 s, hold 1 s, +A in 1 s, hold 3 s
  (A = 10° in the paper; 10 s in all). The node believes the pose an HMD's inertial sensor gives
  (``believed_poses`` without position noise), as the paper measured the angles.
- ``face-to-face``: two headset users at a table, 1.5–2.5 m apart (drawn from the seed), both
  talking, each headset's camera watching the other, in a room with clutter along its walls.
- ``group``: three or four users around the table, each camera watching the others.

People are 1.55–1.90 m tall and, with MakeHuman bodies, of varied adult shapes, all drawn
from the seed. A scenario is built in memory (:func:`build_scenario`) and written by :func:`write_scenario`, one
recording per camera (:mod:`mutualmocap.io.recording`): the sensor model's depth, the pose the
node believes and the true one, every person's 15 ground-truth joints, and the ideal part-label
and person-id images. A headset camera does not see its own wearer (the body is not drawn in its
own headset's view: the camera sits inside the head's geometry).

>>> scenario = build_scenario("face-to-face", seconds=0.5, seed=1, frame_rate_hz=30.0)
>>> [node.node_id for node in scenario.nodes], len(scenario.performers), scenario.frame_count
(['headset1', 'headset2'], 2, 16)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..camera import Intrinsics, sensor_profile
from ..geometry import camera_pose, invert_rigid, rotation_y
from .analytic import Box, Scene, room_scene
from .capsule_body import CapsuleBody
from .headset import (apply_head_trace, believed_poses, camera_mount, load_head_trace,
                      world_from_hmd_from_motion)
from .mesh_renderer import STATIC_SCENE_ID, MeshRenderer
from .motion import Motion
from .procedural import conversation_motion
from .room import scene_boxes_mesh
from .sensor_noise import sensor_model

__all__ = ["SCENARIOS", "Performer", "Node", "Scenario", "build_scenario", "write_scenario",
           "table1_angles_rad"]

SCENARIOS = ("paper-table1", "face-to-face", "group")
MAX_SECONDS = 600.0


@dataclass
class Performer:
    """A person: ``person_id`` (1, 2, …; the object id in the renders), a body (CapsuleBody or a
    MakeHuman BodyModel) and the motion that drives it, already placed in the world."""

    person_id: int
    body: object
    motion: Motion


@dataclass
class Node:
    """A depth camera: on a tripod (``wearer`` None) or on the headset of person ``wearer``."""

    node_id: str
    sensor: str
    intrinsics: Intrinsics
    world_from_camera_true: np.ndarray      # (F, 4, 4)
    world_from_camera_believed: np.ndarray  # (F, 4, 4)
    wearer: int | None = None


@dataclass
class Scenario:
    name: str
    frame_rate_hz: float
    timestamps_ns: np.ndarray  # (F,) int64, from 0
    performers: list[Performer]
    nodes: list[Node]
    room: Scene
    parameters: dict = field(default_factory=dict)

    @property
    def frame_count(self) -> int:
        return int(self.timestamps_ns.shape[0])


def table1_angles_rad(times_s: np.ndarray, amplitude_deg: float = 10.0) -> np.ndarray:
    """The paper's Table 1 rotation at ``times_s`` (radians; counterclockwise positive), with the
    moves at constant speed; 0 after the 10 s sequence."""
    a = math.radians(amplitude_deg)
    # (start time, end time, angle at start, angle at end)
    pieces = [(0, 1, 0, 0), (1, 2, 0, a), (2, 3, a, a), (3, 5, a, -a), (5, 6, -a, -a),
              (6, 7, -a, 0), (7, 10, 0, 0)]
    t = np.asarray(times_s, dtype=np.float64)
    angle = np.zeros_like(t)
    for start, end, begin, finish in pieces:
        inside = (t >= start) & (t < end)
        angle[inside] = begin + (finish - begin) * (t[inside] - start) / (end - start)
    return angle


def build_scenario(name: str, *, seconds: float = 10.0, seed: int = 0, sensor: str = "xtion-pro-live",
                   frame_rate_hz: float | None = None, body_assets: str | Path | None = None,
                   mocap: str | Path | None = None, head_traces: str | Path | None = None,
                   head_trace_strength: float = 0.3, axis: str = "roll",
                   amplitude_deg: float = 10.0, translation_m: float = 0.0) -> Scenario:
    """The scenario ``name`` (see :data:`SCENARIOS`) over ``seconds``, at the sensor's frame rate
    unless ``frame_rate_hz`` is given.

    body_assets: a MakeHuman assets folder for real bodies (else capsule bodies, no files).
    mocap: a folder of CMU BVH clips; each person plays one (drawn from the seed), looped, in
        place (the root's horizontal travel removed) and turned to face the table, instead of
        the built-in conversation motion.
    head_traces: a folder of head-orientation traces (``*_quaternion.txt``, as in
        ../shared/data/headtraces/multiviewpoint360/); each headset's orientation is disturbed
        by one of them (``apply_head_trace``, mode "perturb", ``head_trace_strength``); in
        paper-table1 the tripod's head is.
    axis, amplitude_deg: paper-table1 only.
    translation_m: paper-table1 only (beyond the paper): the tripod's head also slides by
        Table 1's profile, ``translation_m`` sideways (+X) and half of it up (+Y) at the profile's
        peaks, as a hand-held or worn camera moves.
    """
    if name not in SCENARIOS:
        raise ValueError(f"scenario: expected one of {', '.join(SCENARIOS)}, got {name!r}")
    seconds = float(seconds)
    if not (math.isfinite(seconds) and 0 < seconds <= MAX_SECONDS):
        raise ValueError(f"seconds: expected a duration in (0, {MAX_SECONDS:g}] seconds, got {seconds}")
    profile = sensor_profile(sensor)
    if sensor not in _sensors_with_models():
        raise ValueError(f"sensor: expected a sensor with a noise model ({', '.join(_sensors_with_models())}), got {sensor!r}")
    rate = profile.fps if frame_rate_hz is None else float(frame_rate_hz)
    if not (math.isfinite(rate) and 0 < rate <= 1000):
        raise ValueError(f"frame_rate_hz: expected (0, 1000] frames per second, got {frame_rate_hz}")
    if axis not in ("pitch", "yaw", "roll"):
        raise ValueError(f"axis: expected 'pitch', 'yaw' or 'roll', got {axis!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
    amplitude_deg = float(amplitude_deg)
    if not (math.isfinite(amplitude_deg) and 0 <= amplitude_deg <= 90):
        raise ValueError(f"amplitude_deg: expected a rotation amplitude in [0, 90] degrees, got {amplitude_deg}")
    translation_m = float(translation_m)
    if not (math.isfinite(translation_m) and 0 <= translation_m <= 1):
        raise ValueError(f"translation_m: expected a distance in [0, 1] metres, got {translation_m}")
    rng = np.random.default_rng(seed)
    count = int(math.floor(seconds * rate + 1e-9)) + 1
    times_s = np.arange(count) / rate
    timestamps = np.round(times_s * 1e9).astype(np.int64)
    make_body = _body_factory(body_assets, np.random.default_rng((seed, 1)))
    clips = _load_clips(mocap, rate)
    traces = _load_traces(head_traces)
    pick = np.random.default_rng((seed, 2))

    def motion_for(default: Motion, facing: float, position) -> Motion:
        if not clips:
            return default.frames(0, count)
        clip = clips[int(pick.integers(len(clips)))]
        return _in_place(clip, count, facing, position)

    if name == "paper-table1":
        distance = 2.5
        height = float(rng.uniform(1.55, 1.90))
        motion = conversation_motion(max(seconds, 1.0), frame_rate_hz=rate, seed=seed, height_m=height,
                                     facing_rad=math.pi, position_m=(0.0, 0.0, distance),
                                     behaviours=("weight_shift", "gesturing", "nodding"))
        motion = motion_for(motion, math.pi, (0.0, 0.0, distance))
        performers = [Performer(1, make_body(motion, height), motion)]
        angles = table1_angles_rad(times_s, amplitude_deg)
        # at about the subject's middle, so that the level view (45° high at 2.5 m: ±1.04 m)
        # holds the head and the feet
        position = np.array([0.0, 1.0, 0.0])
        profile_shape = table1_angles_rad(times_s, 1.0) / math.radians(1.0)  # in [-1, 1]
        shifts = profile_shape[:, None] * (translation_m * np.array([1.0, 0.5, 0.0]))
        poses = np.stack([camera_pose(position + shift, **{f"{axis}_rad": float(a)})
                          for a, shift in zip(angles, shifts)])
        if traces:
            trace, start = _trace_window(traces, pick, timestamps, seconds)
            poses = apply_head_trace(poses, trace, timestamps, mode="perturb", strength=head_trace_strength,
                                     start_ns=start)
        # the pose the node believes: the paper's inertial sensor (late, noisy, gravity-corrected
        # in pitch and roll); no position sensing, as the paper's tripod (positions lag only)
        believed = believed_poses(poses, timestamps, seed=seed * 7919 + 101, position_noise_m=0.0)
        nodes = [Node("tripod", sensor, profile.intrinsics, poses, believed)]
        room = room_scene(distance, seed=seed)
        room = Scene().add(*room.boxes)  # the analytic person is replaced by the body
        parameters = {"axis": axis, "amplitude_deg": amplitude_deg, "translation_m": translation_m,
                      "distance_m": distance}
    else:
        users = 2 if name == "face-to-face" else int(rng.integers(3, 5))
        distance = float(rng.uniform(1.5, 2.5))
        # users on a circle around the table's centre, facing it
        radius = distance / 2 if users == 2 else distance / (2 * math.sin(math.pi / users))
        performers, nodes = [], []
        mount = camera_mount()
        for k in range(users):
            heading = 2 * math.pi * k / users  # around the circle, from -Z
            position = (radius * math.sin(heading), 0.0, -radius * math.cos(heading))
            # facing_rad turns +Z about +Y, so the forward is (sin f, 0, cos f); towards the
            # centre it is -position / radius
            facing = math.atan2(-position[0], -position[2])
            height = float(rng.uniform(1.55, 1.90))
            motion = motion_for(conversation_motion(max(seconds, 1.0), frame_rate_hz=rate,
                                                    seed=seed * 101 + k, height_m=height,
                                                    facing_rad=facing, position_m=position),
                                facing, position)
            person = k + 1
            performers.append(Performer(person, make_body(motion, height), motion))
            world_from_hmd = world_from_hmd_from_motion(motion)
            if traces:
                trace, start = _trace_window(traces, pick, timestamps, seconds)
                world_from_hmd = apply_head_trace(world_from_hmd, trace, timestamps, mode="perturb",
                                                  strength=head_trace_strength, start_ns=start)
            true = world_from_hmd @ mount
            # the tracking error is the HMD's; the camera's follows through the mount's lever arm
            believed = believed_poses(world_from_hmd, timestamps, seed=seed * 7919 + k) @ mount
            nodes.append(Node(f"headset{person}", sensor, profile.intrinsics, true, believed, wearer=person))
        room = Scene().add(
            Box([-4.0, 0.0, -4.0], [4.0, 2.8, 4.0], (205, 200, 190), inside=True),
            Box([-0.4, 0.0, -0.35], [0.4, 0.74, 0.35], (140, 100, 60)),  # the table between them
        )
        for _ in range(6):  # clutter along the walls: shelves, cabinets, boxes
            size = rng.uniform([0.3, 0.3, 0.3], [1.2, 2.0, 0.8])
            along = float(rng.uniform(-3.5, 3.5 - size[0]))
            wall = int(rng.integers(4))
            lo = ([along, 0.0, -4.0], [along, 0.0, 4.0 - size[2]], [-4.0, 0.0, along],
                  [4.0 - size[0], 0.0, along])[wall]
            room.add(Box(lo, np.array(lo) + size, tuple(int(c) for c in rng.integers(60, 230, 3))))
        parameters = {"users": users, "distance_m": distance}
    parameters.update({"seed": seed, "seconds": seconds, "frame_rate_hz": rate,
                       "body_assets": None if body_assets is None else str(body_assets),
                       "mocap": None if mocap is None else str(mocap),
                       "head_traces": None if head_traces is None else str(head_traces)})
    return Scenario(name, rate, timestamps, performers, nodes, room, parameters)


def write_scenario(scenario: Scenario, out_dir: str | Path, *, seed: int | None = None,
                   progress: Callable[[int, int], None] | None = None) -> list[Path]:
    """Renders every camera of ``scenario`` and writes one recording per camera into ``out_dir``
    (created; files ``<node_id>.mcap``). ``seed`` draws the sensor noise (None: the scenario's
    own seed). ``progress(done, total)`` is called after each frame. Returns the recordings'
    paths."""
    from ..io.recording import RecordingWriter  # I/O only here: the rest of the module does none

    if seed is None:
        seed = int(scenario.parameters.get("seed", 0))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    room_vertices, room_triangles = scene_boxes_mesh(scenario.room)
    total = scenario.frame_count * len(scenario.nodes)
    done = 0
    paths = []
    for node_index, node in enumerate(scenario.nodes):
        K = node.intrinsics
        renderer = MeshRenderer(K)
        model = sensor_model(node.sensor)
        path = out / f"{node.node_id}.mcap"
        metadata = {"scenario": scenario.name, "sensor": node.sensor, "seed": seed,
                    "wearer": node.wearer, "parameters": scenario.parameters,
                    "persons": [p.person_id for p in scenario.performers]}
        with RecordingWriter(path, K, node_id=node.node_id, metadata=metadata) as writer:
            for frame in range(scenario.frame_count):
                true_pose = node.world_from_camera_true[frame]
                camera_from_world = invert_rigid(true_pose)
                renderer.clear()
                renderer.draw(room_vertices, room_triangles, camera_from_mesh=camera_from_world,
                              object_id=STATIC_SCENE_ID)
                joints = {}
                for performer in scenario.performers:
                    joints[performer.person_id] = performer.body.tracker_joints(performer.motion, frame)
                    if performer.person_id == node.wearer:
                        continue
                    renderer.draw(performer.body.pose(performer.motion, frame), performer.body.faces,
                                  labels=performer.body.part_labels, camera_from_mesh=camera_from_world,
                                  object_id=performer.person_id, cull_back_faces=True)
                image = renderer.read()
                rng = np.random.default_rng((seed, node_index, frame))
                depth = model.apply(image.depth_m, K, rng)
                visible = {pid: _joints_seen(j, pid, camera_from_world, K, image.object_ids)
                           for pid, j in joints.items()}
                writer.write(int(scenario.timestamps_ns[frame]), depth,
                             node.world_from_camera_believed[frame], true_pose, joints,
                             labels=image.labels, object_ids=image.object_ids, joints_visible=visible)
                done += 1
                if progress is not None:
                    progress(done, total)
        paths.append(path)
    return paths


def _sensors_with_models() -> tuple[str, ...]:
    from .sensor_noise import SENSOR_MODELS

    return tuple(SENSOR_MODELS)


def _body_factory(body_assets, rng: np.random.Generator):
    """Bodies for the performers, ``make(motion, height_m)``: capsules on each motion's own
    skeleton, or MakeHuman bodies of that height and varied adult shapes (gender, age 25–60,
    muscle, weight, a little clothing and hair, sometimes a skirt) drawn from ``rng``, one per
    person."""
    if body_assets is None:
        return lambda motion, height_m: CapsuleBody(motion.skeleton)
    from .makehuman import BodyShape, load_makehuman

    load_makehuman(body_assets)  # a missing or bad folder fails here, before any shaping

    def make(motion, height_m):
        gender = float(rng.uniform())
        shape = BodyShape(gender=gender, age=float(rng.uniform(0.5, 0.7)),
                          muscle=float(rng.uniform(0.3, 0.7)), weight=float(rng.uniform(0.3, 0.7)),
                          height_m=height_m, clothing_m=float(rng.uniform(0.0, 0.012)),
                          hair_m=float(rng.uniform(0.0, 0.03)),
                          skirt=bool(gender < 0.5 and rng.uniform() < 0.4))
        return load_makehuman(body_assets, shape=shape)

    return make


def _load_clips(mocap, rate: float) -> list[Motion]:
    """Every BVH clip in the folder ``mocap``, at ``rate`` (none if ``mocap`` is None)."""
    if mocap is None:
        return []
    from .bvh import load_bvh  # file reading only here

    folder = Path(mocap)
    if not folder.is_dir():
        raise FileNotFoundError(f"mocap: expected a folder of BVH clips, {folder} is not a folder")
    paths = sorted(folder.glob("*.bvh"))
    if not paths:
        raise FileNotFoundError(f"mocap: expected BVH clips (*.bvh) in {folder}, found none")
    return [load_bvh(path, skip_reference_frame=True).resample(rate) for path in paths]


def _load_traces(head_traces) -> list:
    if head_traces is None:
        return []
    folder = Path(head_traces)
    if not folder.is_dir():
        raise FileNotFoundError(f"head_traces: expected a folder of head traces, {folder} is not a folder")
    paths = sorted(folder.glob("*_quaternion.txt"))
    if not paths:
        raise FileNotFoundError(f"head_traces: expected *_quaternion.txt traces in {folder}, found none")
    return [load_head_trace(path) for path in paths]


def _trace_window(traces: list, pick: np.random.Generator, timestamps: np.ndarray, seconds: float):
    """One of ``traces`` long enough for the scenario, and where in it to start (ns), drawn from
    ``pick``."""
    long_enough = [t for t in traces if t.duration_ns >= int(timestamps[-1])]
    if not long_enough:
        longest = max(t.duration_ns for t in traces) / 1e9
        raise ValueError(f"seconds: the head traces last at most {longest:.0f} s, expected seconds "
                         f"<= {longest:.0f} with head traces, got {seconds}")
    trace = long_enough[int(pick.integers(len(long_enough)))]
    return trace, int(pick.integers(0, max(1, trace.duration_ns - int(timestamps[-1]))))


def _in_place(clip: Motion, count: int, facing_rad: float, position) -> Motion:
    """``count`` frames of ``clip``, looped, with the root's horizontal travel removed, turned
    about the vertical so that its first frame faces ``facing_rad`` (0 = +Z), and standing at
    ``position`` (x, z; the clip's own height kept)."""
    index = np.arange(count) % clip.frame_count
    roots = clip.root_positions_m[index].copy()
    rotations = clip.local_rotations[index].copy()
    # the clip's first heading: the root's forward (+Z) axis on the floor
    forward = clip.local_rotations[0, 0] @ np.array([0.0, 0.0, 1.0])
    turn = rotation_y(facing_rad - math.atan2(forward[0], forward[2]))
    rotations[:, 0] = turn @ rotations[:, 0]
    roots[:, 0] = position[0]
    roots[:, 2] = position[2]
    return Motion(clip.skeleton, clip.frame_rate_hz, roots, rotations)


def _joints_seen(joints_in_world: np.ndarray, person_id: int, camera_from_world: np.ndarray,
                 intrinsics: Intrinsics, object_ids: np.ndarray) -> np.ndarray:
    """(15,) bool: the joint lies in front of the camera and projects onto a pixel of its own
    person (a joint inside the body is seen when that body is what the camera sees there)."""
    points = joints_in_world @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]
    seen = np.zeros(len(points), bool)
    ahead = points[:, 2] > 0.05
    if ahead.any():
        uv = np.rint(intrinsics.project(points[ahead])).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < intrinsics.width) & (uv[:, 1] >= 0) & (uv[:, 1] < intrinsics.height)
        hits = np.zeros(len(uv), bool)
        hits[inside] = object_ids[uv[inside, 1], uv[inside, 0]] == person_id
        seen[ahead] = hits
    return seen
