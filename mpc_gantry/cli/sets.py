"""The ``sets`` subcommand: ``sets build`` computes, verifies and stores the set bank of a
scenario; ``sets verify`` re-verifies every certificate of a bank from the files alone."""

from __future__ import annotations

import argparse
from typing import Any

from mpc_gantry.cli.exit_codes import EXIT_FAIL, EXIT_OK
from mpc_gantry.cli.progress import Progress
from mpc_gantry.errors import CacheError, InputError

__all__ = ["register"]


def _cmd_sets_build(args: argparse.Namespace) -> int:
    if args.machine is not None:
        return _build_machine_bank(args)
    if args.scenario is None or args.out is None:
        raise InputError("sets build", args.scenario,
                         "a scenario with --out DIR, or --machine NAME [--range LO HI]")
    if args.range is not None:
        raise InputError("--range", args.range, "only with --machine")
    # the API is imported when the subcommand runs, so that ``mpc-gantry --help`` stays fast
    from mpc_gantry.sets import compute_pair, save_pair
    from mpc_gantry.workflows.runs import load_scenario_machine
    from mpc_gantry.workflows.scenario import load_scenario

    sc = load_scenario(args.scenario)
    machine = load_scenario_machine(sc)
    prog = Progress(args.quiet)
    pair = compute_pair(sc, machine, progress=prog, n_jobs=args.jobs)
    prog.done()
    save_pair(pair, args.out, sc, machine)
    b = pair.bounds
    print(f"wrote {1 + len(pair.beam.problem.models)} certificates to {args.out}")
    print(f"head set: {pair.head.n_facets} facets, verified={pair.head.verification['passed']}")
    print(f"beam set: {pair.beam.n_facets} facets, verified={pair.beam.verification['passed']} "
          f"for {len(pair.beam.problem.models)} segment models")
    print(f"certified |e_x| <= {b.ex * 1e3:.4g} mm, |e_y| <= {b.ey * 1e3:.4g} mm, "
          f"contour <= {b.euclidean * 1e3:.4g} mm (Euclidean), {b.lemma1 * 1e3:.4g} mm (Lemma 1)")
    return EXIT_OK


def _build_machine_bank(args: argparse.Namespace) -> int:
    from mpc_gantry.workflows.bank import build_machine_bank

    if args.scenario is not None or args.out is not None:
        raise InputError("--machine", args.machine, "without a scenario and without --out (a "
                         "machine bank is stored in the cache, --cache DIR)")
    lo, hi = (None, None) if args.range is None else args.range
    prog = Progress(args.quiet)
    res = build_machine_bank(args.machine, lo, hi, n_jobs=args.jobs, cache_dir=args.cache,
                             progress=prog)
    prog.done()
    b = res["bounds"]
    print(f"bank {res['bank']}: segments {res['run'][0]}..{res['run'][1] - 1} "
          f"({res['segments']} segments, {res['ordered_pairs']} ordered hand-overs), "
          f"verified={res['verified']}, {res['wall_time_s']:.1f} s, wrote {res['directory']}")
    per = [s["euclidean_m"] for s in res["per_segment"]]
    print(f"certified contour over the run <= {b['euclidean_m'] * 1e3:.4g} mm (Euclidean), "
          f"{b['lemma1_m'] * 1e3:.4g} mm (Lemma 1); per segment "
          f"{min(per) * 1e3:.4g}-{max(per) * 1e3:.4g} mm (Euclidean)")
    return EXIT_OK if res["verified"] else EXIT_FAIL


def _cmd_sets_verify(args: argparse.Namespace) -> int:
    from invariant_sets.certificate import CertificateError, check_certificate, read_bank
    from mpc_gantry.sets import REBUILD_COMMAND

    try:
        bank = read_bank(args.dir, rebuild_hint=REBUILD_COMMAND)
    except CertificateError as exc:
        raise CacheError(str(exc)) from None
    ok = True
    for cert in bank.certificates:
        res = check_certificate(cert.path, rebuild_hint=REBUILD_COMMAND)
        ok &= bool(res.passed)
        print(f"{cert.path.name}: {'PASS' if res.passed else 'FAIL'} "
              f"(worst margin {res.worst_margin:.3g}, {res.n_vertices} vertices, {res.n_lps} LPs)")
    sw = bank.manifest.get("bank_metadata", {}).get("switching", {})
    if sw.get("pair_checks") is not None:
        # per-segment sets: every listed hand-over is re-checked from the two files alone
        ok &= _verify_handovers(bank, sw)
    elif sw:
        print(f"switching: {sw.get('method')}: verified={sw.get('verified')}")
        ok &= bool(sw.get("verified"))
    print("all sets verified" if ok else "VERIFICATION FAILED")
    return EXIT_OK if ok else EXIT_FAIL


def _verify_handovers(bank: Any, sw: dict[str, Any]) -> bool:
    """Re-check every hand-over the manifest lists, from the two segments' files (theory §7.2);
    a bank that lists no pair for some adjacent segments fails."""
    from invariant_sets import verify_handover_witness

    beam = {c.metadata["caller"]["segment"]: c for c in bank.certificates
            if c.metadata["caller"]["axis"] == "y"}
    pairs = [tuple(p) for p in sw.get("adjacency_pairs_checked", [])]
    n = len(beam)
    expected = {(s, s + 1) for s in range(n - 1)} | {(s + 1, s) for s in range(n - 1)}
    ok = set(pairs) == expected
    if not ok:
        print(f"switching: the manifest lists {len(pairs)} hand-overs, not every ordered adjacent "
              f"pair of the {n} segments")
    for s, t in pairs:
        src, dst = beam[s], beam[t]
        if src.witness is None:
            print(f"hand-over {s} -> {t}: FAIL (segment {s} stores no witness)")
            ok = False
            continue
        a = src.arrays
        r = verify_handover_witness(a["A"], a["b"], dst.arrays["A"], dst.arrays["b"], src.system,
                                    src.witness, a["C_A"], a["C_b"])
        ok &= bool(r.passed)
        print(f"hand-over {s} -> {t}: {'PASS' if r.passed else 'FAIL'} "
              f"(worst margin {r.worst_margin:.3g}, {r.n_lps} LPs)")
    return ok


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``sets build SCENARIO --out DIR``, ``sets build --machine NAME [--range LO HI]`` and
    ``sets verify DIR``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned; each subcommand sets ``func``.
    """
    sets = subparsers.add_parser("sets", help="build or verify an invariant-set bank")
    ss = sets.add_subparsers(dest="sets_cmd", required=True)
    b = ss.add_parser("build", help="compute, verify and store the set bank of a scenario, or "
                      "a machine bank's segments (--machine)")
    b.add_argument("scenario", nargs="?", default=None,
                   help="scenario name (scenarios/NAME.toml) or path to a .toml")
    b.add_argument("--out", default=None, help="bank directory to write (with a scenario)")
    b.add_argument("--machine", default=None, metavar="NAME",
                   help="build the machine bank scenarios/banks/NAME.toml (or a .toml path) "
                        "into the cache instead of a scenario's bank")
    b.add_argument("--range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="with --machine: the head range [m] whose segments to build "
                        "(default: the whole travel)")
    b.add_argument("--cache", default=None,
                   help="with --machine: cache root (default $MPC_GANTRY_CACHE)")
    b.add_argument("--jobs", type=int, default=1,
                   help="worker processes over the segments of per-segment sets (default 1)")
    b.set_defaults(func=_cmd_sets_build)
    v = ss.add_parser("verify", help="re-verify every certificate of a bank from the files alone")
    v.add_argument("dir", help="bank directory (with manifest.json)")
    v.set_defaults(func=_cmd_sets_verify)
