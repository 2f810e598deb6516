"""Helpers of the batch tests: the small simulated room and manifest files."""

from __future__ import annotations

from pathlib import Path

from erti.scene import Scene

ITERATIONS = 40


def box_scene() -> Scene:
    return Scene.from_dict(
        {
            "name": "box",
            "walls": [
                {"p0": [-1.0, 0.0], "p1": [-1.0, 1.2], "height_m": 1.8},
                {"p0": [-1.0, 1.2], "p1": [1.2, 1.2], "height_m": 1.8},
                {"p0": [1.2, 1.2], "p1": [1.2, 0.0], "height_m": 1.8},
            ],
            "ceiling": {"height_m": 1.8, "albedo": 1.0},
        }
    )


def write_manifest(folder: Path, text: str, name: str = "manifest.yaml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path
