"""The `mutualmocap` command: help, correct, sensors; errors name the argument, no half-written files
(the demo: test_demo.py)."""

import json
import subprocess
import sys

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.cli import main
from mutualmocap.io import read_depth_png, write_depth_png


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for command in ("demo", "correct", "sensors"):
        assert command in out


def test_console_script_runs():
    result = subprocess.run([sys.executable, "-m", "mutualmocap.cli", "sensors", "--json"],
                            capture_output=True, text=True, check=True)
    names = [row["name"] for row in json.loads(result.stdout)]
    assert names == list(mm.SENSOR_PROFILES)


def test_correct_round_trip(tmp_path):
    K = mm.sensor_profile("xtion-pro-live").intrinsics
    depth = np.full(K.shape, 2.0, np.float32)
    src, dst = tmp_path / "in.png", tmp_path / "out.png"
    write_depth_png(src, depth)
    assert main(["correct", str(src), "--out", str(dst)]) == 0  # level camera: identity
    np.testing.assert_array_equal(read_depth_png(dst), read_depth_png(src))
    assert main(["correct", str(src), "--out", str(dst), "--roll", "30", "--fill", "splat"]) == 0
    rolled = read_depth_png(dst)
    assert 0.3 < (rolled > 0).mean() < 1.0


@pytest.mark.parametrize("args, message", [
    (["--threshold", "0"], "fill_threshold_m"),
    (["--intrinsics", "1,2,3"], "--intrinsics"),
    (["--base", "world"], "--base-pose"),
    (["--base", "target", "--target", "1,x,3"], "--target"),
    (["--sensor", "nope"], "sensor"),
])
def test_correct_bad_arguments_name_them_and_write_nothing(tmp_path, capsys, args, message):
    src, dst = tmp_path / "in.png", tmp_path / "out.png"
    write_depth_png(src, np.full((240, 320), 2.0, np.float32))
    assert main(["correct", str(src), "--out", str(dst), *args]) == 2
    assert message in capsys.readouterr().err
    assert not dst.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["in.png"]  # no temporary left behind


def test_correct_bad_files(tmp_path, capsys):
    dst = tmp_path / "out.png"
    assert main(["correct", str(tmp_path / "missing.png"), "--out", str(dst)]) == 2
    assert "no such file" in capsys.readouterr().err
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(40)))
    assert main(["correct", str(corrupt), "--out", str(dst)]) == 2
    assert "not a readable PNG" in capsys.readouterr().err
    assert not dst.exists()
