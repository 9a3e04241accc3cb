"""``quadgs effects [ID] [--markdown]``: the effects the simulator injects and the analyzer
looks for, with their parameters, units and ranges (from the effect registry)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``quadgs effects``."""
    parser.add_argument("id", nargs="?", help="one effect id: everything known about it")
    parser.add_argument(
        "--markdown", action="store_true", help="print docs/effects.md (every effect)"
    )


def run(args: argparse.Namespace) -> int:
    """List the effects, describe one, or print the markdown page."""
    from quadgs.analyzer import effects_doc

    if args.markdown:
        print(effects_doc.markdown(), end="")
    elif args.id:
        print(effects_doc.describe(args.id))
    else:
        print(effects_doc.listing())
    return 0
