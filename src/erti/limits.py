"""Resource limits: what erti refuses before it allocates, and short messages.

Every reader and every command checks the sizes a file, a scene or a config *declares*
(array shapes, numbers of bins, spots, range cells) against one memory budget before
allocating anything, so that a small file declaring a huge array gives one line
``erti: error: ...`` instead of exhausting the machine. The budget is
:data:`DEFAULT_MEMORY_BUDGET_BYTES` (4 GiB) unless the environment variable
``ERTI_MEMORY_BUDGET_GIB`` gives another figure (a positive number of GiB). The
rationale and the figures are in ``docs/limits.md``.
"""

from __future__ import annotations

import math
import os
import reprlib

from erti.errors import ErtiError

__all__ = [
    "DEFAULT_MEMORY_BUDGET_BYTES",
    "MEMORY_BUDGET_ENV",
    "check_memory",
    "format_bytes",
    "integral",
    "memory_budget_bytes",
    "short_repr",
]

#: Default memory budget of one erti command (bytes): 4 GiB.
DEFAULT_MEMORY_BUDGET_BYTES = 4 * 2**30

#: Environment variable overriding the budget, in GiB (e.g. ``ERTI_MEMORY_BUDGET_GIB=16``).
MEMORY_BUDGET_ENV = "ERTI_MEMORY_BUDGET_GIB"

_REPR = reprlib.Repr()
_REPR.maxstring = 40
_REPR.maxother = 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4
_REPR.maxlevel = 2


#: Largest float taken as an integer: every integer up to it is exact in a double.
_MAX_EXACT_FLOAT = 2.0**53


def integral(value: object) -> int | None:
    """``value`` as an ``int`` if it is one, or a float with an integral value, else None.

    A config writes ``iterations: 1e4`` for ten thousand moves, which YAML 1.2 (and the
    command line's ``--iterations 1e4``) reads as the float 10000.0; it means the
    integer. ``2.5``, NaN, infinities, booleans and floats beyond 2**53 (where doubles
    skip integers) are not integers.
    """
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if (
        isinstance(value, float)
        and math.isfinite(value)
        and value.is_integer()
        and abs(value) <= _MAX_EXACT_FLOAT
    ):
        return int(value)
    return None


def short_repr(value: object) -> str:
    """A repr of ``value`` bounded to about 80 characters, whatever its size or nesting.

    Used in error messages so that a value built by a YAML alias bomb, or a list of a
    million numbers, still gives a one-line message of bounded size.
    """
    text = _REPR.repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def format_bytes(nbytes: float) -> str:
    """``nbytes`` in the largest binary unit that keeps the figure >= 1 (``"8.7 GiB"``)."""
    value = float(nbytes)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(value) < 1024 or unit == "PiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} PiB"  # pragma: no cover - loop always returns


def memory_budget_bytes() -> int:
    """The memory budget (bytes): ``$ERTI_MEMORY_BUDGET_GIB`` GiB, else 4 GiB.

    Raises
    ------
    ErtiError
        If the environment variable is set but not a positive finite number.
    """
    text = os.environ.get(MEMORY_BUDGET_ENV, "").strip()
    if not text:
        return DEFAULT_MEMORY_BUDGET_BYTES
    try:
        gib = float(text)
    except ValueError:
        gib = float("nan")
    if not (gib > 0 and gib < 2**20):
        raise ErtiError(f"{MEMORY_BUDGET_ENV}={short_repr(text)}: must be a positive number of GiB")
    return int(gib * 2**30)


def check_memory(nbytes: float, what: str, source: str) -> None:
    """Refuse work that would need more than the memory budget.

    Parameters
    ----------
    nbytes : float
        Estimated memory the work needs (bytes).
    what : str
        What needs it, e.g. ``"counts of 3124 x 2000000 bins"``.
    source : str
        The file, setting or scene that declared it (starts the message).

    Raises
    ------
    ErtiError
        ``"<source>: <what> would need 8.7 GiB, more than the memory budget of 4.0 GiB
        (set ERTI_MEMORY_BUDGET_GIB to change it)"``.
    """
    budget = memory_budget_bytes()
    if not nbytes <= budget:
        raise ErtiError(
            f"{source}: {what} would need {format_bytes(nbytes)}, more than the memory "
            f"budget of {format_bytes(budget)} (set {MEMORY_BUDGET_ENV} to change it)"
        )


def reconstruction_memory_bytes(meas, settings) -> float:
    """Estimated peak memory (bytes) of reconstructing ``meas`` with ``settings``.

    The two arrays that grow without bound with the inputs (``inference/init.py``):

    * the birth-range distribution, a few float64 arrays of ``num_wedges x num_cells``,
      with ``num_cells = (max_range - min_range) / range_step + 1``;
    * the matched-filter templates, ``num_widths x window_bins x bins`` float64, one
      per distinct model wedge width, over the analysis bins after time rebinning;

    plus the posterior samples kept (``chains x levels x samples x num_wedges`` facet
    rows of a few numbers each). The ranges default to the measurement's window.

    Parameters
    ----------
    meas : Measurement
    settings : ReconstructionSettings

    Returns
    -------
    float
        Bytes; an upper-bound estimate within a factor of about 2.
    """
    import numpy as np

    from erti.constants import SPEED_OF_LIGHT_M_PER_S

    half_c = 0.5 * SPEED_OF_LIGHT_M_PER_S
    num_wedges = max(1, meas.num_spots - 1)
    t0 = meas.first_bin_s or 0.0
    window_end_m = half_c * (t0 + meas.num_bins * meas.bin_width_s)
    step = settings.range_step_m or half_c * meas.bin_width_s
    r_min = settings.min_range_m if settings.min_range_m is not None else 0.0
    r_max = settings.max_range_m if settings.max_range_m is not None else window_end_m
    num_cells = max(1.0, (r_max - r_min) / step + 1)
    bins = meas.num_bins / settings.time_rebin
    widths = meas.wedge_edges_rad[:, 1] - meas.wedge_edges_rad[:, 0]
    num_widths = len(np.unique(np.round(widths * settings.width_factor, 12)))
    samples = settings.iterations * (1 - settings.burn_in_fraction) / settings.thin + 1
    return (
        4.0 * 8 * num_wedges * num_cells
        + 8.0 * num_widths * bins * bins
        + 8.0 * 8 * settings.chains * settings.levels * samples * num_wedges
    )
