"""The ``kbem`` command line: one subcommand per job.

Every bad input ends with ``kbem: error: <what is wrong and how to fix it>`` on
stderr and exit code 2; nothing is written then (outputs are written atomically).
"""

from __future__ import annotations

import argparse
import logging
import sys

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    from pipelines import cmd_added_mass

    parser = argparse.ArgumentParser(
        prog="kbem",
        description="Added mass of underwater hulls by a boundary-element method, and Kirchhoff simulation "
                    "of the vehicles they make. SI units throughout.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log what is being done")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    cmd_added_mass.add_subparser(sub)
    for module_name in ("pipelines.cmd_simulate", "pipelines.cmd_view", "pipelines.batch", "pipelines.cmd_export"):
        _add_optional_commands(sub, module_name)
    return parser


def _add_optional_commands(sub, module_name: str) -> None:
    """Commands whose module exists in this version register themselves."""
    import importlib

    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name == module_name:
            return
        raise
    for attr in ("add_subparser", "batch_subparser", "results_subparser"):
        if hasattr(module, attr):
            getattr(module, attr)(sub)


def _short_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings on stderr as one line a user reads, not a source location."""
    return f"kbem: warning: {message}\n"


def main(argv=None) -> int:
    import warnings

    warnings.formatwarning = _short_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        print(f"kbem: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("kbem: interrupted; results already written are complete, nothing is half-written", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
