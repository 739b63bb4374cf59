"""A recording that cannot be written is a fault of the run: the writer
stops at the first failed write (what is on disk stays readable as a
truncated recording), the supervisor stops the run safely, and `v15 run`
exits 1 with the reason in its JSON, in one line, no traceback."""

from __future__ import annotations

import errno
import json
import shutil
import subprocess
import sys

import pytest

from station.recording.mcap_reader import read_recording
from station.recording.mcap_writer import RecordingWriter


class _FullDisk:
    """A file whose writes fail with ENOSPC after ``room`` bytes (the unit
    test's stand-in for a full file system)."""

    def __init__(self, inner, room: int) -> None:
        self.inner, self.room = inner, room

    def write(self, data):
        if self.room < len(data):
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(data)
        return self.inner.write(data)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def test_the_writer_stops_at_the_first_failed_write(tmp_path):
    w = RecordingWriter(tmp_path / "r.mcap", {"settings": {}})
    w._file = w._writer._stream = _FullDisk(w._file, 40_000)
    n = 0
    while w.failed is None and n < 100_000:
        w.write("v15/cpu2/state", n * 10.0, n + 1, json.dumps({"t_ms": n * 10, "q": [n, 0, 0]})
                .encode())
        w.flush()
        n += 1
    assert w.failed == "cannot be written (No space left on device)" and w.closed
    w.write("v15/cpu2/state", 0.0, 1, b"{}")       # later writes are dropped, never raise
    w.close({"cycles": n})
    rec = read_recording(tmp_path / "r.mcap")
    assert not rec.complete and rec.messages      # truncated, and readable up to there


def _mount_tmpfs(path, size: str) -> bool:
    if shutil.which("mount") is None:
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                       capture_output=True)
    return r.returncode == 0


def test_v15_run_on_a_full_disk_stops_with_the_reason(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    if not _mount_tmpfs(disk, "2m"):
        pytest.skip("no tmpfs could be mounted here (needs root): the writer's unit test "
                    "above covers the failed write")
    try:
        (disk / "fill").write_bytes(b"\0" * (1900 * 1024))
        r = subprocess.run([sys.executable, "-m", "v15hil.cli", "run", "--lockstep",
                            "--duration", "5", "--planner", "sinewave", "--record",
                            str(disk / "r.mcap"), "--json"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 1, r.stderr
        assert "Traceback" not in r.stderr
        summary = json.loads(r.stdout)
        assert any("cannot be written (No space left on device)" in f for f in summary["faults"])
        rec = read_recording(disk / "r.mcap")
        assert not rec.complete and rec.messages
        # the safe stop: the last plant sample recorded shows power off or the run cut early
        assert summary["duration_s"] < 5.0
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)
