"""The BVH loader: forward kinematics on hand-written files, units and axes, malformed files
(each with its line number), fuzzing, and the real CMU clips in ../shared/data/mocap/."""

import doctest
import math
import random
import re
import time
from pathlib import Path

import numpy as np
import pytest

import mutualmocap.synth.bvh as bvh_module
from mutualmocap.geometry import rotation_x, rotation_y, rotation_z
from mutualmocap.skeleton import BONES, JOINT_INDEX
from mutualmocap.synth.bvh import CMU_UNIT_M, MAX_JOINTS, BvhError, load_bvh, parse_bvh
from mutualmocap.synth.motion import Motion

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
MOCAP = DATA / "mocap"
needs_data = pytest.mark.skipif(not MOCAP.is_dir(),
                                reason=f"the shared mocap data is absent ({MOCAP} not found)")


def chain(root_channels="Xposition Yposition Zposition Zrotation Yrotation Xrotation",
          b_channels="Zrotation Yrotation Xrotation", c_channels="Zrotation Yrotation Xrotation",
          frames=("1 2 3 90 0 0 0 0 0 0 0 0",), frame_time="0.0333333"):
    """A 3-joint chain a → b → c along +Y, one unit apart, with an end site +Z of c."""
    count = lambda channels: len(channels.split())  # noqa: E731
    return "\n".join([
        "HIERARCHY",
        "ROOT a",
        "{",
        "  OFFSET 0 0 0",
        f"  CHANNELS {count(root_channels)} {root_channels}",
        "  JOINT b",
        "  {",
        "    OFFSET 0 1 0",
        f"    CHANNELS {count(b_channels)} {b_channels}",
        "    JOINT c",
        "    {",
        "      OFFSET 0 1 0",
        f"      CHANNELS {count(c_channels)} {c_channels}",
        "      End Site",
        "      {",
        "        OFFSET 0 0 1",
        "      }",
        "    }",
        "  }",
        "}",
        "MOTION",
        f"Frames: {len(frames)}",
        f"Frame Time: {frame_time}",
        *frames,
    ]) + "\n"


# ---------------------------------------------------------------- forward kinematics by hand

def test_root_position_and_turn_move_the_chain():
    # Rz(90°) takes +Y to -X: b = (1,2,3) + (-1,0,0), c one more unit along -X; the end site's
    # +Z is untouched by a turn about Z.
    motion = parse_bvh(chain(), unit_m=1.0)
    positions = motion.joint_positions()[0]
    np.testing.assert_allclose(positions, [[1, 2, 3], [0, 2, 3], [-1, 2, 3]], atol=1e-12)
    np.testing.assert_allclose(motion.end_site_positions()[0, 2], [-1, 2, 4], atol=1e-12)
    np.testing.assert_allclose(motion.local_rotations[0, 0], rotation_z(math.pi / 2), atol=1e-12)
    assert np.all(np.isnan(motion.end_site_positions()[0, :2]))


def test_end_site_follows_its_joints_rotation():
    # c turns 90° about X: its end site's +Z becomes -Y, then the root's Rz(90°) makes it +X.
    motion = parse_bvh(chain(frames=("1 2 3 90 0 0 0 0 0 0 0 90",)), unit_m=1.0)
    np.testing.assert_allclose(motion.joint_positions()[0, 2], [-1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(motion.end_site_positions()[0, 2], [0, 2, 3], atol=1e-12)


def test_channel_order_is_the_multiplication_order():
    # b carries Z = 90° and X = 90°. Listed "Z ... X": Rz @ Rx takes c's offset +Y to +Z;
    # listed "X ... Z": Rx @ Rz takes it to -X. Same numbers per axis, different poses.
    zyx = parse_bvh(chain(b_channels="Zrotation Yrotation Xrotation",
                          frames=("0 0 0 0 0 0 90 0 90 0 0 0",)), unit_m=1.0)
    xyz = parse_bvh(chain(b_channels="Xrotation Yrotation Zrotation",
                          frames=("0 0 0 0 0 0 90 0 90 0 0 0",)), unit_m=1.0)
    np.testing.assert_allclose(zyx.joint_positions()[0, 2], [0, 1, 1], atol=1e-12)
    np.testing.assert_allclose(xyz.joint_positions()[0, 2], [-1, 1, 0], atol=1e-12)
    quarter = math.pi / 2
    np.testing.assert_allclose(zyx.local_rotations[0, 1], rotation_z(quarter) @ rotation_x(quarter),
                               atol=1e-12)
    np.testing.assert_allclose(xyz.local_rotations[0, 1], rotation_x(quarter) @ rotation_z(quarter),
                               atol=1e-12)


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_every_order_of_three_angles(order):
    angles = {"X": 30.0, "Y": -50.0, "Z": 70.0}
    elementary = {"X": rotation_x, "Y": rotation_y, "Z": rotation_z}
    channels = " ".join(f"{axis}rotation" for axis in order)
    numbers = " ".join(str(angles[axis]) for axis in order)
    motion = parse_bvh(chain(b_channels=channels, frames=(f"0 0 0 0 0 0 {numbers} 0 0 0",)),
                       unit_m=1.0)
    expected = np.eye(3)
    for axis in order:
        expected = expected @ elementary[axis](math.radians(angles[axis]))
    np.testing.assert_allclose(motion.local_rotations[0, 1], expected, atol=1e-12)


def test_position_channels_in_any_order_and_root_without_them():
    # Position channels may come in any order and mixed with rotations.
    mixed = parse_bvh(chain(root_channels="Zrotation Zposition Xposition Yposition",
                            frames=("90 3 1 2 0 0 0 0 0 0",)), unit_m=1.0)
    np.testing.assert_allclose(mixed.root_positions_m[0], [1, 2, 3])
    np.testing.assert_allclose(mixed.joint_positions()[0, 1], [0, 2, 3], atol=1e-12)
    # A root with only Yposition keeps its OFFSET's x and z.
    text = chain(root_channels="Yposition", frames=("5 0 0 0 0 0 0",))
    text = text.replace("  OFFSET 0 0 0", "  OFFSET 4 0 6", 1)
    np.testing.assert_allclose(parse_bvh(text, unit_m=1.0).root_positions_m, [[4, 5, 6]])
    # No position channels: the root stays at its OFFSET in every frame.
    still = parse_bvh(chain(root_channels="Yrotation", frames=("0 0 0 0 0 0 0",) * 2)
                      .replace("  OFFSET 0 0 0", "  OFFSET 4 0 6", 1), unit_m=1.0)
    np.testing.assert_allclose(still.root_positions_m, [[4, 0, 6], [4, 0, 6]])


def test_constant_position_channels_on_a_joint_replace_its_offset():
    text = chain(b_channels="Xposition Yposition Zposition Zrotation Yrotation Xrotation",
                 frames=("0 0 0 0 0 0 0 3 0 0 0 0 0 0 0",) * 2)
    motion = parse_bvh(text, unit_m=1.0)
    np.testing.assert_allclose(motion.skeleton.offsets_m[1], [0, 3, 0])
    np.testing.assert_allclose(motion.joint_positions()[1, 2], [0, 4, 0])


def test_frame_rate_and_reference_frame():
    frames = ("0 0 0 0 0 0 0 0 0 0 0 0", "1 0 0 0 0 0 0 0 0 0 0 0", "2 0 0 0 0 0 0 0 0 0 0 0")
    assert parse_bvh(chain(frame_time=".0083333", frames=frames), unit_m=1).frame_rate_hz == 120.0
    assert parse_bvh(chain(frame_time="0.0333333", frames=frames), unit_m=1).frame_rate_hz == 30.0
    # 29.97 fps is not rounded to 30.
    assert parse_bvh(chain(frame_time="0.0333667", frames=frames),
                     unit_m=1).frame_rate_hz == pytest.approx(1 / 0.0333667)
    skipped = parse_bvh(chain(frames=frames), unit_m=1.0, skip_reference_frame=True)
    assert skipped.frame_count == 2
    np.testing.assert_allclose(skipped.root_positions_m[:, 0], [1, 2])


def test_layout_is_free_and_line_endings_any():
    # One-line hierarchy, braces glued to words, CRLF and CR line ends, blank lines, a BOM.
    text = ("\ufeffHIERARCHY ROOT a{OFFSET 0 0 0 CHANNELS 3 Xposition Yposition Zposition "
            "JOINT b{OFFSET 0 1 0 CHANNELS 1 Xrotation End site{OFFSET 0 1 0}}}\r\n"
            "MOTION\r\rFrames:2\rFrame Time: 0.5\r\n1 2 3 0\r\n\r\n4 5 6 90\r\n\r\n")
    motion = parse_bvh(text, unit_m=1.0)
    assert motion.frame_rate_hz == 2.0 and motion.frame_count == 2
    np.testing.assert_allclose(motion.end_site_positions()[1, 1], [4, 6, 7], atol=1e-12)


# ----------------------------------------------------------------------------- units, axes

def standing(height, up="y"):
    """A stick figure whose rest pose is ``height`` file units tall: half legs, half above."""
    legs = top = height / 2  # halves and quarters are exact, so the height is

    def vec(down):  # a vertical offset in the file's axes
        return f"0 {down} 0" if up == "y" else f"0 0 {down}"

    return f"""HIERARCHY
ROOT hips
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT head
  {{
    OFFSET {vec(top / 2)}
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {{
      OFFSET {vec(top / 2)}
    }}
  }}
  JOINT leg
  {{
    OFFSET {vec(-legs / 2)}
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {{
      OFFSET {vec(-legs / 2)}
    }}
  }}
}}
MOTION
Frames: 1
Frame Time: 0.01
1 2 3 0 0 0 0 0 0 0 0 0
"""


@pytest.mark.parametrize("height, unit", [(1.75, 1.0), (1.0, 1.0), (30.0, CMU_UNIT_M),
                                          (20.0, CMU_UNIT_M), (68.0, 0.0254), (46.0, 0.0254),
                                          (175.0, 0.01), (100.0, 0.01), (1750.0, 0.001)])
def test_unit_is_inferred_from_the_rest_height(height, unit):
    motion = parse_bvh(standing(height))
    np.testing.assert_allclose(motion.root_positions_m[0], np.array([1, 2, 3]) * unit)
    tips = motion.end_site_positions()[0, 1:, 1]
    assert tips[0] - tips[1] == pytest.approx(height * unit)


@pytest.mark.parametrize("height", [0.5, 2.6, 10.0, 19.9, 300.0, 999.0, 5000.0])
def test_a_height_that_names_no_unit_asks_for_unit_m(height):
    with pytest.raises(BvhError, match="pass unit_m"):
        parse_bvh(standing(height), source="figure.bvh")
    motion = parse_bvh(standing(height), unit_m=0.5)
    np.testing.assert_allclose(motion.root_positions_m[0], [0.5, 1.0, 1.5])


def test_explicit_unit_wins_and_bad_arguments_are_value_errors():
    motion = parse_bvh(standing(30.0), unit_m=0.01)
    np.testing.assert_allclose(motion.root_positions_m[0], [0.01, 0.02, 0.03])
    for bad in (0, -1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="unit_m") as caught:
            parse_bvh(standing(30.0), unit_m=bad)
        assert not isinstance(caught.value, BvhError)
    with pytest.raises(ValueError, match="up_axis"):
        parse_bvh(standing(30.0), up_axis="x")


def test_z_up_files_turn_to_y_up():
    world_from_file = rotation_x(-math.pi / 2)
    np.testing.assert_allclose(world_from_file @ [0, 0, 1], [0, 1, 0], atol=1e-15)
    # The same file read Y up and Z up: every point turns by Rx(-90°), rotations are conjugated.
    text = chain(frames=("1 2 3 40 -20 10 30 15 -60 5 70 0",))
    as_y = parse_bvh(text, unit_m=1.0)
    as_z = parse_bvh(text, unit_m=1.0, up_axis="z")
    np.testing.assert_allclose(as_z.joint_positions(), as_y.joint_positions() @ world_from_file.T,
                               atol=1e-12)
    np.testing.assert_allclose(as_z.end_site_positions()[:, 2],
                               as_y.end_site_positions()[:, 2] @ world_from_file.T, atol=1e-12)
    np.testing.assert_allclose(as_z.local_rotations,
                               world_from_file @ as_y.local_rotations @ world_from_file.T,
                               atol=1e-12)
    np.testing.assert_allclose(as_z.root_positions_m[0], [1, 3, -2])
    # A turn about the file's Z (its vertical) is a turn about world Y.
    turned = parse_bvh(chain(frames=("0 0 0 90 0 0 0 0 0 0 0 0",)), unit_m=1.0, up_axis="z")
    np.testing.assert_allclose(turned.local_rotations[0, 0], rotation_y(math.pi / 2), atol=1e-12)


def test_z_up_standing_figure_is_upright_and_its_unit_inferred():
    motion = parse_bvh(standing(175.0, up="z"), up_axis="z")
    tips = motion.end_site_positions()[0, 1:]
    np.testing.assert_allclose(tips[0] - tips[1], [0, 1.75, 0], atol=1e-12)
    with pytest.raises(BvhError, match="up_axis='z'"):  # read as Y up it lies flat
        parse_bvh(standing(175.0, up="z"))


# --------------------------------------------------------------------------- malformed files

BASE = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
  JOINT leg
  {
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -10 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 20 0 0 0 0 0 0 0 0 0 0
1 20 0 0 0 0 10 0 0 0 0 0
2 20 0 0 0 0 20 0 0 0 0 0
"""
LINES = BASE.split("\n")


def edit(line, new):
    """BASE with its line ``line`` (1-based) replaced by ``new`` (which may hold newlines)."""
    lines = list(LINES)
    lines[line - 1] = new
    return "\n".join(lines)


def cut(lines):
    """BASE's first ``lines`` lines."""
    return "\n".join(LINES[:lines]) + "\n"


def long_chain(count):
    opening = "".join(f"JOINT j{k}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n" for k in range(1, count))
    return ("HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 1 Yposition\n" + opening
            + "}\n" * count + "MOTION\nFrames: 1\nFrame Time: 0.01\n0\n")


MALFORMED = {
    # name: (text, line, a fragment of the message)
    "empty": ("", 1, "expected 'HIERARCHY', got the end of the file"),
    "not bvh": ("hello world\n", 1, "expected 'HIERARCHY', got 'hello'"),
    "cut in the hierarchy": (cut(9), 9, "got the end of the file"),
    "cut inside an offset": (cut(7) + "    OFFSET 0 10\n", 8, "OFFSET's z"),
    "cut before MOTION": (cut(24), 24, "expected 'MOTION', got the end of the file"),
    "cut after MOTION": (cut(25), 25, "expected 'Frames: N', got the end of the file"),
    "cut after Frames": (cut(26), 26, "'Frame Time: seconds', got the end of the file"),
    "cut in the frames": (cut(29), 29, "expected 3 frames"),
    "no frames at all": (cut(27), 27, "expected 3 frames ('Frames:' at line 26), got 0"),
    "cut mid-line": (BASE[:BASE.index("1 20 0 0 0 0 10") + 8], 29, "expected 12 numbers"),
    "too few numbers": (edit(29, "1 20 0"), 29, "expected 12 numbers (one per channel), got 3"),
    "too many numbers": (edit(30, LINES[29] + " 7"), 30, "got 13"),
    "more frames than Frames says": (BASE + LINES[29] + "\n", 31, "expected the end of the file"),
    "nan": (edit(30, "2 20 0 0 0 0 nan 0 0 0 0 0"), 30, "channel 7 (spine Zrotation), got 'nan'"),
    "inf": (edit(28, "0 20 0 0 0 0 0 0 0 0 0 -inf"), 28, "channel 12 (leg Yrotation), got '-inf'"),
    "overflowing number": (edit(29, "1 20 1e999 0 0 0 0 0 0 0 0 0"), 29, "channel 3 (hips Zposition), got '1e999'"),
    "not a number": (edit(29, "1 20 0 0 0 0 ten 0 0 0 0 0"), 29, "channel 7 (spine Zrotation), got 'ten'"),
    "nan offset": (edit(8, "    OFFSET 0 nan 0"), 8, "OFFSET's y (a number), got 'nan'"),
    "word offset": (edit(17, "    OFFSET 0 -10 x"), 17, "got 'x'"),
    "absurd frame count": (edit(26, "Frames: 1000000000"), 26, "expected 1 to 10000000 frames"),
    "zero frames": (edit(26, "Frames: 0"), 26, "got 0"),
    "negative frames": (edit(26, "Frames: -3"), 26, "whole number of frames, got '-3'"),
    "fractional frames": (edit(26, "Frames: 2.5"), 26, "whole number"),
    "huge frame count": (edit(26, "Frames: " + "9" * 5000), 26, "whole number"),
    "missing Frames": (edit(26, "Frame: 3"), 26, "expected 'Frames: N', got 'Frame: 3'"),
    "zero frame time": (edit(27, "Frame Time: 0"), 27, "positive finite frame time"),
    "negative frame time": (edit(27, "Frame Time: -0.01"), 27, "got '-0.01'"),
    "nan frame time": (edit(27, "Frame Time: nan"), 27, "got 'nan'"),
    "inf frame time": (edit(27, "Frame Time: inf"), 27, "got 'inf'"),
    "tiny frame time": (edit(27, "Frame Time: 1e-320"), 27, "got '1e-320'"),
    "absurd frame time": (edit(27, "Frame Time: 1e-7"), 27, "(at least 1e-06), got '1e-7'"),
    "seven channels": (edit(9, "    CHANNELS 7 Zrotation Yrotation Xrotation"), 9,
                       "a channel count 0..6, got '7'"),
    "negative channels": (edit(9, "    CHANNELS -1"), 9, "got '-1'"),
    "fewer channel names": (edit(9, "    CHANNELS 3 Zrotation Yrotation"), 10,
                            "channel name 3 of 3"),
    "unknown channel": (edit(18, "    CHANNELS 3 Zrotation Wrotation Yrotation"), 18,
                        "got 'Wrotation'"),
    "repeated channel": (edit(18, "    CHANNELS 3 Zrotation Zrotation Yrotation"), 18,
                         "each channel once on joint 'leg', got Zrotation twice"),
    "extra closing brace": (edit(24, "}\n}"), 25, "expected 'MOTION' after the root's closing"),
    "missing closing brace": (edit(14, ""), 25, "closing joint 'hips' opened at line 3"),
    "missing opening brace": (edit(7, ""), 8, "expected '{', got 'OFFSET'"),
    "unknown keyword": (edit(15, "  JOINTS leg"), 15, "JOINT, End Site or '}' (closing joint"),
    "misspelt OFFSET": (edit(8, "    OFSET 0 10 0"), 8, "expected 'OFFSET', got 'OFSET'"),
    "missing CHANNELS": (edit(9, ""), 10, "expected 'CHANNELS', got 'End'"),
    "End without Site": (edit(10, "    End"), 11, "expected 'Site', got '{'"),
    "two end sites": (edit(13, "    }\n    End Site { OFFSET 0 1 0 }"), 14,
                      "at most one End Site in joint 'spine'"),
    "duplicate joint": (edit(15, "  JOINT spine"), 15,
                        "a new joint name ('spine' is already the joint at line 6)"),
    "joint without a name": (edit(15, "  JOINT"), 16, "expected a joint name, got '{'"),
    "second root": (edit(24, "}\nROOT other"), 25, "one ROOT per file"),
    "text after MOTION": (edit(25, "MOTION 3"), 25, "the end of the line after MOTION"),
    "moving non-root translation": (
        "\n".join(LINES[:8] + ["    CHANNELS 4 Yposition Zrotation Yrotation Xrotation"]
                  + LINES[9:27] + [f"0 20 0 0 0 0 {y} 0 0 0 0 0 0" for y in (10, 10, 12)]), 30,
        "expected joint 'spine''s Yposition to stay 10 as in the first frame (only the root "
        "may move), got 12"),
    "no channels anywhere": ("HIERARCHY ROOT a { OFFSET 0 0 0 CHANNELS 0 }\nMOTION\n"
                             "Frames: 1\nFrame Time: 1\n\n", 2, "at least one channel"),
    "too many joints": (long_chain(MAX_JOINTS + 1), 6 + 4 * (MAX_JOINTS - 1),
                        f"at most {MAX_JOINTS} joints"),
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_file_names_its_line(name):
    text, line, fragment = MALFORMED[name]
    with pytest.raises(BvhError) as caught:
        parse_bvh(text, source="clip.bvh", unit_m=0.01)
    message = str(caught.value)
    assert message.startswith(f"clip.bvh:{line}: expected "), message
    assert fragment in message, message
    assert isinstance(caught.value, ValueError)


def test_the_largest_skeleton_loads():
    motion = parse_bvh(long_chain(MAX_JOINTS), unit_m=0.001)
    assert motion.skeleton.joint_count == MAX_JOINTS
    assert motion.joint_positions()[0, -1, 1] == pytest.approx((MAX_JOINTS - 1) * 0.001)


def test_bytes_must_be_utf8():
    data = BASE.encode().replace(b"leg", b"l\xffg")
    with pytest.raises(BvhError, match=r"^clip.bvh:15: expected UTF-8 text, got byte 0xff"):
        parse_bvh(data, source="clip.bvh")
    assert parse_bvh(BASE.encode()).frame_count == 3


def test_reference_frame_needs_a_frame_after_it():
    with pytest.raises(BvhError, match="^<string>:24: expected a frame after the reference"):
        parse_bvh(chain(), unit_m=1.0, skip_reference_frame=True)


def test_overflow_to_metres_is_an_error():
    with pytest.raises(BvhError, match="finite in metres"):
        parse_bvh(edit(8, "    OFFSET 0 1e300 0"), unit_m=1e10)


def test_load_bvh_names_the_path(tmp_path):
    path = tmp_path / "broken.bvh"
    path.write_text(edit(29, "1 2 3"))
    with pytest.raises(BvhError, match=rf"^{re.escape(str(path))}:29: expected 12 numbers"):
        load_bvh(path)
    path.write_text(BASE)
    assert load_bvh(str(path), skip_reference_frame=True).frame_count == 2
    with pytest.raises(FileNotFoundError):
        load_bvh(tmp_path / "missing.bvh")


def check_outcome(data):
    """Fuzzing's one rule: a Motion or a BvhError with a path:line message, nothing else."""
    try:
        motion = parse_bvh(data, source="fuzz.bvh")
    except BvhError as error:
        assert re.match(r"fuzz\.bvh(:\d+)?: expected ", str(error)), str(error)
        return "error"
    assert isinstance(motion, Motion)
    assert np.all(np.isfinite(motion.joint_positions()))
    return "motion"


def fuzz_seeds():
    files = [BASE.encode(), chain(frames=("1 2 3 90 0 0 0 0 0 0 0 0",) * 3).encode(),
             long_chain(4).encode()]
    real = MOCAP / "cmu" / "143_02.bvh"
    if real.is_file():
        files.append(real.read_bytes())
    return files


def test_fuzz_truncations():
    rng = random.Random(20240611)
    outcomes = {"error": 0, "motion": 0}
    for data in fuzz_seeds():
        cuts = {rng.randrange(len(data)) for _ in range(100)} | {0, 1, len(data) - 1}
        for cut_at in sorted(cuts):
            outcomes[check_outcome(data[:cut_at])] += 1
    assert outcomes["error"] > 0


def test_fuzz_byte_edits():
    rng = random.Random(7)
    # Edits favour the bytes that matter to the grammar, with plain random bytes among them.
    alphabet = b"{}\n\r \t-+.0123456789eEnaifJOINTEndSiteMOTIONFrames:\x00\xff\xc3"
    outcomes = {"error": 0, "motion": 0}
    for data in fuzz_seeds():
        for _ in range(120):
            mutated = bytearray(data)
            for _ in range(rng.randint(1, 4)):
                where = rng.randrange(len(mutated))
                action = rng.random()
                byte = rng.randrange(256) if rng.random() < 0.3 else rng.choice(alphabet)
                if action < 0.5:
                    mutated[where] = byte
                elif action < 0.75:
                    mutated.insert(where, byte)
                else:
                    del mutated[where]
            outcomes[check_outcome(bytes(mutated))] += 1
    assert outcomes["error"] > 0 and outcomes["motion"] > 0


def test_reading_is_linear_time():
    frames = 100_000
    line = " ".join(["1.5"] * 12)
    text = BASE.replace("Frames: 3", f"Frames: {frames}").split("0 20 0 0")[0]
    text += "\n".join([line] * frames) + "\n"
    start = time.perf_counter()
    assert parse_bvh(text, unit_m=0.01).frame_count == frames
    assert time.perf_counter() - start < 10.0
    # A huge line is rejected as quickly as it can be split.
    start = time.perf_counter()
    with pytest.raises(BvhError, match="got 2000000"):
        parse_bvh(edit(28, "1 " * 2_000_000), unit_m=0.01)
    with pytest.raises(BvhError, match="^<string>:4: expected 'OFFSET', got '{'"):
        parse_bvh("HIERARCHY\nROOT a\n" + "{\n" * 200_000)
    with pytest.raises(BvhError, match="^<string>:200004: expected 'MOTION'"):
        parse_bvh("HIERARCHY\nROOT a\n{ OFFSET 0 0 0 CHANNELS 0\n" + "\n" * 200_000 + "}")
    assert time.perf_counter() - start < 10.0


def test_docstring_examples():
    result = doctest.testmod(bvh_module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


# ---------------------------------------------------------------------------- the real clips

def readme_clips():
    """{file: (fps, frames)} from the table in mocap/cmu/README.md."""
    clips = {}
    for row in (MOCAP / "cmu" / "README.md").read_text().splitlines():
        match = re.match(r"\|\s*`([^`]+\.bvh)`\s*\|[^|]*\|\s*(\d+)\s*\|\s*(\d+)\s*\|", row)
        if match:
            clips[match.group(1)] = (int(match.group(2)), int(match.group(3)))
    return clips


# mocap/cmu131/README.md gives no frame counts: these are the files' 'Frames:' headers.
CMU131 = {"131_01.bvh": (120, 994), "131_02.bvh": (120, 1247), "131_03.bvh": (120, 1102)}


def real_clips():
    if not MOCAP.is_dir():  # one skipped case that says why, not pytest's "empty parameter set"
        return [pytest.param(MOCAP, marks=pytest.mark.skip(
            reason=f"the shared mocap data is absent ({MOCAP} not found)"))]
    return sorted(MOCAP.glob("cmu/*.bvh")) + sorted(MOCAP.glob("cmu131/*.bvh"))


@pytest.fixture(scope="module")
def loaded():
    cache = {}

    def load(path, **options):
        key = (path, tuple(sorted(options.items())))
        if key not in cache:
            cache[key] = load_bvh(path, **options)
        return cache[key]

    return load


@needs_data
def test_every_clip_is_listed_and_every_listed_clip_is_there():
    assert set(readme_clips()) == {p.name for p in MOCAP.glob("cmu/*.bvh")}
    assert set(CMU131) == {p.name for p in MOCAP.glob("cmu131/*.bvh")}


@needs_data
@pytest.mark.parametrize("path", real_clips(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_real_clip_frames_rate_and_naming(path, loaded):
    fps, frames = (readme_clips() if path.parent.name == "cmu" else CMU131)[path.name]
    start = time.perf_counter()
    motion = load_bvh(path)
    assert time.perf_counter() - start < 1.0
    assert motion.frame_count == frames  # the README counts the reference frame
    assert motion.frame_rate_hz == fps
    assert motion.skeleton.naming() == ("cmu_motionbuilder" if path.parent.name == "cmu"
                                        else "cmu_3dsmax")
    captured = loaded(path, skip_reference_frame=True)
    assert captured.frame_count == frames - 1
    np.testing.assert_array_equal(captured.local_rotations, motion.local_rotations[1:])
    np.testing.assert_array_equal(captured.root_positions_m, motion.root_positions_m[1:])


def rest_height_m(skeleton):
    positions = np.zeros((skeleton.joint_count, 3))
    for j, parent in enumerate(skeleton.parents):
        positions[j] = skeleton.offsets_m[j] + (positions[parent] if parent >= 0 else 0)
    tips = positions + skeleton.end_sites_m
    heights = np.concatenate([positions[:, 1], tips[np.isfinite(tips[:, 1]), 1]])
    return heights.max() - heights.min()


@needs_data
@pytest.mark.parametrize("path", real_clips(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_real_clip_is_human_sized(path, loaded):
    motion = loaded(path, skip_reference_frame=True)
    skeleton = motion.skeleton
    # Inferred as CMU units; the rest pose spans toe tip to the head bone's end (below the
    # crown, and the CMU rest pose splays the legs by about 20°): 1.27-1.45 m on these clips.
    assert 1.2 < rest_height_m(skeleton) < 1.6
    np.testing.assert_allclose(skeleton.offsets_m, load_bvh(path, unit_m=CMU_UNIT_M)
                               .skeleton.offsets_m)
    joints = motion.tracker_joints()
    lengths = {bone: np.linalg.norm(joints[:, JOINT_INDEX[bone[0]]] - joints[:, JOINT_INDEX[bone[1]]],
                                    axis=-1) for bone in BONES}
    plausible = {"neck": (0.02, 0.15), "torso": (0.15, 0.40), "shoulder": (0.08, 0.30),
                 "elbow": (0.20, 0.40), "hand": (0.15, 0.35), "hip": (0.15, 0.40),
                 "knee": (0.30, 0.60), "foot": (0.30, 0.60)}
    for (parent, child), length in lengths.items():
        low, high = plausible[child.split("_")[-1]]
        assert np.all((low < length) & (length < high)), (parent, child, length.min(), length.max())
    for limb in ("elbow", "hand", "knee", "foot"):  # limbs are rigid and left ≈ right
        left = lengths[next(b for b in BONES if b[1] == f"left_{limb}")]
        right = lengths[next(b for b in BONES if b[1] == f"right_{limb}")]
        assert np.ptp(left) < 1e-6 and abs(left[0] - right[0]) < 0.15 * left[0]
    # Upright: the head is typically 1.1-1.6 m above the lowest point, never below 0.6 m (the
    # deepest crouch, in 131_01, is 0.77 m).
    everything = np.concatenate([motion.joint_positions(), motion.end_site_positions()], axis=1)
    head_height = joints[:, 0, 1] - np.nanmin(everything[..., 1], axis=1)
    assert 1.1 < np.median(head_height) < 1.6
    assert np.all((head_height > 0.6) & (head_height < 1.7))


@needs_data
@pytest.mark.parametrize("path", real_clips(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_real_clip_feet_are_lowest(path, loaded):
    motion = loaded(path, skip_reference_frame=True)
    skeleton = motion.skeleton
    naming = skeleton.naming()
    foot_names = {"cmu_motionbuilder": ("LeftFoot", "RightFoot"),
                  "cmu_3dsmax": ("LeftAnkle", "RightAnkle")}[naming]
    below_ankles = set(skeleton.index(name) for name in foot_names)
    for j, parent in enumerate(skeleton.parents):  # the feet and the toes below them
        if parent in below_ankles:
            below_ankles.add(j)
    everything = np.concatenate([motion.joint_positions(), motion.end_site_positions()], axis=1)
    heights = np.where(np.isnan(everything[..., 1]), np.inf, everything[..., 1])
    lowest = np.argmin(heights, axis=1) % skeleton.joint_count
    assert set(lowest.tolist()) <= below_ankles
    joints = motion.tracker_joints()
    feet = np.minimum(joints[:, JOINT_INDEX["left_foot"], 1], joints[:, JOINT_INDEX["right_foot"], 1])
    assert np.all(feet - heights.min(axis=1) < 0.25)
    # CMU's floor is y = 0: the lowest point of the clip is within 10 cm of it.
    assert abs(heights.min()) < 0.1


@needs_data
def test_resampling_a_real_clip_keeps_its_poses(loaded):
    # 16_27, not 16_23: 16_23's right arm jumps by 0.7 m between its captured frames 2 and 3
    # (the data's own glitch), which no interpolation of rotations follows linearly.
    motion = loaded(MOCAP / "cmu" / "16_27.bvh", skip_reference_frame=True)
    assert motion.frame_rate_hz == 120.0
    original = motion.joint_positions()
    assert np.linalg.norm(np.diff(original, axis=0), axis=-1).max() < 0.06  # smooth at 120 Hz
    for rate, step in ((60.0, 2), (30.0, 4)):
        resampled = motion.resample(rate)
        assert resampled.frame_count == (motion.frame_count - 1) // step + 1
        np.testing.assert_allclose(resampled.joint_positions(), original[::step], atol=1e-9)
    # Between source frames: close to the joints interpolated linearly (120 Hz is smooth).
    resampled = motion.resample(50.0)
    at = np.arange(resampled.frame_count) * (120.0 / 50.0)
    lower = np.floor(at).astype(int)
    upper = np.minimum(lower + 1, motion.frame_count - 1)
    fraction = (at - lower)[:, None, None]
    expected = (1 - fraction) * original[lower] + fraction * original[upper]
    assert np.abs(resampled.joint_positions() - expected).max() < 0.01
