"""The `sqs-cosim` command: one entry point, one subcommand module per area.

User mistakes (`SqsCosimError`) end as one line on stderr and exit status 2 (a failure of the
machine's, such as a full disk, 1); nothing here calls sys.exit, the console-script wrapper
turns `main`'s return value into the status.
"""

from __future__ import annotations

import argparse
import os
import sys

from . import __version__
from .commands import export as export_commands
from .commands import fmu as fmu_commands
from .commands import hil as hil_commands
from .commands import paper as paper_commands
from .commands import run as run_commands
from .commands import sweep as sweep_commands
from .errors import RunStopped, SqsCosimError, describe_error

EXIT_BROKEN_PIPE = 128 + 13  # as a shell reports a process ended by SIGPIPE
EXIT_FAILED = 1  # not the user's input: the machine (a full disk) or a run that failed


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sqs-cosim",
        description="Co-simulation and MAVLink HIL of the SQS-adaptive AUV tracking controller.",
    )
    parser.add_argument("--version", action="version", version=f"sqs-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    fmu_commands.register(sub)
    run_commands.register(sub)
    paper_commands.register(sub)
    sweep_commands.register(sub)
    hil_commands.register(sub)
    export_commands.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except SqsCosimError as exc:
        print(f"sqs-cosim: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("sqs-cosim: interrupted", file=sys.stderr)
        return 130
    except RunStopped as exc:  # SIGTERM before a run had anything to keep
        print(f"sqs-cosim: {exc}", file=sys.stderr)
        return 143
    except BrokenPipeError:  # `sqs-cosim fmu info X | head`: the reader has all it wanted
        _drop_stdout()
        return EXIT_BROKEN_PIPE
    except OSError as exc:  # the machine's, not the input's: a full disk, a folder gone mid-run
        print(f"sqs-cosim: error: {describe_error(exc)}", file=sys.stderr)
        return EXIT_FAILED


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush of what is still
    buffered does not fail on the closed pipe (and print a traceback) after `main` returns."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


if __name__ == "__main__":
    raise SystemExit(main())
