"""Time ``erti.simulate.simulate`` on every built-in scene at the default acquisition.

Run: ``.venv/bin/python benchmarks/simulate.py``. Prints seconds per scene (no assertions).
"""

from __future__ import annotations

import time

from erti.render import DEFAULT_PATCH_SIZE_M
from erti.simulate import builtin_scenes, load_scene, simulate


def main() -> None:
    print(f"patch size {DEFAULT_PATCH_SIZE_M} m; default acquisition (45 spots x 3124 bins)")
    for name in builtin_scenes():
        scene, acq = load_scene(name)
        simulate(scene, acq, rng=0)  # warm-up (imports, caches)
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            meas = simulate(scene, acq, rng=0)
            best = min(best, time.perf_counter() - t0)
        print(f"{name:<12} {best:6.2f} s  ({int(meas.counts.sum())} counts)")


if __name__ == "__main__":
    main()
