"""The generated part of a docs page: the text between ``<!-- NAME:start -->`` and
``<!-- NAME:end -->``, written by a study and read by another (results.md copies it)."""

from __future__ import annotations

from pathlib import Path

from erti.io.atomic import atomic_path


def markers(name: str) -> tuple[str, str]:
    """The start and end markers of block ``name``."""
    return f"<!-- {name}:start -->", f"<!-- {name}:end -->"


def read_between(path: Path, name: str) -> str | None:
    """The block ``name`` of ``path`` (stripped), or None if the page or block is missing."""
    start, end = markers(name)
    text = path.read_text(encoding="utf-8") if path.is_file() else ""
    if start not in text or end not in text:
        return None
    return text[text.index(start) + len(start) : text.index(end)].strip()


def write_between(path: Path, name: str, lines: list[str], title: str) -> None:
    """Replace block ``name`` of ``path`` by ``lines`` (atomically); a missing page is
    created with ``title``, a missing block appended."""
    start, end = markers(name)
    text = path.read_text(encoding="utf-8") if path.exists() else f"# {title}\n"
    if start not in text or end not in text:
        text += f"\n{start}\n{end}\n"
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    with atomic_path(path) as tmp:
        tmp.write_text(head + start + "\n" + "\n".join(lines) + "\n" + end + tail, encoding="utf-8")
