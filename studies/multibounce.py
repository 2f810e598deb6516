"""Does multi-bounce light explain the late light and the pedestal of the 2020 data?

Renders 2020-like rooms with the multi-bounce backend (:mod:`erti.render_mitransient`)
at 1, 2 and 3 hidden bounces with one Monte Carlo seed (common random numbers: the
renders share their paths, so ``order_n = render(n) - render(n - 1)`` is exactly the
light of bounce order ``n``), and measures on the differenced wedge transients, summed
over the wedges (the hidden light of the last spot):

* ``late``: the fraction of the gate's counts beyond 4.6 m of range;
* ``plateau``: the fractions in 3.84-4.2 m (the data's ceiling plateau) and 4.2-4.6 m,
  and the ratio of their mean levels per bin (1: flat; a bare ceiling falls steeply);
* ``early``: the mean level per bin from the gate's opening (0.65 m) to 5 cm before the
  scene's first single-bounce return, over the mean level per bin in the gate: where the
  data's pedestal is the only light (the data: ~0.25, i.e. a pedestal holding ~25 % of a
  wedge's counts);
* the late fraction of every wedge (quartiles over the lit wedges).

Every surface is white in the render (reflectance 1). Bounce order ``n`` carries ``n``
reflectances, so for rooms of one reflectance ``rho`` the order-``n`` light scales as
``rho^(n-1)`` relative to the single bounce; the tables give ``rho`` = 1, 0.8, 0.5.
The same figures are measured on the real 2020 files (``last spot - spot 0`` in the
gate), if the data folder is there.

Run from the repo root: ``.venv/bin/python studies/multibounce.py`` (~15 min on 2 shared
cores; renders are cached in ``build/multibounce/``). Writes
``docs/figures/multibounce_*.png`` and prints the tables of docs/multibounce.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.irf import gaussian_irf
from erti.measurement import default_spot_angles_rad
from erti.render import apply_irf
from erti.render_mitransient import MitransientSettings, render_spot_histograms_mitransient
from erti.scene import Ceiling, Scene
from erti.simulate import load_scene

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
CACHE = REPO_ROOT / "build" / "multibounce"
FIGURES = REPO_ROOT / "docs" / "figures"

BIN_S = 64e-12  # the real-data figures' bin width
NUM_BINS = 781  # 50 ns
NUM_SPOTS = 45
GATE_M = (0.65, 7.35)  # the 2020 detector's gate (bins ~273-3067 at 16 ps)
LATE_M = 4.6
PLATEAU_M = (3.84, 4.2, 4.6)
RHOS = (1.0, 0.8, 0.5)
ORDERS = (1, 2, 3, 4, 5)
#: Orders shown in the tables.
TABLE_ORDERS = (1, 2, 3, 5)
#: End of the early window on the real files (no hidden surface nearer than this).
REAL_EARLY_HI_M = 0.9
REAL_FILES = ("staircase_30s", "empty_room_30s", "big_empty_room_30s", "board_30s")


def scenes() -> dict[str, Scene]:
    """The rooms: the built-in staircase (3.9 m) and the built-in empty room at 3.85 m."""
    staircase, _ = load_scene("staircase")
    empty, _ = load_scene("empty_room")
    h = 3.85
    empty = Scene(
        walls=tuple(dataclasses.replace(w, height_m=h) for w in empty.walls),
        ceiling=Ceiling(h),
        name="empty_room_385",
    )
    return {"staircase": staircase, "empty_room_385": empty}


def nearest_range_m(scene: Scene) -> float:
    """Distance from the edge base to the nearest wall foot or the ceiling (m)."""
    best = scene.ceiling.height_m if scene.ceiling is not None else np.inf
    for w in scene.walls:
        p0, p1 = np.asarray(w.p0), np.asarray(w.p1)
        e = p1 - p0
        u = np.clip(-(p0 @ e) / (e @ e), 0.0, 1.0)
        best = min(best, float(np.hypot(*(p0 + u * e))))
    return best


def render_orders(scene: Scene, samples: int, seed: int) -> np.ndarray:
    """Cumulative renders, shape (len(ORDERS), NUM_SPOTS, NUM_BINS), cached on disk."""
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"{scene.name}_{samples}_{seed}.npy"
    if path.is_file():
        return np.load(path)
    phi = default_spot_angles_rad(NUM_SPOTS)
    out = []
    for n in ORDERS:
        t = time.perf_counter()
        settings = MitransientSettings(max_bounces=n, samples_per_spot=samples)
        out.append(
            render_spot_histograms_mitransient(
                scene, phi, 0.0, BIN_S, NUM_BINS, settings=settings, rng=seed
            )
        )
        print(f"  {scene.name}: {n} bounce(s), {time.perf_counter() - t:.0f} s", flush=True)
    arr = np.stack(out)
    np.save(path, arr)
    return arr


@dataclasses.dataclass(frozen=True)
class Figures:
    """Fractions of a summed wedge transient's counts in the gate (dimensionless)."""

    late: float
    plateau: float
    shoulder: float
    shoulder_level: float
    early: float
    late_wedge_q1: float
    late_wedge_q3: float


def fractions(wedges: np.ndarray, range_m: np.ndarray, early_hi_m: float) -> Figures:
    """Figures of differenced transients ``wedges`` (L, bins) against ``range_m`` (bins,).

    ``early_hi_m``: the end of the early window (before any hidden return).
    """
    gate = (range_m >= GATE_M[0]) & (range_m <= GATE_M[1])
    total = wedges[:, gate].sum()

    def share(lo: float, hi: float) -> float:
        sel = gate & (range_m >= lo) & (range_m < hi)
        return float(wedges[:, sel].sum() / total)

    per = wedges[:, gate & (range_m >= LATE_M)].sum(axis=1) / wedges[:, gate].sum(axis=1)
    lit = wedges[:, gate].sum(axis=1) > 0.2 * np.median(wedges[:, gate].sum(axis=1))
    return Figures(
        late=share(LATE_M, np.inf),
        plateau=share(PLATEAU_M[0], PLATEAU_M[1]),
        shoulder=share(PLATEAU_M[1], PLATEAU_M[2]),
        shoulder_level=share(PLATEAU_M[1], PLATEAU_M[2])
        / share(PLATEAU_M[0], PLATEAU_M[1])
        * (PLATEAU_M[1] - PLATEAU_M[0])
        / (PLATEAU_M[2] - PLATEAU_M[1]),
        early=share(GATE_M[0], early_hi_m)
        / (np.mean((range_m >= GATE_M[0]) & (range_m < early_hi_m)) / np.mean(gate)),
        late_wedge_q1=float(np.percentile(per[lit], 25)),
        late_wedge_q3=float(np.percentile(per[lit], 75)),
    )


def model_wedges(cum: np.ndarray, rho: float, up_to: int) -> np.ndarray:
    """Differenced wedges of orders 1..up_to, order n weighted by rho^(n-1)."""
    orders = np.diff(cum, axis=0, prepend=0.0)  # order n light, per spot
    spots = sum(rho ** (n - 1) * orders[n - 1] for n in range(1, up_to + 1))
    irf = gaussian_irf(1.0e-10, BIN_S)
    return np.diff(apply_irf(spots, irf), axis=0)


def real_wedges(name: str, data: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """Differenced real wedges at 64 ps and their ranges, or ``None`` without the data."""
    from erti.io.read import read_measurement
    from erti.preprocess import rebin_time

    path = data / f"{name}.mat"
    if not path.is_file():
        return None
    meas = rebin_time(read_measurement(path), 4)
    return np.diff(meas.counts.astype(float), axis=0), meas.bin_centers_range_m()


def unpedestal(wedges: np.ndarray, range_m: np.ndarray) -> np.ndarray:
    """Wedges less their flat pedestal: the mean level from the gate's opening to 0.9 m."""
    early = (range_m >= GATE_M[0]) & (range_m < REAL_EARLY_HI_M)
    return wedges - wedges[:, early].mean(axis=1, keepdims=True)


def row(label: str, f: Figures) -> str:
    return (
        f"| {label} | {100 * f.late:.1f} % ({100 * f.late_wedge_q1:.0f}-"
        f"{100 * f.late_wedge_q3:.0f} %) | {100 * f.plateau:.1f} % | {100 * f.shoulder:.1f} % "
        f"| {f.shoulder_level:.2f} | {f.early:.4f} |"
    )


def plot(name: str, range_m: np.ndarray, cum: np.ndarray, real, out: Path) -> None:
    """Summed wedge transients, each normalised to unit counts in the gate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gate = (range_m >= GATE_M[0]) & (range_m <= GATE_M[1])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.0))
    for ax, log in zip(axes, (False, True), strict=True):
        colours = ("k", "tab:blue", "tab:orange", "tab:red")
        for up_to, colour in zip(TABLE_ORDERS, colours, strict=True):
            y = model_wedges(cum, 1.0, up_to).sum(axis=0)
            ax.plot(range_m, y / y[gate].sum(), colour, lw=1, label=f"{up_to} bounce(s), white")
        y = model_wedges(cum, 0.5, ORDERS[-1]).sum(axis=0)
        label = f"{ORDERS[-1]} bounces, reflectance 0.5"
        ax.plot(range_m, y / y[gate].sum(), "tab:green", lw=1, ls="--", label=label)
        if real is not None:
            yr, rr = real
            real_gate = (rr >= GATE_M[0]) & (rr <= GATE_M[1])
            s = unpedestal(yr, rr).sum(axis=0)
            ax.plot(
                rr[real_gate],
                s[real_gate] / s[real_gate].sum(),
                color="0.55",
                lw=0.8,
                label="real 30 s file, pedestal removed",
            )
        for x in (PLATEAU_M[0], PLATEAU_M[1], LATE_M):
            ax.axvline(x, color="0.8", lw=0.6, ls=":")
        ax.set_xlim(0, 7.5)
        ax.set_xlabel("range c t / 2 (m)")
        if log:
            ax.set_yscale("log")
            ax.set_ylim(1e-6, None)
        else:
            ax.set_ylabel("share of the gate's counts per 64 ps bin")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{name}: summed wedge transients by bounce order (45 spots)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def near_relay(samples: int, seed: int) -> None:
    """The occluder's hidden face as a second relay, for a detector patch beside it.

    Staircase, last spot, 2 bounces: the detector at (0, 1.5 cm), beside the occluding
    wall's hidden face, with that face white and black; their difference is the light
    the face relays from the room into the patch.
    """
    scene, _ = load_scene("staircase")
    phi = default_spot_angles_rad(NUM_SPOTS)[-1:]
    beside = {"detector_xy_m": (0.0, 0.015), "samples_per_spot": samples}

    def render(**kw) -> np.ndarray:
        settings = MitransientSettings(**{**beside, **kw})
        return render_spot_histograms_mitransient(
            scene, phi, 0.0, BIN_S, NUM_BINS, settings=settings, rng=seed
        )[0]

    path = CACHE / f"near_relay_{samples}_{seed}.npy"
    if path.is_file():
        one, relay = np.load(path)
    else:
        one = render(max_bounces=1)
        relay = render(max_bounces=2) - render(max_bounces=2, occluder_albedo=0.0)
        CACHE.mkdir(parents=True, exist_ok=True)
        np.save(path, np.stack([one, relay]))
    range_m = 0.5 * SPEED_OF_LIGHT_M_PER_S * BIN_S * (np.arange(NUM_BINS) + 0.5)
    print(f"near relay (detector beside the occluder): {relay.sum() / one.sum():.3f} x single")
    for lo, hi in ((1.0, 1.5), (1.5, 2.5), (2.5, 3.8), (3.8, 4.6), (4.6, 7.5)):
        sel = (range_m >= lo) & (range_m < hi)
        print(
            f"  {lo}-{hi} m: single {one[sel].sum() / one.sum():.3f}, "
            f"relay {relay[sel].sum() / relay.sum():.3f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2**22, help="paths per spot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = parser.parse_args()
    c = SPEED_OF_LIGHT_M_PER_S
    range_m = 0.5 * c * BIN_S * (np.arange(NUM_BINS) + 0.5)
    FIGURES.mkdir(parents=True, exist_ok=True)
    print(
        "| model | beyond 4.6 m (wedge quartiles) | 3.84-4.2 m | 4.2-4.6 m "
        "| level 4.2-4.6 / 3.84-4.2 m | early level |"
    )
    print("|---|---|---|---|---|---|")
    reals = {name: real_wedges(name, args.data) for name in REAL_FILES}
    near_relay(args.samples, args.seed)
    for name, scene in scenes().items():
        cum = render_orders(scene, args.samples, args.seed)
        early_hi = nearest_range_m(scene) - 0.05
        for rho in RHOS:
            for up_to in TABLE_ORDERS:
                if rho != 1.0 and up_to == 1:
                    continue
                f = fractions(model_wedges(cum, rho, up_to), range_m, early_hi)
                print(row(f"{name}, {up_to} bounce(s), reflectance {rho}", f))
        orders = np.diff(cum, axis=0, prepend=0.0)[:, -1].sum(axis=1)
        print(f"  {name}: light per order / single bounce: {np.round(orders / orders[0], 3)}")
        real = reals.get("staircase_30s" if name == "staircase" else "empty_room_30s")
        plot(name, range_m, cum, real, FIGURES / f"multibounce_{name}.png")
    for name, real in reals.items():
        if real is not None:
            yr, rr = real
            print(row(f"real {name}", fractions(yr, rr, REAL_EARLY_HI_M)))
            print(row(f"real {name}, pedestal removed", fractions(unpedestal(yr, rr), rr, 0.9)))


if __name__ == "__main__":
    main()
