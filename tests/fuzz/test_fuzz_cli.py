"""Property-based fuzzing of command lines, in-process and as real processes.

Each case takes a valid command line of one subcommand and applies one misuse that must
be refused before any work: an unknown option, a bad or negative seed, a non-integer
count, an output that is a directory, read-only, in a missing folder, the input itself
or another output, an input that is a FIFO or a directory, an impossible spot span or
cell size. A few of the cases run through the installed ``erti`` script (real process,
real argv parsing and exit status); the rest through :func:`erti.cli.main`.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from harness import CASES, check_refused, erti_executable
from hypothesis import given
from hypothesis import strategies as st
from profiles import fast, slow
from test_fuzz_files import _measurement, _valid_result, case_folder

from erti.io.hdf5 import write_measurement

_MISUSES = {
    "info": ["bogus_option", "missing_input", "fifo", "directory", "span"],
    "reconstruct": [
        "bogus_option", "seed", "count", "out_dir", "out_is_input", "samples_is_out",
        "report_is_out", "report_dir", "missing_folder", "read_only", "fifo", "directory",
        "span", "config_is_out", "missing_input",
    ],
    "simulate": ["bogus_option", "seed", "out_dir", "out_is_input", "missing_folder", "read_only",
                 "no_output", "missing_input"],
    "export": ["bogus_option", "out_dir", "out_is_input", "read_only", "format", "cell",
               "missing_input", "fifo"],
    "report": ["bogus_option", "out_dir", "out_is_input", "read_only", "missing_input"],
    "plot": ["bogus_option", "out_file", "missing_input", "fifo"],
}  # fmt: skip


@st.composite
def argv_cases(draw):
    """(command, misuse, value drawn for it)."""
    command = draw(st.sampled_from(sorted(_MISUSES)))
    misuse = draw(st.sampled_from(_MISUSES[command]))
    value = None
    if misuse == "bogus_option":
        value = "--" + draw(st.from_regex(r"[a-z]{3,12}", fullmatch=True)) + "-zz"
    elif misuse == "seed":
        value = draw(
            st.one_of(
                st.integers(max_value=-1).map(str),
                st.sampled_from(["x", "1e3", "1.5", "", str(2**63), "0x10"]),
            )
        )
    elif misuse == "count":
        value = (
            draw(st.sampled_from(["--iterations", "--chains"])),
            draw(st.sampled_from(["0", "-5", "abc", "1.5", "1", "99999999999"])),
        )
        if value[0] == "--chains" and value[1] == "1":
            value = ("--chains", "0")
    elif misuse == "span":
        value = draw(st.sampled_from(["1e-6", "0", "-1", "4", "nan", "inf", "x"]))
    elif misuse == "cell":
        value = draw(st.sampled_from(["0", "-1", "nan", "inf", "x"]))
    elif misuse == "format":
        value = draw(st.sampled_from([".txt", "", ".json", ".stl"]))
    return command, misuse, value


def _inputs(folder: Path) -> dict[str, Path]:
    meas = folder / "m.h5"
    write_measurement(_measurement(), meas)
    result = folder / "r.json"
    result.write_text(json.dumps(_valid_result()))
    scene = folder / "s.yaml"
    scene.write_text("walls: [{p0: [-1, 0.5], p1: [1, 0.5], height_m: 1}]\n")
    (folder / "a_dir").mkdir()
    fifo = folder / "pipe"
    os.mkfifo(fifo)
    ro = folder / "ro.out"
    ro.write_bytes(b"read-only\n")
    ro.chmod(0o444)
    return {"meas": meas, "result": result, "scene": scene, "fifo": fifo, "ro": ro}


def _argv(case, folder: Path, files: dict[str, Path]) -> list[str]:
    command, misuse, value = case
    out = str(folder / "out.json")
    base = {
        "info": ["info", str(files["meas"])],
        "reconstruct": ["reconstruct", str(files["meas"]), "-o", out, "--quiet"],
        "simulate": ["simulate", str(files["scene"]), "-o", str(folder / "new.h5")],
        "export": ["export", str(files["result"]), "-o", str(folder / "room.ply")],
        "report": ["report", str(files["result"]), "-o", str(folder / "r.html")],
        "plot": ["plot", str(files["result"]), "-o", str(folder / "figures")],
    }[command]
    argv = list(base)
    out_index = argv.index("-o") + 1 if "-o" in argv else None
    if misuse == "bogus_option":
        argv.append(value)
    elif misuse == "seed":
        argv.append(f"--seed={value}")
    elif misuse == "count":
        argv += list(value)
    elif misuse == "out_dir":
        argv[out_index] = str(folder / "a_dir")
    elif misuse == "out_file":
        argv[out_index] = str(folder / "out.json")  # plot: an existing file is not a folder
    elif misuse == "out_is_input":
        argv[out_index] = argv[1]
    elif misuse == "samples_is_out":
        argv += ["--samples", out]
    elif misuse == "report_is_out":
        argv += ["--report", out]
    elif misuse == "report_dir":
        argv += ["--report", str(folder / "a_dir")]
    elif misuse == "config_is_out":
        config = folder / "c.yaml"
        config.write_text("chains: 1\n")
        argv += ["--config", str(config)]
        argv[out_index] = str(config)
    elif misuse == "missing_folder":
        argv[out_index] = str(folder / "no" / "such" / "x.out")
    elif misuse == "read_only":
        argv[out_index] = str(files["ro"])
        if command == "export":
            ro = folder / "ro.ply"
            ro.write_bytes(b"ply\n")
            ro.chmod(0o444)
            argv[out_index] = str(ro)
    elif misuse == "fifo":
        argv[1] = str(files["fifo"])
    elif misuse == "directory":
        argv[1] = str(folder / "a_dir")
    elif misuse == "span":
        argv += ["--spot-span-rad", value]
    elif misuse == "cell":
        argv[out_index] = str(folder / "grid.npz")
        argv += ["--cell-size-m", value]
    elif misuse == "format":
        argv[out_index] = str(folder / f"room{value}")
    elif misuse == "no_output":
        argv = argv[:2]
    elif misuse == "missing_input":
        argv[1] = str(folder / "absent.file")
        if command == "reconstruct" and value is None:
            argv = [a for i, a in enumerate(argv) if i != 1]  # no INPUT at all
    return argv


def _check_argv(case, *, real_process: bool = False) -> None:
    with case_folder() as folder:
        files = _inputs(folder)
        check_refused(_argv(case, folder, files), folder, "argv", subprocess_run=real_process)


@fast(80)
@given(argv_cases())
def test_command_lines_fast(case):
    _check_argv(case)


@slow(300, 606)
@given(argv_cases())
def test_command_lines_slow(case):
    _check_argv(case)


@fast(3)
@given(argv_cases())
def test_command_lines_real_process_fast(case):
    _check_argv(case, real_process=True)


@slow(8, 707)
@given(argv_cases())
def test_command_lines_real_process_slow(case):
    _check_argv(case, real_process=True)


# --- fixed real-process cases: FIFO, closed pipe ---------------------------------------
def test_fifo_input_does_not_hang(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    (tmp_path / "out.json").write_bytes(b"{}")
    message = check_refused(["info", str(fifo)], tmp_path, "argv", subprocess_run=True)
    assert "FIFO" in message


@pytest.mark.parametrize("argv", [["reconstruct", "--print-config"], ["simulate", "--list"]])
def test_closed_stdout_is_quiet(argv):
    """A reader that is gone before erti writes (``| head -1`` that already exited): no
    BrokenPipeError traceback, the SIGPIPE status 141."""
    with subprocess.Popen(
        [erti_executable(), *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
    ) as proc:
        proc.stdout.close()  # the reader goes away before anything is written
        err = proc.stderr.read().decode()
        rc = proc.wait(timeout=60)
    CASES["subprocess"] += 1
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert err == "" and rc == 141, (rc, err)


def test_closed_stdout_info(tmp_path):
    """``erti info FILE | head -1`` through a real shell pipeline, repeated."""
    path = tmp_path / "m.h5"
    write_measurement(_measurement(), path)
    for _ in range(3):
        done = subprocess.run(
            f"set -o pipefail; '{erti_executable()}' info '{path}' | head -1",
            shell=True,
            executable="/bin/bash",
            capture_output=True,
            text=True,
            timeout=60,
        )
        CASES["subprocess"] += 1
        assert "Traceback" not in done.stderr, done.stderr
        assert done.stdout.startswith("file "), done.stdout
        assert done.returncode in (0, 141)
