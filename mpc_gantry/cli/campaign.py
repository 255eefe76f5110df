"""The ``campaign`` subcommand: a Monte-Carlo robustness campaign of a scenario
(:func:`mpc_gantry.workflows.campaign.run_campaign`), resumable, with its HTML and JSON report.

Exit 0 when no counted run broke the certified bound and none failed, 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from mpc_gantry.cli.exit_codes import EXIT_FAIL, EXIT_OK
from mpc_gantry.errors import InputError
from mpc_gantry.reports.campaign import write_campaign_report
from mpc_gantry.workflows.campaign import (
    BACKENDS,
    DEFAULT_VARIATION,
    RANGES_VARIATION,
    CampaignSettings,
    Variation,
    run_campaign,
)
from mpc_gantry.workflows.campaign_paths import PATH_KINDS

__all__ = ["register"]

#: The relative half-ranges of the machine parameters, each one option (``--force-constant``).
_GROUPS = ("mass", "friction", "stiffness", "force_constant")


def _variation(args: argparse.Namespace) -> Variation:
    """The default variation (plants inside the declared uncertainty, ``--scale`` times it),
    or, when any own range is given, a stress campaign of those ranges."""
    kw: dict[str, Any] = {}
    for name in _GROUPS:
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    if args.noise is not None:
        kw["noise_std_m"] = tuple(args.noise)
    if args.delay is not None:
        kw["input_delay_steps"] = tuple(args.delay)
    if args.nominal:
        # the nominal plant: no mismatch, and no noise or delay unless asked for explicitly
        kw.update(mass=0.0, friction=0.0, stiffness=0.0, force_constant=0.0)
        kw.setdefault("noise_std_m", (0.0, 0.0))
        kw.setdefault("input_delay_steps", (0, 0))
    base = RANGES_VARIATION if kw else DEFAULT_VARIATION
    if kw and args.scale is not None:
        raise InputError("--scale", args.scale, "only without own ranges (--mass, --noise, "
                         "--delay, --nominal, ...): it scales the declared uncertainty")
    if args.scale is not None:
        kw["scale"] = args.scale
    if args.paths is not None:
        kw["paths"] = tuple(args.paths.split(","))
    if args.feed is not None:
        kw["feed_fraction"] = tuple(args.feed)
    return dataclasses.replace(base, **kw) if kw else base


def _cmd_campaign(args: argparse.Namespace) -> int:
    st = CampaignSettings(runs=args.runs, seed=args.seed, variation=_variation(args),
                          jobs=args.jobs, backend=args.backend or "loky",
                          dask_address=args.dask_address)
    out = args.out or f"campaign-{Path(str(args.scenario)).stem}"

    def progress(k: int, n: int) -> None:
        if not args.quiet:
            print(f"\r  runs {k}/{n}", end="", flush=True)

    res = run_campaign(args.scenario, out, st, cache_dir=args.cache, progress=progress,
                       report=write_campaign_report)
    s = res.summary()
    if not args.quiet:
        print()
        for line in res.log:
            print(f"  {line}")
        rate = s["pass_rate"]
        print(f"{s['scenario']}: {s['counted']} runs counted, pass rate "
              f"{'n/a' if rate is None else f'{rate:.1%}'}; outcomes {s['outcomes']}")
        print(f"  wrote {res.out_dir / 'report.html'} and {res.out_dir / 'summary.json'}")
    ok = s["outcomes"]["broke_bound"] == 0 and s["outcomes"]["error"] == 0
    return EXIT_OK if ok else EXIT_FAIL


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``campaign SCENARIO --runs N [--jobs N] [--backend loky|dask|ray] ...``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned; the subcommand sets ``func``.
    """
    p = subparsers.add_parser(
        "campaign", help="Monte-Carlo robustness campaign of a scenario",
        description="Many closed-loop runs; by default every plant is drawn inside the declared "
        "uncertainty (parameters, detents, bounded noise, delay) on every path kind; "
        "writes OUT/summary.json, OUT/report.html and one JSON per run (resumable). Exit 0 when "
        "no counted run broke the certified bound and none failed, 1 otherwise, 2 on bad input.",
    )
    p.add_argument("scenario", help="scenario name or TOML file")
    p.add_argument("--runs", type=int, default=20, help="number of runs (default 20)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--jobs", type=int, default=1, help="parallel workers (default 1)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="joblib backend (default loky; dask/ray need the extras)")
    p.add_argument("--dask-address", default=None, help="scheduler of an existing Dask cluster")
    p.add_argument("--out", default=None, help="campaign directory (default campaign-NAME)")
    p.add_argument("--cache", default=None, help="set-bank cache directory")
    p.add_argument("--scale", type=float, default=None, metavar="LAMBDA",
                   help="draw the plants from LAMBDA times the declared uncertainty (default 1; "
                   "above 1 the runs leave the certified box and are flagged)")
    for name in _GROUPS:
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float, default=None,
                       help=f"own relative half-range of the {name.replace('_', ' ')} "
                       "parameters (a stress campaign beyond the declaration)")
    p.add_argument("--nominal", action="store_true",
                   help="nominal plant: no parameter mismatch (and no noise/delay unless given)")
    p.add_argument("--noise", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="range of the encoder noise std [m]")
    p.add_argument("--delay", type=int, nargs=2, metavar=("LO", "HI"), default=None,
                   help="range of the input delay [samples]")
    p.add_argument("--paths", default=None, help=f"comma list of {', '.join(PATH_KINDS)}")
    p.add_argument("--feed", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="range of the feed as a fraction of the scenario's")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_campaign)
