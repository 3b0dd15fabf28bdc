"""The ``kneetrack`` command line. Thin: parses arguments, calls the library,
prints one readable line on error (never a traceback) and exits non-zero."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from kneetrack.errors import KneetrackError

# Sub-command modules, each exposing ``register(subparsers)``.
_COMMAND_MODULES = {
    "process": "kneetrack.cli.process",
    "simulate": "kneetrack.cli.simulate",
    "evaluate": "kneetrack.cli.evaluate",
    "convert": "kneetrack.cli.convert",
    "serve": "kneetrack.cli.serve",
    "demo": "kneetrack.cli.serve",
    "stream": "kneetrack.cli.stream",
    "gateway": "kneetrack.cli.gateway",
    "users": "kneetrack.cli.users",
    "worker": "kneetrack.cli.worker",
    "report": "kneetrack.cli.report",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``command`` only that sub-command's module is imported (start-up
    time matters for ``kneetrack process`` on big files), otherwise all of them (help)."""
    parser = argparse.ArgumentParser(
        prog="kneetrack",
        description="Knee flexion/extension angle from a thigh and a shank IMU.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    names = [_COMMAND_MODULES[command]] if command in _COMMAND_MODULES else dict.fromkeys(_COMMAND_MODULES.values())
    for name in names:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv and argv[0] in _COMMAND_MODULES else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KneetrackError as exc:
        print(f"kneetrack {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"kneetrack {args.command}: error: {exc.strerror}: {exc.filename}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # e.g. `kneetrack evaluate ... | head -1`: the reader left, not an error
        _silence_stdout()
        return 0
    except Exception as exc:  # a bug of ours: still one line, the traceback on request
        if os.environ.get("KNEETRACK_DEBUG"):
            raise
        print(f"kneetrack {args.command}: internal error: {type(exc).__name__}: {exc} (this is a bug in "
              "kneetrack, not in your data; rerun with KNEETRACK_DEBUG=1 for details and please report it)",
              file=sys.stderr)
        return 3


def _silence_stdout() -> None:
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


# Commands that only read and write files: when run as the console script they leave with
# os._exit once their output is closed, skipping the interpreter's teardown of hundreds of MB
# of arrays (~0.1-0.2 s on a 10-minute 1000 Hz file).
_FAST_EXIT_COMMANDS = ("process", "convert", "evaluate", "simulate")


def console_main() -> None:
    """Entry point of the ``kneetrack`` console script and ``python -m kneetrack``."""
    argv = sys.argv[1:]
    rc = main(argv)
    if argv and argv[0] in _FAST_EXIT_COMMANDS:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BrokenPipeError:
            pass
        os._exit(rc)
    sys.exit(rc)


if __name__ == "__main__":  # pragma: no cover
    console_main()
