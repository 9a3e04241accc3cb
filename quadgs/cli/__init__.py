"""The ``quadgs`` console script (contract: ``docs/cli.md``).

Each form lives in the package responsible for it, in a module that exposes
``add_arguments(parser)`` and ``run(args) -> int``. Only the chosen form's module is
imported, so ``quadgs design`` does not pay for viser and ``quadgs`` does not pay for the
analyzer.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from dataclasses import dataclass

from quadgs.errors import QuadgsError


@dataclass(frozen=True)
class Form:
    """One form of the command line: its module and its one-line help."""

    module: str
    help: str


DASHBOARD = Form(
    "quadgs.cli.dashboard", "the dashboard (default: on the built-in simulated vehicle)"
)

SUBCOMMANDS: dict[str, Form] = {
    "vehicle": Form("quadgs.cli.vehicle", "serve the simulated vehicle on zenoh in real time"),
    "bridge": Form("quadgs.cli.bridge", "publish a real vehicle's serial link on zenoh"),
    "simulate": Form("quadgs.cli.simulate", "fly a command script in batch, write a recording"),
    "analyze": Form(
        "quadgs.cli.analyze", "find what physics a recording shows that the model lacks"
    ),
    "mavlink": Form(
        "quadgs.cli.mavlink", "show a vehicle on zenoh to MAVLink ground stations (no page)"
    ),
    "export": Form("quadgs.cli.export", "write a recording as MCAP (Foxglove, PlotJuggler)"),
    "import": Form(
        "quadgs.cli.import_log", "a PX4, ArduPilot, MAVLink or research-stack log as a table"
    ),
    "design": Form("quadgs.cli.design", "trim, linearization and LQR beside the thesis"),
    "effects": Form("quadgs.cli.effects", "the injectable effects, their parameters and ranges"),
    "reproduce": Form(
        "quadgs.cli.reproduce", "the thesis's tables and figures from the project's model"
    ),
    "router": Form("quadgs.cli.router", "a zenoh router that joins a fleet's hosts"),
    "zenoh-config": Form(
        "quadgs.cli.zenoh_config", "print a zenoh client configuration with a role's credentials"
    ),
}


def _build_parser(prog: str, form: Form) -> argparse.ArgumentParser:
    module = importlib.import_module(form.module)
    parser = argparse.ArgumentParser(prog=prog, description=form.help)
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback of an internal error"
    )
    module.add_arguments(parser)
    parser.set_defaults(_run=module.run)
    return parser


def _usage() -> str:
    lines = ["usage: quadgs [dashboard flags] | quadgs COMMAND [flags]", "", "commands:"]
    width = max(len(name) for name in SUBCOMMANDS)
    lines.append(f"  {'(none)':<{width}} {DASHBOARD.help}")
    lines += [f"  {name:<{width}} {form.help}" for name, form in SUBCOMMANDS.items()]
    lines.append("")
    lines.append("'quadgs --help-dashboard' or 'quadgs COMMAND --help' lists a form's flags.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the ``quadgs`` command line; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv and argv[0] in SUBCOMMANDS:
        name, form, rest = argv[0], SUBCOMMANDS[argv[0]], argv[1:]
        prog = f"quadgs {name}"
    elif argv and not argv[0].startswith("-"):
        print(f"quadgs: unknown command {argv[0]!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    else:
        name, form, rest = "dashboard", DASHBOARD, argv
        rest = ["--help" if a == "--help-dashboard" else a for a in rest]
        prog = "quadgs"

    parser = _build_parser(prog, form)
    args = parser.parse_args(rest)
    try:
        return int(args._run(args) or 0)
    except QuadgsError as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return 2
    except FileNotFoundError as error:
        print(f"{prog}: no such file: {error.filename}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`quadgs import LOG | head`): nothing is wrong, and Python's
        # own flush at exit must not write to the closed pipe again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as error:  # the last line of defence: one line, never a bare traceback
        if args.debug:
            traceback.print_exc()
        print(
            f"{prog}: internal error: {type(error).__name__}: {error} "
            "(run again with --debug for the traceback, and please report it)",
            file=sys.stderr,
        )
        return 1
