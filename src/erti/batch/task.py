"""What a Dask worker runs for one batch run, and the goodness of fit it reports."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from erti.errors import ErtiError
from erti.measurement import Measurement
from erti.reconstruction import Reconstruction

__all__ = ["RunOutcome", "one_line_error", "reduced_chi2", "run_one", "worker_name"]


@dataclass(frozen=True)
class RunOutcome:
    """What a worker sends back: the result or the one-line error, and where and how long.

    Attributes
    ----------
    result : Reconstruction or None
    error : str or None
        One line; ``None`` when the run succeeded.
    reduced_chi2 : float
        :func:`reduced_chi2` of the result (NaN on error).
    worker : str
        Address of the Dask worker (or ``host:pid`` outside Dask).
    task_s : float
        Wall time of the whole task on the worker (s): reconstruction and fit check.
    """

    result: Reconstruction | None
    error: str | None
    reduced_chi2: float
    worker: str
    task_s: float


def one_line_error(exc: BaseException) -> str:
    """An exception as one line: an ErtiError's own message, else ``Type: message``."""
    text = str(exc).strip().splitlines()
    first = text[0] if text else ""
    if isinstance(exc, ErtiError):
        return first or "error"
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def worker_name() -> str:
    """The current Dask worker's address, else ``hostname:pid``."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        import os
        import socket

        return f"{socket.gethostname()}:{os.getpid()}"


def reduced_chi2(result: Reconstruction, measurement: Measurement) -> float:
    """Mean squared normalised residual of the result's model against its data.

    ``chi2_nu = (1/N) sum_{k,i} (y_ki - g u_ki)^2 / v_ki`` over the wedges ``k`` the
    result kept and the analysis bins ``i`` (rebinned by ``model["time_rebin"]``) at
    ranges ``>= model["min_range_m"]`` where either spot recorded counts; ``y`` is the
    wedge difference ``m_{k+1} - m_k``, ``v = m_{k+1} + m_k`` its Skellam variance
    (docs/inference.md, section 3), ``g u`` the model (gain times the
    closed-form transient of the result's facets and ceiling, with its instrument
    response, plus the result's nuisance terms at their posterior means when it has
    them, :func:`erti.plotting.fit.nuisance_part`, as the fit figure draws). 1 means
    the residuals are as large as the photon noise; the model's known omissions on real
    data (docs/results.md) push it above 1.

    Returns
    -------
    float
        ``chi2_nu``, or NaN if the result carries no gain or no bin qualifies.
    """
    from erti.plotting.fit import model_transients, nuisance_part, wedge_signals_for

    gain = result.model.get("gain")
    if gain is None or not result.wedges:
        return float("nan")
    signals = wedge_signals_for(result, measurement)
    y = np.asarray(signals.y, dtype=float)
    var = np.asarray(signals.variance, dtype=float)
    counted = (np.asarray(signals.lower) + np.asarray(signals.upper)) > 0
    u = model_transients(result, signals.first_bin_s, signals.bin_width_s, y.shape[1], signals.irf)
    r = np.asarray(signals.bin_centers_range_m())
    use = counted & (r >= float(result.model.get("min_range_m") or 0.0))[None, :]
    if not use.any():
        return float("nan")
    expected = float(gain) * u
    nuisance = nuisance_part(result, measurement, expected)  # the nuisance terms, if any
    if nuisance is not None and nuisance.shape == expected.shape:
        expected = expected + nuisance
    resid = (y - expected) ** 2 / var
    return float(resid[use].mean())


def run_one(measurement: Measurement, overrides: dict[str, Any], seed: int) -> RunOutcome:
    """Reconstruct one measurement; never raises for a failing run (the error is returned).

    Parameters
    ----------
    measurement : Measurement
    overrides : dict
        Settings overrides (validated by
        :meth:`~erti.inference.settings.ReconstructionSettings.from_mapping`).
    seed : int
        Seed of :func:`erti.inference.run.reconstruct`.
    """
    from erti.inference.run import reconstruct
    from erti.inference.settings import ReconstructionSettings

    t0 = time.perf_counter()
    where = worker_name()
    try:
        settings = ReconstructionSettings.from_mapping(dict(overrides), source="batch settings")
        result = reconstruct(measurement, settings, seed=seed)
        chi2 = reduced_chi2(result, measurement)
    except Exception as exc:  # a failing run is a row with its error, the batch goes on
        return RunOutcome(None, one_line_error(exc), float("nan"), where, time.perf_counter() - t0)
    return RunOutcome(result, None, chi2, where, time.perf_counter() - t0)
