"""`mutualmocap demo` end to end (issue 7): every output written and readable by its own reader
(BVH, the rerun .rrd by rerun itself, the session file, the report self-contained); bad
arguments named, nothing written; the real data when ../shared/data is there."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mutualmocap.demo import DEMO_OUTPUTS
from mutualmocap.session.protocol import SessionState, decode
from mutualmocap.session.recorder import read_session
from mutualmocap.skeleton import JOINTS
from mutualmocap.synth.bvh import load_bvh

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent))


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "mutualmocap.cli", *args], capture_output=True, text=True)


def rrd_entities(path: Path) -> set[str]:
    printed = subprocess.run([RERUN, "rrd", "print", str(path)], capture_output=True, text=True, check=True,
                             env={"RERUN_ANALYTICS": "false", "PATH": ""}).stdout
    return set(re.findall(r"/world/[A-Za-z0-9_/]+", printed))


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    result = run_cli("demo", "--out", str(out), "--seconds", "2", "--frame-rate", "15")
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def test_demo_writes_every_output(demo):
    out, stdout = demo
    summary = json.loads((out / "summary.json").read_text())
    for name in DEMO_OUTPUTS:
        assert (out / name).exists(), name
    bvh = sorted(p.name for p in out.glob("*.bvh"))
    assert bvh == sorted(n for n in summary["outputs"] if n.endswith(".bvh"))
    assert len(bvh) == 2 and all(re.fullmatch(r"person\d+_headset\d\.bvh", n) for n in bvh)
    assert not list(out.glob(".*partial"))  # nothing half-written left behind
    assert "naive" in stdout and "transform+fill" in stdout and "report.html" in stdout
    assert stdout.startswith("head motion: ")


def test_the_summary_holds_the_three_conditions_and_the_session(demo):
    out, _ = demo
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["conditions"]) == ["naive", "transform", "transform+fill"]
    frames = summary["frames"]
    assert frames == 31  # 2 s at 15 frames/s, both ends
    for condition in summary["conditions"].values():
        assert condition["fps"] > 0
        head = condition["joints"]["head"]
        assert 0 < head["frames"] <= 2 * frames  # each headset sees the other's head
        assert 0 <= head["frames_over_threshold"] <= head["frames"]
    session = summary["session"]
    assert session["states"] == frames
    assert session["association_share"] >= 0.9  # each user's own body given to them
    assert session["fused_error_mm"] < 250
    assert session["refused_messages"] == {}


def test_the_bvh_files_read_back_to_the_fused_skeletons(demo):
    out, _ = demo
    states = [decode(data) for _, _, data in read_session(out / "session.mmsess")]
    states = [m for m in states if isinstance(m, SessionState)]
    for path in out.glob("*.bvh"):
        person = int(re.match(r"person(\d+)_", path.name).group(1))
        fused = np.stack([next(p.joints for p in s.people if p.person == person) for s in states])
        motion = load_bvh(path, unit_m=0.01)
        names = list(motion.skeleton.names)
        back = motion.joint_positions()[:, [names.index(j) for j in JOINTS]]
        assert back.shape == fused.shape
        # bones of varying length are written at their median: within a few cm of the states
        assert np.median(np.linalg.norm(back - fused, axis=2)) < 0.03


def test_the_report_is_self_contained(demo):
    out, _ = demo
    page = (out / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == 3
    assert "<script" not in page and "http://" not in page and "https://" not in page
    assert "transform+fill" in page and "session.rrd" in page


@pytest.mark.skipif(RERUN is None, reason="the rerun command (rerun-sdk) is not installed beside this Python")
def test_rerun_reads_the_recording(demo):
    out, _ = demo
    subprocess.run([RERUN, "rrd", "verify", str(out / "session.rrd")], check=True, capture_output=True,
                   env={"RERUN_ANALYTICS": "false", "PATH": ""})
    entities = rrd_entities(out / "session.rrd")
    for node in ("headset1", "headset2"):
        for path in ("camera", "camera/depth", "base", "base/depth", "headset"):
            assert f"/world/{node}/{path}" in entities
    assert {"/world/people/person1/bones", "/world/people/person2/points"} <= entities


@pytest.mark.skipif(RERUN is None, reason="the rerun command (rerun-sdk) is not installed beside this Python")
def test_view_saves_a_session_and_a_recording(demo, tmp_path):
    out, _ = demo
    result = run_cli("view", str(out / "session.mmsess"), "--save", str(tmp_path / "session.rrd"))
    assert result.returncode == 0, result.stderr
    assert "31 states" in result.stdout
    assert "/world/people/person1/bones" in rrd_entities(tmp_path / "session.rrd")
    result = run_cli("view", str(out / "recordings" / "headset1.mcap"), "--save", str(tmp_path / "rec.rrd"))
    assert result.returncode == 0, result.stderr
    entities = rrd_entities(tmp_path / "rec.rrd")
    assert {"/world/headset1/camera/depth", "/world/headset1/base/depth", "/world/truth/person2"} <= entities


def test_view_bad_arguments(demo, tmp_path):
    out, _ = demo
    result = run_cli("view", str(out / "session.mmsess"))
    assert result.returncode == 2 and "--save" in result.stderr
    result = run_cli("view", str(tmp_path / "none.mmsess"), "--save", str(tmp_path / "a.rrd"))
    assert result.returncode == 2 and "source: expected" in result.stderr
    result = run_cli("view", str(out / "report.html"), "--save", str(tmp_path / "a.rrd"))
    assert result.returncode == 2 and "report.html" in result.stderr
    result = run_cli("view", str(out / "session.mmsess"), "--save", str(out / "summary.json"))
    assert result.returncode == 2 and "--save" in result.stderr
    result = run_cli("view", str(out / "session.mmsess"), "--save", str(tmp_path / "a.txt"))
    assert result.returncode == 2 and ".rrd" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written, nothing half-written


@pytest.mark.parametrize("args, message", [
    (["--seconds", "0"], "--seconds"),
    (["--seconds", "nan"], "--seconds"),
    (["--frame-rate", "1000"], "--frame-rate"),
    (["--seed", "-1"], "--seed"),
    (["--mocap", "/nonexistent/mocap"], "--mocap"),
    (["--body-assets", "/nonexistent/assets"], "--body-assets"),
    (["--head-traces", "/nonexistent/traces"], "--head-traces"),
])
def test_demo_bad_arguments_name_them_and_write_nothing(tmp_path, args, message):
    out = tmp_path / "demo"
    result = run_cli("demo", "--out", str(out), *args)
    assert result.returncode == 2
    assert message in result.stderr
    assert not out.exists()


def test_demo_out_is_a_file(tmp_path):
    target = tmp_path / "file"
    target.write_text("keep")
    result = run_cli("demo", "--out", str(target), "--seconds", "1")
    assert result.returncode == 2 and "--out" in result.stderr
    assert target.read_text() == "keep"


@pytest.mark.skipif(not (DATA / "mocap" / "cmu").is_dir() or not (DATA / "bodymodel" / "makehuman").is_dir(),
                    reason=f"the CMU clips or the MakeHuman assets are not under {DATA} (shared data absent)")
def test_demo_with_the_real_motion_and_bodies(tmp_path):
    traces = DATA / "headtraces" / "multiviewpoint360"
    result = run_cli("demo", "--out", str(tmp_path), "--seconds", "1.5", "--frame-rate", "10",
                     "--mocap", str(DATA / "mocap" / "cmu"), "--body-assets", str(DATA / "bodymodel" / "makehuman"),
                     "--head-traces", str(traces))
    assert result.returncode == 0, result.stderr
    assert f"real head traces from {traces}" in result.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["scenario"]["mocap"].endswith("cmu") and summary["scenario"]["body_assets"].endswith("makehuman")
    assert summary["scenario"]["head_traces"] == str(traces)
    assert summary["session"]["association_share"] >= 0.9
    assert len(list(tmp_path.glob("*.bvh"))) == 2
