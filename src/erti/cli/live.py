"""``erti live``: the map grows as the spots arrive (replay a file or watch a folder)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from erti.cli._inputs import path_arg, seed_type
from erti.errors import ErtiError

#: Dwell between checks of the stopping rule (s) when --dwell-step-s is not given (or the
#: maximum dwell, if shorter: a file of 1 s spots is checked once per spot).
DEFAULT_DWELL_STEP_S = 5.0


def register(subparsers) -> None:
    """Add the ``live`` subcommand."""
    p = subparsers.add_parser(
        "live",
        help="reconstruct spot by spot as the spots arrive (replay a file or watch a folder)",
        description=(
            "Live reconstruction (docs/live.md): after each spot the current map is written "
            "to OUT.json (replaced atomically) and one progress line is printed. Ends after "
            "the last spot or on Ctrl-C, leaving the last complete map."
        ),
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--replay", metavar="FILE", type=path_arg, help="replay a measurement (.mat or .h5)"
    )
    src.add_argument(
        "--watch",
        metavar="DIR",
        type=path_arg,
        help="take spot files (.npz, see docs/live.md) from DIR",
    )
    p.add_argument(
        "-o", "--output", metavar="OUT.json", required=True, type=path_arg, help="the current map"
    )
    p.add_argument(
        "--speed",
        type=float,
        default=0.0,
        help="replay speed: 1 = one spot per dwell, 0 = as fast as possible (default); "
        "otherwise at least 0.001",
    )
    p.add_argument("--spots", type=int, default=None, help="end after this many spots")
    p.add_argument("--serve", type=int, metavar="PORT", help="live view on 127.0.0.1:PORT")
    p.add_argument(
        "--seed", type=seed_type, default=0, help="random seed, an integer >= 0 (default 0)"
    )
    p.add_argument(
        "--config", metavar="FILE", type=path_arg, help="YAML/TOML reconstruction settings"
    )
    p.add_argument(
        "--spot-span-rad",
        type=float,
        default=None,
        help="angular span of the spots when the files do not store angles",
    )
    p.add_argument(
        "--on-bad-spot",
        choices=("skip", "stop"),
        default=None,
        help="--watch: skip a bad spot file (default) or stop",
    )
    p.add_argument(
        "--adaptive",
        action="store_true",
        help="--replay: choose each spot's dwell by the stopping rule (thinned counts)",
    )
    p.add_argument(
        "--max-dwell-s", type=float, default=None, help="--adaptive: longest dwell per spot"
    )
    p.add_argument(
        "--dwell-step-s",
        type=float,
        default=None,
        help=f"--adaptive: dwell between checks (default {DEFAULT_DWELL_STEP_S:g} s, at most "
        "the maximum dwell)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(handler=run)


def _printer(quiet: bool, server):
    tty = sys.stderr.isatty()

    def on_update(u) -> None:
        if server is not None:
            server.publish(u.result)
        if quiet:
            return
        if tty and not u.final:
            print("\r" + u.line().ljust(100), end="", file=sys.stderr, flush=True)
        else:
            print(("\r" if tty else "") + u.line(), file=sys.stderr, flush=True)

    return on_update


def _check_mode_options(args: argparse.Namespace) -> None:
    """Refuse options that the chosen mode would ignore, and a spot span out of range.

    ``--max-dwell-s`` and ``--dwell-step-s`` apply only with ``--adaptive``,
    ``--on-bad-spot`` only with ``--watch``; with ``--watch`` a ``--spot-span-rad`` gives
    the step between spots without angles as ``span / (spots - 1)``, so it needs
    ``--spots`` (a ``--replay`` file's span is checked by its reader).
    """
    from erti.constants import MIN_SPOT_SPAN_RAD

    if not args.adaptive:
        for option, value in (
            ("--max-dwell-s", args.max_dwell_s),
            ("--dwell-step-s", args.dwell_step_s),
        ):
            if value is not None:
                raise ErtiError(f"{option} applies only with --adaptive (it would be ignored)")
    if args.replay is not None and args.on_bad_spot is not None:
        raise ErtiError("--on-bad-spot applies only to --watch (it would be ignored)")
    if args.watch is not None and args.spot_span_rad is not None:
        span = args.spot_span_rad
        if not MIN_SPOT_SPAN_RAD <= span <= math.pi:
            raise ErtiError(
                f"--spot-span-rad must lie in [{MIN_SPOT_SPAN_RAD:.4f}, pi] rad (5 to 180 deg), "
                f"got {span:g}"
            )
        if args.spots is None:
            raise ErtiError(
                "--spot-span-rad with --watch needs --spots (the step between spots without "
                "angles is span / (spots - 1))"
            )


def run(args: argparse.Namespace) -> int:
    """Handle ``erti live``; returns the exit status."""
    from erti.cli._inputs import check_outputs
    from erti.constants import DEFAULT_SPOT_SPAN_RAD
    from erti.live._engine import ReconstructionSettings, load_settings
    from erti.live.settings import LiveSettings

    output = Path(args.output)
    check_outputs({"-o": args.output}, inputs=[args.replay, args.config])
    if args.spots is not None and args.spots < 2:
        raise ErtiError(f"--spots must be at least 2, got {args.spots}")
    if args.adaptive and args.replay is None:
        raise ErtiError("--adaptive needs --replay (the counts are thinned from a file)")
    _check_mode_options(args)
    recon = load_settings(args.config) if args.config else ReconstructionSettings()
    server = None
    if args.serve is not None:
        from erti.live.serve import LiveServer

        server = LiveServer(args.serve, title=Path(args.replay or args.watch).name)
        print(f"live view: {server.url}", file=sys.stderr)
    on_update = _printer(args.quiet, server)
    try:
        if args.replay is not None:
            from erti.io.read import read_measurement
            from erti.live.adaptive import AdaptivePolicy
            from erti.live.session import replay

            meas = read_measurement(args.replay, spot_span_rad=args.spot_span_rad)
            num = meas.num_spots if args.spots is None else min(args.spots, meas.num_spots)
            settings = LiveSettings.from_measurement(
                meas, reconstruction=recon, num_spots=num, source=Path(args.replay).name
            )
            policy = None
            if args.adaptive:
                longest = meas.dwell_s if args.max_dwell_s is None else args.max_dwell_s
                step = args.dwell_step_s
                if step is None and math.isfinite(longest) and longest > 0:
                    step = min(DEFAULT_DWELL_STEP_S, longest)
                policy = AdaptivePolicy(
                    max_dwell_s=longest,
                    step_s=DEFAULT_DWELL_STEP_S if step is None else step,
                )
            result = replay(
                meas,
                output,
                settings=settings,
                seed=args.seed,
                speed=args.speed,
                num_spots=num,
                adaptive=policy,
                on_update=on_update,
            )
        else:
            from erti.live.session import watch

            span = DEFAULT_SPOT_SPAN_RAD if args.spot_span_rad is None else args.spot_span_rad

            def settings_for(spot) -> LiveSettings:
                return LiveSettings(
                    num_bins=int(spot.counts.shape[-1]),
                    bin_width_s=spot.bin_width_s,
                    first_bin_s=spot.first_bin_s,
                    irf=spot.irf,
                    num_spots=args.spots,
                    spot_step_rad=span / (args.spots - 1) if args.spots else None,
                    source=Path(args.watch).name,
                    reconstruction=recon,
                )

            result = watch(
                args.watch,
                output,
                settings_for=settings_for,
                seed=args.seed,
                num_spots=args.spots,
                on_bad_spot=args.on_bad_spot or "skip",
                on_update=on_update,
                on_bad=lambda m: print(f"erti: warning: {m}", file=sys.stderr),
            )
        if result is None:
            print("erti: no spot was taken; no map written", file=sys.stderr)
            return 1
        print(f"output:   {output}", file=sys.stderr)
        if server is not None:
            import time

            print(f"serving the final map at {server.url} until Ctrl-C", file=sys.stderr)
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        note = f"{output} holds the last complete map" if output.is_file() else "no map yet"
        print(f"\nerti: stopped ({note})", file=sys.stderr)
        return 0
    finally:
        if server is not None:
            server.close()
    return 0
