"""The ``neuromesh`` command: one sub-command per module, imported only when it runs."""

from __future__ import annotations

import argparse
import importlib
import logging
import math
import sys
from pathlib import Path

# name -> module providing ``add_arguments(parser)`` and ``run(args) -> int``, and optionally ``RANGES``
# (see ``out_of_range``); the first line of the module docstring is the help text.
COMMANDS: dict[str, str] = {
    "slam": "neuromesh.cli.slam",
    "report": "neuromesh.cli.report",
    "gateway": "neuromesh.cli.gateway",
    "sim": "neuromesh.cli.sim",
    "bench": "neuromesh.cli.bench",
    "trace": "neuromesh.cli.trace",
    "run": "neuromesh.cli.run",
    "worker": "neuromesh.cli.worker",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="neuromesh", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, modname in COMMANDS.items():
        mod = importlib.import_module(modname)
        help_line = (mod.__doc__ or "").strip().splitlines()[0] if mod.__doc__ else ""
        p = sub.add_parser(name, help=help_line, description=mod.__doc__)
        mod.add_arguments(p)
        p.set_defaults(_module=mod)
    return parser


POSITIVE = "positive"  # a RANGES bound: a finite number > 0 (durations, timeouts)
NONZERO = "nonzero"  # a RANGES bound: a finite number other than 0 (a signed speed)


def counts(text: str) -> list[int]:
    """An option's comma-separated list of positive integers (argparse type), e.g. ``--workers 1,2,4``."""
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers separated by commas, got {text!r}")
    return values


def out_of_range(args: argparse.Namespace, ranges: dict[str, int | str]) -> str | None:
    """The first numeric option outside its range, worded for the user; None when all are in range.

    ``ranges`` maps an option's dest to its least value (an int), to POSITIVE or to NONZERO. Options left at a default
    of None are not checked. A command declares them once, as ``RANGES``, so that a negative duration or
    zero workers is refused here in one line instead of failing deep inside the run."""
    for dest, bound in ranges.items():
        v = getattr(args, dest)
        if v is None:
            continue
        if bound == POSITIVE:
            ok, need = 0 < v < float("inf"), "a positive number"
        elif bound == NONZERO:
            ok, need = v != 0 and math.isfinite(v), "a finite number other than 0"
        else:
            ok, need = v >= bound, f">= {bound}"
        if not ok:
            return f"--{dest.replace('_', '-')} must be {need}, got {v}"
    return None


def check_out_dir(path: Path) -> None:
    """An output directory may exist (its files are written again), but not as a file."""
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"--out {path}: exists and is not a directory")


def run_checked(args: argparse.Namespace, module, prog: str) -> int:
    """``module.run(args)``, unless an option is outside the module's RANGES (then one line, exit 2).
    Ctrl-C ends a command with one line and the shell's 130; a trace it was writing is closed and says
    where it ends (its run manifest: failed, interrupted)."""
    bad = out_of_range(args, getattr(module, "RANGES", {}))
    if bad is not None:
        print(f"{prog}: {bad}", file=sys.stderr)
        return 2
    try:
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        # an interrupt inside the event loop leaves tasks whose exception asyncio would report at exit, with a
        # traceback, after this line: noise once the user has chosen to abort
        logging.getLogger("asyncio").disabled = True
        sys.unraisablehook = _quiet_asyncio(sys.unraisablehook)
        print(f"\n{prog}: interrupted", file=sys.stderr)
        return 130


def _quiet_asyncio(previous):
    """An unraisable-exception hook that drops asyncio's own: an interrupt that lands while an event loop
    closes leaves it half closed, and its ``__del__`` at exit then prints a traceback after the one line."""

    def hook(unraisable) -> None:
        if not getattr(unraisable.object, "__module__", "").startswith("asyncio"):
            previous(unraisable)

    return hook


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_checked(args, args._module, f"neuromesh {args.command}")


if __name__ == "__main__":
    sys.exit(main())
