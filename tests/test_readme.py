"""README.md's commands work from the repository's root as written: each
command of its code blocks runs in a folder laid out as the root (the tree's
entries linked in, .venv and build among them), so that what the commands
write - pick.sp, recordings/, out/ - stays out of the tree. A command that
runs until Ctrl-C is started, seen ready, then interrupted. The few commands
too long for the suite are named in NOT_RUN with the tests that run their
machinery; their command lines are still checked against the parser."""

from __future__ import annotations

import json
import re
import shlex
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

from v15hil.cli import build_parser, command_word

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TIMEOUT_S = 240

# parsed but not run: each takes minutes, or is the suite itself
NOT_RUN = {
    "make demo": "the main job, 100-200 s on 2 cores (tests/validation/test_demo.py runs it "
                 "on the smoke profile)",
    "make test": "the whole test suite, this test among it",
    ".venv/bin/v15 demo": "the main job, 100-200 s (tests/validation/test_demo.py)",
    ".venv/bin/v15 report --profile quick": "plans and executes four rows: minutes "
                                            "(tests/validation/test_report.py)",
    ".venv/bin/v15 identify --truth mismatch --out robot.toml":
        "eleven excitation runs and a fit: minutes (tests/identify/test_identification.py)",
    ".venv/bin/v15 report --truth mismatch --identify": "the report, identification and "
                                                        "replanning: minutes "
                                                        "(tests/validation/test_report.py)",
    ".venv/bin/v15 faults": "the whole catalogue, 30-40 s (tests/fault_scenarios)",
}
# run until Ctrl-C: what each prints when it is ready
SERVES = {
    ".venv/bin/v15 run --external cpu2": "waiting for the external cpu2",
    ".venv/bin/v15 ui": "http://127.0.0.1:8047/",
}
# a name in the README that stands for a file the reader has
PLACEHOLDERS = {"RECORDING.mcap"}


def tour_commands(text: str) -> list[str]:
    """The shell commands of the code blocks of ``text`` (indented or fenced),
    in order, without their comments; comment-only lines continue a comment."""
    out, fenced, last_blank = [], False, True
    in_block = False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            continue
        indented = line.startswith("    ") and (in_block or last_blank)
        in_block = fenced or indented or (in_block and not line.strip())
        last_blank = not line.strip()
        if not (fenced or indented):
            continue
        command = re.sub(r"\s+#.*$", "", line).strip()
        if command and not command.startswith("#"):
            out.append(command)
    return out


COMMANDS = tour_commands(README.read_text())


def _matches(command: str, table) -> str | None:
    return next((k for k in table if command == k or command.startswith(k + " ")
                 or (k.startswith("--") and k in command)), None)


def _written(command: str) -> list[str]:
    """The files ``command`` writes that a later command of the tour reads:
    its ``--out FILE`` and a ``> FILE`` redirection."""
    words = shlex.split(command)
    return [words[i + 1] for i, w in enumerate(words[:-1]) if w in ("--out", ">")]


def _case(command: str):
    return pytest.param(command, id=command.removeprefix(".venv/bin/"))


@pytest.fixture(scope="module")
def root_copy(tmp_path_factory) -> Path:
    """A folder laid out as the repository's root: every entry of the tree
    linked in, except what the tour writes (recordings/, out/, its files)."""
    written = {w for c in COMMANDS for w in _written(c)}
    folder = tmp_path_factory.mktemp("readme-root")
    for entry in ROOT.iterdir():
        name = entry.name
        if name in written or name in ("recordings", "out", "ui-data"):
            continue
        if name.startswith(".") and name != ".venv":
            continue
        (folder / name).symlink_to(entry)
    return folder


def _run(command: str, folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", command], cwd=folder, capture_output=True, text=True,
                          timeout=TIMEOUT_S)


def _run_first(maker: str, folder: Path) -> None:
    done = _run(maker, folder)
    assert done.returncode == 0, f"{maker}: exit {done.returncode}\n{done.stderr[-3000:]}"


def _prepared(command: str, folder: Path) -> str:
    """``command`` with what it reads made first: a file an earlier command of
    the tour writes, a recording for RECORDING.mcap (the tour's lockstep run's)."""
    before = COMMANDS[:COMMANDS.index(command)]
    for word in shlex.split(command)[1:]:
        maker = next((c for c in before if word in _written(c)), None)
        if maker is not None and not (folder / word).exists():
            _run_first(maker, folder)
    for name in PLACEHOLDERS & set(shlex.split(command)):
        if not list((folder / "recordings").glob("run-*.mcap")):
            _run_first(next(c for c in before if " run " in c and "--lockstep" in c), folder)
        made = sorted((folder / "recordings").glob("run-*.mcap"))
        command = command.replace(name, str(made[-1].relative_to(folder)))
    return command


def _serve(command: str, ready: str, folder: Path) -> None:
    """Start ``command``, wait until it prints ``ready``, interrupt it as
    Ctrl-C does, and see it stop."""
    port = re.search(r"127\.0\.0\.1:(\d+)", ready)
    if port:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", int(port[1]))) == 0:
                pytest.skip(f"port {port[1]}, the README's, is in use on this machine")
    proc = subprocess.Popen(["bash", "-c", "exec " + command], cwd=folder, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        t_end = time.monotonic() + TIMEOUT_S
        while not any(ready in line for line in lines):
            assert proc.poll() is None, f"exit {proc.returncode} before ready:\n{''.join(lines)}"
            assert time.monotonic() < t_end, f"not ready in {TIMEOUT_S} s:\n{''.join(lines)}"
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(10)
    assert rc in (0, 130, -signal.SIGINT), f"exit {rc} after Ctrl-C:\n{''.join(lines)}"


def test_the_readme_says_where_the_commands_run_from():
    text = " ".join(README.read_text().split())
    assert "from the repository's root" in text
    assert len(COMMANDS) >= 20 and all(c.startswith((".venv/bin/", "make ")) for c in COMMANDS)


@pytest.mark.parametrize("command", [c for c in COMMANDS if _matches(c, NOT_RUN)])
def test_a_command_too_long_for_the_suite_parses(command):
    words = shlex.split(command)
    if words[0] == "make":      # the target exists (make -n runs nothing)
        done = subprocess.run(["make", "-n", *words[1:]], cwd=ROOT, capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        return
    argv = words[1:]
    assert build_parser(command_word(argv)).parse_args(argv).func


@pytest.mark.parametrize("command", [_case(c) for c in COMMANDS if not _matches(c, NOT_RUN)])
def test_a_readme_command_works_as_written(command, root_copy):
    served = _matches(command, SERVES)
    if served:
        _serve(command, SERVES[served], root_copy)
        return
    done = _run(_prepared(command, root_copy), root_copy)
    assert done.returncode == 0, f"exit {done.returncode}\n{done.stderr[-3000:]}"
    if "--json" in shlex.split(command):
        json.loads(done.stdout)
