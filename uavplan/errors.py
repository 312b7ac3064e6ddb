"""The exception hierarchy.  Messages name the field, the value and the fix.

The CLI maps each class to an exit code (see :mod:`uavplan.app.cli` and docs/ERRORS.md): input
errors exit 2, infeasible plans and failed checks exit 3, vehicle/link/scheduler errors exit 4,
a later stage of ``plan`` failing after the solve exits 5.
"""

from __future__ import annotations


class UavplanError(Exception):
    """Base class of every error uavplan raises on purpose."""

    exit_code = 1


class ScenarioError(UavplanError, ValueError):
    """A scenario file or value is malformed, of the wrong type or out of range."""

    exit_code = 2


class InputError(UavplanError, ValueError):
    """A command-line argument, path or input file is unusable."""

    exit_code = 2


class InfeasibleError(UavplanError):
    """The scenario admits no plan that meets its requirements."""

    exit_code = 3


class SolverError(UavplanError):
    """A convex solver failed and no feasible iterate was available to fall back on."""

    exit_code = 3


class MissionFormatError(UavplanError, ValueError):
    """A mission file is malformed; the message names the file and the line or field."""

    exit_code = 2


class MissionValidationError(UavplanError, ValueError):
    """A mission cannot be flown as planned by the vehicle profile (e.g. a speed out of range)."""

    exit_code = 2


class LinkError(UavplanError):
    """A link or a remote peer failed: a vehicle, a MAVLink link, a Dask scheduler."""

    exit_code = 4


class UploadError(LinkError):
    """The link or the vehicle failed during a mission transfer."""


def read_text_file(path, error_cls: type[UavplanError], what: str = "file") -> str:
    """Read a UTF-8 text file, turning OS and decoding errors into ``error_cls`` naming the file."""
    from pathlib import Path

    p = Path(path)
    try:
        return p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise error_cls(f"{p}: {what} not found") from None
    except IsADirectoryError:
        raise error_cls(f"{p}: is a directory, expected a {what}") from None
    except OSError as exc:
        raise error_cls(f"{p}: cannot read {what}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise error_cls(f"{p}: {what} is not UTF-8 text") from None
    except ValueError:          # a NUL byte in the path: no file system has such a name
        raise error_cls(f"{str(p)!r}: not a valid {what} path (it contains a NUL byte)") from None
