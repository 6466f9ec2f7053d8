"""The ``kbem`` command line: one subcommand per job.

Every bad input ends with ``kbem: error: <what is wrong and how to fix it>`` on
stderr and exit code 2; nothing is written then (outputs are written atomically).
Bad input is a :class:`kirchhoff.errors.KbemError` (raised by the project for
its user) or an ``OSError`` (a file that cannot be read or written: the message
names the path and the fix). Anything else is a bug of kirchhoff-bem: its
traceback is shown with a line asking for a report, exit code 1.
"""

from __future__ import annotations

import argparse
import errno
import logging
import re
import sys

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse that takes any word starting with '-' and a digit as a value, not an option: ``--point -0.5,0,0``
    and ``--motion -1,0,0,0,0,0`` work without '=' (plain argparse only knows a lone negative number; Python 3.13
    does the same). Subcommand parsers inherit it."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d")


def build_parser() -> argparse.ArgumentParser:
    from pipelines import cmd_added_mass

    parser = _Parser(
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
    from kirchhoff.errors import KbemError

    try:
        return int(args.func(args) or 0)
    except KbemError as exc:
        print(f"kbem: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"kbem: error: {os_error_message(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("kbem: interrupted; results already written are complete, nothing is half-written", file=sys.stderr)
        return 130
    except MemoryError:
        print("kbem: error: out of memory. Use fewer panels, --method matrix-free (O(N) memory), or a machine "
              "with more memory; nothing was written.", file=sys.stderr)
        return 1
    except Exception:
        import traceback

        traceback.print_exc()
        print("kbem: this is a bug in kirchhoff-bem, not a problem with your input; please report it with the "
              "command line and the traceback above.", file=sys.stderr)
        return 1


def os_error_message(exc: OSError) -> str:
    """One sentence for a file system error: what failed, on which path, and what to do."""
    path = exc.filename if exc.filename is not None else None
    where = f" {path}" if path is not None else ""
    why = (exc.strerror or str(exc)).lower()
    if exc.errno in (errno.EACCES, errno.EPERM):
        return (f"permission denied:{where or ' a file this command needs'}. Choose another path (one you can read, "
                "or a folder you can write to), or change the file's permissions.")
    if exc.errno == errno.ENOSPC or exc.errno == getattr(errno, "EDQUOT", None):
        return (f"no space left on the disk (or over quota) writing{where or ' an output'}. Free some space or "
                "write to another disk; nothing half-written was left.")
    if exc.errno == errno.EROFS:
        return f"read-only file system:{where}. Write to another folder."
    if exc.errno == errno.ENOENT:
        return f"no such file or folder:{where}. Check the path and the working directory."
    return f"{why}:{where}." if where else f"{why}."


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
