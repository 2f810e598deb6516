"""The batch manifest: which inputs, seeds and settings to reconstruct, as a list of runs.

A manifest (YAML) names the work::

    inputs: ["../shared/data/erti2020/*_30s.mat", "erti2020:staircase_*", "scans/a.h5"]
    seeds: [0, 1, 2]                            # default [0]
    settings: {iterations: 3000}                # optional, the keys of --config
    sweep: {irf_fwhm_s: [1.0e-10, 1.25e-10]}    # optional: a grid, crossed with the rest

Paths and globs are relative to the manifest's folder; ``erti2020:<pattern>`` names the
2020 files (:mod:`erti.datasets`). The runs are every input x seed x sweep point; each
writes ``runs/<input stem>.s<seed>[.<sweep tag>].json`` below the output folder.
"""

from __future__ import annotations

import glob
import itertools
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from erti import datasets
from erti.errors import ErtiError
from erti.inference.settings import ReconstructionSettings

__all__ = ["Manifest", "RunSpec", "load_manifest", "plan_runs"]

_KEYS = ("inputs", "seeds", "settings", "sweep")


@dataclass(frozen=True)
class Manifest:
    """A validated manifest.

    Attributes
    ----------
    inputs : tuple of str
        Expanded inputs: absolute file paths or dataset names (``erti2020:...``), in
        manifest order, without duplicates.
    seeds : tuple of int
        Non-negative seeds.
    settings : dict
        Settings overrides common to every run (validated keys of
        :class:`~erti.inference.settings.ReconstructionSettings`).
    sweep : tuple of (str, tuple)
        Swept settings and their values, in manifest order; the grid is their product.
    source : str
        Where the manifest came from (for messages).
    """

    inputs: tuple[str, ...]
    seeds: tuple[int, ...] = (0,)
    settings: Mapping[str, Any] | None = None
    sweep: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    source: str = "manifest"

    @classmethod
    def from_mapping(
        cls, d: Any, *, base_dir: str | os.PathLike = ".", source: str = "manifest"
    ) -> Manifest:
        """Validate a plain mapping (the parsed YAML); relative paths are from ``base_dir``.

        Raises
        ------
        ErtiError
            Not a mapping, unknown key, no inputs, a glob or path matching nothing, an
            unknown dataset, a negative or non-integer seed, an invalid setting or sweep.
        """
        if not isinstance(d, dict):
            raise ErtiError(f"{source}: a manifest must be a mapping with an 'inputs' list")
        unknown = [k for k in d if k not in _KEYS]
        if unknown:
            raise ErtiError(f"{source}: unknown key {unknown[0]!r} (allowed: {', '.join(_KEYS)})")
        inputs = _expand_inputs(d.get("inputs"), Path(base_dir), source)
        seeds = _seeds(d.get("seeds", [0]), source)
        settings = d.get("settings") or {}
        ReconstructionSettings.from_mapping(settings, source=f"{source}: settings")
        sweep = _sweep(d.get("sweep"), settings, source)
        return cls(inputs, seeds, dict(settings), sweep, source)


def load_manifest(path: str | os.PathLike) -> Manifest:
    """Read and validate a YAML manifest (paths relative to its folder), with the bounds
    of :func:`erti.io.structured.parse_yaml` (duplicate keys, alias bombs, deep nesting)."""
    from erti.io.files import read_text
    from erti.io.structured import parse_yaml

    path = Path(path)
    if not path.exists():
        raise ErtiError(f"{path}: no such manifest file")
    d = parse_yaml(read_text(path, "manifest"), str(path))  # a folder, a FIFO: one line
    return Manifest.from_mapping(d, base_dir=path.resolve().parent, source=str(path))


def _expand_inputs(value: Any, base: Path, source: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value:
        raise ErtiError(f"{source}: 'inputs' must list at least one path, glob or dataset name")
    out: list[str] = []
    for item in value:
        if not isinstance(item, str) or not item.strip():
            raise ErtiError(f"{source}: inputs must be strings, got {item!r}")
        if datasets.is_dataset_name(item):
            if any(ch in item for ch in "*?["):
                found = datasets.expand_names(item)
                if not found:
                    raise ErtiError(f"{source}: no dataset matches {item!r} (see erti data list)")
            else:
                datasets.status(item)  # unknown name -> ErtiError
                found = [item]
        else:
            pattern = Path(item).expanduser()
            pattern = pattern if pattern.is_absolute() else base / pattern
            if any(ch in item for ch in "*?["):
                found = sorted(p for p in glob.glob(str(pattern)) if Path(p).is_file())
                if not found:
                    raise ErtiError(f"{source}: the glob {item!r} matches no file")
            else:
                if pattern.is_dir():
                    raise ErtiError(
                        f"{source}: input {item!r} is a folder, not a measurement file "
                        f"(a glob such as '{item.rstrip('/')}/*.mat' takes its files)"
                    )
                if not pattern.is_file():
                    what = "no such file" if not pattern.exists() else "not a regular file"
                    raise ErtiError(f"{source}: input {item!r}: {what}")
                found = [str(pattern)]
            found = [str(Path(p).resolve()) for p in found]
        out += found
    return tuple(dict.fromkeys(out))


def _seeds(value: Any, source: str) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not value:
        raise ErtiError(f"{source}: 'seeds' must be a non-empty list of integers >= 0")
    for s in value:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ErtiError(f"{source}: seeds must be integers >= 0, got {s!r}")
    return tuple(dict.fromkeys(value))


def _sweep(value: Any, settings: Mapping[str, Any], source: str):
    if value is None:
        return ()
    if not isinstance(value, dict) or not value:
        raise ErtiError(f"{source}: 'sweep' must map setting names to lists of values")
    sweep = []
    for key, values in value.items():
        if not isinstance(values, list) or not values:
            raise ErtiError(f"{source}: sweep.{key} must be a non-empty list of values")
        if key in settings:
            raise ErtiError(f"{source}: {key} is both in settings and in sweep")
        sweep.append((str(key), tuple(values)))
    for point in _grid(tuple(sweep)):
        ReconstructionSettings.from_mapping({**settings, **point}, source=f"{source}: sweep")
    return tuple(sweep)


def _grid(sweep) -> list[dict[str, Any]]:
    keys = [k for k, _ in sweep]
    return [
        dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in sweep))
    ]


def _tag_value(value: Any) -> str:
    if isinstance(value, float):
        text = repr(value) if math.isfinite(value) else str(value)
    elif isinstance(value, (bool, int, str)) or value is None:
        text = str(value)
    else:
        text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return "".join(ch if ch.isalnum() or ch in "+-._" else "_" for ch in text)


def sweep_tag(point: Mapping[str, Any]) -> str:
    """File-name tag of a sweep point: ``key=value`` joined by commas (``""`` if none)."""
    return ",".join(f"{k}={_tag_value(v)}" for k, v in point.items())


@dataclass(frozen=True)
class RunSpec:
    """One reconstruction of a batch.

    Attributes
    ----------
    input : str
        Absolute file path or dataset name.
    stem : str
        The input's name without folder and suffix (``staircase_30s``).
    seed : int
    overrides : dict
        The settings that differ from the defaults for this run (manifest settings and
        the sweep point).
    sweep : dict
        This run's sweep point (empty without a sweep).
    tag : str
        :func:`sweep_tag` of the sweep point.
    output_name : str
        ``<stem>.s<seed>[.<tag>].json``.
    """

    input: str
    stem: str
    seed: int
    overrides: Mapping[str, Any]
    sweep: Mapping[str, Any]
    tag: str
    output_name: str

    @property
    def settings(self) -> ReconstructionSettings:
        """The run's validated settings."""
        return ReconstructionSettings.from_mapping(dict(self.overrides), source=self.output_name)


def _stem(name: str) -> str:
    if datasets.is_dataset_name(name):
        return name.split(":", 1)[1]
    return Path(name).stem


def plan_runs(manifest: Manifest) -> list[RunSpec]:
    """Every run of a manifest: inputs x seeds x sweep points, in that nesting order.

    Raises
    ------
    ErtiError
        If two inputs share a stem (their outputs would collide).
    """
    stems: dict[str, str] = {}
    for name in manifest.inputs:
        stem = _stem(name)
        if stem in stems:
            raise ErtiError(
                f"{manifest.source}: inputs {stems[stem]} and {name} have the same name "
                f"{stem!r}; their outputs would collide"
            )
        stems[stem] = name
    points = _grid(manifest.sweep) if manifest.sweep else [{}]
    runs = []
    for name in manifest.inputs:
        for seed in manifest.seeds:
            for point in points:
                tag = sweep_tag(point)
                out = f"{_stem(name)}.s{seed}" + (f".{tag}" if tag else "") + ".json"
                runs.append(
                    RunSpec(
                        input=name,
                        stem=_stem(name),
                        seed=int(seed),
                        overrides={**(manifest.settings or {}), **point},
                        sweep=dict(point),
                        tag=tag,
                        output_name=out,
                    )
                )
    return runs
