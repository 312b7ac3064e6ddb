"""``power_schedule.csv``: the transmit power per slot, keyed to mission seq and time.

Columns, in order: ``t_s`` (slot start, seconds after service start), ``seq`` (wire seq of
the NAV_WAYPOINT whose arrival starts the slot), ``power_w``, ``power_dbm``.  The power of
a row holds until the next row's ``t_s``; the last row holds for one slot.  Power is not a
MAVLink mission item, so a payload controller applies it from MISSION_ITEM_REACHED/time.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from mission_io.build import ScheduleRow
from uavplan.errors import MissionFormatError, read_text_file
from uavplan.units import w_to_dbm
from uavplan.voyage.tracks import datetime_text

__all__ = ["COLUMNS", "write_schedule", "read_schedule"]

COLUMNS = ("t_s", "seq", "power_w", "power_dbm")


def write_schedule(rows: list[ScheduleRow], *, start_unix_s: float | None = None) -> str:
    """The CSV; with ``start_unix_s`` (the scenario's ``[time] start_utc``) a fifth column ``utc``
    gives each row's start as ISO 8601 UTC."""

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS + (("utc",) if start_unix_s is not None else ()))
    for r in rows:
        row = [f"{r.t_s:.6f}", r.seq, f"{r.power_w:.9g}", f"{r.power_dbm:.6f}"]
        if start_unix_s is not None:
            row.append(datetime_text(start_unix_s + r.t_s))
        w.writerow(row)
    return buf.getvalue()


def read_schedule(path: str | Path) -> list[ScheduleRow]:
    """Read a power schedule; errors name the file, line and column."""
    p = Path(path)
    text = read_text_file(p, MissionFormatError, "power schedule")
    try:  # one record per line (LF, CRLF or CR); a quote opened on one line is closed at its end
        records = [next(csv.reader([line]), []) for line in text.splitlines()]
    except csv.Error as exc:
        raise MissionFormatError(f"{p}: not a CSV file: {exc}") from None
    reader = iter(records)
    header = next(reader, None)
    names = tuple(h.strip() for h in header) if header is not None else ()
    if names not in (COLUMNS, COLUMNS + ("utc",)):
        raise MissionFormatError(f"{p}:1: expected the header {','.join(COLUMNS)} (and optionally ,utc)")
    width = len(names)
    rows: list[ScheduleRow] = []
    for line_no, rec in enumerate(reader, start=2):
        if not rec or not "".join(rec).strip():
            continue
        if len(rec) != width:
            raise MissionFormatError(f"{p}:{line_no}: expected {width} columns, got {len(rec)}")
        for col, text in enumerate(rec[:4]):
            kind = int if COLUMNS[col] == "seq" else float
            try:
                kind(text)
            except ValueError:
                raise MissionFormatError(f"{p}:{line_no}: column {COLUMNS[col]}: {text.strip()!r} is not "
                                         f"{'an integer' if kind is int else 'a number'}") from None
        t_s, seq, power_w, power_dbm = float(rec[0]), int(rec[1]), float(rec[2]), float(rec[3])
        if not (math.isfinite(t_s) and math.isfinite(power_w)) or power_w < 0:
            raise MissionFormatError(f"{p}:{line_no}: t_s and power_w must be finite, power_w >= 0")
        if t_s < 0 or seq < 0:
            raise MissionFormatError(f"{p}:{line_no}: t_s and seq must be >= 0")
        expected_dbm = float(w_to_dbm(power_w))
        if not (power_dbm == expected_dbm or abs(power_dbm - expected_dbm) <= 0.01):
            raise MissionFormatError(f"{p}:{line_no}: power_dbm {rec[3].strip()} contradicts power_w {rec[2].strip()} "
                                     f"({expected_dbm:.3f} dBm); fix one of them")
        if rows and t_s <= rows[-1].t_s:
            raise MissionFormatError(f"{p}:{line_no}: column t_s must increase")
        rows.append(ScheduleRow(t_s=t_s, seq=seq, power_w=power_w))
    if not rows:
        raise MissionFormatError(f"{p}: no rows")
    return rows
