"""Running a live session: spots in (a replayed file or a watched folder), maps out.

After each spot the current map is written to the output JSON atomically
(:mod:`erti.io.atomic`: an interrupted write never damages the previous map) and a
:class:`Update` is handed to the caller (the command prints it, the live view shows it).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from erti.errors import ErtiError
from erti.live.adaptive import AdaptivePolicy, replay_adaptive
from erti.live.core import LiveReconstruction, SpotError
from erti.live.settings import LiveSettings
from erti.live.spotfile import read_spot_file
from erti.measurement import Measurement
from erti.reconstruction import Reconstruction

__all__ = ["MIN_REPLAY_SPEED", "Update", "replay", "watch"]

#: Slowest replay speed accepted (a thousandth of real time); 0 means as fast as possible.
MIN_REPLAY_SPEED = 1e-3


class Update(NamedTuple):
    """One map update.

    Attributes
    ----------
    spots, expected_spots : int, int or None
        Spots done and expected.
    wedges, facets : int
    ceiling_height_m : float
        NaN before the first wedge.
    latency_s : float
        From the spot's arrival to its map written.
    total_dwell_s : float
    result : Reconstruction
    final : bool
        The map after the last spot's final refresh.
    """

    spots: int
    expected_spots: int | None
    wedges: int
    facets: int
    ceiling_height_m: float
    latency_s: float
    total_dwell_s: float
    result: Reconstruction
    final: bool = False

    def line(self) -> str:
        """The one-line progress: spots, facets, ceiling, update latency."""
        of = f"/{self.expected_spots}" if self.expected_spots else ""
        ceil = f"{self.ceiling_height_m:.2f} m" if math.isfinite(self.ceiling_height_m) else "-"
        tag = "final map" if self.final else f"spot {self.spots}{of}"
        return (
            f"{tag}  wedges {self.wedges}  facets {self.facets}  ceiling {ceil}  "
            f"dwell {self.total_dwell_s:.0f} s  update {1e3 * self.latency_s:.0f} ms"
        )


def _publish(live, output, arrival, on_update, final=False) -> Update:
    result = live.snapshot()
    result.save_json(output)
    u = Update(
        spots=live.num_spots,
        expected_spots=live.settings.num_spots,
        wedges=len(result.wedges),
        facets=len(result.facets),
        ceiling_height_m=result.ceiling.height_m if result.ceiling else math.nan,
        latency_s=time.perf_counter() - arrival,
        total_dwell_s=float(sum(live.dwell_s)),
        result=result,
        final=final,
    )
    if on_update is not None:
        on_update(u)
    return u


def replay(
    meas: Measurement,
    output: str | Path,
    *,
    settings: LiveSettings,
    seed=0,
    speed: float = 0.0,
    num_spots: int | None = None,
    adaptive: AdaptivePolicy | None = None,
    on_update: Callable[[Update], None] | None = None,
    finish: bool = True,
) -> Reconstruction:
    """Replay a measurement spot by spot.

    Parameters
    ----------
    meas : Measurement
    output : path
        The map after every spot (replaced atomically).
    settings : LiveSettings
    seed : int or None
        Seed of the sampler (and of the thinning with ``adaptive``).
    speed : float
        ``1``: one spot per dwell (real time), ``S``: ``S`` times faster, ``0``: as fast
        as possible; otherwise at least :data:`MIN_REPLAY_SPEED`.
    num_spots : int, optional
        Stop after this many spots (default all).
    adaptive : AdaptivePolicy, optional
        Choose each spot's dwell with the stopping rule (thinned counts).
    on_update : callable, optional
        Called with every :class:`Update`.
    finish : bool
        After the last spot, run the final refresh and write that map.

    Returns
    -------
    Reconstruction
        The last map written.
    """
    # below a thousandth of real time the waits overflow the clock (1e-300: a traceback)
    if not (math.isfinite(speed) and (speed == 0 or speed >= MIN_REPLAY_SPEED)):
        raise ErtiError(f"speed must be 0 or at least {MIN_REPLAY_SPEED:g}, got {speed}")
    n = meas.num_spots if num_spots is None else min(num_spots, meas.num_spots)
    if n < 2:
        raise ErtiError(f"need at least 2 spots to replay, got {n}")
    live = LiveReconstruction(settings, seed=seed)
    last = None
    start = time.perf_counter()
    if adaptive is not None:
        m = meas.replace(counts=meas.counts[:n], spot_angles_rad=meas.spot_angles_rad[:n])
        mark = [time.perf_counter()]
        elapsed = [0.0]

        def spot_done(j: int) -> None:
            nonlocal last
            last = _publish(live, output, mark[0], on_update)
            elapsed[0] += live.dwell_s[-1]
            if speed > 0:
                time.sleep(max(0.0, start + elapsed[0] / speed - time.perf_counter()))
            mark[0] = time.perf_counter()

        replay_adaptive(m, live, adaptive, rng=seed, on_spot=spot_done)
    else:
        for j in range(n):
            if speed > 0:  # spot j's histogram is complete after (j + 1) dwells
                time.sleep(max(0.0, start + (j + 1) * meas.dwell_s / speed - time.perf_counter()))
            arrival = time.perf_counter()
            live.add_spot(meas.counts[j], meas.dwell_s, float(meas.spot_angles_rad[j]))
            last = _publish(live, output, arrival, on_update)
    if finish:
        last = _publish(live, output, _finish(live), on_update, final=True)
    return last.result


def _finish(live: LiveReconstruction) -> float:
    arrival = time.perf_counter()
    live.finish()
    return arrival


def _spot_files(folder: Path, seen: set[str]) -> list[Path]:
    names = sorted(
        p.name
        for p in folder.iterdir()
        if p.name.endswith(".npz") and not p.name.startswith(".") and p.name not in seen
    )
    return [folder / n for n in names]


def watch(
    folder: str | Path,
    output: str | Path,
    *,
    settings_for: Callable[[object], LiveSettings],
    seed=0,
    num_spots: int | None = None,
    on_bad_spot: str = "skip",
    poll_s: float = 0.05,
    timeout_s: float | None = None,
    on_update: Callable[[Update], None] | None = None,
    on_bad: Callable[[str], None] | None = None,
) -> Reconstruction | None:
    """Take spots from the spot files appearing in ``folder`` (:mod:`erti.live.spotfile`).

    Parameters
    ----------
    folder : path
    output : path
    settings_for : callable
        ``settings_for(first_spot_file) -> LiveSettings`` (the instrument is read from
        the first good spot file).
    seed : int or None
    num_spots : int, optional
        End after this many spots (then the final refresh); default: until interrupted.
    on_bad_spot : {"skip", "stop"}
        A bad spot is reported through ``on_bad`` and skipped, or ends the session with
        :class:`SpotError` (the map written so far stays).
    poll_s : float
        How often the folder is listed (s).
    timeout_s : float, optional
        End when no new spot file came for this long.
    on_update, on_bad : callable, optional

    Returns
    -------
    Reconstruction or None
        The last map written (None if no spot was taken).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ErtiError(f"{folder}: no such folder to watch")
    if on_bad_spot not in ("skip", "stop"):
        raise ErtiError(f"on_bad_spot must be 'skip' or 'stop', got {on_bad_spot!r}")
    live: LiveReconstruction | None = None
    seen: set[str] = set()
    last = None
    quiet_since = time.perf_counter()
    while num_spots is None or live is None or live.num_spots < num_spots:
        files = _spot_files(folder, seen)
        if not files:
            if timeout_s is not None and time.perf_counter() - quiet_since > timeout_s:
                break
            time.sleep(poll_s)
            continue
        quiet_since = time.perf_counter()
        for path in files:
            arrival = time.perf_counter()
            seen.add(path.name)
            try:
                spot = read_spot_file(path)
                if live is None:
                    live = LiveReconstruction(settings_for(spot), seed=seed)
                elif spot.bin_width_s != live.settings.bin_width_s:
                    raise SpotError(
                        f"bin width {spot.bin_width_s:g} s differs from the first spot's "
                        f"{live.settings.bin_width_s:g} s"
                    )
                live.add_spot(spot.counts, spot.dwell_s, spot.spot_angle_rad)
            except ErtiError as exc:
                message = f"bad spot {path.name}: {exc}"
                if on_bad_spot == "stop":
                    raise SpotError(message) from None
                if on_bad is not None:
                    on_bad(message)
                continue
            last = _publish(live, output, arrival, on_update)
            if num_spots is not None and live.num_spots >= num_spots:
                break
    if live is not None and live.num_wedges:
        last = _publish(live, output, _finish(live), on_update, final=True)
    return None if last is None else last.result
