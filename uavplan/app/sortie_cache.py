"""Sorties kept between campaigns: a sortie whose inputs did not change is not planned again.

A campaign re-planned — before a launch, with a newer AIS history, a longer window, one more vehicle — changes the
inputs of some sorties only.  Each sortie planned (:func:`uavplan.app.campaign_sortie.plan_sortie`) is kept under a key
of exactly what its plan is made of:

* its scenario as the planner sees it — with the served ship's and the protected vessels' tracks reduced to their
  positions at the sortie's own slot times (to the centimetre: a new AIS report after the sortie's window does not
  change them, and the planner, the export and the check see the ship only there and between), every other number
  to 10 significant digits (a sortie reached by another route — the rest of a campaign — keys alike);
* the vehicle's parameter file, whether it is checked, how its service is flown (the fleet's speed cap and reach);
* and the source of the planner, the exporter and the simulator (a new uavplan plans everything again).

A sortie found is copied whole into the campaign (its files and its record, marked ``cached``).  Kept in
``UAVPLAN_CACHE_DIR`` (as the flight envelopes; ``off``: nothing kept), the most recently used
:data:`KEEP_SORTIES` of them.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from uavplan.arduplane.envelope import cache_dir

__all__ = ["sortie_key", "cached_sortie", "keep_sortie", "KEEP_SORTIES"]

KEEP_SORTIES = 2000
"""Sorties kept (the least recently used beyond it are removed)."""

_PACKAGES = ("uavplan", "mission_io", "sim")


@lru_cache(maxsize=1)
def _source_digest() -> str:
    """A hash of the planner's, exporter's and simulator's source (every .py file of the three packages)."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for pkg in _PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            h.update(path.relative_to(root).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def sortie_key(scenario, file_params: dict | None, check: bool, level: tuple) -> str:
    """The key of a sortie (see the module's text); ``scenario`` is the sortie's own (its slots, weather sampled)."""
    from uavplan.model.scenario import scenario_to_dict

    doc: dict[str, Any] = scenario_to_dict(scenario, all_sections=True)
    ship = dict(doc.get("ship", {}))
    if ship.get("track"):
        ship["track"] = np.round(scenario.ship_positions_m(), 2).tolist()
    ship.pop("track_note", None)
    doc["ship"] = ship
    users = dict(doc.get("satellite_users", {}))
    if users.get("tracks"):
        users["tracks"] = np.round(scenario.satellite_positions_m(), 2).tolist()
    doc["satellite_users"] = users
    ship_keys = ("start_m", "end_m")
    for k in ship_keys:                            # the straight line's ends, to the centimetre as the tracks
        if ship.get(k):
            ship[k] = [round(float(v), 2) for v in ship[k]]
    text = json.dumps(_rounded({"scenario": doc, "params": file_params or {}, "check": bool(check),
                                "level": list(level), "source": _source_digest()}), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _rounded(value):
    """Every float to 10 significant digits: the same sortie reached by another route (a campaign's rest, its energy
    share ``E0 * slots / window``) keys alike, whatever the last bits of its arithmetic."""
    if isinstance(value, float):
        return float(f"{value:.10g}")
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v) for v in value]
    return value


def _root() -> Path | None:
    base = cache_dir()
    return None if base is None else base / "sorties"


def cached_sortie(key: str, out: Path) -> dict | None:
    """The record of the sortie kept under ``key``, its files copied into ``out`` (which must not exist); None when
    none is kept."""
    root = _root()
    if root is None:
        return None
    entry = root / key
    record_path = entry / "record.json"
    if not record_path.is_file():
        return None
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
        files = entry / "files"
        if files.is_dir():
            shutil.copytree(files, out)
        os.utime(entry)                                   # recently used
    except (OSError, ValueError):
        shutil.rmtree(out, ignore_errors=True)
        return None
    return {**record, "cached": True}


def keep_sortie(key: str, record: dict, out: Path) -> None:
    """Keep a planned sortie (its record, and its folder ``out`` when it has one) under ``key``; best effort."""
    root = _root()
    if root is None:
        return
    try:
        root.mkdir(parents=True, exist_ok=True)
        part = root / f".{key}.{os.getpid()}.part"
        shutil.rmtree(part, ignore_errors=True)
        part.mkdir()
        if out.is_dir():
            shutil.copytree(out, part / "files")
        (part / "record.json").write_text(json.dumps(record, indent=1), encoding="utf-8")
        entry = root / key
        if entry.exists():
            shutil.rmtree(part, ignore_errors=True)
            return
        os.replace(part, entry)
        _prune(root)
    except OSError:
        return


def _prune(root: Path) -> None:
    entries = [p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")]
    if len(entries) <= KEEP_SORTIES:
        return
    entries.sort(key=lambda p: p.stat().st_mtime)
    for p in entries[: len(entries) - KEEP_SORTIES]:
        shutil.rmtree(p, ignore_errors=True)
