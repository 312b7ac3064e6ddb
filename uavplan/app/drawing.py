"""The pipeline's figures (plan.png, check.png): drawn aside in a forked process while the check flies
(:class:`PlotAside`), or put off (:class:`Drawing`) and drawn once the command's files are in place, in a detached
process the command's exit does not wait for (:func:`draw_in_background`).  matplotlib (0.2–0.8 s to import) is
imported only where a figure is drawn."""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from uavplan.parallel import fork_call

__all__ = ["Drawing", "draw_in_background", "PlotAside", "plot_plan_later", "plot_check_later", "FAILED_DRAWINGS",
           "PUT_OFF", "put_off", "draw_put_off"]


def plot_check_later(*args, **kwargs):
    from uavplan.app.plots import plot_check  # matplotlib (0.8 s to import) only where a figure is drawn

    return plot_check(*args, **kwargs)


@dataclass
class Drawing:
    """A figure put off (``run_pipeline(defer_plots=...)``): ``fn(*args, path, **kwargs)`` draws file ``name``."""

    name: str
    fn: Callable[..., Any]
    args: tuple
    kwargs: dict = field(default_factory=dict)


FAILED_DRAWINGS = "plots_failed.txt"
"""Written beside the figures when one drawn in the background failed (why); removed by the next that succeeds."""


def draw_in_background(drawings: list[Drawing], directory: Path, *, wait: bool = False) -> None:
    """Draw ``drawings`` into ``directory`` in a detached process (forked twice: the command's exit code and its
    exit do not wait for matplotlib, and no child is left for it to reap) — each figure drawn under a hidden name
    and renamed into place whole; a failure is told in FAILED_DRAWINGS.  Where the system cannot fork, or with
    ``wait``, they are drawn here and now."""
    directory = Path(directory)
    if drawings:
        _detached(lambda: _draw_all(drawings, directory), wait=wait)


PUT_OFF = ".figures.pickle"
"""A folder's figures put off (:func:`put_off`): the drawings, pickled, until :func:`draw_put_off` draws them."""


def put_off(directory: Path, drawings: list[Drawing]) -> None:
    """Keep ``drawings`` in ``directory`` (:data:`PUT_OFF`) to be drawn there later: a campaign's sortie is planned
    in a worker, kept in its staging and the sortie cache, and only the sorties the campaign keeps are drawn, once
    their folders are in place.  The file is written and read only by this process's own campaign code, in folders
    it made."""
    import pickle

    if drawings:
        with open(Path(directory) / PUT_OFF, "wb") as f:
            pickle.dump(drawings, f, protocol=pickle.HIGHEST_PROTOCOL)


def draw_put_off(folders: list[Path], plots: str = "background") -> None:
    """The figures put off in each of ``folders`` (:func:`put_off`): drawn in a detached process the command's exit
    does not wait for (``"background"``), here and now (``"wait"``), or not at all (``"none"``); each folder's
    :data:`PUT_OFF` file is removed once its figures are drawn (or dropped)."""
    pending = [Path(f) for f in folders if (Path(f) / PUT_OFF).is_file()]
    if plots == "none":
        for folder in pending:
            (folder / PUT_OFF).unlink(missing_ok=True)
        return
    if pending:
        _detached(lambda: _draw_folders(pending), wait=plots == "wait")


def _draw_folders(folders: list[Path]) -> None:
    import pickle

    for folder in folders:
        path = folder / PUT_OFF
        try:
            with open(path, "rb") as f:
                drawings = pickle.load(f)
        except Exception as exc:  # noqa: BLE001 - unreadable (truncated, another version's): told in the folder
            (folder / FAILED_DRAWINGS).write_text(f"the figures put off: {type(exc).__name__}: {exc}\n",
                                                  encoding="utf-8")
            path.unlink(missing_ok=True)
            continue
        _draw_all(drawings, folder)
        path.unlink(missing_ok=True)


def _detached(job: Callable[[], None], *, wait: bool) -> None:
    """``job()`` in a detached process (see :func:`draw_in_background`), or here with ``wait`` or without fork."""
    if wait or not hasattr(os, "fork"):
        job()
        return
    pid = os.fork()
    if pid:
        os.waitpid(pid, 0)                  # the first child leaves at once: its child is the drawing
        return
    try:
        os.setsid()                         # out of the terminal's process group: a Ctrl-C after exit spares it
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):                # nor the command's pipes held open: a reader sees their end at the exit
            os.dup2(null, fd)
        if os.fork() == 0:
            try:
                job()
            finally:
                os._exit(0)
    finally:
        os._exit(0)


def _draw_all(drawings: list[Drawing], directory: Path) -> None:
    failed = []
    for d in drawings:
        tmp = directory / f".{Path(d.name).stem}.drawing{Path(d.name).suffix}"
        try:
            d.fn(*d.args, tmp, **d.kwargs)
            os.replace(tmp, directory / d.name)
        except Exception as exc:  # noqa: BLE001 - told in the folder: nobody is left to read a traceback
            tmp.unlink(missing_ok=True)
            failed.append(f"{d.name}: {type(exc).__name__}: {exc}")
    note = directory / FAILED_DRAWINGS
    if failed:
        note.write_text("\n".join(failed) + "\n", encoding="utf-8")
    else:
        note.unlink(missing_ok=True)


def plot_plan_later(*args, **kwargs):
    """plots.plot_plan, imported where it runs (in the forked child: matplotlib takes 0.8 s to import, and a
    command that fails on its input never draws)."""
    from uavplan.app.plots import plot_plan

    return plot_plan(*args, **kwargs)


class PlotAside:
    """``plan.png`` drawn in a forked process while the check runs (or, without a check, the export and the battery's
    budget; matplotlib's layout and rendering take about as long), into a scratch directory — a later stage that
    fails cleans the stage of what it wrote, and must not find the plot there half-written — and moved into place
    by :meth:`finish`,
    which raises the drawing's failure as if it had been drawn here."""

    def __init__(self, doc: dict, path: Path, baselines) -> None:
        self.path = path
        self.scratch = Path(tempfile.mkdtemp(prefix="uavplan-plot-"))
        try:
            self.pending = fork_call(plot_plan_later, doc, self.scratch / path.name, baselines=baselines)
        except BaseException:        # drawn here (one worker) and interrupted
            shutil.rmtree(self.scratch, ignore_errors=True)
            raise

    def finish(self, *, keep: bool) -> None:
        try:
            if keep:
                self.pending.result()
                shutil.move(self.scratch / self.path.name, self.path)
            else:
                self.pending.cancel()     # the run already failed: that failure is the one reported
        finally:
            shutil.rmtree(self.scratch, ignore_errors=True)
