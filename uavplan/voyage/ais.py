"""AIS position reports from a file: NMEA ``!AIVDM``/``!AIVDO`` or the common CSV export.

NMEA (decoded with pyais): position reports of types 1, 2, 3 (Class A), 18 and 19 (Class B);
multi-part sentences are assembled (a group that never completes is reported); each line's time
comes from an NMEA 4 tag block ``\\c:UNIX,...*hh\\`` (seconds, or milliseconds when the number
is that large) or from a leading ISO 8601 time (``2024-05-01T12:00:00Z !AIVDM,...``).
Sentences with a wrong checksum (of the sentence or of its tag block) are dropped and counted.

CSV: a header with ``MMSI``, ``BaseDateTime`` (ISO 8601, UTC), ``LAT``, ``LON`` and optionally
``SOG`` [kn] and ``COG`` [deg] — the layout of the US MarineCadastre exports; column names are
matched case-insensitively and extra columns are ignored.

:func:`read_ais` returns every report by MMSI with what was dropped and why;
:func:`clean_track` removes unavailable positions (lat 91 / lon 181), duplicates and
physically impossible jumps from one vessel's reports.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from uavplan.errors import ScenarioError, read_text_file
from uavplan.units import knots_to_m_s, m_s_to_knots

if TYPE_CHECKING:       # pyais is imported where a sentence is decoded
    from pyais import NMEAMessage
    from pyais.messages import MessageType1, MessageType18, MessageType19

__all__ = ["AisReport", "AisReadout", "NmeaDecoder", "read_ais", "clean_track", "parse_utc", "MAX_SPEED_M_S"]

POSITION_TYPES = {1, 2, 3, 18, 19}
MAX_SPEED_M_S = 30.0   # ~58 kn: faster than any ship in ordinary service; a jump implying more is an error
_TAG = re.compile(rb"^\\([^\\]*)\\(.*)$")
_ISO_PREFIX = re.compile(r"^(\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}:\d{2}(?:\.\d+)?(?:Z|[+-]\d{2}:?\d{2})?)[\s,;]+(.*)$")


@dataclass(frozen=True)
class AisReport:
    """One position report: time [UNIX s, UTC], WGS84 position, speed and course over ground."""

    mmsi: int
    t_unix_s: float
    lat_deg: float
    lon_deg: float
    sog_m_s: float | None
    cog_deg: float | None
    where: str


@dataclass
class AisReadout:
    """The reports of a file by MMSI, and every line or report left out with the reason."""

    source: str
    kind: str                                           # "nmea" or "csv"
    reports: dict[int, list[AisReport]] = field(default_factory=dict)
    dropped: list[tuple[str, str]] = field(default_factory=list)   # (where, reason)

    def reasons(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for _, reason in self.dropped:
            key = reason.split(":")[0]
            out[key] = out.get(key, 0) + 1
        return out


def parse_utc(text: str, where: str) -> float:
    """ISO 8601 time with a UTC offset (or ``Z``) -> UNIX seconds; naive times are refused."""
    value = text.strip()
    try:
        t = datetime.fromisoformat(value.replace("Z", "+00:00").replace("z", "+00:00"))
    except ValueError:
        raise ScenarioError(f"{where} = {text!r}: not an ISO 8601 time, e.g. 2024-05-01T12:00:00Z") from None
    if t.tzinfo is None:
        raise ScenarioError(f"{where} = {text!r}: give the UTC offset, e.g. {value}Z")
    return t.timestamp()


def _as_utc(text: str) -> str:
    """A log's time without an offset is UTC (AIS logs and MarineCadastre's BaseDateTime are)."""
    return text if re.search(r"(Z|[+-]\d{2}:?\d{2})$", text) else text + "Z"


def _unix_from_tag(value: str) -> float:
    t = float(value)
    return t / 1000.0 if t > 1e11 else t   # some receivers write milliseconds


def _sog(knots: float | None) -> float | None:
    return None if knots is None or knots >= 102.2 or knots < 0 else float(knots_to_m_s(knots))


def _cog(deg: float | None) -> float | None:
    return None if deg is None or deg >= 360.0 or deg < 0 else float(deg)


def _add(out: AisReadout, mmsi: int, t: float, lat: float | None, lon: float | None, sog: float | None,
         cog: float | None, where: str) -> None:
    if lat is None or lon is None or not (math.isfinite(lat) and math.isfinite(lon)):
        out.dropped.append((where, "no position"))
        return
    if abs(lat - 91.0) < 1e-6 or abs(lon - 181.0) < 1e-6:
        out.dropped.append((where, "position not available: lat 91 / lon 181"))
        return
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        out.dropped.append((where, f"position out of range: {lat}, {lon}"))
        return
    out.reports.setdefault(mmsi, []).append(AisReport(mmsi=mmsi, t_unix_s=t, lat_deg=float(lat), lon_deg=float(lon),
                                                      sog_m_s=sog, cog_deg=cog, where=where))


def _time_and_sentence(line: str, where: str, out: AisReadout) -> tuple[bool, float | None, bytes]:
    """(usable, UNIX time or None, the sentence's bytes) of a line: a leading ISO time, or an NMEA 4.10 tag block's
    ``c:`` time (its checksum checked); a line to drop is recorded in ``out`` and comes back unusable."""
    t_unix = None
    m = _ISO_PREFIX.match(line)
    if m:
        try:
            t_unix = parse_utc(_as_utc(m.group(1)), where)
        except ScenarioError:
            out.dropped.append((where, "unreadable leading time"))
            return False, None, b""
        line = m.group(2)
    data = line.encode("ascii", errors="replace")
    tag = _TAG.match(data)
    if tag:
        body, data = tag.group(1), tag.group(2)
        fields_text, _, check = body.decode("ascii", errors="replace").partition("*")
        expected = 0
        for ch in fields_text:
            expected ^= ord(ch)
        try:
            if int(check, 16) != expected:
                raise ValueError
        except ValueError:
            out.dropped.append((where, "tag block checksum"))
            return False, None, b""
        for item in fields_text.split(","):
            key, _, value = item.partition(":")
            if key == "c":
                try:
                    t_unix = _unix_from_tag(value)
                except ValueError:
                    out.dropped.append((where, f"unreadable tag block time: {value!r}"))
                    t_unix = None
    return True, t_unix, data


def _assembled(msg: NMEAMessage, where: str, t_unix: float | None,
               pending: dict[tuple[Any, ...], list[tuple[str, float | None, NMEAMessage]]],
               out: AisReadout) -> tuple[NMEAMessage, str, float | None] | None:
    """A multi-part sentence's fragment into ``pending``: (the whole message, where and when its first part was)
    once its last part is in, None until then (or when the parts are out of order or do not assemble)."""
    from pyais import NMEAMessage
    from pyais.exceptions import InvalidNMEAMessageException

    parts = pending.setdefault((msg.seq_id, msg.channel, msg.frag_cnt), [])
    if msg.frag_num == 1 and parts:
        out.dropped.append((parts[0][0], "multi-part message never completed"))
        parts.clear()
    if msg.frag_num != len(parts) + 1:
        out.dropped.append((where, "multi-part message out of order"))
        parts.clear()
        return None
    parts.append((where, t_unix, msg))
    if len(parts) < msg.frag_cnt:
        return None
    first_where, first_t = parts[0][0], parts[0][1]
    try:
        whole = NMEAMessage.assemble_from_iterable([p[2] for p in parts])
    except (InvalidNMEAMessageException, ValueError):
        out.dropped.append((first_where, "multi-part message could not be assembled"))
        return None
    finally:
        parts.clear()
    return whole, first_where, first_t


class NmeaDecoder:
    """NMEA ``!AIVDM`` lines -> position reports, one line at a time (a file, or a live stream: a UDP datagram, a
    TCP or serial line).  Multi-part messages are assembled across lines; what is dropped goes to ``out.dropped``.
    A line without a time (no tag block ``c:``, no leading ISO time) takes ``t_default_unix_s`` when given (a live
    stream: when it arrived on the flight's clock) and is dropped otherwise."""

    def __init__(self, source: str) -> None:
        self.out = AisReadout(source=source, kind="nmea")
        # (seq id, channel, fragment count) -> [(where, time, message), ...]
        self._pending: dict[tuple[Any, ...], list[tuple[str, float | None, NMEAMessage]]] = {}

    def feed(self, raw_line: str, where: str, t_default_unix_s: float | None = None) -> list[AisReport]:
        """The reports ``raw_line`` completes (usually none or one)."""
        from pyais import NMEAMessage
        from pyais.exceptions import InvalidNMEAMessageException

        out = self.out
        line = raw_line.strip()
        if not line or line.startswith("#"):
            return []
        usable, t_unix, data = _time_and_sentence(line, where, out)
        if not usable:
            return []
        if not data.startswith((b"!AIVDM", b"!AIVDO", b"!BSVDM", b"!ABVDM", b"!SAVDM")):
            out.dropped.append((where, "not an AIS sentence"))
            return []
        try:
            msg = NMEAMessage(data)
        except (InvalidNMEAMessageException, ValueError, IndexError):
            out.dropped.append((where, "malformed sentence"))
            return []
        if not msg.is_valid:
            out.dropped.append((where, "checksum"))
            return []
        if t_unix is None:
            t_unix = t_default_unix_s
        if msg.frag_cnt > 1:
            got = _assembled(msg, where, t_unix, self._pending, out)
            if got is None:
                return []
            msg, where, t_unix = got
        try:
            decoded = msg.decode()
        except Exception:  # noqa: BLE001 - pyais raises several types for a corrupt payload
            out.dropped.append((where, "undecodable payload"))
            return []
        if getattr(decoded, "msg_type", None) not in POSITION_TYPES:
            return []   # static and voyage data, base stations, ...: not positions of a ship
        if t_unix is None:
            out.dropped.append((where, "no time: give a tag block \\c:UNIX*hh\\ or a leading ISO time"))
            return []
        # types 1, 2, 3 (MessageType1 and its two subclasses), 18 and 19: the fields read here are in all five
        report = cast("MessageType1 | MessageType18 | MessageType19", decoded)
        mmsi = int(report.mmsi)
        before = len(out.reports.get(mmsi, ()))
        _add(out, mmsi, t_unix, report.lat, report.lon, _sog(report.speed), _cog(report.course), where)
        got_reports = out.reports.get(mmsi, [])
        return got_reports[before:]

    def finish(self) -> AisReadout:
        """The readout, every multi-part message still incomplete recorded as dropped."""
        for parts in self._pending.values():
            if parts:
                self.out.dropped.append((parts[0][0], "multi-part message never completed"))
                parts.clear()
        return self.out


def _read_nmea(text: str, source: str) -> AisReadout:
    decoder = NmeaDecoder(source)
    for line_no, raw_line in enumerate(text.splitlines(), start=1):
        decoder.feed(raw_line, f"{source}:{line_no}")
    return decoder.finish()


def _read_csv(text: str, source: str) -> AisReadout:
    out = AisReadout(source=source, kind="csv")
    rows = csv.reader(io.StringIO(text))
    header = next(rows, None) or []
    col = {name.strip().lower(): k for k, name in enumerate(header)}
    need = ("mmsi", "basedatetime", "lat", "lon")
    missing = [n for n in need if n not in col]
    if missing:
        raise ScenarioError(f"{source}:1: an AIS CSV needs the columns MMSI, BaseDateTime, LAT, LON (SOG, COG "
                            f"optional); missing: {', '.join(n.upper() for n in missing)}")

    def number(rec, name):
        k = col.get(name)
        if k is None or k >= len(rec) or not rec[k].strip():
            return None
        return float(rec[k])

    for line_no, rec in enumerate(rows, start=2):
        where = f"{source}:{line_no}"
        if not rec or not "".join(rec).strip():
            continue
        try:
            mmsi = int(rec[col["mmsi"]])
            t_text = rec[col["basedatetime"]].strip()
            t = parse_utc(_as_utc(t_text), where)
            lat, lon = number(rec, "lat"), number(rec, "lon")
            sog, cog = number(rec, "sog"), number(rec, "cog")
        except (ValueError, IndexError, ScenarioError):
            out.dropped.append((where, "unreadable row"))
            continue
        _add(out, mmsi, t, lat, lon, _sog(sog), _cog(cog), where)
    return out


def read_ais(path: str | Path) -> AisReadout:
    """Every position report in an AIS file (NMEA or CSV, recognised by the content)."""
    p = Path(path)
    text = read_text_file(p, ScenarioError, "AIS file")
    first = next((ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")), "")
    nmea = first.startswith(("!", "\\")) or bool(_ISO_PREFIX.match(first) and "!" in first)
    readout = _read_nmea(text, str(p)) if nmea else _read_csv(text, str(p))
    for reports in readout.reports.values():
        reports.sort(key=lambda r: r.t_unix_s)
    return readout


def clean_track(reports: list[AisReport], *, max_speed_m_s: float = MAX_SPEED_M_S
                ) -> tuple[list[AisReport], list[tuple[str, str]]]:
    """One vessel's reports in time order without duplicates (same time) and without reports that
    imply a speed above ``max_speed_m_s`` from the last kept one; returns (kept, dropped)."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    kept: list[AisReport] = []
    dropped: list[tuple[str, str]] = []
    for r in sorted(reports, key=lambda r: r.t_unix_s):
        if kept and abs(r.t_unix_s - kept[-1].t_unix_s) < 1e-3:
            dropped.append((r.where, "duplicate: same time as " + kept[-1].where))
            continue
        if kept:
            prev = kept[-1]
            _, _, dist_m = geod.inv(prev.lon_deg, prev.lat_deg, r.lon_deg, r.lat_deg)
            dt = r.t_unix_s - prev.t_unix_s
            if dist_m / dt > max_speed_m_s and dist_m > 50.0:
                dropped.append((r.where, f"impossible jump: {dist_m:.0f} m in {dt:.0f} s "
                                         f"({m_s_to_knots(dist_m / dt):.0f} kn) after {prev.where}"))
                continue
        kept.append(r)
    return kept, dropped
