"""Output directories that never lose a user's file and never leave partial output.

:func:`staged_output` collects every file in a temporary directory beside the target and
moves them into place only when the whole job succeeded.  A non-empty target is refused
unless ``force`` is given; even then only the files the job writes are replaced.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from .errors import InputError

__all__ = ["check_output_dir", "staged_output", "write_file_atomically"]


def check_output_dir(out_dir: Path, *, force: bool) -> None:
    """Refuse a path that is a file, or a non-empty directory without ``force``."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: exists and is not a directory; choose another path")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not force:
        raise InputError(f"--out {out_dir}: directory is not empty; choose an empty one or add --force "
                         "to replace the files this command writes")


@contextlib.contextmanager
def staged_output(out_dir: Path, *, force: bool) -> Iterator[Path]:
    """Yield a staging directory; on success move its files into ``out_dir``."""
    out_dir = Path(out_dir)
    check_output_dir(out_dir, force=force)
    parent = out_dir.resolve().parent
    if not parent.is_dir():
        raise InputError(f"--out {out_dir}: parent directory {parent} does not exist")
    stage = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=parent))
    try:
        yield stage
        created = not out_dir.exists()
        out_dir.mkdir(exist_ok=True)
        try:
            for item in sorted(stage.iterdir()):
                os.replace(item, out_dir / item.name)
        except OSError:
            if created:
                shutil.rmtree(out_dir, ignore_errors=True)
            raise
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
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
