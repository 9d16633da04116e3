"""BVH export read back by Blender's own importer (issue 6: "Blender's importer and common BVH
parsers read back to the same joint positions within 1 cm").

Blender runs as the `bpy` module in its own Python (it pins a NumPy the project does not use),
named by MUTUALMOCAP_BLENDER_PYTHON; scripts/test.sh makes that environment. Without it these
tests skip."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mutualmocap.io.bvh_writer import write_bvh
from mutualmocap.skeleton import JOINTS

from test_bvh_writer import read_back, skeletons

BLENDER_PYTHON = os.environ.get("MUTUALMOCAP_BLENDER_PYTHON", "")
PROBE = Path(__file__).with_name("blender") / "read_bvh_with_blender.py"

pytestmark = pytest.mark.skipif(not BLENDER_PYTHON, reason="MUTUALMOCAP_BLENDER_PYTHON is not set (a Python with "
                                                          "Blender's bpy module; scripts/test.sh makes one)")


def read_with_blender(path: Path, tmp_path: Path) -> tuple[np.ndarray, float]:
    """(frames, 15, 3) joint positions in metres and the frame rate, as Blender imports the file."""
    out = tmp_path / "blender.json"
    result = subprocess.run([BLENDER_PYTHON, str(PROBE), str(path), "0.01", str(out)], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    read = json.loads(out.read_text())
    return np.array([read["joints"][name] for name in JOINTS]).transpose(1, 0, 2), read["frame_rate_hz"]


def test_blender_reads_every_joint_back_where_it_was(tmp_path):
    joints = skeletons(40)
    path = write_bvh(tmp_path / "person.bvh", joints, 30.0)
    back, rate = read_with_blender(path, tmp_path)
    assert back.shape == joints.shape
    assert np.abs(back - joints).max() < 1e-4  # the file's six decimals, through Blender's floats
    assert rate == pytest.approx(30.0, abs=1e-4)


def test_blender_and_the_project_parser_agree_on_a_tracked_body(tmp_path):
    # bones that vary by a few millimetres, as a tracker's do: both readers give the same
    # positions, within 1 cm of the input (the file keeps each bone's median length)
    joints = skeletons(60, jitter_m=0.002)
    path = write_bvh(tmp_path / "tracked.bvh", joints, 60.0)
    blender, rate = read_with_blender(path, tmp_path)
    ours = read_back(path)
    assert np.abs(blender - ours).max() < 1e-4
    assert np.abs(blender - joints).max() < 0.01
    assert rate == pytest.approx(60.0, abs=1e-3)
