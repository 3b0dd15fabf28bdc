"""The ``kneetrack`` command line. Thin: parses arguments, calls the library,
prints one readable line on error (never a traceback) and exits non-zero."""

from __future__ import annotations

import argparse
import importlib
import sys

from kneetrack.errors import KneetrackError

# Sub-command modules, each exposing ``register(subparsers)``. A module that is
# not there (a partial checkout) is skipped rather than breaking the CLI.
_COMMAND_MODULES = (
    "kneetrack.cli_process",
    "kneetrack.cli_simulate",
    "kneetrack.cli_evaluate",
    "kneetrack.cli_convert",
    "kneetrack.cli_serve",
    "kneetrack.cli_stream",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kneetrack",
        description="Knee flexion/extension angle from a thigh and a shank IMU.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
