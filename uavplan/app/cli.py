"""Command line: argument parsing and dispatch; every command is a module of :mod:`uavplan.app.commands`.

Exit codes: 0 ok; 2 bad input (the message names the key/line); 3 infeasible plan or failed
check; 4 vehicle/link error; 5 a stage after the solve failed.  Tracebacks only with ``--debug``.
A command's module is imported when the command runs, so ``uavplan upload`` does not load the
optimiser and ``uavplan --help`` loads nothing heavy.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.metadata as md
import importlib.util
import sys
from pathlib import Path
from typing import Sequence

from uavplan import __version__
from uavplan.app import parsers
from uavplan.errors import UavplanError
from uavplan.output import dump_json

__all__ = ["main", "build_parser", "COMMANDS"]


def _versions() -> str:
    parts = [f"uavplan {__version__}"]
    for dist in ("numpy", "scipy", "cvxpy", "clarabel", "pyproj", "pymavlink", "matplotlib"):
        try:
            parts.append(f"{dist} {md.version(dist)}")
        except md.PackageNotFoundError:
            parts.append(f"{dist} (not installed)")
    if flight_model_compiled():
        parts.append("flight model compiled (mypyc)")
    else:
        note = build_note()
        why = {"": "a source checkout or an editable install"}.get(note, note.removeprefix("plain: "))
        parts.append(f"flight model plain Python ({why})")
    return ", ".join(parts)


def build_note() -> str:
    """The install's build outcome as ``setup.py`` recorded it (``compiled``, ``plain: requested``,
    ``plain: failed: <why>``); "" where none was recorded (an editable install, a source checkout)."""
    spec = importlib.util.find_spec("uavplan")
    if spec is None or not spec.submodule_search_locations:
        return ""
    for where in spec.submodule_search_locations:
        path = Path(where) / "_build.txt"
        if path.is_file():
            return path.read_text(encoding="utf-8").strip()
    return ""


FLYING_COMMANDS = ("plan", "check", "export", "sweep", "campaign", "reproduce", "fly", "sim-vehicle", "bench")
"""The commands that fly the flight model (a failed compile makes them 4-6x slower: they say so)."""


def _say_failed_compile(command: str) -> None:
    note = build_note()
    if command in FLYING_COMMANDS and note.startswith("plain: failed") and not flight_model_compiled():
        print(f"uavplan: note: the flight model runs as plain Python, 4-6x slower: its compile failed at install "
              f"({note.removeprefix('plain: failed: ')}); reinstall where a C compiler works "
              "(pip install --force-reinstall --no-deps .)", file=sys.stderr)


def flight_model_compiled() -> bool:
    """Whether this install runs the flight model compiled (setup.py), without importing it."""
    spec = importlib.util.find_spec("uavplan.arduplane.flight")
    return spec is not None and spec.origin is not None and not spec.origin.endswith(".py")


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, help="print versions of uavplan and its dependencies")

    def __call__(self, parser, namespace, values, option_string=None):
        print(_versions())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The CLI's parser (:mod:`uavplan.app.parsers`), ``--version`` included."""
    return parsers.build_parser(_VersionAction)


def _command(module: str):
    """``run(args)`` of :mod:`uavplan.app.commands.<module>`, imported when the command runs."""
    def run(args) -> int:
        return importlib.import_module(f"uavplan.app.commands.{module}").run(args)

    run.__name__ = f"run_{module}"
    return run


COMMANDS = {"plan": _command("plan"), "check": _command("check"), "export": _command("export"),
            "upload": _command("upload"), "fly": _command("fly"), "sim-vehicle": _command("sim_vehicle"),
            "download": _command("download"), "wind": _command("wind"), "weather": _command("weather"),
            "sweep": _command("sweep"),
            "campaign": _command("campaign"), "reproduce": _command("reproduce"), "bench": _command("bench"),
            "scenario": _command("scenario")}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI.  Every failure is one line on stderr and an exit code (docs/ERRORS.md); with
    ``--json``, stdout carries exactly one JSON object (anything else printed goes to stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.stdout = sys.stdout
    _say_failed_compile(args.command)
    quiet = contextlib.redirect_stdout(sys.stderr) if getattr(args, "json", False) else contextlib.nullcontext()
    try:
        with quiet:
            return COMMANDS[args.command](args)
    except UavplanError as exc:
        if args.debug:
            raise
        return _fail(args, str(exc), exc.exit_code)
    except KeyboardInterrupt:
        print("uavplan: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except MemoryError:
        if args.debug:
            raise
        return _fail(args, "out of memory; reduce the problem (fewer slots, points or rounds)", 1)
    except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback with --debug
        if args.debug:
            raise
        return _fail(args, f"internal error {type(exc).__name__}: {exc} — a bug in uavplan; rerun with --debug "
                     "for the traceback and report it", 1)


def _fail(args, message: str, code: int) -> int:
    message = " ".join(message.split()) if "\n" in message else message
    if getattr(args, "json", False):
        print(dump_json({"status": "error", "error": message, "exit_code": code}), file=args.stdout)
    print(f"uavplan: error: {message}", file=sys.stderr)
    return code
