"""Running ``erti`` on a generated bad input and checking the promises of docs/limits.md.

Every case must end with exit status 2, exactly one line ``erti: error: ...`` on stderr,
no traceback, within :data:`CASE_TIMEOUT_S`, with every pre-existing file in its folder
byte-identical and no new file (no partial output, no temporary file) left behind.

The number of cases run per kind is counted in :data:`CASES` and printed at the end of
the test session (``tests/fuzz/conftest.py``).
"""

from __future__ import annotations

import collections
import contextlib
import io
import os
import signal
import subprocess
import sys
from pathlib import Path

from erti.cli import main

#: Generated cases run in this session, by kind ("mat", "hdf5", ..., "subprocess").
CASES: collections.Counter = collections.Counter()

#: Wall-clock bound of one in-process case (s); a case that takes longer is a hang.
CASE_TIMEOUT_S = 30.0

#: Bound of one subprocess case (s): interpreter start and imports included.
SUBPROCESS_TIMEOUT_S = 90.0


class Hang(Exception):
    """A case ran longer than its time bound."""


@contextlib.contextmanager
def time_limit(seconds: float):
    """Raise :class:`Hang` in the main thread if the body runs longer than ``seconds``."""

    def on_alarm(signum, frame):
        raise Hang(f"no result after {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_in_process(argv: list[str]) -> tuple[int, str, str]:
    """``erti argv`` through :func:`erti.cli.main`: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with (
        time_limit(CASE_TIMEOUT_S),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
    ):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse usage errors and --help
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def erti_executable() -> str:
    """The ``erti`` console script of the running interpreter's environment."""
    exe = Path(sys.executable).parent / "erti"
    if not exe.exists():
        raise AssertionError(f"no erti script beside {sys.executable}")
    return str(exe)


def run_subprocess(argv: list[str], cwd: Path) -> tuple[int, str, str]:
    """``erti argv`` as a real process: (exit status, stdout, stderr)."""
    env = dict(os.environ, PYTHONWARNINGS="error")
    done = subprocess.run(
        [erti_executable(), *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT_S,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    return done.returncode, done.stdout, done.stderr


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every entry of ``folder`` (recursively) with its bytes (None for non-files)."""
    found: dict[str, bytes | None] = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        if path.is_symlink() or not path.is_file():
            found[rel] = None
        else:
            found[rel] = path.read_bytes()
    return found


def check_refused(argv: list[str], folder: Path, kind: str, *, subprocess_run: bool = False) -> str:
    """Run a case that must be refused and assert every promise; returns the message."""
    before = snapshot(folder)
    if subprocess_run:
        rc, out, err = run_subprocess(argv, folder)
        CASES["subprocess"] += 1  # counted once, as a real-process case
    else:
        rc, out, err = run_in_process(argv)
        CASES[kind] += 1
    shown = " ".join(argv)
    assert rc == 2, f"erti {shown}: exit status {rc}, expected 2\nstdout: {out}\nstderr: {err}"
    assert "Traceback" not in err and "Traceback" not in out, f"erti {shown}: traceback\n{err}"
    lines = err.splitlines()
    assert len(lines) == 1, f"erti {shown}: {len(lines)} lines on stderr, expected 1:\n{err}"
    assert lines[0].startswith("erti: error: "), f"erti {shown}: {lines[0]!r}"
    assert len(lines[0]) < 1000, f"erti {shown}: a message of {len(lines[0])} characters"
    after = snapshot(folder)
    assert after == before, (
        f"erti {shown}: the folder changed: new {sorted(set(after) - set(before))}, "
        f"changed {sorted(k for k in before if after.get(k, b'?') != before[k])}"
    )
    return lines[0]
