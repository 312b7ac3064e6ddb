"""``QGC WPL 110`` text missions (Mission Planner ``.waypoints``, ArduPilot autotest files).

Format: the header line ``QGC WPL 110``, then one line per item with 12 tab-separated
fields ``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT AUTOCONTINUE``; row 0 is the
home position (ArduPilot's seq 0).  The writer uses LF line endings, tabs, 8 decimals for
latitude/longitude (1 mm; pymavlink's ``mavwp`` writes only 6) and 6 for the other values;
an unset parameter is written as 0 (MAVLink's ``nan`` is not understood by every reader).
The reader accepts LF or CRLF, blank lines and ``#`` comment lines, and any whitespace
between fields; every error names the file, the line and the field.
"""

from __future__ import annotations

from pathlib import Path

from uavplan.arduplane.mission import Mission, MissionItem, home_item
from uavplan.errors import MissionFormatError, read_text_file

__all__ = ["HEADER", "write_wpl", "read_wpl", "parse_wpl", "FIELDS"]

HEADER = "QGC WPL 110"
FIELDS = ("index", "current", "frame", "command", "param1", "param2", "param3", "param4",
          "latitude", "longitude", "altitude", "autocontinue")


def _f(value: float | None, decimals: int) -> str:
    return f"{0.0 if value is None else value:.{decimals}f}"


def _row(index: int, item: MissionItem) -> str:
    fields = [str(index), "1" if item.current else "0", str(item.frame), str(item.command),
              _f(item.param1, 6), _f(item.param2, 6), _f(item.param3, 6), _f(item.param4, 6),
              _f(item.latitude_deg, 8), _f(item.longitude_deg, 8), _f(item.altitude_m, 6),
              "1" if item.autocontinue else "0"]
    return "\t".join(fields)


def write_wpl(mission: Mission, path: str | Path | None = None) -> str:
    """Serialise to ``QGC WPL 110`` text with the home row (and write it if ``path``)."""

    home = mission.home or home_item(0.0, 0.0, 0.0)
    rows = [HEADER, _row(0, home)] + [_row(i + 1, it) for i, it in enumerate(mission.items)]
    text = "\n".join(rows) + "\n"
    if path is not None:
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
    return text


def _int_field(source: str, line_no: int, k: int, token: str) -> int:
    try:
        return int(token)
    except ValueError:
        try:
            value = float(token)
        except ValueError:
            value = None
        if value is not None and value.is_integer():
            return int(value)
        raise MissionFormatError(f"{source}:{line_no}: field {k + 1} ({FIELDS[k]}) = {token!r}: "
                                 "expected an integer") from None


def _float_field(source: str, line_no: int, k: int, token: str) -> float:
    try:
        return float(token)
    except ValueError:
        raise MissionFormatError(f"{source}:{line_no}: field {k + 1} ({FIELDS[k]}) = {token!r}: "
                                 "expected a number") from None


def parse_wpl(text: str, *, source: str = "waypoints", flavour: str = "ardupilot") -> Mission:
    """Parse ``QGC WPL 110`` text; row 0 becomes the home position."""
    lines = text.splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None:
        raise MissionFormatError(f"{source}:1: empty file (expected the header '{HEADER}')")
    if lines[first].strip() != HEADER:
        raise MissionFormatError(f"{source}:{first + 1}: expected the header '{HEADER}', got {lines[first].strip()!r}")
    rows: list[MissionItem] = []
    for line_no, line in enumerate(lines[first + 1:], start=first + 2):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        tokens = stripped.split()
        if len(tokens) != 12:
            raise MissionFormatError(f"{source}:{line_no}: expected 12 tab-separated fields "
                                     f"(index, current, frame, command, 4 params, lat, lon, alt, autocontinue), "
                                     f"got {len(tokens)}")
        index, current, frame, command = (_int_field(source, line_no, k, tokens[k]) for k in range(4))
        values = [_float_field(source, line_no, k, tokens[k]) for k in range(4, 11)]
        auto = _int_field(source, line_no, 11, tokens[11])
        if index != len(rows):
            raise MissionFormatError(f"{source}:{line_no}: field 1 (index) = {index}: expected {len(rows)} "
                                     "(indices must count up from 0)")
        if current not in (0, 1) or auto not in (0, 1):
            k = 1 if current not in (0, 1) else 11
            raise MissionFormatError(f"{source}:{line_no}: field {k + 1} ({FIELDS[k]}) = {tokens[k]!r}: "
                                     "expected 0 or 1")
        try:
            rows.append(MissionItem.from_params(command, frame, values, current=bool(current), autocontinue=bool(auto)))
        except ValueError as exc:
            raise MissionFormatError(f"{source}:{line_no}: {exc}") from None
    if not rows:
        raise MissionFormatError(f"{source}: no items (expected at least the home row)")
    return Mission(items=tuple(rows[1:]), home=rows[0], flavour=flavour, source=source)


def read_wpl(path: str | Path, *, flavour: str = "ardupilot") -> Mission:
    """Read a ``QGC WPL 110`` file (LF or CRLF)."""
    return parse_wpl(read_text_file(path, MissionFormatError), source=str(path), flavour=flavour)
