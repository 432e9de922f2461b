"""Recordings that lose nothing: a recorder killed with SIGKILL leaves a file that reads back
every message of its finished chunks, and a truncated file never makes the reader raise."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from harness.atomic import atomic_path, write_atomic
from harness.datasets import Recording, stitches
from harness.recording import Recorder, read_messages, read_recording

#: The recording process: writes `total` messages as `mode` says, prints how many it has
#: written and how many are durable, then waits (on stdin) to be killed.
CHILD = r"""
import sys
from pathlib import Path
from harness.recording import Recorder

path, mode, total = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
if mode == "flush":  # one explicit flush after 80 %, the rest stays in the open chunk
    recorder = Recorder(path, chunk_size=1 << 20, flush_interval=None)
elif mode == "chunks":  # small chunks finished as they fill, never flushed by hand
    recorder = Recorder(path, chunk_size=2048, flush_interval=None)
else:  # "interval": the open chunk finished every 50 ms of recording time
    recorder = Recorder(path, flush_interval=0.05)
for k in range(total):
    recorder.message("/kinematics/psm1" if k % 3 else "/events", k * 1e-3, {"k": k, "q": [0.1 * k] * 6})
    if mode == "flush" and k + 1 == total * 4 // 5:
        recorder.flush()
print(recorder.messages, recorder.durable, flush=True)
sys.stdin.read()
"""


def _record_and_kill(path: Path, mode: str, total: int) -> tuple[int, int]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path), mode, str(total)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True)
    try:
        written, durable = map(int, child.stdout.readline().split())
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert child.returncode == -signal.SIGKILL
    return written, durable


@pytest.mark.parametrize("mode, total", [("flush", 1000), ("chunks", 1000), ("interval", 1000)])
def test_a_recorder_killed_with_sigkill_leaves_every_message_of_its_finished_chunks(tmp_path, mode, total):
    path = tmp_path / "run.mcap"
    written, durable = _record_and_kill(path, mode, total)
    back = read_recording(path)
    assert written == total and not back.complete and back.bytes_read <= back.bytes_total
    assert len(back.messages) == durable  # all of them: nothing flushed is lost
    assert [payload["k"] for _, _, payload in back.messages] == list(range(durable))
    assert {topic for topic, _, _ in back.messages} == {"/kinematics/psm1", "/events"}
    lost = total - durable
    if mode == "flush":
        assert durable == 800 and lost == 200  # the open chunk after the flush
    elif mode == "chunks":
        assert 0 < lost < 40  # less than one 2 KiB chunk of ~80-byte messages
    else:
        assert 0 < lost <= 51  # at most the 50 ms since the last interval flush


def test_a_closed_recording_reads_back_whole_and_as_mcap_s_own_reader_reads_it(tmp_path):
    path = tmp_path / "run.mcap"
    recorder = Recorder(path, chunk_size=1024, flush_interval=0.01)
    for k in range(300):
        recorder.message(f"/topic{k % 4}", k * 1e-3, {"k": k})
    recorder.close()
    back = read_recording(path)
    assert back.complete and back.bytes_read == back.bytes_total == path.stat().st_size
    with path.open("rb") as f:
        theirs = [(c.topic, m.log_time / 1e9, m.data) for _, c, m in make_reader(f).iter_messages()]
    assert [(t, time) for t, time, _ in back.messages] == [(t, time) for t, time, _ in theirs]
    assert [p["k"] for _, _, p in read_messages(path)] == list(range(300))


def test_a_recording_cut_at_any_byte_reads_back_a_prefix_of_its_messages(tmp_path):
    path = tmp_path / "run.mcap"
    recorder = Recorder(path, chunk_size=512, flush_interval=None)
    for k in range(120):
        recorder.message("/t", k * 1e-3, {"k": k})
    recorder.close()
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    previous = 0
    for cut in range(0, len(data), 7):
        cut_path.write_bytes(data[:cut])
        back = read_recording(cut_path)
        ks = [p["k"] for _, _, p in back.messages]
        assert ks == list(range(len(ks))) and len(ks) >= previous, cut
        assert not back.complete
        previous = len(ks)
    assert previous >= 100  # the cut just before the summary keeps all finished chunks


#: A writer killed in the middle of an atomic write: half the new bytes are in its temporary.
KILLED_WRITER = r"""
import os, signal, sys
from harness.atomic import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    tmp.write_bytes(b"half of the new")
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_writer_killed_mid_write_leaves_the_previous_file_whole(tmp_path):
    target = tmp_path / "result.json"
    write_atomic(target, b'{"old": true}')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    done = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(target)], env=env)
    assert done.returncode == -signal.SIGKILL
    assert target.read_bytes() == b'{"old": true}'
    write_atomic(target, b'{"new": true}')
    assert target.read_bytes() == b'{"new": true}'


def test_a_failed_atomic_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "summary.md"
    write_atomic(target, b"old")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.md"]


def test_stitches_recordings_are_written_atomically(tmp_path, monkeypatch):
    """write_stitches goes through write_atomic: a failing write leaves the previous file."""
    path = tmp_path / "Suturing_S01.txt"
    first = Recording("Suturing_S01", "S", "01", np.arange(2 * 76, dtype=float).reshape(2, 76), np.array([0, 1]),
                      np.arange(2))
    stitches.write_stitches(path, first)
    before = path.read_bytes()

    def failing(target, data):
        with atomic_path(target) as tmp:
            tmp.write_bytes(data[: len(data) // 2])
            raise OSError("no space left on device")

    monkeypatch.setattr(stitches, "write_atomic", failing)
    second = Recording("Suturing_S01", "S", "01", -first.kinematics, np.array([2, 3]), np.arange(2))
    with pytest.raises(OSError, match="no space"):
        stitches.write_stitches(path, second)
    assert path.read_bytes() == before
    assert np.array_equal(stitches.read_stitches(path).kinematics, first.kinematics)


#: A target-reaching run whose process kills itself at 2.5 s of simulated time (a tick hook).
KILLED_RUN = r"""
import os, signal, sys
from pathlib import Path
from harness.reaching.runner import run_scenario
from harness.scenarios import load_scenario

class KillAt:
    def before_tick(self, now, rig, hands):
        pass

    def after_tick(self, now, rig):
        if now >= 2.5:
            os.kill(os.getpid(), signal.SIGKILL)

run_scenario(load_scenario("target-reaching"), seed=1, out_dir=Path(sys.argv[1]), hooks=[KillAt()])
"""


@pytest.mark.slow
def test_a_target_reaching_run_killed_with_sigkill_reads_back_to_its_last_flushed_second(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    done = subprocess.run([sys.executable, "-c", KILLED_RUN, str(tmp_path)], env=env, capture_output=True)
    assert done.returncode == -signal.SIGKILL, done.stderr.decode()[-2000:]
    back = read_recording(tmp_path / "run.mcap")
    assert not back.complete
    times = [t for _, t, _ in back.messages]
    assert times == sorted(times) and 2.0 <= times[-1] < 2.5  # chunks finish every 1 s of recording time
    per_topic = Counter(topic for topic, _, _ in back.messages)
    # 50 Hz from 0.02 s up to the flush that the first message at 2.0 s sets off (the chunks open
    # at 0 s, with the run_start event)
    assert per_topic["/psm1/measured_js"] >= 99 and per_topic["/psm1/supervisor"] >= 99
