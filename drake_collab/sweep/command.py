"""``drake-collab sweep SWEEP.yaml --out DIR`` (and ``python -m drake_collab.sweep``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_collab.exceptions import DrakeCollabError, InvalidInputError
from drake_collab.sweep.config import load_sweep
from drake_collab.sweep.rows import one_line
from drake_collab.sweep.runner import SweepInterrupted, run_sweep

__all__ = ["add_sweep_arguments", "main", "run_sweep_command"]


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``drake-collab sweep``'s arguments to ``parser``; return it."""
    parser.add_argument("config", metavar="SWEEP.yaml", help="the sweep file (SweepConfig)")
    parser.add_argument("--out", required=True, metavar="DIR", help="the sweep's folder")
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask scheduler (default: a local cluster)"
    )
    where.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: the cores)"
    )
    parser.add_argument(
        "--robust",
        action="store_true",
        help="also one placement per cell, robot and role for all its takes (robust.csv)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run ``drake-collab sweep``: 0 all has a result, 1 a job or group failed, 130 interrupted."""
    if args.workers is not None and args.workers < 1:
        raise InvalidInputError(f"--workers must be >= 1, got {args.workers}")
    config_path = Path(args.config)
    config = load_sweep(config_path)
    jobs = config.to_jobs(config_path.parent)
    try:
        summary = run_sweep(
            jobs,
            args.out,
            client=args.scheduler,
            n_workers=args.workers,
            progress=not args.quiet,
            robust=bool(getattr(args, "robust", False) or config.robust),
        )
    except SweepInterrupted as stop:
        print(f"\n{stop}", file=sys.stderr)
        print(f"  summary of what finished -> {stop.summary.summary_csv}", file=sys.stderr)
        return 130
    print(summary)
    return 0 if not summary.failed and not summary.robust_failed else 1


def main(argv: list[str] | None = None) -> int:
    """``python -m drake_collab.sweep`` (the same as ``drake-collab sweep``)."""
    parser = add_sweep_arguments(
        argparse.ArgumentParser(prog="drake-collab sweep", description=run_sweep.__doc__)
    )
    args = parser.parse_args(argv)
    try:
        return run_sweep_command(args)
    except DrakeCollabError as err:
        print(f"drake-collab sweep: error: {one_line(err)}", file=sys.stderr)
        return 2
