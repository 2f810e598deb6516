"""Inputs and outputs shared by the subcommands: loading results, checking paths, seeds.

Every command checks all its output paths *before* doing any work
(:func:`check_outputs`): an output that is a directory, read-only, in a missing folder,
the same file as an input, or the same file as another output is refused up front, so
that an hour of sampling is never lost to a typo and no input is ever overwritten.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterable
from pathlib import Path

from erti.errors import ErtiError
from erti.io.atomic import check_output_path
from erti.io.files import file_sha256
from erti.limits import integral
from erti.reconstruction import Reconstruction, load_reconstruction

#: Largest seed accepted on the command line (numpy seeds are non-negative integers).
MAX_SEED = 2**63 - 1


def seed_type(text: str) -> int:
    """argparse type of ``--seed``: an integer in ``[0, 2**63 - 1]``."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid seed {text[:40]!r}: not an integer") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(
            f"invalid seed {value}: must be a non-negative integer below 2**63"
        )
    return value


def count_type(text: str) -> int:
    """argparse type of a count (``--iterations``, ``--chains``, ``--workers``): an
    integer, also written as an integral float (``1e4``, ``3000.0``) as a config file
    may write it; ``2.5``, ``nan`` and values beyond 2**53 are not counts. The range is
    checked by the settings, which name the option."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = integral(float(text))
    except ValueError:
        value = None
    if value is None:
        raise argparse.ArgumentTypeError(f"invalid count {text[:40]!r}: not an integer")
    return value


def path_arg(text: str) -> str:
    """argparse type of a file or folder option: any path but the empty one (an unset
    shell variable, ``-o "$OUT"``, would otherwise mean 'here', or 'not given')."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path")
    return text


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        return False
    return os.path.realpath(a) == os.path.realpath(b)


def _input_files(inputs: Iterable) -> Iterable[tuple[str | os.PathLike, Path]]:
    """Each input as (as given, file): a dataset name (``erti2020:NAME``) stands for the
    local copy it resolves to and for its place in the download cache (no download)."""
    from erti import datasets

    for source in inputs:
        if source is None:
            continue
        if datasets.is_dataset_name(source):
            state = datasets.status(str(source))  # an unknown name: ErtiError, up front
            if state.path is not None:
                yield source, state.path
            yield source, datasets.cache_dir() / state.file
        else:
            yield source, Path(source)


def check_outputs(outputs: dict[str, str | os.PathLike | None], inputs: Iterable = ()) -> None:
    """Refuse unusable outputs before any work is done.

    Parameters
    ----------
    outputs : dict
        Option name (``"-o"``, ``"--samples"``) -> path, or ``None`` if not given.
    inputs : iterable of path-like
        Files the command reads; no output may be one of them.

    Raises
    ------
    ErtiError
        An output is a directory (or written as one, ``out.h5/``), read-only, not a
        regular file, in a missing or unwritable folder, one of the inputs, or the same
        file as another output.
    """
    for opt, p in outputs.items():
        # Path() drops a trailing slash: 'out.h5/' (a folder, to the shell and to cp)
        # would silently become the file 'out.h5'
        if isinstance(p, str) and p.endswith(("/", os.sep)):
            raise ErtiError(f"{opt} {p}: ends with '/', a folder; give an output file name")
    given = [(opt, Path(p)) for opt, p in outputs.items() if p is not None]
    sources = list(_input_files(inputs))
    for opt, path in given:
        try:
            check_output_path(path)
        except ErtiError as exc:
            raise ErtiError(f"{opt} {exc}") from None
        for source, file in sources:
            if _same_file(path, file):
                named = source if str(source) == str(file) else f"{file} ({source})"
                raise ErtiError(f"{opt} {path}: is the input file {named}; not overwritten")
    for i, (opt_a, a) in enumerate(given):
        for opt_b, b in given[i + 1 :]:
            if _same_file(a, b):
                raise ErtiError(
                    f"{opt_a} and {opt_b} name the same file {a}; one would replace the other"
                )


def load_result(path: str) -> Reconstruction:
    """A reconstruction JSON file, or the authors' ``reference_out_*.mat`` (converted)."""
    p = Path(path)
    if p.suffix.lower() == ".mat":
        from erti.io.reference2020 import read_reference_reconstruction

        return read_reference_reconstruction(p)
    return load_reconstruction(p)


def _note(message: str) -> None:
    print(f"erti: note: {message}", file=sys.stderr)


def load_measurement(result: Reconstruction, result_path: str, explicit: str | None):
    """The measurement named by ``--measurement``, else the result's input if it is found.

    The result records its input's absolute path and SHA-256 (``input``,
    ``input_sha256``). An explicit file that cannot be read is an error; one whose hash
    differs from the recorded one is used with a warning on stderr. Without
    ``--measurement`` the recorded path, then the same name beside the result, are
    tried; a file found there is used only if its hash matches (when one is recorded).
    When none is usable, a note on stderr says why, and the figures that need data
    are skipped.
    """
    from erti.io.read import read_measurement

    recorded = getattr(result, "input_sha256", "") or ""
    if explicit is not None:
        meas = read_measurement(explicit)
        if recorded and file_sha256(explicit) != recorded:
            print(
                f"erti: warning: {explicit} is not the measurement this result was "
                f"reconstructed from (SHA-256 differs from the recorded {recorded[:12]}...)",
                file=sys.stderr,
            )
        return meas
    if not result.input:
        _note("the result names no input measurement; give --measurement FILE")
        return None
    name = Path(result.input)
    candidates = [name, Path(result_path).parent / name, Path(result_path).parent / name.name]
    seen: list[Path] = []
    for candidate in candidates:
        if candidate in seen or not candidate.is_file():
            continue
        seen.append(candidate)
        if recorded and file_sha256(candidate) != recorded:
            _note(f"not using {candidate}: its SHA-256 differs from the result's input")
            continue
        try:
            return read_measurement(candidate)
        except ErtiError as exc:
            _note(f"not using the result's input ({exc})")
            return None
    if not seen:
        _note(f"the result's input {result.input} was not found; give --measurement FILE")
    return None
