"""The ``mutualmocap`` command."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return 0
    try:
        return args.run(args)
    except (ValueError, TypeError, OSError) as exc:
        print(f"mutualmocap {args.command}: error: {exc}", file=sys.stderr)
        return 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mutualmocap",
        description="Mutual motion capture for face-to-face VR/AR: head-mounted RGB-D cameras "
        "that capture each other (Nakamura et al. 2017). Depth frames are re-rendered from a "
        "level virtual camera (coordinate transformation + mesh hole filling) before body tracking.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    commands = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")

    demo = commands.add_parser(
        "demo", help="the whole system on a synthetic face-to-face session (no data needed, about 30 s)",
        description="Synthesises two headset users talking across a table (built-in bodies and motion, "
        "or the real CMU motion and MakeHuman bodies with --mocap and --body-assets), runs both headsets' "
        "nodes under the paper's three conditions and the hub in this process, and writes to --out: "
        "report.html (pictures, errors, frame rates), one BVH per user, session.rrd (rerun), "
        "session.mmsess (mutualmocap replay), summary.json and recordings/. Prints a summary table.")
    demo.add_argument("--out", type=Path, default=Path("mutualmocap-demo"), help="output folder (default: %(default)s)")
    demo.add_argument("--seconds", type=float, default=6.0, help="length of the session, 1 to 60 s (default: %(default)s)")
    demo.add_argument("--frame-rate", type=float, default=30.0, help="frames per second per headset, 5 to 60 (default: %(default)s)")
    demo.add_argument("--seed", type=int, default=0, help="draws the people, the room and the noise (default: %(default)s)")
    demo.add_argument("--mocap", type=Path, help="a folder of CMU BVH clips, e.g. ../shared/data/mocap/cmu (default: built-in motion)")
    demo.add_argument("--body-assets", type=Path, help="the MakeHuman assets folder, e.g. ../shared/data/bodymodel/makehuman "
                      "(default: built-in capsule bodies)")
    demo.add_argument("--head-traces", default="auto", help="real head-orientation traces to shake the headsets with: "
                      "a folder, `auto` (../shared/data/headtraces/multiviewpoint360 when it is there, else the built-in "
                      "head motion; the default) or `none` (the built-in head motion)")
    demo.set_defaults(run=_demo)

    correct = commands.add_parser(
        "correct", help="correct one depth PNG to a level Base camera",
        description="Reads a 16-bit depth PNG, re-renders it from the Base camera (paper §3.2) "
        "and writes a 16-bit PNG in the same units. The camera pose is given by angles "
        "(--pitch/--yaw/--roll, degrees, and --height) or by --pose, a text file with the 4x4 "
        "world_from_camera matrix.")
    correct.add_argument("input", type=Path, help="16-bit depth PNG")
    correct.add_argument("--out", type=Path, required=True, help="corrected 16-bit depth PNG to write")
    correct.add_argument("--sensor", default="xtion-pro-live", help="sensor profile for the intrinsics (default: %(default)s)")
    correct.add_argument("--intrinsics", help="fx,fy,cx,cy in pixels instead of the sensor profile")
    correct.add_argument("--depth-scale", type=float, default=0.001, help="metres per PNG unit (default: %(default)s = mm; TUM: 0.0002)")
    correct.add_argument("--pitch", type=float, default=0.0, help="camera pitch, degrees")
    correct.add_argument("--yaw", type=float, default=0.0, help="camera yaw, degrees")
    correct.add_argument("--roll", type=float, default=0.0, help="camera roll, degrees")
    correct.add_argument("--height", type=float, default=1.6, help="camera height above the floor, metres (default: %(default)s)")
    correct.add_argument("--pose", type=Path, help="text file: 4x4 world_from_camera (overrides the angles)")
    correct.add_argument("--base", choices=("level", "world", "target"), default="level", help="base policy (default: %(default)s)")
    correct.add_argument("--base-pose", type=Path, help='text file: 4x4 world_from_base, for --base world')
    correct.add_argument("--target", help="x,y,z of the tracked partner in the world, metres, for --base target")
    correct.add_argument("--fill", choices=("mesh", "splat"), default="mesh", help="hole filling (default: %(default)s)")
    correct.add_argument("--threshold", type=float, default=0.10, help="mesh depth-difference threshold, metres (default: %(default)s)")
    correct.set_defaults(run=_correct)

    synth = commands.add_parser(
        "synth", help="render a synthetic scenario into recordings (one per camera)",
        description="Builds a scenario of the synthetic world (docs/synthetic-world.md) and writes "
        "one recording per depth camera into --out: the sensor model's depth, the pose the node "
        "believes and the true one, every person's 15 ground-truth joints, and ideal part-label "
        "and person-id images (docs/recording-format.md). Scenarios: paper-table1 (the paper's "
        "experiment: a tripod camera turning about --axis by Table 1's sequence), face-to-face "
        "(two headset users at a table), group (three or four).")
    synth.add_argument("scenario", help="paper-table1 | face-to-face | group")
    synth.add_argument("--out", type=Path, required=True, help="output folder for the recordings")
    synth.add_argument("--body-assets", type=Path, help="MakeHuman assets folder (default: file-free capsule bodies)")
    synth.add_argument("--mocap", type=Path, help="folder of CMU BVH clips for the people's motion, played in place "
                       "(default: built-in conversation motion)")
    synth.add_argument("--head-traces", type=Path, help="folder of head-orientation traces (*_quaternion.txt) that "
                       "disturb the headsets' orientation")
    synth.add_argument("--head-trace-strength", type=float, default=0.3,
                       help="fraction of the traces' deviation applied (default: %(default)s)")
    synth.add_argument("--sensor", default="xtion-pro-live", help="sensor profile with a noise model (default: %(default)s)")
    synth.add_argument("--seconds", type=float, default=10.0, help="duration (default: %(default)s)")
    synth.add_argument("--rate", type=float, help="frames per second (default: the sensor's)")
    synth.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    synth.add_argument("--axis", choices=("pitch", "yaw", "roll"), default="roll", help="paper-table1: rotation axis (default: %(default)s)")
    synth.add_argument("--amplitude", type=float, default=10.0, help="paper-table1: rotation amplitude, degrees (default: %(default)s, as the paper)")
    synth.set_defaults(run=_synth)

    train = commands.add_parser(
        "train", help="train the body tracker's model (body-part forest) on the synthetic world",
        description="Renders labelled depth images of people (MakeHuman bodies from --body-assets, "
        "CMU clips from --mocap except the held-out test clips, blends, random poses within joint "
        "limits, conversation motion, mirrored, every facing direction; the sensor's noise model; "
        "a level camera at 0.9-1.8 m, people 1.5-3.5 m away), trains the forest and learns the "
        "joint proposals (bandwidth, push-back, vertical offset), and writes the model file "
        "(docs/model-card.md). The shipped model is made by this command with the options the model "
        "card gives.")
    train.add_argument("--out", type=Path, required=True, help="the model file to write")
    train.add_argument("--mocap", type=Path, action="append", default=[],
                       help="folder of CMU BVH clips (repeatable; default: procedural poses only)")
    train.add_argument("--body-assets", type=Path, help="MakeHuman assets folder (default: capsule bodies only)")
    train.add_argument("--images", type=int, default=16000, help="training images (default: %(default)s)")
    train.add_argument("--validation-images", type=int, default=300,
                       help="images for learning the push-back (default: %(default)s)")
    train.add_argument("--seed", type=int, default=1, help="random seed (default: %(default)s)")
    train.add_argument("--trees", type=int, default=3, help="trees (default: %(default)s)")
    train.add_argument("--depth", type=int, default=20, help="maximum tree depth (default: %(default)s)")
    train.add_argument("--pixels", type=int, default=500, help="training pixels per image (default: %(default)s)")
    train.add_argument("--min-samples", type=int, default=60,
                       help="a node with fewer training pixels becomes a leaf (default: %(default)s)")
    train.add_argument("--features", type=int, default=100,
                       help="candidate offset pairs per node (default: %(default)s)")
    train.add_argument("--thresholds", type=int, default=10,
                       help="candidate thresholds per offset pair (default: %(default)s)")
    train.add_argument("--threads", type=int, default=2, help="training threads (default: %(default)s)")
    train.add_argument("--uniform-pixels", action="store_true",
                       help="draw each image's training pixels uniformly over the body, not evenly across "
                       "its parts (for comparison; the shipped model balances the parts)")
    train.add_argument("--augment-rotation", action="store_true",
                       help="cameras with any roll (±90°) and pitch (±60°) instead of a level camera: the "
                       "augmentation experiment's model, not the shipped one")
    train.add_argument("--sensor", default="xtion-pro-live", help="sensor profile with a noise model (default: %(default)s)")
    train.set_defaults(run=_train)

    run = commands.add_parser(
        "run", help="track every frame of a source with the node and write the skeletons in the world",
        description="Runs the per-headset node on each frame of --source (a recording such as `mutualmocap "
        "synth` writes, a TUM RGB-D sequence, a ROS bag, a RealSense recording or camera; docs/sources.md): "
        "the Base from the frame's pose (--pose), the condition's correction, the body tracker, the joints "
        "moved to the world. Writes one JSON line per frame to --out and prints a summary: people per frame, "
        "milliseconds per stage, frames/s, and, where the source holds true joints, the mean error of the "
        "supported joints.")
    _add_source_arguments(run)
    run.add_argument("--out", type=Path, required=True, help="the JSON-lines file to write")
    run.add_argument("--condition", choices=("naive", "transform", "transform+fill"), default="transform+fill",
                     help="the paper's condition (default: %(default)s)")
    run.add_argument("--fill-threshold", type=float, default=0.10,
                     help="transform+fill: the depth difference above which pixels are not meshed, metres "
                     "(default: %(default)s, as the paper)")
    run.add_argument("--model", type=Path, help="tracker model file (default: the shipped one)")
    run.set_defaults(run=_run)

    floor = commands.add_parser(
        "floor", help="find the floor in a source's frames: the camera's pitch, roll and height (mount calibration)",
        description="Finds the floor in every frame of --source (RANSAC, docs/sources.md) and prints the camera's "
        "pitch and roll against gravity and its height above the floor, the median over the frames where it was "
        "found. With the headset held level, these are the mount's pitch_down_deg and roll_deg (docs/mounting.md).")
    floor.add_argument("--source", required=True, help="a recording, TUM folder, bag or RealSense source (as `run`)")
    floor.add_argument("--frames", type=int, default=100, help="at most this many frames (default: %(default)s)")
    floor.set_defaults(run=_floor)

    export = commands.add_parser(
        "export", help="write a source in another format (TUM RGB-D)",
        description="Writes --source as a TUM RGB-D sequence folder (docs/sources.md): depth PNGs at 5000 units per "
        "metre, colour where the frames have it, depth.txt, rgb.txt, groundtruth.txt (for a synthetic recording the "
        "true camera poses, unless --believed-poses) and camera.txt (the intrinsics). The folder appears whole or "
        "not at all.")
    export.add_argument("--source", required=True, help="what to write: a recording, or any --source of `run`")
    export.add_argument("--format", choices=("tum",), default="tum", help="the format (default: %(default)s)")
    export.add_argument("--out", type=Path, required=True, help="the folder to create (new or empty)")
    export.add_argument("--believed-poses", action="store_true",
                        help="write the poses the node would believe (IMU-like), not the true ones")
    export.add_argument("--up", default="auto", help="for a TUM source: its world's up axis (default: %(default)s)")
    export.set_defaults(run=_export)

    evaluate = commands.add_parser(
        "eval", help="run an experiment: `eval paper` is the paper's §5 on the synthetic world",
        description="paper: the paper's experiment (§5). A standing subject, a tripod camera turned "
        "by Table 1's sequence about each axis, the node under the paper's three conditions (and the "
        "rotation-augmented model as a fourth, with --augmented-model); per body part (head, hands, "
        "feet) the frames whose Eq. 7 error exceeds 17 px (at 320 wide), the mean errors in pixels and "
        "millimetres, AP at 10 cm, paired t-tests, each condition's frames/s and the issue's targets; "
        "with a still, level camera as the reference and, beyond the paper, a real head trace, camera "
        "translation and two users face to face. Writes --out/results.json, PNG figures and a "
        "self-contained report.html (docs/paper-experiment.md).")
    evaluate.add_argument("experiment", choices=("paper",), help="the experiment")
    evaluate.add_argument("--out", type=Path, required=True, help="output folder")
    evaluate.add_argument("--body-assets", type=Path, help="MakeHuman assets folder (default: capsule bodies)")
    evaluate.add_argument("--mocap", type=Path, help="folder of CMU BVH clips for the subjects' motion")
    evaluate.add_argument("--head-traces", type=Path, help="folder of head traces (*_quaternion.txt): adds the "
                          "head-trace case (the still tripod shaken by a real head trace)")
    evaluate.add_argument("--axes", nargs="+", choices=("pitch", "yaw", "roll"),
                          help="rotation axes (default: pitch yaw roll; --quick: roll pitch)")
    evaluate.add_argument("--amplitudes", nargs="+", type=float,
                          help="Table 1 amplitudes in degrees (default: 10 30 60 90; --quick: 10 30)")
    evaluate.add_argument("--subjects", type=int, help="subjects (bodies and motions) per case (default: 3; --quick: 1)")
    evaluate.add_argument("--extensions", nargs="*", choices=("head-trace", "translation", "face-to-face"),
                          help="cases beyond the paper (default: all that the data allows; --quick: none; "
                          "give the flag alone for none)")
    evaluate.add_argument("--quick", action="store_true", help="roll and pitch at 10 and 30 degrees, one subject, "
                          "15 frames/s")
    evaluate.add_argument("--seed", type=int, default=0, help="first subject's seed (default: %(default)s)")
    evaluate.add_argument("--model", type=Path, help="tracker model file (default: the shipped one)")
    evaluate.add_argument("--augmented-model", type=Path, help="the rotation-augmented model, tracked on raw frames "
                          "as a fourth condition (models/body_tracker_augmented.mmtrack in the repository)")
    evaluate.set_defaults(run=_eval)

    hub = commands.add_parser(
        "hub", help="run the session hub (docs/protocol.md)",
        description="Runs the session hub: nodes publish to tcp://HOST:PORT, the hub publishes pongs and "
        "the fused state of everyone to tcp://HOST:PORT+1 at --rate. Prints a status line each second "
        "and a summary at the end (Ctrl-C or --seconds). Beyond loopback it listens only with --keys "
        "(CurveZMQ encryption and authentication).")
    hub.add_argument("--host", default="127.0.0.1", help="address to listen on (default: %(default)s; beyond "
                     "loopback only with --keys)")
    hub.add_argument("--port", type=int, default=5555, help="inbound port; the state goes out on PORT+1 (default: %(default)s)")
    hub.add_argument("--rate", type=float, default=60.0, help="state messages per second (default: %(default)s)")
    hub.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    hub.add_argument("--record", type=Path, help="write every message in and out to this session file (not overwritten)")
    hub.add_argument("--vmc", type=int, metavar="PORT", help="also send every person as VMC over OSC/UDP to "
                     "127.0.0.1: person k of each state to PORT+k (VSeeFace, EVMC4U; VMC's port is 39539)")
    hub.add_argument("--keys", type=Path, help="session keys folder (`mutualmocap keys`): CurveZMQ encryption, and "
                     "only nodes with the key get in; required to listen beyond loopback")
    hub.add_argument("--colocate", action="store_true", help="every headset tracks in a space of its own: place each "
                     "in the first headset's space from the headsets watching each other (docs/fusion.md)")
    hub.set_defaults(run=_hub)

    keys = commands.add_parser(
        "keys", help="make a session's keys (CurveZMQ) for the hub and its nodes",
        description="Writes a new session's keys into --out: the hub's key pair (hub.key, hub.key_secret) and "
        "the nodes' (node.key, node.key_secret). Give the folder to `mutualmocap hub --keys` and "
        "`mutualmocap node --keys`. Existing keys are never overwritten; secret files are readable by their "
        "owner only.")
    keys.add_argument("--out", type=Path, required=True, help="folder for the keys")
    keys.set_defaults(run=_keys)

    replay = commands.add_parser(
        "replay", help="summarise a session file, or send its node messages to a hub again",
        description="Reads a session file written by `mutualmocap hub --record` and prints what it holds: "
        "messages per node and kind, and its length. With --hub, sends its inbound messages (the nodes') "
        "to that hub again, at their recorded pace (--speed scales it).")
    replay.add_argument("session", type=Path, help="a session file")
    replay.add_argument("--hub", help="tcp://HOST:PORT of a hub to send the nodes' messages to")
    replay.add_argument("--speed", type=float, default=1.0, help="pace factor for --hub (default: %(default)s)")
    replay.add_argument("--bvh", type=Path, help="also write one BVH file per person of the hub's states into this "
                        "folder (docs/bvh.md)")
    replay.set_defaults(run=_replay)

    view = commands.add_parser(
        "view", help="show a session, a recording or a live hub in rerun, or save it as .rrd",
        description="Logs SOURCE to rerun (docs/view.md): a session file (`mutualmocap hub --record`: every "
        "person's fused skeleton and every headset), a recording (.mcap: its camera, raw and corrected depth, "
        "the people the node tracks and the true skeletons), or a running hub's published state "
        "(tcp://HOST:PORT+1, until --seconds or Ctrl-C). --save writes an .rrd file (`rerun FILE.rrd` opens it); "
        "--spawn opens a rerun viewer (it needs a display).")
    view.add_argument("source", help="a session file, a recording (.mcap) or tcp://HOST:PORT of a hub's outbound")
    view.add_argument("--save", type=Path, help="the .rrd file to write (not overwritten)")
    view.add_argument("--spawn", action="store_true", help="open a rerun viewer and stream to it")
    view.add_argument("--condition", choices=("naive", "transform", "transform+fill"), default="transform+fill",
                      help="for a recording: the node's correction (default: %(default)s)")
    view.add_argument("--seconds", type=float, help="for a hub: stop after this long (default: until Ctrl-C)")
    view.add_argument("--keys", type=Path, help="for a hub that uses keys: the session's keys folder")
    view.set_defaults(run=_view)

    node = commands.add_parser(
        "node", help="run a node on a source and send what it sees to a hub",
        description="Tracks every frame of --source with the node (docs/node.md, docs/sources.md) and sends the "
        "hub a hello, the headset pose (when the camera is worn: a recording's wearer, or --mount), the skeletons "
        "in the world and a clock ping each second; prints what the hub's state holds at the end.")
    _add_source_arguments(node)
    node.add_argument("--hub", default="tcp://127.0.0.1:5555", help="the hub's inbound endpoint (default: %(default)s)")
    node.add_argument("--condition", choices=("naive", "transform", "transform+fill"), default="transform+fill",
                      help="the correction (default: %(default)s)")
    node.add_argument("--realtime", action="store_true", help="pace the frames at the recording's times")
    node.add_argument("--keys", type=Path, help="the session's keys folder, when the hub uses keys")
    node.add_argument("--rrd", type=Path, help="also log this node's view to a rerun file: its camera, raw and "
                      "corrected depth, the people it tracks (docs/view.md; not overwritten)")
    node.add_argument("--spawn-viewer", action="store_true", help="also stream this node's view to a rerun viewer")
    node.set_defaults(run=_node)

    sensors = commands.add_parser("sensors", help="list the built-in sensor profiles")
    sensors.add_argument("--json", action="store_true", help="print JSON")
    sensors.set_defaults(run=_sensors)
    return parser


def _version() -> str:
    from . import __version__

    return __version__


def _floats(text: str, count: int, name: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name}: expected {count} comma-separated numbers, got {text!r}")
    return values


def _matrix_file(path: Path, name: str) -> np.ndarray:
    if not path.is_file():
        raise FileNotFoundError(f"{name}: no such file {str(path)!r}")
    try:
        matrix = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{name}: {str(path)!r} is not a 4x4 matrix of numbers ({exc})") from exc
    if matrix.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 matrix in {str(path)!r}, got shape {matrix.shape}")
    return matrix


def _correct(args) -> int:
    import mutualmocap as mm
    from .io import read_depth_png, write_depth_png

    profile = mm.sensor_profile(args.sensor)
    depth = read_depth_png(args.input, args.depth_scale)
    height, width = depth.shape
    if args.intrinsics:
        fx, fy, cx, cy = _floats(args.intrinsics, 4, "--intrinsics")
        K = mm.Intrinsics(fx, fy, cx, cy, width, height)
    else:
        K = profile.intrinsics
        if K.shape != depth.shape:
            K = K.scaled(width, height)
    if args.pose is not None:
        world_from_camera = mm.validate_rigid(_matrix_file(args.pose, "--pose"), "--pose")
    else:
        world_from_camera = mm.camera_pose((0.0, args.height, 0.0), pitch_rad=math.radians(args.pitch),
                                           yaw_rad=math.radians(args.yaw), roll_rad=math.radians(args.roll))
    if args.base == "world":
        if args.base_pose is None:
            raise ValueError("--base-pose: --base world needs the fixed Base pose file")
        world_from_base = mm.base_pose("world", world_from_camera, world_from_base=_matrix_file(args.base_pose, "--base-pose"))
    elif args.base == "target":
        if args.target is None:
            raise ValueError("--target: --base target needs the partner's position x,y,z")
        world_from_base = mm.base_pose("target", world_from_camera, target_in_world=_floats(args.target, 3, "--target"))
    else:
        world_from_base = mm.base_pose("level", world_from_camera)
    corrector = mm.DepthCorrector(K, fill=args.fill, fill_threshold_m=args.threshold)
    start = time.perf_counter()
    frame = corrector.correct(depth, world_from_camera, world_from_base)
    elapsed_ms = (time.perf_counter() - start) * 1e3
    write_depth_png(args.out, frame.depth_m, args.depth_scale)
    print(f"{args.input} -> {args.out}: {width}x{height}, fill={args.fill}, "
          f"{(depth > 0).mean():.1%} -> {(frame.depth_m > 0).mean():.1%} pixels with depth, {elapsed_ms:.2f} ms")
    return 0


def _sensors(args) -> int:
    import mutualmocap as mm

    rows = []
    for p in mm.SENSOR_PROFILES.values():
        h, v = p.intrinsics.fov_deg
        rows.append({"name": p.name, "description": p.description, "width": p.intrinsics.width,
                     "height": p.intrinsics.height, "fov_deg": [round(h, 1), round(v, 1)], "fps": p.fps,
                     "range_m": [p.min_range_m, p.max_range_m], "technology": p.technology})
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            print(f"{r['name']:<18} {r['width']}x{r['height']:<4} {r['fov_deg'][0]:>5.1f}x{r['fov_deg'][1]:<5.1f} deg "
                  f"{r['fps']:>4.0f} Hz {r['range_m'][0]}-{r['range_m'][1]} m  {r['technology']:<16} {r['description']}")
    return 0


def _synth(args) -> int:
    from .synth.scenarios import build_scenario, write_scenario

    if args.body_assets is not None and not args.body_assets.is_dir():
        raise FileNotFoundError(f"--body-assets: expected a MakeHuman assets folder, {args.body_assets} is not a folder")
    try:
        scenario = build_scenario(args.scenario, seconds=args.seconds, seed=args.seed, sensor=args.sensor,
                                  frame_rate_hz=args.rate, body_assets=args.body_assets, mocap=args.mocap,
                                  head_traces=args.head_traces, head_trace_strength=args.head_trace_strength,
                                  axis=args.axis, amplitude_deg=args.amplitude)
    except ValueError as error:  # name the flag, not the Python parameter
        raise ValueError(_flag_names(str(error), _SYNTH_FLAGS)) from None
    progress = _Progress(f"synth {args.scenario}")
    start = time.perf_counter()
    paths = write_scenario(scenario, args.out, seed=args.seed, progress=progress)
    progress.finish()
    elapsed = time.perf_counter() - start
    frames = scenario.frame_count * len(scenario.nodes)
    print(f"wrote {len(paths)} recordings, {frames} frames in {elapsed:.1f} s "
          f"({frames / elapsed:.0f} frames/s): " + ", ".join(str(p) for p in paths))
    # Recordings of an earlier run in the same folder stay (they are the user's); say so, so
    # that nobody mistakes them for this scenario's.
    written = {Path(p).resolve() for p in paths}
    others = sorted(p.name for p in Path(args.out).glob("*.mcap") if p.resolve() not in written)
    if others:
        print(f"note: --out also holds recordings this run did not write: {', '.join(others)}", file=sys.stderr)
    return 0


def _add_source_arguments(parser) -> None:
    from .sources import POSE_SOURCES, SOURCE_SYNTAX

    group = parser.add_argument_group("source (docs/sources.md)")
    group.add_argument("--source", required=True, help=f"where the frames come from: {SOURCE_SYNTAX}")
    group.add_argument("--pose", default="source", help=f"where each frame's pose comes from: {', '.join(POSE_SOURCES)} "
                       "(gravity from the depth image's floor) or a TUM trajectory file (default: %(default)s)")
    group.add_argument("--mount", type=Path, help="a mount file (TOML, docs/mounting.md): the poses are the "
                       "headset's, the camera sits at its hmd_from_camera")
    group.add_argument("--up", default="auto", help="TUM: the axis of its world that points up, e.g. +z, or auto "
                       "(found from the floor; default)")
    group.add_argument("--intrinsics", help="fx,fy,cx,cy,width,height of the depth camera, when the source does not "
                       "say them (or to override them)")
    group.add_argument("--depth-topic", help="ROS bag: the depth image topic (default: the only one)")
    group.add_argument("--pose-topic", help="ROS bag: a PoseStamped, TransformStamped or Odometry topic")
    group.add_argument("--imu-topic", help="ROS bag: a sensor_msgs/Imu topic (for --pose imu)")
    group.add_argument("--camera-info-topic", help="ROS bag: the depth camera's CameraInfo topic (default: found)")


def _open_posed_source(args):
    """The source of ``args`` with its pose source and mount: (PosedSource, hmd_from_camera or None)."""
    from .camera import Intrinsics
    from .sources import PosedSource, load_mount, open_source

    intrinsics = None
    if args.intrinsics is not None:
        parts = args.intrinsics.split(",")
        try:
            fx, fy, cx, cy, width, height = (float(v) for v in parts)
            intrinsics = Intrinsics(fx, fy, cx, cy, int(width), int(height))
        except ValueError as error:
            raise ValueError(f"--intrinsics: expected fx,fy,cx,cy,width,height, got {args.intrinsics!r} ({error})") from None
    source = open_source(args.source, up=args.up, depth_topic=args.depth_topic, pose_topic=args.pose_topic,
                         imu_topic=args.imu_topic, camera_info_topic=args.camera_info_topic, intrinsics=intrinsics)
    mount = load_mount(args.mount) if args.mount is not None else None
    return PosedSource(source, args.pose, hmd_from_camera=mount), mount


def _tracker_factor(intrinsics) -> int:
    """Frames wider than the tracker's 320 pixels by a whole factor are subsampled to it (the
    forest was trained at 320×240; docs/sources.md): that factor, or 1."""
    if intrinsics.width % 320 == 0 and intrinsics.height % 240 == 0:
        return max(intrinsics.width // 320, 1)
    return 1


def _run(args) -> int:
    import json

    import numpy as np

    from .io.atomic import atomic_file
    from .node import STAGES, Node
    from .skeleton import JOINTS
    from .sources import subsample, subsampled_intrinsics
    from .tracking import BodyTracker

    if not args.out.parent.is_dir() and str(args.out.parent):
        raise FileNotFoundError(f"--out: the folder {args.out.parent} does not exist")
    source, _ = _open_posed_source(args)
    factor = _tracker_factor(source.intrinsics)
    K = subsampled_intrinsics(source.intrinsics, factor)
    node = Node(K, condition=args.condition, fill_threshold_m=args.fill_threshold, tracker=BodyTracker(args.model))
    torso = JOINTS.index("torso")
    timings = {stage: [] for stage in STAGES + ("total",)}
    people_seen, errors = [], []
    progress = _Progress(f"run {args.condition}")
    try:
        with source, atomic_file(args.out, "w") as out:
            for frame in source.frames():
                progress(frame.index + 1, len(source))
                if frame.world_from_camera is None:
                    continue  # counted in source.stats
                depth, _ = subsample(frame.depth_m, source.intrinsics, factor)
                result = node.process(depth, frame.world_from_camera, frame.timestamp_ns)
                for stage, ms in result.timings_ms.items():
                    timings[stage].append(ms)
                people_seen.append(len(result.people))
                truths = list(frame.joints_in_world.items())
                for person in result.people:
                    if truths:  # the true person nearest by the torso, its visible joints
                        pid, truth = min(truths, key=lambda t: np.linalg.norm(t[1][torso] - person.joints_in_world[torso]))
                        use = person.supported & frame.joints_visible.get(pid, np.ones(len(JOINTS), bool))
                        errors.extend(np.linalg.norm(person.joints_in_world[use] - truth[use], axis=1))
                out.write(json.dumps({
                    "index": frame.index, "timestamp_ns": result.timestamp_ns,
                    "people": [{"track_id": p.track_id, "joints_in_world": np.round(p.joints_in_world, 5).tolist(),
                                "confidence": np.round(p.confidence, 4).tolist(),
                                "supported": p.supported.tolist()} for p in result.people],
                    "timings_ms": {k: round(v, 4) for k, v in result.timings_ms.items()}}) + "\n")
    finally:
        progress.finish()
    frames = len(people_seen)
    skipped = source.stats["without_pose"]
    note = f" ({skipped} frames without a pose skipped)" if skipped else ""
    if frames == 0:
        print(f"wrote {args.out}: no frame was tracked{note}")
        return 0
    mean = {stage: float(np.mean(v)) for stage, v in timings.items()}
    print(f"wrote {args.out}: {frames} frames{note}, condition {args.condition}, "
          f"{np.mean(people_seen):.2f} people per frame")
    print("ms per frame: " + ", ".join(f"{stage} {mean[stage]:.2f}" for stage in STAGES)
          + f"; total {mean['total']:.2f} ({1e3 / mean['total']:.0f} frames/s)")
    if errors:
        print(f"mean error of the supported joints against the true ones: {np.mean(errors) * 1e3:.0f} mm "
              f"({len(errors)} joints)")
    return 0


def _floor(args) -> int:
    from .geometry import camera_angles
    from .sources import find_floor, open_source, world_from_camera_on_floor

    if args.frames < 1:
        raise ValueError(f"--frames: expected at least 1, got {args.frames}")
    source = open_source(args.source, up="+y")
    found = []
    seen = 0
    with source:
        for frame in source.frames():
            seen += 1
            floor = find_floor(frame.depth_m, source.intrinsics)
            if floor is not None:
                pitch, _, roll = camera_angles(world_from_camera_on_floor(floor))
                found.append((math.degrees(pitch), math.degrees(roll), floor.height_m))
            if seen >= args.frames:
                break
    if not found:
        print(f"{args.source}: no floor found in {seen} frames (point the camera so that the floor fills a fifth of the view)")
        return 1
    pitch, roll, height = np.median(np.array(found), axis=0)
    spread = np.percentile(np.array(found), [10, 90], axis=0)
    print(f"{args.source}: the floor in {len(found)} of {seen} frames; the camera is pitched {pitch:+.2f}° "
          f"(down is +), rolled {roll:+.2f}°, {height:.3f} m above the floor "
          f"(10-90 %: pitch {spread[0, 0]:+.2f}..{spread[1, 0]:+.2f}°, roll {spread[0, 1]:+.2f}..{spread[1, 1]:+.2f}°)")
    return 0


def _export(args) -> int:
    from .sources import open_source, write_tum

    source = open_source(args.source, up=args.up)
    progress = _Progress("export tum")
    try:
        with source:
            out = write_tum(source, args.out, true_poses=not args.believed_poses, progress=progress)
    finally:
        progress.finish()
    print(f"wrote {out}: {len(source)} frames as a TUM RGB-D sequence")
    return 0


def _eval(args) -> int:
    from .paper_experiment import EXTENSIONS, PAPER_JOINTS, run_paper_experiment

    for name in ("body_assets", "mocap", "head_traces"):
        folder = getattr(args, name)
        if folder is not None and not folder.is_dir():
            raise FileNotFoundError(f"--{name.replace('_', '-')}: expected a folder, {folder} is not a folder")
    for name in ("model", "augmented_model"):
        path = getattr(args, name)
        if path is not None and not path.is_file():
            raise FileNotFoundError(f"--{name.replace('_', '-')}: expected a model file, {path} is not a file")
    if args.seed < 0:
        raise ValueError(f"--seed: expected a non-negative integer, got {args.seed}")
    progress = _Progress("eval paper", unit="runs")
    start = time.perf_counter()
    try:
        results = run_paper_experiment(args.out, body_assets=args.body_assets, mocap=args.mocap,
                                       head_traces=args.head_traces, axes=args.axes, amplitudes=args.amplitudes,
                                       subjects=args.subjects, extensions=args.extensions, quick=args.quick,
                                       seed=args.seed, tracker_model=args.model,
                                       augmented_model=args.augmented_model, progress=progress)
    except ValueError as error:
        raise ValueError(_flag_names(str(error), {"axes": "--axes", "amplitudes": "--amplitudes",
                                                  "subjects": "--subjects", "extensions": "--extensions",
                                                  "head_traces": "--head-traces"})) from None
    finally:
        progress.finish()
    conditions = results["protocol"]["conditions"]
    print(f"wrote {args.out / 'results.json'} and {args.out / results['report']} in "
          f"{time.perf_counter() - start:.0f} s; frames over {results['protocol']['threshold_px']:g} px, "
          + " -> ".join(conditions) + ":")
    cells = [("level", results["level"])]
    cells += [(f"{axis} {a}°", cell) for axis, by in results["axes"].items() for a, cell in by.items()]
    cells += [(name, results["extensions"][name]) for name in EXTENSIONS if name in results["extensions"]]
    for name, cell in cells:
        parts = [f"{joint} " + " -> ".join(str(cell[c][joint]["frames_over_threshold"]) for c in conditions)
                 for joint in PAPER_JOINTS]
        print(f"  {name}: " + "; ".join(parts))
    print("frames/s: " + ", ".join(f"{c} {results['conditions'][c]['fps']}" for c in conditions))
    targets = results["targets"]
    cuts = [e for by in targets["over_threshold_cut"].values() for j in by.values() for e in j.values()]
    ratios = [e for by in targets["error_ratio"].values() for e in by.values()]
    print(f"targets: frames over cut >= 90%: {sum(e['met'] for e in cuts)}/{len(cuts)} "
          f"(of what the rotation added: {sum(e['met_on_excess'] for e in cuts)}/{len(cuts)}); "
          f"3-D error within 15% of level: {sum(e['met'] for e in ratios)}/{len(ratios)}; "
          f"transform+fill at {targets['fps_ratio']['value']:.0%} of naive's frames/s "
          f"({'met' if targets['fps_ratio']['met'] else 'not met'}); node {targets['node_fps']['value']} frames/s "
          f"({'met' if targets['node_fps']['met'] else 'not met'})")
    return 0


def _hub_endpoints(host: str, port: int, flag: str, keys) -> tuple[str, str]:
    if host not in ("127.0.0.1", "localhost", "::1") and keys is None:
        raise ValueError(f"{flag}: expected a loopback address (127.0.0.1) without --keys: listening beyond it "
                         f"is encrypted and authenticated, so it needs the session's keys (`mutualmocap keys`); "
                         f"got {host!r}")
    if not 1 <= port <= 65534:
        raise ValueError(f"--port: expected a port in [1, 65534] (PORT+1 is used too), got {port}")
    return f"tcp://{host}:{port}", f"tcp://{host}:{port + 1}"


def _hub(args) -> int:
    import gc
    import threading

    from .session.hub import Hub

    inbound, outbound = _hub_endpoints(args.host, args.port, "--host", args.keys)
    if args.keys is not None and not args.keys.is_dir():
        raise FileNotFoundError(f"--keys: expected a folder of session keys, {args.keys} is not a folder")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise ValueError(f"--seconds: expected a positive duration, got {args.seconds}")
    if args.record is not None and args.record.exists():
        raise FileExistsError(f"--record: expected a new file, {args.record} exists (it is never overwritten)")
    sinks = []
    if args.vmc is not None:
        from .session.vmc import VmcSink

        try:
            sinks.append(VmcSink("127.0.0.1", args.vmc))
        except ValueError as error:
            raise ValueError(_flag_names(str(error), {"base_port": "--vmc"})) from None
    try:
        hub = Hub(inbound, outbound, rate_hz=args.rate, record=args.record, keys=args.keys, sinks=sinks,
                  colocate=args.colocate)
    except Exception as error:  # zmq.ZMQError: the port is taken
        if type(error).__name__ == "ZMQError":
            raise OSError(f"--port: could not listen on {inbound} and {outbound}: {error}") from None
        raise
    # This process is the hub: everything alive now (modules, NumPy, ZeroMQ) is moved out of
    # the garbage collector's reach. A full collection over it took ~20 ms, the hub's slowest
    # ticks (docs/protocol.md, "Load"); what the session allocates from here on is collected.
    gc.collect()
    gc.freeze()
    thread = threading.Thread(target=hub.run, daemon=True)
    thread.start()
    print(f"hub: nodes publish to {hub.inbound_endpoint}; state at {args.rate:g}/s on {hub.outbound_endpoint}"
          + ("; CurveZMQ with the keys in " + str(args.keys) if args.keys else "; loopback, no keys"), flush=True)
    start = time.monotonic()
    try:
        while args.seconds is None or time.monotonic() - start < args.seconds:
            time.sleep(min(1.0, max(0.0, (args.seconds or 1.0) - (time.monotonic() - start))))
            state = hub.last_state
            people = "no state yet" if state is None else f"{len(state.people)} people in the state"
            refused = ", ".join(f"{k} {v}" for k, v in sorted(hub.refused.items())) or "none"
            placement = ""
            if hub.colocator is not None:
                placed = [f"{n} (rms {f['rms_m'] * 100:.1f} cm)" for n, f in sorted(hub.colocator.fits.items())]
                space = f"{hub.colocator.reference}'s" if hub.colocator.reference else "the first headset's, none yet"
                placement = f", session space: {space}, placed: " + (", ".join(placed) or "none yet")
            print(f"hub: {len(hub.nodes)} nodes, {people}, {hub.states_sent} states sent, refused: {refused}{placement}",
                  flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        hub.stop()
        thread.join(timeout=5)
        hub.close()
        for sink in sinks:
            sink.close()
    late = (f"sent {hub.lateness_ms(50):.2f} ms after the tick (p50), {hub.lateness_ms(99):.2f} ms (p99)"
            if hub.lateness_ns else "no state sent")
    skipped = f" ({hub.skipped_ticks} ticks skipped after stalls)" if hub.skipped_ticks else ""
    print(f"hub: stopped after {time.monotonic() - start:.1f} s, {hub.states_sent} states {late}{skipped}, nodes: "
          f"{', '.join(sorted(hub.nodes)) or 'none'}")
    return 0


def _keys(args) -> int:
    from .session.security import make_keys

    written = make_keys(args.out)
    print(f"wrote {len(written)} key files to {args.out}: " + ", ".join(p.name for p in written)
          + ". Give the folder to the hub and to every node of the session; keep the *_secret files private.")
    return 0


def _replay(args) -> int:
    from collections import Counter

    from .io.bvh_writer import write_session_bvh
    from .session.protocol import ProtocolError, decode
    from .session.recorder import INBOUND, read_session

    if not args.session.is_file():
        raise FileNotFoundError(f"session: expected a session file, {args.session} is not a file")
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise ValueError(f"--speed: expected a positive pace factor, got {args.speed}")
    client = None
    if args.hub is not None:
        import zmq

        if not args.hub.startswith("tcp://"):
            raise ValueError(f"--hub: expected tcp://HOST:PORT, got {args.hub!r}")
        client = zmq.Context.instance().socket(zmq.PUB)
        client.setsockopt(zmq.LINGER, 1000)
        client.connect(args.hub)
        time.sleep(0.3)  # PUB/SUB: let the link come up before the first message
    kinds: Counter = Counter()
    first = last = None
    states = []  # (state_t_ns, {person: (user, joints)}) for --bvh
    start = time.monotonic_ns()
    try:
        for t_ns, direction, data in read_session(args.session):
            first = t_ns if first is None else first
            last = t_ns
            try:
                message = decode(data)
                kinds[(message.node, type(message).__name__, "in" if direction == INBOUND else "out")] += 1
                if args.bvh is not None and type(message).__name__ == "SessionState":
                    states.append((message.state_t_ns, {p.person: (p.user, p.joints) for p in message.people}))
            except ProtocolError:
                kinds[("?", "malformed", "in" if direction == INBOUND else "out")] += 1
            if client is not None and direction == INBOUND:
                delay = (t_ns - first) / args.speed - (time.monotonic_ns() - start)
                if delay > 0:
                    time.sleep(delay * 1e-9)
                client.send(data)
    finally:
        if client is not None:
            client.close()
    total = sum(kinds.values())
    length = 0.0 if first is None else (last - first) * 1e-9
    print(f"{args.session}: {total} messages over {length:.1f} s" + (f", the nodes' sent to {args.hub}" if client else ""))
    for (node, kind, direction), count in sorted(kinds.items()):
        print(f"  {direction:3s} {node:16s} {kind:14s} {count}")
    if args.bvh is not None:
        if len(states) < 2:
            raise ValueError(f"--bvh: expected a session with at least two states, this one has {len(states)}")
        for path in write_session_bvh(states, args.bvh):
            print(f"wrote {path}")
    return 0


def _view(args) -> int:
    from .session.view import RerunView, view_hub, view_recording, view_session

    if args.save is None and not args.spawn:
        raise ValueError("view: expected --save FILE.rrd, --spawn or both")
    if args.save is not None and args.save.exists():
        raise FileExistsError(f"--save: {args.save} exists; choose another name (a view is never overwritten)")
    live = args.source.startswith("tcp://")
    if not live and not Path(args.source).is_file():
        raise FileNotFoundError(f"source: expected a session file, a recording or tcp://HOST:PORT, "
                                f"{args.source} is not a file")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise ValueError(f"--seconds: expected a positive duration, got {args.seconds}")
    if args.keys is not None and not args.keys.is_dir():
        raise FileNotFoundError(f"--keys: expected a folder of session keys, {args.keys} is not a folder")
    is_session = False
    if not live:
        from .session.recorder import MAGIC

        with open(args.source, "rb") as f:
            is_session = f.read(len(MAGIC)) == MAGIC
    view = RerunView(save=args.save, spawn=args.spawn)
    progress = _Progress("view")
    try:
        if live:
            counts = view_hub(args.source, view, args.seconds, args.keys)
        elif is_session:
            counts = view_session(args.source, view)
        else:
            counts = view_recording(args.source, view, args.condition, progress)
    except BaseException:
        progress.finish()
        view.abort()
        raise
    progress.finish()
    saved = view.close()
    print(f"{args.source}: " + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in counts.items())
          + (f"; wrote {saved} (open it with `rerun {saved}`)" if saved else ""))
    return 0


def _node(args) -> int:
    from .geometry import invert_rigid
    from .node import Node
    from .session.hub import NodeClient
    from .sources import subsample, subsampled_intrinsics
    from .synth.headset import camera_mount

    host, _, port = args.hub.removeprefix("tcp://").rpartition(":")
    if not args.hub.startswith("tcp://") or not port.isdigit():
        raise ValueError(f"--hub: expected tcp://HOST:PORT, got {args.hub!r}")
    if args.keys is not None and not args.keys.is_dir():
        raise FileNotFoundError(f"--keys: expected a folder of session keys, {args.keys} is not a folder")
    inbound, outbound = f"tcp://{host}:{port}", f"tcp://{host}:{int(port) + 1}"
    if args.rrd is not None and args.rrd.exists():
        raise FileExistsError(f"--rrd: {args.rrd} exists; choose another name (a view is never overwritten)")
    source, mount = _open_posed_source(args)
    metadata = getattr(source.source, "metadata", {})
    view = None
    if args.rrd is not None or args.spawn_viewer:
        from .session.view import RerunView, log_node_frame

        view = RerunView(save=args.rrd, spawn=args.spawn_viewer, application_id=f"mutualmocap node {source.node_id}")
    # a worn camera: a synthetic recording's wearer (its headset's mount is the synthetic one), or --mount
    worn = mount is not None or metadata.get("wearer") is not None
    camera_from_hmd = invert_rigid(mount if mount is not None else camera_mount())
    client = NodeClient(source.node_id, inbound, outbound, has_headset=worn,
                        sensor=str(metadata.get("sensor", "")), software=f"mutualmocap {_version()}", keys=args.keys)
    factor = _tracker_factor(source.intrinsics)
    K = subsampled_intrinsics(source.intrinsics, factor)
    node = Node(K, condition=args.condition)
    progress = _Progress(f"node {source.node_id}")
    frames = sent = 0
    start = time.monotonic_ns()
    first_ns = None
    last_ping = 0
    try:
        time.sleep(0.3)  # PUB/SUB: the first messages after connecting are lost until the link is up
        client.hello()
        with source:
            for frame in source.frames():
                progress(frame.index + 1, len(source))
                if frame.world_from_camera is None:
                    continue
                if first_ns is None:
                    first_ns = frame.timestamp_ns
                if args.realtime:
                    delay = (frame.timestamp_ns - first_ns) - (time.monotonic_ns() - start)
                    if delay > 0:
                        time.sleep(delay * 1e-9)
                now = time.monotonic_ns()
                if now - last_ping > 1_000_000_000:
                    client.ping()
                    last_ping = now
                depth, _ = subsample(frame.depth_m, source.intrinsics, factor)
                result = node.process(depth, frame.world_from_camera, frame.timestamp_ns)
                if worn:
                    client.send_pose(frame.world_from_camera @ camera_from_hmd, now)
                client.send_skeletons(result.people, now)
                sent += len(result.people)
                if view is not None:
                    log_node_frame(view, source.node_id, K, frame.timestamp_ns, frame.world_from_camera, depth, result)
                client.poll(0)
                frames += 1
        client.poll(300)
    except BaseException:
        if view is not None:
            view.abort()
            view = None
        raise
    finally:
        progress.finish()
        client.close()
        if view is not None:
            view.close()
    state = client.state
    offset = client.clock.offset_ns
    skipped = source.stats["without_pose"]
    print(f"node {source.node_id}: {frames} frames" + (f" ({skipped} without a pose skipped)" if skipped else "")
          + f", {sent} skeletons sent to {inbound}; clock offset "
          + (f"{offset / 1e6:.3f} ms (within {client.clock.delay_ns / 2e6:.3f})" if offset is not None else "unknown")
          + "; last state: " + ("none received" if state is None else
                                f"{len(state.people)} people ({', '.join(p.user or 'no headset' for p in state.people)})"))
    return 0


def _train(args) -> int:
    from .tracking.labelled_images import CameraRange
    from .tracking.training import ForestSettings, train_model

    for folder in args.mocap:
        if not folder.is_dir():
            raise FileNotFoundError(f"--mocap: expected a folder of BVH clips, {folder} is not a folder")
    if args.body_assets is not None and not args.body_assets.is_dir():
        raise FileNotFoundError(f"--body-assets: expected a MakeHuman assets folder, {args.body_assets} is not a folder")
    for name in ("images", "validation_images", "trees", "depth", "pixels", "min_samples", "features", "thresholds"):
        value = getattr(args, name)
        if value < 1:
            raise ValueError(f"--{name.replace('_', '-')}: expected a positive count, got {value}")
    if not 1 <= args.threads <= 64:
        raise ValueError(f"--threads: expected 1 ... 64, got {args.threads}")
    if args.seed < 0:
        raise ValueError(f"--seed: expected a non-negative integer, got {args.seed}")
    if not args.out.parent.is_dir() and str(args.out.parent):
        raise FileNotFoundError(f"--out: the folder {args.out.parent} does not exist")
    cameras = CameraRange(pitch_deg=60.0, roll_deg=90.0) if args.augment_rotation else CameraRange()
    settings = ForestSettings(trees=args.trees, max_depth=args.depth, pixels_per_image=args.pixels,
                              candidate_features=args.features, candidate_thresholds=args.thresholds,
                              min_samples=args.min_samples, balance_classes=not args.uniform_pixels)
    bars: dict[str, _Progress] = {}

    def progress(stage: str, done: int, total: int) -> None:
        if stage not in bars:
            for bar in bars.values():
                bar.finish()
            bars.clear()
            bars[stage] = _Progress(stage, unit="images")
        bars[stage](done, total)

    def log(line: str) -> None:
        for bar in bars.values():
            bar.finish()
        bars.clear()
        print(line, file=sys.stderr, flush=True)

    checkpoint = args.out.with_name(args.out.name + ".forest")  # removed once the model is written
    model = train_model(mocap_dirs=args.mocap, body_assets=args.body_assets, images=args.images, seed=args.seed,
                        settings=settings, cameras=cameras, sensor=args.sensor, threads=args.threads,
                        validation_images=args.validation_images, progress=progress, log=log,
                        checkpoint=checkpoint)
    if args.augment_rotation:
        model.training["augment_rotation"] = True
    for bar in bars.values():
        bar.finish()
    model.save(args.out)
    checkpoint.unlink(missing_ok=True)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.1f} MB, {model.forest.node_count} nodes) "
          f"in {model.training['seconds']:.0f} s")
    return 0


_SYNTH_FLAGS = {"frame_rate_hz": "--rate", "seconds": "--seconds", "amplitude_deg": "--amplitude",
                "seed": "--seed", "strength": "--head-trace-strength", "sensor": "--sensor", "axis": "--axis",
                "scenario": "scenario"}


def _flag_names(message: str, flags: dict[str, str]) -> str:
    """``message`` with a leading ``parameter:`` replaced by its command-line flag."""
    name, colon, rest = message.partition(":")
    return flags[name] + colon + rest if colon and name in flags else message


class _Progress:
    """A one-line progress bar on stderr (only when it is a terminal, at most 10 updates/s)."""

    def __init__(self, label: str, unit: str = "frames"):
        self.label = label
        self.unit = unit
        self.start = time.perf_counter()
        self.shown = 0.0
        self.live = sys.stderr.isatty()

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if not self.live or (now - self.shown < 0.1 and done < total):
            return
        self.shown = now
        rate = done / max(now - self.start, 1e-9)
        if total <= 0:  # a live source: no end to show
            print(f"\r{self.label}: {done} {self.unit}, {rate:.0f} {self.unit}/s ", end="", file=sys.stderr, flush=True)
            return
        width = 30
        filled = min(width, int(width * done / total))
        left = max(total - done, 0) / rate if rate > 0 else 0.0
        print(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total} "
              f"{rate:.0f} {self.unit}/s, {left:.0f} s left ", end="", file=sys.stderr, flush=True)

    def finish(self) -> None:
        if self.live:
            print(file=sys.stderr)


def _demo(args) -> int:
    from .demo import format_summary, run_demo

    if args.seed < 0:
        raise ValueError(f"--seed: expected a non-negative integer, got {args.seed}")
    bars: dict[str, _Progress] = {}
    labels = {"render": "rendering both headsets", "track": "nodes and hub", "report": "writing the report"}

    def progress(stage: str, done: int, total: int) -> None:
        if stage not in bars:
            for bar in bars.values():
                bar.finish()
            bars.clear()
            bars[stage] = _Progress(labels[stage], unit="steps" if stage == "report" else "frames")
        bars[stage](done, total)

    head_traces = None if args.head_traces == "none" else Path(args.head_traces)
    if args.head_traces == "auto":
        shared = Path("..") / "shared" / "data" / "headtraces" / "multiviewpoint360"
        head_traces = shared if shared.is_dir() else None
    print("head motion: " + (f"real head traces from {head_traces}" if head_traces is not None
                             else "built-in (the conversation motion's own head)"), flush=True)
    start = time.perf_counter()
    try:
        summary = run_demo(args.out, seconds=args.seconds, frame_rate_hz=args.frame_rate, seed=args.seed,
                           mocap=args.mocap, body_assets=args.body_assets, head_traces=head_traces,
                           progress=progress)
    finally:
        for bar in bars.values():
            bar.finish()
    print(format_summary(summary))
    print(f"wrote {args.out}/: " + ", ".join(summary["outputs"]) + f" in {time.perf_counter() - start:.0f} s; "
          f"open {args.out / 'report.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
