"""``erti simulate SCENE -o OUT.h5``: simulate a measurement of a hidden scene."""

from __future__ import annotations

import argparse
import dataclasses
import secrets

import numpy as np

from erti.cli._inputs import check_outputs, path_arg, seed_type
from erti.errors import ErtiError


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand."""
    p = subparsers.add_parser(
        "simulate",
        help="simulate SPAD histograms of a hidden scene (built-in name or YAML/JSON file)",
        description=(
            "Render a hidden scene by brute force, add the visible-scene light, background "
            "and Poisson noise, and write the measurement as erti HDF5."
        ),
    )
    p.add_argument("scene", nargs="?", metavar="SCENE", help="scene file or built-in name")
    p.add_argument(
        "-o",
        "--output",
        metavar="OUT.h5",
        type=path_arg,
        help="measurement file to write (erti HDF5)",
    )
    p.add_argument(
        "--seed",
        type=seed_type,
        default=None,
        help="random seed of the photon noise, an integer >= 0 (default: a fresh random "
        "seed, printed and recorded in the file's provenance notes)",
    )
    p.add_argument("--list", action="store_true", help="list the built-in scenes and exit")
    p.add_argument(
        "--renderer",
        choices=("builtin", "mitransient"),
        default="builtin",
        help="hidden-light renderer: erti's single-bounce one (default) or Mitsuba 3 + "
        "mitransient with interreflections (needs erti[render]; docs/multibounce.md)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``erti simulate``; returns the exit status."""
    from erti.simulate import builtin_scenes, load_scene, simulate

    if args.list:
        scenes = builtin_scenes()
        width = max(len(n) for n in scenes)
        for name, description in scenes.items():
            print(f"{name:<{width}}  {description}")
        return 0
    if args.scene is None:
        raise ErtiError("simulate: give a SCENE (a scene file or a built-in name; see --list)")
    if args.output is None:
        raise ErtiError("simulate: give an output file with -o OUT.h5")

    from erti.io.hdf5 import write_measurement
    from erti.preprocess import difference, wedge_snr

    check_outputs({"-o": args.output}, inputs=[args.scene])
    scene, acquisition = load_scene(args.scene)
    seed = secrets.randbits(63) if args.seed is None else args.seed
    if args.renderer == "mitransient":
        from erti.render_mitransient import simulate_mitransient

        meas = simulate_mitransient(scene, acquisition, rng=seed)
    else:
        meas = simulate(scene, acquisition, rng=seed)
    prov = meas.provenance
    meas = meas.replace(
        provenance=dataclasses.replace(prov, notes=f"{prov.notes}\nnoise seed: {seed}")
    )
    write_measurement(meas, args.output)
    totals = meas.counts.sum(axis=1)
    snr = wedge_snr(difference(meas))
    print(f"scene:   {scene.name or args.scene}")
    print(
        f"spots:   {meas.num_spots} x {meas.num_bins} bins of {meas.bin_width_s * 1e12:.0f} ps, "
        f"dwell {meas.dwell_s:g} s"
    )
    print(
        f"counts:  {int(totals.sum())} total, per spot {int(totals[0])} .. {int(totals[-1])} "
        f"(mean {totals.mean() / meas.dwell_s:.3g} /s)"
    )
    print(f"SNR:     median wedge SNR {float(np.median(snr)):.1f}")
    print(f"seed:    {seed}")
    print(f"output:  {args.output}")
    return 0
