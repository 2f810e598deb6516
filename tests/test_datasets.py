"""The 2020 data by name: offline against a local HTTP server serving copies of a few files.

The server (python's http.server in a thread, on 127.0.0.1) serves a temporary folder
holding byte copies of three small 2020 files and, under the name of a fourth, a file
whose bytes differ (so its SHA-256 is wrong). The expected checksums are the release's
own ``SHA256SUMS`` next to the data, read independently of erti's registry.
"""

from __future__ import annotations

import functools
import hashlib
import http.server
import shutil
import threading

import numpy as np
import pytest

from erti import datasets
from erti.cli import main
from erti.errors import ErtiError
from erti.io.mat import read_mat
from erti.io.read import read_measurement

GOOD = ("mannequin_10s.mat", "mannequin_20s.mat", "board_10s.mat")
BAD = "mannequin_30s.mat"  # served with altered bytes


def _sha256(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _release_sums(data_dir) -> dict[str, str]:
    out = {}
    for line in (data_dir / "SHA256SUMS").read_text().splitlines():
        digest, name = line.split()
        out[name] = digest
    return out


@pytest.fixture()
def server(tmp_path, data_dir, monkeypatch):
    """A local mirror; ERTI_DATA points at an empty folder so that only the cache is used."""
    served = tmp_path / "served"
    served.mkdir()
    for name in GOOD:
        shutil.copyfile(data_dir / name, served / name)
    corrupt = bytearray((data_dir / BAD).read_bytes())
    corrupt[len(corrupt) // 2] ^= 0xFF
    (served / BAD).write_bytes(bytes(corrupt))
    handler = functools.partial(_QuietHandler, directory=str(served))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    empty = tmp_path / "no-local-data"
    empty.mkdir()
    cache = tmp_path / "cache"
    monkeypatch.setenv("ERTI_DATA", str(empty))
    monkeypatch.setenv("ERTI_DATA_CACHE", str(cache))
    monkeypatch.setenv("ERTI_DATA_URL", f"http://127.0.0.1:{httpd.server_address[1]}/")
    yield cache
    httpd.shutdown()
    httpd.server_close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:  # keep pytest's output clean
        pass


def test_registry_is_the_release_checksums(data_dir):
    sums = _release_sums(data_dir)
    reg = datasets.registry()
    assert {k: v for k, v in sums.items() if not k.startswith("truth/")} == reg
    assert "erti2020:staircase_30s" in datasets.dataset_names()
    # 6 scenes at 30 s and the authors' reconstruction reference_out_staircase_30s
    assert len(datasets.expand_names("erti2020:*_30s")) == 7


def test_fetch_downloads_and_checks(server, data_dir, capsys):
    sums = _release_sums(data_dir)
    assert main(["data", "fetch", "erti2020:mannequin_10s", "erti2020:board_10s"]) == 0
    for name in ("mannequin_10s.mat", "board_10s.mat"):
        assert _sha256(server / name) == sums[name]
    out = capsys.readouterr().out
    assert "downloaded" in out
    # a second fetch does not download again
    assert main(["data", "fetch", "erti2020:board_10s"]) == 0
    assert "already cached" in capsys.readouterr().out


def test_corrupted_download_is_refused(server, capsys):
    assert main(["data", "fetch", "erti2020:mannequin_30s"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: ") and "SHA-256" in err and err.count("\n") == 1
    left = sorted(p.name for p in server.iterdir()) if server.exists() else []
    assert left == []  # neither the bad file nor a partial download is kept


def test_corrupted_cache_file_is_downloaded_again(server, data_dir):
    server.mkdir(parents=True, exist_ok=True)
    (server / "mannequin_20s.mat").write_bytes(b"half a download")
    assert datasets.status("erti2020:mannequin_20s").state == "corrupt"
    path = datasets.fetch("erti2020:mannequin_20s")
    assert _sha256(path) == _release_sums(data_dir)["mannequin_20s.mat"]
    assert datasets.status("erti2020:mannequin_20s").state == "cached"


def test_reader_accepts_a_dataset_name(server, data_dir, capsys):
    meas = read_measurement("erti2020:mannequin_10s")
    direct = read_mat(data_dir / "mannequin_10s.mat")
    np.testing.assert_array_equal(meas.counts, direct.counts)
    assert main(["data", "path", "erti2020:mannequin_10s"]) == 0
    assert capsys.readouterr().out.strip() == str(server / "mannequin_10s.mat")


def test_missing_file_on_server_and_unknown_name(server, capsys):
    assert main(["data", "fetch", "erti2020:staircase_60s"]) == 2  # not served: HTTP 404
    err = capsys.readouterr().err
    assert "404" in err and err.startswith("erti: error: ")
    with pytest.raises(ErtiError, match="unknown dataset"):
        read_measurement("erti2020:no_such_scene")


def test_unreachable_server(server, monkeypatch, capsys):
    import socket

    with socket.socket() as s:  # a port with no server behind it
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setenv("ERTI_DATA_URL", f"http://127.0.0.1:{port}/")
    assert main(["data", "fetch", "erti2020:board_10s"]) == 2
    assert "download from" in capsys.readouterr().err


def test_local_folder_is_preferred_and_checked(tmp_path, data_dir, monkeypatch):
    local = tmp_path / "local"
    local.mkdir()
    shutil.copyfile(data_dir / "board_10s.mat", local / "board_10s.mat")
    (local / "board_20s.mat").write_bytes(b"not the file")
    monkeypatch.setenv("ERTI_DATA", str(local))
    monkeypatch.setenv("ERTI_DATA_CACHE", str(tmp_path / "cache"))
    assert datasets.local_path("erti2020:board_10s") == local / "board_10s.mat"
    assert datasets.local_path("erti2020:board_20s") is None  # wrong checksum: not used
    assert datasets.status("erti2020:board_20s").state == "missing"
