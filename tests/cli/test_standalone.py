"""The repository stands alone: it cites papers and its own docs/, nothing outside it."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _texts():
    for folder in ("src", "docs", "benchmarks", "studies"):
        for path in sorted((REPO / folder).rglob("*")):
            if path.suffix in (".py", ".md", ".yaml", ".js", ".html") and path.is_file():
                yield path
    yield REPO / "README.md"


def test_no_citation_of_documents_outside_the_repository():
    offenders = []
    for path in _texts():
        text = path.read_text(encoding="utf-8", errors="replace")
        for pattern in (
            "erti-model",
            "real-data.md",
            "style.md",
            "shared/docs",
            "/work/",
            "/home/",
        ):
            if pattern in text:
                offenders.append(f"{path.relative_to(REPO)}: {pattern}")
    assert offenders == []


def test_every_cited_doc_exists():
    missing = []
    for path in _texts():
        text = path.read_text(encoding="utf-8", errors="replace")
        for name in re.findall(r"docs/([\w.-]+\.md)", text):
            if not (REPO / "docs" / name).is_file():
                missing.append(f"{path.relative_to(REPO)}: docs/{name}")
    assert missing == []
