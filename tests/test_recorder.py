"""The session recorder (mutualmocap.session.recorder), the hub's --record and `mutualmocap replay`."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from mutualmocap.session.protocol import Heartbeat, decode, encode
from mutualmocap.session.recorder import INBOUND, OUTBOUND, SessionRecorder, read_session


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "mutualmocap.cli", *args], capture_output=True, text=True)


def test_records_read_back_and_a_torn_one_ends_the_file(tmp_path):
    path = tmp_path / "s.session"
    messages = [encode(Heartbeat("n", k, k * 10)) for k in range(1, 6)]
    with SessionRecorder(path) as recorder:
        for k, data in enumerate(messages):
            recorder.write(100 + k, INBOUND if k % 2 else OUTBOUND, data)
    back = list(read_session(path))
    assert [r[2] for r in back] == messages and [r[0] for r in back] == [100, 101, 102, 103, 104]
    assert [r[1] for r in back] == [OUTBOUND, INBOUND, OUTBOUND, INBOUND, OUTBOUND]
    whole = path.read_bytes()
    for cut in (len(whole) - 1, len(whole) - len(messages[-1]) - 3):
        path.write_bytes(whole[:cut])
        assert [r[2] for r in read_session(path)] == messages[:-1]
    with pytest.raises(FileExistsError):
        SessionRecorder(path)  # never overwritten
    (tmp_path / "other").write_bytes(b"PNG....")
    with pytest.raises(ValueError, match="expected a mutualmocap session recording"):
        list(read_session(tmp_path / "other"))
    with pytest.raises(ValueError, match="direction: expected 0"):
        SessionRecorder(tmp_path / "t").write(0, 5, b"")


def test_a_hub_killed_mid_recording_keeps_what_it_flushed(tmp_path):
    from mutualmocap.session.hub import NodeClient, free_port_pair

    path = tmp_path / "killed.session"
    port = free_port_pair()
    hub = subprocess.Popen([sys.executable, "-m", "mutualmocap.cli", "hub", "--port", str(port), "--record", str(path)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        node = NodeClient("headset1", f"tcp://127.0.0.1:{port}", f"tcp://127.0.0.1:{port + 1}")
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            node.heartbeat()
            time.sleep(0.01)
        node.close()
        killed_ns = time.monotonic_ns()
        os.kill(hub.pid, signal.SIGKILL)
        hub.wait(timeout=10)
    finally:
        hub.kill()
    records = list(read_session(path))
    inbound = [r for r in records if r[1] == INBOUND]
    assert len(inbound) > 50 and all(decode(r[2]).node == "headset1" for r in inbound)
    # flushed at least each second: the last record kept is recent (monotonic clocks are shared)
    assert killed_ns - records[-1][0] < 1.6e9


def test_replay_summarises_a_session(tmp_path):
    path = tmp_path / "s.session"
    with SessionRecorder(path) as recorder:
        for k in range(1, 4):
            recorder.write(k * 1_000_000_000, INBOUND, encode(Heartbeat("headset1", k, 0)))
        recorder.write(4_000_000_000, INBOUND, b"garbage")
    result = run_cli("replay", str(path))
    assert result.returncode == 0, result.stderr
    assert "4 messages over 3.0 s" in result.stdout and "Heartbeat" in result.stdout and "malformed" in result.stdout
    result = run_cli("replay", str(tmp_path / "none"))
    assert result.returncode == 2 and "session: expected a session file" in result.stderr
    result = run_cli("hub", "--record", str(path), "--seconds", "1")
    assert result.returncode == 2 and "--record: expected a new file" in result.stderr


def test_replay_writes_a_bvh_per_person(tmp_path):
    import numpy as np

    from mutualmocap.session.protocol import PersonState, SessionState
    from mutualmocap.synth.bvh import load_bvh

    path = tmp_path / "s.session"
    rng = np.random.default_rng(0)
    body = rng.normal(size=(15, 3)) * 0.3 + [0.0, 1.0, 2.0]
    with SessionRecorder(path) as recorder:
        for k in range(10):
            people = [PersonState(1, "headset1", body + [0.01 * k, 0, 0], np.ones(15), np.ones(15, bool))]
            if k < 6:
                people.append(PersonState(2, "", body + [1.0, 0, 0], np.ones(15), np.ones(15, bool)))
            recorder.write(k * 20_000_000, OUTBOUND,
                           encode(SessionState("hub", k + 1, 0, state_t_ns=k * 20_000_000, people=tuple(people))))
    result = run_cli("replay", str(path), "--bvh", str(tmp_path / "bvh"))
    assert result.returncode == 0, result.stderr
    files = sorted(p.name for p in (tmp_path / "bvh").iterdir())
    assert files == ["person1_headset1.bvh", "person2_no-headset.bvh"]
    one = load_bvh(tmp_path / "bvh" / "person1_headset1.bvh", unit_m=0.01)
    assert one.frame_count == 10 and abs(one.frame_rate_hz - 50.0) < 1e-6
    assert load_bvh(tmp_path / "bvh" / "person2_no-headset.bvh", unit_m=0.01).frame_count == 6
