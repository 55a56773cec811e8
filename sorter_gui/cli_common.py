"""What every console script shares: the common options, argparse types that refuse
non-finite and out-of-range numbers, output-path checks and one-line errors.

Common options (the same meaning in every script)::

    --version          print the program's name and the package version
    -v, --verbose      log at debug level on stderr (and in the log file)
    --log-file FILE    also write a rotating log file here
    --config FILE      the configuration, where the script takes one

A script builds its parser with :func:`make_parser` (and :func:`add_subcommands`, whose
commands take ``-v`` and ``--log-file`` after their name too), then calls :func:`log_file`
and :func:`log_level` (or :func:`start_logging`) after parsing. Bad input raises
:class:`UsageError`, reported by :func:`fail` as one line and exit status 2.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sorter_gui import paths
from sorter_gui.log import setup_logging
from sorter_gui.version import version

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad command-line input: one line on stderr, exit status 2."""


def fail(prog: str, error: BaseException | str) -> int:
    """Print ``prog: error: message`` as one line on stderr; return exit status 2."""
    message = " ".join(str(error).split("\n"))
    print(f"{prog}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


# --- parsers -------------------------------------------------------------------------------


def _verbose(parser: Any, default: Any) -> None:
    parser.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=default,
        help="log every step (debug level) on stderr and in the log file",
    )


def _log_file(parser: Any, default: Any) -> None:
    parser.add_argument(
        "--log-file",
        type=Path,
        default=default,
        metavar="FILE",
        help="write a rotating log file here too",
    )


def common_options(
    config_help: str | None = None, config_required: bool = False
) -> argparse.ArgumentParser:
    """A parent parser with the common options (``--config`` only with ``config_help``)."""
    parent = argparse.ArgumentParser(add_help=False)
    group = parent.add_argument_group("common options")
    group.add_argument(
        "--version",
        action="version",
        version=f"%(prog)s {version()}",
        help="print the program's version and exit",
    )
    _verbose(group, False)
    _log_file(group, None)
    if config_help is not None:
        group.add_argument(
            "--config",
            type=Path,
            default=None,
            required=config_required,
            metavar="FILE",
            help=config_help,
        )
    return parent


class HelpFormatter(argparse.HelpFormatter):
    """Wraps one-paragraph texts (descriptions, option help) without breaking file names at
    their hyphens; keeps texts of several lines (examples) as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return "\n".join(self._wrap(text, width, indent))

    def _split_lines(self, text: str, width: int) -> list[str]:
        return self._wrap(text, width, "")

    @staticmethod
    def _wrap(text: str, width: int, indent: str) -> list[str]:
        return textwrap.wrap(
            " ".join(text.split()),
            width,
            initial_indent=indent,
            subsequent_indent=indent,
            break_on_hyphens=False,
            break_long_words=False,
        )


def make_parser(
    prog: str,
    description: str,
    *,
    config_help: str | None = None,
    config_required: bool = False,
    epilog: str | None = None,
) -> argparse.ArgumentParser:
    """A script's parser with the common options; ``epilog`` is shown as written (examples)."""
    return argparse.ArgumentParser(
        prog=prog,
        description=description,
        epilog=epilog,
        parents=[common_options(config_help, config_required)],
        formatter_class=HelpFormatter,
    )


class _Subcommands(argparse._SubParsersAction):  # type: ignore[type-arg]
    """Subcommands that take ``-v`` and ``--log-file`` after their name as well."""

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        sub_common = argparse.ArgumentParser(add_help=False)
        # SUPPRESS: left out after the command, the value given before it (or the default) stays
        _verbose(sub_common, argparse.SUPPRESS)
        _log_file(sub_common, argparse.SUPPRESS)
        kwargs["parents"] = [*kwargs.get("parents", ()), sub_common]
        kwargs.setdefault("formatter_class", HelpFormatter)
        if "help" in kwargs:
            kwargs.setdefault("description", kwargs["help"])
        return super().add_parser(name, **kwargs)


def add_subcommands(parser: argparse.ArgumentParser, **kwargs: Any) -> argparse._SubParsersAction:  # type: ignore[type-arg]
    kwargs.setdefault("dest", "command")
    kwargs.setdefault("required", True)
    kwargs.setdefault("metavar", "COMMAND")
    return parser.add_subparsers(action=_Subcommands, **kwargs)


# --- logging -------------------------------------------------------------------------------


def default_workers() -> int:
    """Worker processes a command uses unless told (``--workers``)."""
    return max(1, min(4, os.cpu_count() or 1))


def log_level(args: argparse.Namespace, default: int = logging.WARNING) -> int:
    return logging.DEBUG if getattr(args, "verbose", False) else default


def log_file(args: argparse.Namespace, program: str, by_default: bool = False) -> Path | None:
    """``--log-file``, checked; else (``by_default``, for programs that move hardware) the
    program's file in the user's log folder; else None."""
    given = getattr(args, "log_file", None)
    if given is not None:
        return output_file(given, "--log-file")
    if not by_default:
        return None
    return output_file(paths.log_file(program), "log file")


def start_logging(
    args: argparse.Namespace,
    program: str,
    default_level: int = logging.WARNING,
    by_default: bool = False,
) -> Path | None:
    """Set up logging from the common options; the log file's path (or None)."""
    path = log_file(args, program, by_default)
    setup_logging(log_level(args, default_level), path)
    return path


# --- output paths ----------------------------------------------------------------------------


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path.cwd()


def output_file(path: str | os.PathLike[str], flag: str) -> Path:
    """A file that can be written: not a folder, and its folder exists or can be created."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag} {p}: is a folder (expected a file name)")
    if p.exists():
        if not os.access(p, os.W_OK):
            raise UsageError(f"{flag} {p}: the file is not writable")
        return p
    _check_creatable(p, flag)
    return p


def output_dir(path: str | os.PathLike[str], flag: str) -> Path:
    """A folder that exists, or can be created (nothing is created here)."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise UsageError(f"{flag} {p}: exists and is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise UsageError(f"{flag} {p}: the folder is not writable")
        return p
    _check_creatable(p, flag)
    return p


def _check_creatable(p: Path, flag: str) -> None:
    base = _nearest_existing(p.parent)
    if not base.is_dir():
        raise UsageError(f"{flag} {p}: cannot be created ({base} is not a folder)")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {p}: cannot be created ({base} is not writable)")


# --- argparse types: finite, bounded numbers ------------------------------------------------


def _shown(value: float) -> str:
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else f"{value:g}"


def _bounds(low: float | None, high: float | None, above: float | None) -> str:
    parts = []
    if above is not None:
        parts.append(f"above {_shown(above)}")
    if low is not None:
        parts.append(f"at least {_shown(low)}")
    if high is not None:
        parts.append(f"at most {_shown(high)}")
    return " and ".join(parts)


def number(
    low: float | None = None, high: float | None = None, *, above: float | None = None
) -> Callable[[str], float]:
    """argparse type: a finite number, optionally ``>= low``, ``<= high``, ``> above``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if (
            (low is not None and value < low)
            or (high is not None and value > high)
            or (above is not None and value <= above)
        ):
            raise argparse.ArgumentTypeError(
                f"expected a number {_bounds(low, high, above)}, got {text!r}"
            )
        return value

    parse.__name__ = "number"
    return parse


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """argparse type: a whole number in ``[low, high]``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(
                f"expected a whole number {_bounds(low, high, None)}, got {text!r}"
            )
        return value

    parse.__name__ = "integer"
    return parse


finite = number()
probability = number(0.0, 1.0)
positive = number(above=0.0)
