"""Shared test fixtures: the 2020 data folder and small helpers."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))


def _require_shared_data() -> Path:
    if SHARED_DATA.is_dir() and any(SHARED_DATA.glob("*.mat")):
        return SHARED_DATA
    message = f"the 2020 data folder {SHARED_DATA} is missing"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{message} (CI=true: tests that need it must not skip)")
    pytest.skip(message)


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """Folder of the 2020 measurements (../shared/data/erti2020); fails loudly in CI."""
    return _require_shared_data()


CHROMIUM = "/usr/bin/chromium"


@pytest.fixture
def chromium() -> str:
    """Path of Debian's chromium for playwright, or a skip; in CI (CI=true) a failure."""
    missing = []
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the playwright package (pip install -e '.[test]')")
    if not (Path(CHROMIUM).is_file() or shutil.which("chromium")):
        missing.append("Debian's chromium (make browser)")
    if missing:
        message = "browser test needs " + " and ".join(missing)
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message + " (CI=true: must not skip)")
        pytest.skip(message)
    return CHROMIUM if Path(CHROMIUM).is_file() else shutil.which("chromium")
