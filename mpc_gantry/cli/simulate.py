"""The ``simulate`` subcommand: one controller in closed loop on the high-fidelity plant, its
summary as JSON, and optionally the logged run as ``.npz``."""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path

import numpy as np

from mpc_gantry.cli.exit_codes import EXIT_OK
from mpc_gantry.cli.progress import Progress
from mpc_gantry.fileio import write_atomic
from mpc_gantry.workflows.runs import (
    CONTROLLERS,
    build_plant,
    build_trajectory,
    load_scenario_machine,
    make_controller,
)
from mpc_gantry.workflows.scenario import load_scenario
from mpc_gantry.workflows.simulation import simulate

__all__ = ["register"]


def _cmd_simulate(args: argparse.Namespace) -> int:
    sc = load_scenario(args.scenario)
    machine = load_scenario_machine(sc)
    traj = build_trajectory(sc)
    pair = None
    if args.controller in ("mpc", "mpc-nosets"):
        # the set bank (and the set library) is imported only when an MPC needs it: it is slow
        from mpc_gantry.sets import get_pair

        pair, _ = get_pair(sc, machine, args.cache)
    prog = Progress(args.quiet)
    ctrl = make_controller(args.controller, sc, machine, pair)
    res = simulate(build_plant(sc, machine), ctrl, traj, machine,
                   progress=lambda k, K: prog(args.controller, k, K))
    prog.done()
    summ = res.summary()
    print(json.dumps({"scenario": sc.name, "controller": res.controller, **summ}, indent=2))
    if args.out:
        buf = io.BytesIO()
        np.savez(buf, t=res.t, q=res.q, qd=res.qd, u_cmd=res.u_cmd, u_applied=res.u_applied,
                 p_ref=res.p_ref, tool=res.tool, e_x=res.e_x, e_y=res.e_y, contour=res.contour)
        write_atomic(Path(args.out) / f"simulation_{args.controller}.npz", buf.getvalue())
    return EXIT_OK


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``simulate SCENARIO [--controller NAME] [--out DIR] [--cache DIR]``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned; the subcommand sets ``func``.
    """
    s = subparsers.add_parser("simulate", help="run one controller in closed loop on the plant")
    s.add_argument("scenario")
    s.add_argument("--controller", default="mpc", choices=list(CONTROLLERS))
    s.add_argument("--out", default=None, help="directory for the logged run (.npz)")
    s.add_argument("--cache", default=None)
    s.set_defaults(func=_cmd_simulate)
