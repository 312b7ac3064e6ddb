"""Output directories that never lose a user's file and never leave partial output.

:func:`staged_output` collects every file in a temporary directory beside the target and
moves them into place only when the whole job succeeded.  A non-empty target is refused
unless ``force`` is given.  An output directory holds one run: each run records the files it
wrote in ``.uavplan-run.json``, and a forced run removes the files the earlier run recorded
(and, in a directory from before that record, the file names uavplan writes) that it does not
write itself — never any other file, and never one of its own inputs.

:func:`json_safe` is the one place that turns NaN and infinities into JSON ``null``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Iterator

from uavplan.errors import InputError

__all__ = ["check_output_dir", "staged_output", "write_file_atomically", "json_safe", "dump_json", "MANIFEST",
           "OUR_FILE_NAMES"]

MANIFEST = ".uavplan-run.json"
# every file name a uavplan run writes into an output directory (plan, check)
OUR_FILE_NAMES = frozenset({"result.json", "plan.png", "mission.plan", "mission.waypoints", "track.geojson",
                            "track.kml", "power_schedule.csv", "check.json", "track.csv", "check.png",
                            "plots_failed.txt"})


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, +-inf; Python or NumPy) replaced by None and NumPy
    scalars/arrays turned into Python numbers/lists — what ``json.dump(..., allow_nan=False)`` takes.
    A null in uavplan's JSON means "undefined" (e.g. the arrival time of a waypoint never reached)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, (str, int)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a dependency
        return obj
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return json_safe(float(obj))
    return obj


def dump_json(doc: Any, **kw) -> str:
    """``json.dumps`` of :func:`json_safe` (``doc``), never NaN/Infinity in the text."""
    return json.dumps(json_safe(doc), allow_nan=False, **kw)


def check_output_dir(out_dir: Path, *, force: bool) -> None:
    """Refuse a path that is a file, or a non-empty directory without ``force``."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: exists and is not a directory; choose another path")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not force:
        raise InputError(f"--out {out_dir}: directory is not empty; choose an empty one or add --force "
                         "to replace what an earlier uavplan run wrote there (other files are kept)")


def _earlier_run_files(out_dir: Path) -> set[str]:
    """The files the earlier run in ``out_dir`` wrote (its record; without one, uavplan's file names)."""
    record = out_dir / MANIFEST
    try:
        files = json.loads(record.read_text(encoding="utf-8"))["files"]
        if isinstance(files, list) and all(isinstance(f, str) for f in files):
            return {f for f in files if f and "/" not in f and "\\" not in f and f not in (".", "..")}
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return {p.name for p in out_dir.iterdir() if p.name in OUR_FILE_NAMES} if out_dir.is_dir() else set()


@contextlib.contextmanager
def staged_output(out_dir: Path, *, force: bool, command: str = "uavplan",
                  inputs: Iterable[Path] = (), pending: list[str] | None = None) -> Iterator[Path]:
    """Yield a staging directory; on success move its files into ``out_dir`` as one run.

    With ``force``, files of the earlier run recorded in ``out_dir`` that this run does not write
    are removed (except ``inputs``, this run's own input files).  ``pending``: names the caller fills in before
    the block ends — files this run writes into ``out_dir`` afterwards (figures drawn in the background): recorded
    as the run's, an earlier run's file of the same name removed now.
    """
    out_dir = Path(out_dir)
    check_output_dir(out_dir, force=force)
    parent = out_dir.resolve().parent
    if not parent.is_dir():
        raise InputError(f"--out {out_dir}: parent directory {parent} does not exist")
    stage = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=parent))
    try:
        yield stage
        later = sorted(set(pending or ()) - {p.name for p in stage.iterdir()})
        written = sorted([p.name for p in stage.iterdir()] + later)
        created = not out_dir.exists()
        stale = set() if created else _earlier_run_files(out_dir) - set(written)
        keep = set()
        for p in inputs:
            with contextlib.suppress(OSError):
                keep.add(Path(p).resolve())
        out_dir.mkdir(exist_ok=True)
        try:
            for name in written:
                if name in later:
                    if (out_dir / name).is_file() and force:
                        (out_dir / name).unlink()       # the earlier run's: this run's comes later
                    continue
                os.replace(stage / name, out_dir / name)
        except OSError:
            if created:
                shutil.rmtree(out_dir, ignore_errors=True)
            raise
        for name in sorted(stale):
            target = out_dir / name
            if target.is_file() and not target.is_symlink() and target.resolve() not in keep:
                with contextlib.suppress(OSError):
                    target.unlink()
        record = {"schema": "uavplan.run/1", "command": command, "files": written,
                  "written_at": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        write_file_atomically(out_dir / MANIFEST, json.dumps(record, indent=1) + "\n", force=True)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def write_file_atomically(path: Path, data: bytes | str, *, force: bool) -> None:
    """Write one file via a temporary sibling; refuse to overwrite without ``force``."""
    path = Path(path)
    if path.exists() and not force:
        raise InputError(f"{path}: file exists; choose another name or add --force to overwrite it")
    if path.exists() and path.is_dir():
        raise InputError(f"{path}: is a directory; give a file name")
    parent = path.resolve().parent
    if not parent.is_dir():
        raise InputError(f"{path}: directory {parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is for the temporary name only
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
