"""Write a small, plausible AIS recording of a coastal voyage off Cape Hatteras, as a receiver
would log it: NMEA 0183 ``!AIVDM`` sentences encoded with pyais, each with an NMEA 4 tag block
``\\s:station,c:UNIX*hh\\``, and the same reports as a MarineCadastre-style CSV.

The served ship (MMSI 367123450) steams at 14 kn, turning slowly from 075 deg to 095 deg, about
45 km east of the lighthouse; two satellite-served vessels (367555001, 367555002) pass 6-9 km
north and south of it; a tug (367999003) works far inshore. Class A reports every 10 s from
11:50 to 12:20 UTC on 2026-06-01, plus what real logs contain: a static-data message in two
parts, a sentence with a corrupt checksum, a report with the "not available" position (lat 91,
lon 181), a duplicated report, a report whose position jumps 5 km, and a multi-part message whose
second part never arrived.

    python examples/ais/make_voyage.py [OUT_DIR]   # writes voyage.nmea and voyage.csv
"""

from __future__ import annotations

import sys
from datetime import datetime, timezone
from pathlib import Path

START_UNIX_S = datetime(2026, 6, 1, 11, 50, tzinfo=timezone.utc).timestamp()
SPAN_S = 30 * 60
STEP_S = 10.0
KNOT_M_S = 1852.0 / 3600.0
SHIP = 367123450
VESSELS = {
    # mmsi: (start lat, start lon, speed [kn], course at start [deg], course change over the span [deg])
    SHIP: (35.300, -75.040, 14.0, 75.0, 20.0),
    367555001: (35.390, -75.020, 11.0, 100.0, 0.0),
    367555002: (35.215, -74.990, 12.5, 70.0, -10.0),
    367999003: (35.240, -75.480, 6.0, 180.0, 30.0),
}


def voyage_reports():
    """[(t_unix_s, mmsi, lat_deg, lon_deg, sog_kn, cog_deg), ...] on geodesic legs of 10 s."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    out = []
    for mmsi, (lat, lon, sog_kn, cog0, dcog) in VESSELS.items():
        n = int(SPAN_S / STEP_S) + 1
        for k in range(n):
            cog = cog0 + dcog * k / (n - 1)
            t = START_UNIX_S + k * STEP_S + (mmsi % 7)   # receivers do not hear everyone at once
            out.append((t, mmsi, round(lat, 6), round(lon, 6), round(sog_kn, 1), round(cog % 360.0, 1)))
            lon, lat, _ = geod.fwd(lon, lat, cog, sog_kn * KNOT_M_S * STEP_S)
    return sorted(out)


def _tag(fields: str) -> str:
    check = 0
    for ch in fields:
        check ^= ord(ch)
    return f"\\{fields}*{check:02X}\\"


def _position(mmsi, lat, lon, sog, cog) -> str:
    import pyais
    from pyais.messages import MessageType1

    return pyais.encode_msg(MessageType1.create(mmsi=mmsi, lat=lat, lon=lon, speed=sog, course=cog,
                                                heading=round(cog) % 360, status=0), sentence_type="VDM")[0]


def write(out_dir: Path) -> tuple[Path, Path]:
    import pyais
    from pyais.messages import MessageType5

    out_dir.mkdir(parents=True, exist_ok=True)
    reports = voyage_reports()
    lines, rows = [], ["MMSI,BaseDateTime,LAT,LON,SOG,COG,Heading,VesselName,Status"]

    def iso(t):
        return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")

    def emit(t, sentence):
        lines.append(_tag(f"s:hatteras,c:{int(t)}") + sentence)

    static = pyais.encode_msg(MessageType5.create(mmsi=SHIP, shipname="OUTER BANKS TRADER", callsign="WDK1234",
                                                  ship_type=70, destination="NORFOLK"), sentence_type="VDM", seq_id=3)
    emit(START_UNIX_S, static[0])
    lines.append(static[1])
    for n, (t, mmsi, lat, lon, sog, cog) in enumerate(reports):
        emit(t, _position(mmsi, lat, lon, sog, cog))
        rows.append(f"{mmsi},{iso(t)},{lat:.6f},{lon:.6f},{sog:.1f},{cog:.1f},{round(cog) % 360},,0")
        if mmsi != SHIP:
            continue
        if n == 40:    # the same report heard twice (two receivers)
            emit(t, _position(mmsi, lat, lon, sog, cog))
            rows.append(rows[-1])
        if n == 80:    # a report with "position not available"
            emit(t + 1, _position(mmsi, 91.0, 181.0, sog, cog))
            rows.append(f"{mmsi},{iso(t + 1)},91.000000,181.000000,{sog:.1f},{cog:.1f},{round(cog) % 360},,0")
        if n == 120:   # a report whose position jumps 5 km (a bad GNSS fix)
            emit(t + 2, _position(mmsi, round(lat + 0.045, 6), lon, sog, cog))
            rows.append(f"{mmsi},{iso(t + 2)},{lat + 0.045:.6f},{lon:.6f},{sog:.1f},{cog:.1f},{round(cog) % 360},,0")
        if n == 160:   # a sentence corrupted on the way (wrong checksum): only in the NMEA log
            bad = _position(mmsi, lat, lon, sog, cog)
            emit(t + 3, bad[:-2] + ("00" if bad[-2:] != "00" else "11"))
    late = pyais.encode_msg(MessageType5.create(mmsi=367555001, shipname="ATLANTIC STAR"), sentence_type="VDM",
                           seq_id=5)
    emit(START_UNIX_S + SPAN_S, late[0])   # its second part never arrived
    nmea, csv = out_dir / "voyage.nmea", out_dir / "voyage.csv"
    nmea.write_text("\n".join(lines) + "\n", encoding="ascii")
    csv.write_text("\n".join(rows) + "\n", encoding="ascii")
    return nmea, csv


if __name__ == "__main__":
    for path in write(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent):
        print(f"wrote {path}")
