"""``hybridgen sweep``: Monte-Carlo closed-loop robustness through Dask
(``hybridgen.runtime.scenarios.sweep``; docs/sweeps.md).

    python -m hybridgen sweep SPEC.toml [--samples N] [--seed S] [--duration S] [--workers W]
                              [--scheduler ADDRESS] [--out DIR] [--generated DIR] [--no-progress]
    python -m hybridgen sweep --list-parameters [FUNCTION]

runs the spec's samples on a LocalCluster of W single-threaded worker processes (default 1), or
on the Dask scheduler at ADDRESS (``tcp://host:8786``); prints a summary per parameter bin
(runs, success rate, error medians and maxima) and writes ``<task>_<function>_sweep.csv``,
``.json`` and ``.png`` to DIR (default ``sweep``). Exit 2 on a malformed spec, naming the key.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``sweep`` on the top-level parser's subcommands."""
    sw = sub.add_parser("sweep", help="Monte-Carlo closed-loop robustness of a control function "
                        "(Dask), with a table and a plot", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    sw.add_argument("spec", nargs="?", help="sweep spec (TOML; examples/sweep/*.toml)")
    sw.add_argument("--samples", type=int, help="number of runs (overrides the spec)")
    sw.add_argument("--seed", type=int, help="seed of the draws (overrides the spec)")
    sw.add_argument("--duration", type=float, help="simulated time per run [s] (overrides)")
    sw.add_argument("--workers", type=int, default=1,
                    help="worker processes of the local cluster (default 1)")
    sw.add_argument("--scheduler", metavar="ADDRESS",
                    help="a running Dask scheduler (instead of the local cluster)")
    sw.add_argument("--out", default="sweep", help="folder for the table and plot "
                    "(default: sweep)")
    sw.add_argument("--generated", default="generated",
                    help="parent folder of the generated code (default: generated)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.add_argument("--list-parameters", nargs="?", const="", metavar="FUNCTION",
                    help="print the sweepable parameters (of FUNCTION, else of every function) "
                         "and exit")


def command(args: argparse.Namespace) -> int:
    from hybridgen.derive.task import TaskError
    from hybridgen.runtime.scenarios.sweep import (
        SweepError,
        load_spec,
        parameters_text,
        run_sweep,
    )

    try:
        if args.list_parameters is not None:
            sys.stdout.write(parameters_text(args.list_parameters or None))
            return 0
        if args.spec is None:
            raise SweepError("give a sweep spec (SPEC.toml), or --list-parameters")
        spec = load_spec(args.spec, samples=args.samples, seed=args.seed,
                         duration=args.duration)
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise SweepError(f"--out {out}: a file is in the way, not a folder")
        result = run_sweep(spec, args.generated, args.workers, args.scheduler,
                           progress=not args.no_progress)
    except (SweepError, TaskError) as exc:
        print(f"hybridgen sweep: error: {exc}", file=sys.stderr)
        return 2
    paths = result.write(out)  # before printing: a closed stdout must not lose the table
    print(result.summary())
    for kind, path in paths.items():
        print(f"  {kind}: {path}")
    return 0
