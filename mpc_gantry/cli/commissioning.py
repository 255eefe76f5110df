"""The ``experiments`` and ``identify`` subcommands: commissioning a machine from its own logs.

``mpc-gantry experiments MACHINE --out DIR`` writes the identification programs
(:mod:`mpc_gantry.commissioning.experiments`) and, with ``--simulate``, runs them on the
high-fidelity plant and writes the logs. ``mpc-gantry identify LOGS... --base FILE --out DIR``
identifies the machine (:func:`mpc_gantry.commissioning.identification.identify`) and writes
``machine.toml``, ``fit_report.html`` and ``fit.json`` together
(:func:`mpc_gantry.reports.identification.write_fit_report`). Bad input raises
:class:`~mpc_gantry.errors.InputError`, which :func:`mpc_gantry.cli.main.main` turns into exit
code 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from mpc_gantry.commissioning import experiments as ex
from mpc_gantry.commissioning.identification import identify
from mpc_gantry.commissioning.logs import load_log, save_log
from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.reports.identification import write_fit_report

__all__ = ["register"]


def _cmd_identify(args: argparse.Namespace) -> int:
    base = load_machine(args.base)
    logs = [load_log(p) for p in args.logs]
    val = [load_log(p) for p in (args.validate or [])]
    res = identify(logs, base, name=args.name, validation_logs=val)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("--out", str(out), "a directory")
    html_path, json_path, path = write_fit_report(res, out)
    for k, e in res.estimates.items():
        print(f"{k:>11} = {e.value:.6g} +- {e.se:.2g} {e.unit}   [{e.experiment.split(' (')[0]}]")
    for w in res.warnings:
        print(f"warning: {w}")
    print(f"wrote {path}, {html_path}, {json_path}")
    return 0


def _cmd_experiments(args: argparse.Namespace) -> int:
    from mpc_gantry.machine.plant import PlantOptions

    machine = load_machine(args.machine)
    out = Path(args.out)
    progs: dict[str, Callable[[], list[ex.Experiment]]] = {
        "chirp": lambda: [ex.chirp(machine, x_bar_m=x, drive=dr) for x in args.x_bar
                          for dr in (1, 2)],
        "beam_motion": lambda: [ex.beam_motion(machine)],
        "head_motion": lambda: [ex.head_motion(machine)],
        "rotation_hold": lambda: [ex.rotation_hold(machine)],
        "rotation_motion": lambda: [ex.rotation_motion(machine)],
    }
    # defaults: what identifies each kind of machine (the laser's stiff joint leaves rotation
    # cycles no measurable inertia torque; chirps are validated on the laser only)
    default = (["chirp", "beam_motion", "head_motion", "rotation_hold"] if machine.kind == "yuan"
               else ["beam_motion", "head_motion", "rotation_hold", "rotation_motion"])
    kinds = args.kinds or default
    for k in kinds:
        if k not in progs:
            raise InputError("--kinds", k, f"one of {list(progs)}")
    for k in kinds:
        for i, e in enumerate(progs[k]()):
            stem = f"{k}_{i}"
            e.to_csv(out / f"{stem}_program.csv")
            if args.simulate:
                opts = PlantOptions(noise_std_m=args.noise_um * 1e-6, seed=args.seed + i)
                log = ex.simulate(e, machine, opts)
                save_log(log, out / f"{stem}_log.csv")
            print(f"wrote {out / stem}_*.csv ({e.duration:.3g} s)")
    return 0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``identify`` and ``experiments`` subcommands to an argparse subparsers object.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned; each subcommand sets ``func``.
    """
    p = subparsers.add_parser("identify", help="identify machine parameters from measured logs")
    p.add_argument("logs", nargs="+", help="measured logs (.csv or .npz) of identification runs")
    p.add_argument("--base", required=True, help="nominal machine file (geometry, data sheet)")
    p.add_argument("--out", required=True, help="output directory (machine.toml, fit report)")
    p.add_argument("--name", default=None, help="name of the identified machine")
    p.add_argument("--validate", nargs="*", default=None, help="held-out logs for validation")
    p.set_defaults(func=_cmd_identify)
    e = subparsers.add_parser("experiments",
                              help="write identification programs (and simulate them)")
    e.add_argument("machine", help="nominal machine file or name")
    e.add_argument("--out", required=True)
    e.add_argument("--kinds", nargs="*", default=None,
                   help=f"subset of {list(ex.EXPERIMENT_KINDS)}")
    e.add_argument("--x-bar", type=float, nargs="*", default=[0.0],
                   help="head positions of the chirps [m]")
    e.add_argument("--simulate", action="store_true",
                   help="also run them on the high-fidelity plant and write the logs")
    e.add_argument("--noise-um", type=float, default=0.0, help="encoder noise std [um]")
    e.add_argument("--seed", type=int, default=0)
    e.set_defaults(func=_cmd_experiments)
