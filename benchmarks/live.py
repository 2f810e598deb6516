"""Live reconstruction: update latency and the final live map against the batch result.

1. ``staircase_30s`` (the 2020 data) replayed spot by spot as fast as possible
   (``erti live --replay ... --speed 0``): per spot, the time from the spot's arrival to
   its updated map written (snapshot + atomic JSON); median, 95th percentile, maximum;
   and the final refresh after the last spot.
2. The final live map beside the batch reconstruction of the same file
   (``erti reconstruct``, seed 0): share of wedges whose nearest-surface ranges agree
   within 3 cm (both empty counts as agreeing); for scale, the same figure for two batch
   runs with different seeds.
3. The simulated scenes (``erti simulate``, 2020-like acquisition, seed 0): recovered
   fraction (``erti.evaluate``, 10 cm tolerance) of the final live map and of the batch
   result.

The machine's load average is printed: timings on a shared machine vary with it.

Run: ``.venv/bin/python benchmarks/live.py [--data ../shared/data/erti2020]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from erti.evaluate import evaluate
from erti.inference.run import reconstruct
from erti.io.read import read_measurement
from erti.live import LiveSettings
from erti.live.compare import range_agreement
from erti.live.session import replay
from erti.simulate import builtin_scenes, load_scene, simulate


def _replay(meas, seed=0):
    """Replay at --speed 0; the updates and each update's CPU time (s) of this process."""
    updates, cpu = [], []
    mark = [time.process_time()]

    def on_update(u) -> None:
        now = time.process_time()
        updates.append(u)
        cpu.append(now - mark[0])
        mark[0] = now

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "live.json"
        settings = LiveSettings.from_measurement(meas)
        result = replay(meas, out, settings=settings, seed=seed, on_update=on_update)
    return result, updates, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="../shared/data/erti2020")
    ap.add_argument("--skip-simulated", action="store_true")
    args = ap.parse_args()
    print(f"cpus: {os.cpu_count()}, load average at start: {os.getloadavg()}")

    # warm the numba caches (not timed)
    warm = read_measurement(Path(args.data) / "staircase_30s.mat")
    _replay(warm.replace(counts=warm.counts[:4], spot_angles_rad=warm.spot_angles_rad[:4]))

    meas = read_measurement(Path(args.data) / "staircase_30s.mat")
    t0 = time.perf_counter()
    live, updates, cpu = _replay(meas)
    wall = time.perf_counter() - t0
    spots = [u for u in updates if not u.final]
    lat = np.array([u.latency_s for u in spots[1:]])  # spot 0 forms no wedge
    cpu = np.array(cpu[1 : len(spots)])
    final = [u for u in updates if u.final][0]
    print("\n## staircase_30s replayed at --speed 0")
    print(f"spots: {len(spots)}, wall time {wall:.1f} s, load average now {os.getloadavg()}")
    print(
        f"latency (spot arrival -> map written), spots 1..{len(spots) - 1}: "
        f"median {1e3 * np.median(lat):.0f} ms, 95th percentile "
        f"{1e3 * np.percentile(lat, 95):.0f} ms, max {1e3 * lat.max():.0f} ms"
    )
    print(
        f"CPU time of this process per update: median {1e3 * np.median(cpu):.0f} ms, "
        f"95th percentile {1e3 * np.percentile(cpu, 95):.0f} ms (what the latency would be "
        "on an otherwise idle core)"
    )
    print(f"final refresh after the last spot: {final.latency_s:.2f} s")
    print("per-spot latency (ms):", " ".join(f"{1e3 * x:.0f}" for x in lat))

    batch = reconstruct(meas, seed=0)
    batch1 = reconstruct(meas, seed=1)
    a = range_agreement(live, batch)
    b = range_agreement(batch1, batch)
    print("\n## final live map vs batch (nearest-surface range within 3 cm)")
    print(f"live vs batch seed 0:     {100 * a.fraction:.1f} % of {a.num_wedges} wedges")
    print(f"batch seed 1 vs seed 0:   {100 * b.fraction:.1f} % of {b.num_wedges} wedges")
    print(
        f"batch runtime {batch.runtime_s:.1f} s; live facets {len(live.facets)}, "
        f"batch facets {len(batch.facets)}"
    )
    print(f"ceiling: live {live.ceiling.height_m:.3f} m, batch {batch.ceiling.height_m:.3f} m")
    print(
        "live - batch nearest range (cm):",
        " ".join("-" if np.isnan(x) else f"{100 * x:.0f}" for x in a.differences_m),
    )

    if args.skip_simulated:
        return
    print("\n## simulated scenes: recovered fraction (10 cm), final live map vs batch")
    print("| scene | live | batch | live - batch (points) | live median latency (ms) |")
    print("|---|---|---|---|---|")
    for name in sorted(builtin_scenes()):
        scene, acq = load_scene(name)
        sim = simulate(scene, acq, rng=0)
        lv, ups, _ = _replay(sim)
        bt = reconstruct(sim, seed=0)
        ev_l, ev_b = evaluate(lv, scene), evaluate(bt, scene)
        med = np.median([u.latency_s for u in ups if not u.final][1:])
        print(
            f"| {name} | {100 * ev_l.recovered_fraction:.1f} % | "
            f"{100 * ev_b.recovered_fraction:.1f} % | "
            f"{100 * (ev_l.recovered_fraction - ev_b.recovered_fraction):+.1f} | "
            f"{1e3 * med:.0f} |",
            flush=True,
        )
    print(f"\nload average at the end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
