"""``erti reconstruct INPUT -o OUT.json``: the hidden room from a measurement."""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import sys
import threading
from pathlib import Path

from erti.cli._inputs import check_outputs, count_type, file_sha256, path_arg, seed_type
from erti.errors import ErtiError


def register(subparsers) -> None:
    """Add the ``reconstruct`` subcommand."""
    p = subparsers.add_parser(
        "reconstruct",
        help="reconstruct the hidden room (reversible-jump MCMC) and write it as JSON",
        description=(
            "Reconstruct a 2.5D map of the hidden room (vertical facets per wedge and the "
            "ceiling, with posterior uncertainty) from an ERTI measurement: a 2020 .mat file, "
            "erti HDF5 or simulator output."
        ),
    )
    p.add_argument("input", metavar="INPUT", nargs="?", help="measurement file (.mat or .h5)")
    p.add_argument(
        "-o",
        "--output",
        type=path_arg,
        metavar="OUT.json",
        help="result file (default: INPUT's name with .erti.json, here)",
    )
    p.add_argument(
        "--seed", type=seed_type, default=0, help="random seed, an integer >= 0 (default 0)"
    )
    p.add_argument(
        "--iterations",
        type=count_type,
        default=None,
        help="moves per wedge per resolution level (default 3000)",
    )
    p.add_argument(
        "--chains",
        type=count_type,
        default=None,
        help="independent chains, run in parallel (default 2)",
    )
    p.add_argument(
        "--config",
        type=path_arg,
        metavar="FILE",
        help="YAML/TOML/JSON file of settings (--print-config lists them; see docs/inference.md)",
    )
    p.add_argument(
        "--preset",
        default="default",
        metavar="NAME",
        help="named settings to start from: default, fast (a config file and options apply "
        "on top; see docs/inference.md)",
    )
    p.add_argument(
        "--spot-span-rad",
        type=float,
        default=None,
        help="angular span (rad) of the spot arc for .mat files that do not store spot "
        "angles (default 0.95*pi; at least 5 deg)",
    )
    p.add_argument(
        "--samples",
        metavar="OUT.h5",
        type=path_arg,
        help="also keep the posterior samples (erti-samples HDF5)",
    )
    p.add_argument(
        "--report", metavar="REPORT.html", type=path_arg, help="also write the HTML report"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print every setting with its default (YAML, usable with --config)",
    )
    p.set_defaults(handler=run)


def _progress_bar(enabled: bool):
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(
        total=1,
        unit="move",
        unit_scale=True,
        desc="sampling",
        file=sys.stderr,
        leave=False,
        dynamic_ncols=True,
    )

    def update(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.n = done
        bar.refresh()

    return update, bar.close


class _Terminated(Exception):
    """SIGTERM arrived (raised by the handler, so that ``finally`` blocks run)."""


def _terminated_handler(owner_pid: int):
    """SIGTERM handler: raise :class:`_Terminated` in the process that installed it.

    A chain worker forked while the handler is installed inherits it until it resets
    SIGTERM itself; terminated before that (when another worker failed at once, say), it
    ends quietly instead of printing the parent's exception.
    """

    def handler(signum, frame) -> None:
        if os.getpid() != owner_pid:
            os._exit(128 + signum)
        raise _Terminated

    return handler


def run(args: argparse.Namespace) -> int:
    """Handle ``erti reconstruct``; returns the exit status.

    SIGINT (KeyboardInterrupt, exit 130 in :func:`erti.cli.main`) and SIGTERM (exit 143)
    stop the chain workers (:func:`erti.inference.levels.run_chains` terminates them)
    and leave every output as it was: results are written only at the end, atomically.
    """
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminated_handler(os.getpid())) if in_main else None
    try:
        return _run(args)
    except _Terminated:
        print("erti: terminated", file=sys.stderr)
        return 143
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    from erti.inference.run import reconstruct
    from erti.inference.settings import (
        ReconstructionSettings,
        load_settings,
        preset_settings,
        records_per_chain,
    )
    from erti.io.read import read_measurement

    if args.print_config:
        import yaml

        print(f"# erti reconstruct settings (preset {args.preset}); see docs/inference.md and")
        print("# erti.inference.settings.ReconstructionSettings for what each one means")
        print(yaml.safe_dump(preset_settings(args.preset).to_dict(), sort_keys=False), end="")
        return 0
    if args.input is None:
        raise ErtiError("reconstruct: give an INPUT measurement file (.mat or .h5)")
    settings = (
        load_settings(args.config, preset=args.preset)
        if args.config
        else preset_settings(args.preset)
    )
    changes = {}
    if args.iterations is not None:
        changes["iterations"] = args.iterations
    if args.chains is not None:
        changes["chains"] = args.chains
    if changes:
        settings = ReconstructionSettings.from_mapping(
            {**settings.to_dict(), **changes}, source="command line"
        )
    if records_per_chain(settings) < 4:
        raise ErtiError(
            f"reconstruct: {records_per_chain(settings)} posterior samples per chain are too "
            "few to estimate the effective sample size (need 4; raise iterations or lower "
            "thin or burn_in_fraction)"
        )
    from erti.datasets import is_dataset_name

    # a dataset name ``erti2020:staircase_30s`` gives ``staircase_30s.erti.json``
    name = str(args.input)
    stem = name.split(":", 1)[1] if is_dataset_name(name) else Path(name).stem
    output = Path(args.output) if args.output else Path(stem + ".erti.json")
    check_outputs(
        {"-o": args.output or output, "--samples": args.samples, "--report": args.report},
        inputs=[args.input, args.config],
    )

    meas = read_measurement(args.input, spot_span_rad=args.spot_span_rad)
    update, close = _progress_bar(not args.quiet and sys.stderr.isatty())
    try:
        result = reconstruct(
            meas, settings, seed=args.seed, progress=update, samples_path=args.samples
        )
    finally:
        close()
    from erti.datasets import is_dataset_name, resolve

    # a dataset name (erti2020:NAME) was read from its local file: record that file
    source = resolve(args.input) if is_dataset_name(args.input) else Path(args.input)
    result = dataclasses.replace(
        result,
        input=str(source.resolve()),
        input_sha256=file_sha256(source),
    )
    result.save_json(output)
    if args.report:
        from erti.report import write_report

        write_report(result, meas, args.report)
    _summary(result, output, args)
    return 0


def _terms_line(nuisance: dict) -> str:
    """The instrument terms of a result (docs/model.md), e.g. ``pedestal 0.24 of the
    wedge's mean difference; interreflection 0.23 of the single bounce (median over
    wedges)``."""
    parts = []
    means = nuisance.get("posterior_mean") or {}
    for name in nuisance.get("terms") or []:
        if name == "pedestal" and "fraction" in (nuisance.get("pedestal") or {}):
            parts.append(
                f"pedestal {nuisance['pedestal']['fraction']:.2f} of the wedge's mean difference"
            )
        elif name == "interreflection" and means.get(name):
            rho = sorted(means[name])[len(means[name]) // 2]
            parts.append(f"interreflection {rho:.2f} of the single bounce (median over wedges)")
        else:
            parts.append(name.replace("_", " "))
    return "; ".join(parts)


def _summary(result, output: Path, args) -> None:
    c = result.ceiling
    rhat = result.diagnostics.get("rhat", {})
    worst = max((v for v in rhat.values() if v is not None and v == v), default=float("nan"))
    ess = result.diagnostics.get("ess_bulk", {})
    least = min((v for v in ess.values() if v is not None and v == v), default=float("nan"))
    sure = sum(1 for f in result.facets if f.existence_probability >= 0.9)
    shadows = sum(1 for f in result.facets if f.shadow_only)
    split = sum(1 for f in result.facets if f.existence_split)
    seen = f"; {split} in one chain only" if split else ""
    seen += f"; {shadows} seen only by their shadow: docs/open-side.md" if shadows else ""
    print(f"input:    {args.input}  ({len(result.wedges)} wedges)")
    print(f"facets:   {len(result.facets)} ({sure} with existence probability >= 0.9{seen})")
    if c is not None:
        if result.diagnostics.get("ceiling_detected", True):
            print(f"ceiling:  {c.height_m:.2f} +- {c.height_std_m:.2f} m, albedo {c.albedo:.2f}")
        else:
            print("ceiling:  none detected (no ceiling light in the data)")
    chains = result.settings.get("chains")
    print(
        f"runtime:  {result.runtime_s:.1f} s, {chains} chain{'' if chains == 1 else 's'} x "
        f"{result.settings.get('iterations')} moves per wedge per level"
    )
    fit = result.diagnostics.get("fit", {})
    chi2 = f"; fit chi2/dof {fit['chi2_per_dof']:.3f}" if "chi2_per_dof" in fit else ""
    if worst != worst:  # NaN: no R-hat (one chain, or too few draws)
        why = "one chain, nothing to compare" if chains == 1 else "too few draws"
        rhat_text = f"max R-hat not computed ({why})"
    else:
        agree = "good" if worst <= 1.05 else ("fair" if worst < 1.3 else "poor")
        rhat_text = f"max R-hat {worst:.2f} ({agree} agreement)"
    ess_text = f"min bulk ESS {least:.0f}" if least == least else "min bulk ESS not computed"
    print(
        f"chains:   {rhat_text}, {ess_text} "
        f"(facet count, ceiling, log posterior; rank-normalised, Vehtari et al. 2021){chi2}"
    )
    terms = _terms_line(result.model.get("nuisance") or {})
    if terms:
        print(f"terms:    {terms}")
    print(f"output:   {output}")
    if args.samples:
        print(f"samples:  {args.samples}")
    if args.report:
        print(f"report:   {args.report}")
