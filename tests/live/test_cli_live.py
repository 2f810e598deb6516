"""``erti live``: replay and watch write a valid map after every spot; errors are one line."""

from __future__ import annotations

import contextlib
import io
import json
import socket
import threading
import time

import numpy as np
import pytest

from erti.cli import main
from erti.io.hdf5 import write_measurement
from erti.live.session import watch
from erti.live.settings import LiveSettings
from erti.live.spotfile import spot_file_name, write_spot_file
from erti.reconstruction import load_reconstruction


def _run(argv):
    """Exit status, stdout and stderr of ``erti ARGV`` (argparse's errors exit)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def box_file(tmp_path_factory, box_measurement):
    path = tmp_path_factory.mktemp("live") / "box.h5"
    write_measurement(box_measurement, path)
    return path


def test_replay_writes_the_map_and_one_line_per_spot(box_file, tmp_path):
    out = tmp_path / "live.json"
    code, _, err = _run(["live", "--replay", str(box_file), "-o", str(out), "--spots", "6"])
    assert code == 0, err
    lines = [x for x in err.splitlines() if x.startswith(("spot ", "final map"))]
    assert len(lines) == 7 and lines[0].startswith("spot 1/6") and "update" in lines[3]
    assert lines[-1].startswith("final map  wedges 5")
    result = load_reconstruction(out)
    assert [w.index for w in result.wedges] == [0, 1, 2, 3, 4]
    assert result.diagnostics["live"]["finished"] is True
    assert [p.name for p in tmp_path.iterdir()] == ["live.json"]  # no temporary left


def test_replay_user_errors_are_one_line(box_file, tmp_path):
    code, _, err = _run(
        ["live", "--replay", str(tmp_path / "none.h5"), "-o", str(tmp_path / "o.json")]
    )
    assert code == 2 and err.count("\n") == 1 and err.startswith("erti: error:")
    code, _, err = _run(["live", "--replay", str(box_file), "-o", str(tmp_path / "no" / "o.json")])
    assert code == 2 and "does not exist" in err
    code, _, err = _run(
        ["live", "--watch", str(tmp_path), "-o", str(tmp_path / "o.json"), "--adaptive"]
    )
    assert code == 2 and "--adaptive needs --replay" in err


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--seed", "-1"], "invalid seed -1"),
        (["--speed", "1e-300"], "speed must be 0 or at least 0.001"),
        (["--speed", "-1"], "speed must be 0 or at least 0.001"),
        (["--adaptive", "--max-dwell-s", "0"], "max dwell must be positive"),
        (["--adaptive", "--dwell-step-s", "1e-300"], "at most 1000 checks per spot"),
    ],
)
def test_impossible_replay_options_are_one_line(box_file, tmp_path, extra, words):
    """Each was a traceback (or, for a maximum dwell of 0, the file's dwell silently)."""
    out = tmp_path / "o.json"
    code, _, err = _run(["live", "--replay", str(box_file), "-o", str(out), *extra])
    assert code == 2 and err.count("\n") == 1 and words in err, err
    assert not out.exists()


def test_port_in_use_is_one_line_exit_2(box_file, tmp_path):
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(1)
    port = sock.getsockname()[1]
    try:
        code, _, err = _run(
            [
                "live",
                "--replay",
                str(box_file),
                "-o",
                str(tmp_path / "o.json"),
                "--serve",
                str(port),
            ]
        )
    finally:
        sock.close()
    assert code == 2
    assert err == f"erti: error: port {port} on 127.0.0.1 is already in use\n"
    assert not (tmp_path / "o.json").exists()


def _write_spots(folder, meas, indices, bad=None):
    for j in indices:
        counts = meas.counts[j] if j != bad else np.full(meas.num_bins, -1)
        write_spot_file(
            folder / spot_file_name(j),
            counts,
            meas.dwell_s,
            meas.bin_width_s,
            first_bin_s=meas.first_bin_s,
            spot_angle_rad=float(meas.spot_angles_rad[j]),
            irf=meas.irf,
        )


def test_watch_skips_a_bad_spot_and_keeps_a_valid_map(box_measurement, tmp_path):
    meas = box_measurement
    folder, out = tmp_path / "spots", tmp_path / "live.json"
    folder.mkdir()
    _write_spots(folder, meas, range(4), bad=2)
    (folder / "spot_0002x.npz").write_bytes(b"garbage")  # unreadable, also skipped
    code, _, err = _run(["live", "--watch", str(folder), "-o", str(out), "--spots", "3", "--quiet"])
    assert code == 0, err
    warnings = [x for x in err.splitlines() if x.startswith("erti: warning: bad spot")]
    assert len(warnings) == 2
    assert "spot_0002.npz" in warnings[0] and "negative counts" in warnings[0]
    assert "spot_0002x.npz: cannot read" in warnings[1]
    result = load_reconstruction(out)
    assert len(result.wedges) == 2  # spots 0, 1, 3 taken


def test_watch_stop_on_bad_spot_leaves_the_last_map(box_measurement, tmp_path):
    meas = box_measurement
    folder, out = tmp_path / "spots", tmp_path / "live.json"
    folder.mkdir()
    _write_spots(folder, meas, range(4), bad=3)
    code, _, err = _run(
        ["live", "--watch", str(folder), "-o", str(out), "--on-bad-spot", "stop", "--quiet"]
    )
    assert code == 2 and err.count("\n") == 1
    assert "bad spot spot_0003.npz" in err and "spot 3" in err
    result = load_reconstruction(out)  # intact: the map after spot 2
    assert len(result.wedges) == 2


def test_watch_takes_files_as_they_appear(box_measurement, tmp_path):
    meas = box_measurement
    folder, out = tmp_path / "spots", tmp_path / "live.json"
    folder.mkdir()
    seen = []

    def writer():
        for j in range(5):
            _write_spots(folder, meas, [j])
            time.sleep(0.05)

    t = threading.Thread(target=writer)
    t.start()
    result = watch(
        folder,
        out,
        settings_for=lambda s: LiveSettings(
            num_bins=s.counts.size,
            bin_width_s=s.bin_width_s,
            first_bin_s=s.first_bin_s,
            irf=s.irf,
            num_spots=5,
            moves_per_spot=300,
            final_moves_per_wedge=50,
        ),
        num_spots=5,
        on_update=lambda u: seen.append((u.spots, json.loads(out.read_text())["wedges"])),
    )
    t.join()
    assert [n for n, _ in seen] == [1, 2, 3, 4, 5, 5]
    assert [len(w) for _, w in seen] == [0, 1, 2, 3, 4, 4]
    assert len(result.wedges) == 4


def test_adaptive_replay_records_each_spots_dwell(box_file, tmp_path):
    out = tmp_path / "live.json"
    code, _, err = _run(
        ["live", "--replay", str(box_file), "-o", str(out), "--adaptive", "--dwell-step-s", "10"]
    )
    assert code == 0, err
    live = load_reconstruction(out).diagnostics["live"]
    assert live["dwell_s"][0] == 15.0  # half the maximum (the file's 30 s)
    assert set(live["dwell_s"][1:]) <= {10.0, 20.0, 30.0}
    assert live["total_dwell_s"] == sum(live["dwell_s"])
    code, _, err = _run(
        ["live", "--replay", str(box_file), "-o", str(out), "--adaptive", "--max-dwell-s", "60"]
    )
    assert code == 2 and "exceeds the measurement's dwell" in err
