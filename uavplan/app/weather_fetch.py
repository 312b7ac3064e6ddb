"""``uavplan weather fetch``: the newest ECMWF open-data forecast that covers a scenario, cut to what it needs.

What a scenario needs: the area its flight and its ship span (the served ship's positions at every slot, the TBS and
the launch site, plus half a degree: the reader interpolates bilinearly), its window (``[time] start_utc`` to the
last slot) and the pressure levels of its altitude band (the standard levels from 1000 hPa to the first above
``[uav] altitude_max_m``).  The forecast: ECMWF's IFS open data (0.25 deg, runs at 00/06/12/18 UTC, steps of
3 h; ``u``, ``v``, ``t``, ``gh`` on pressure levels), fetched with ECMWF's own client ``ecmwf-opendata`` (the
index of each file first, then only the byte ranges of the fields asked for), from the newest run published that
covers the window's end; or NOAA's GFS (``--source gfs``: 0.25 deg, to 384 h, from its open-data bucket's layout:
each file's ``.idx`` inventory, then the byte ranges of ``UGRD``, ``VGRD``, ``TMP``, ``HGT`` at the levels).
The fields are then cut to the area with ecCodes, one message per field as the
centre wrote it, and written where the user said (never over a file unless ``--force``; nothing left behind on
failure).  ``--mirror URL`` reads a copy in the same layout (a local or institutional mirror; the tests serve one).
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np

from uavplan.errors import InputError, LinkError, ScenarioError
from uavplan.model.forecast import isa_pressure_altitude_m

__all__ = ["Need", "need_of", "fetch_forecast", "LEVELS_HPA", "PARAMS", "cut_grib2", "gfs_url", "SOURCES"]

LEVELS_HPA = (1000, 925, 850, 700, 600, 500, 400, 300, 250, 200, 150, 100, 50)
"""ECMWF open data's pressure levels [hPa]."""

PARAMS = ("u", "v", "t", "gh")
"""Wind (east, north), temperature and geopotential height: what ``[weather] grib2`` reads."""

STEP_H = 3
MAX_STEP_H = {0: 144, 6: 90, 12: 144, 18: 90}
"""The longest 3-hourly step of each run (IFS open data: 00/12 UTC to 144 h, 06/18 UTC to 90 h)."""

LOOK_BACK_RUNS = 8
"""Runs tried, newest first (two days of 6-hourly runs: the service keeps about five days)."""

MARGIN_DEG = 0.5


@dataclass(frozen=True)
class Need:
    lat_min_deg: float
    lat_max_deg: float
    lon_min_deg: float
    lon_max_deg: float
    t0_unix_s: float
    t1_unix_s: float
    levels_hpa: tuple[int, ...]

    def describe(self) -> str:
        return (f"lat {self.lat_min_deg:.2f}..{self.lat_max_deg:.2f}, "
                f"lon {self.lon_min_deg:.2f}..{self.lon_max_deg:.2f} deg, "
                f"{_iso(self.t0_unix_s)} to {_iso(self.t1_unix_s)}, {len(self.levels_hpa)} levels "
                f"({self.levels_hpa[0]}..{self.levels_hpa[-1]} hPa)")


def _iso(t: float) -> str:
    return datetime.fromtimestamp(round(t), tz=timezone.utc).strftime("%Y-%m-%dT%H:%MZ")


def need_of(scenario) -> Need:
    """The area, window and levels the scenario's flight needs (see the module's text)."""
    if scenario.start_unix_s is None:
        raise ScenarioError('[time] start_utc: a forecast is fetched for a time; give the service start in UTC, e.g. '
                            'start_utc = "2026-06-01T12:00:00Z"')
    pts = np.vstack([scenario.ship_positions_m()[:, :3], np.asarray(scenario.tbs.position_m, dtype=float)[None, :],
                     np.asarray(scenario.launch_site_m, dtype=float)[None, :]])
    lat, lon, _ = scenario.frame.local_to_geodetic(pts[:, 0], pts[:, 1], pts[:, 2])
    lat, lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
    top_m = scenario.uav.altitude_max_m + scenario.origin.alt_amsl_m
    levels = []
    for p in LEVELS_HPA:                       # 1000 hPa up to the first level above the band's top
        levels.append(p)
        if isa_pressure_altitude_m(p) > top_m:
            break
    t0 = float(scenario.start_unix_s)
    return Need(lat_min_deg=max(float(lat.min()) - MARGIN_DEG, -90.0),
                lat_max_deg=min(float(lat.max()) + MARGIN_DEG, 90.0),
                lon_min_deg=float(lon.min()) - MARGIN_DEG, lon_max_deg=float(lon.max()) + MARGIN_DEG, t0_unix_s=t0,
                t1_unix_s=t0 + scenario.time.slots * scenario.time.slot_s, levels_hpa=tuple(levels))


GFS_MAX_STEP_H = 384
GFS_VARIABLES = {"UGRD": "u", "VGRD": "v", "TMP": "t", "HGT": "gh"}
"""NCEP's names of the fields in a GFS file's ``.idx`` (wgrib2's inventory) -> ecCodes' short names."""


def _runs(need: Need, now_unix_s: float, max_step_h=lambda hour: MAX_STEP_H[hour]) -> list[datetime]:
    """Candidate runs, newest first: published by now, their last step reaching the window's end."""
    latest = datetime.fromtimestamp(min(now_unix_s, need.t1_unix_s), tz=timezone.utc)
    run = latest.replace(minute=0, second=0, microsecond=0, hour=latest.hour - latest.hour % 6)
    out: list[datetime] = []
    while len(out) < LOOK_BACK_RUNS:
        if run.timestamp() + max_step_h(run.hour) * 3600 >= need.t1_unix_s:
            out.append(run)
        run -= timedelta(hours=6)
        if run.timestamp() < need.t1_unix_s - 400 * 3600:
            break
    return out


def _steps(run: datetime, need: Need, max_step_h: int | None = None) -> list[int]:
    top = MAX_STEP_H[run.hour] if max_step_h is None else max_step_h
    first = max(math.floor((need.t0_unix_s - run.timestamp()) / 3600 / STEP_H) * STEP_H, 0)
    last = min(math.ceil((need.t1_unix_s - run.timestamp()) / 3600 / STEP_H) * STEP_H, top)
    return list(range(int(first), int(last) + 1, STEP_H))


def _url_of(root: str, run: datetime, step: int) -> str:
    stamp = run.strftime("%Y%m%d%H%M%S")
    return f"{root}/{run:%Y%m%d}/{run:%H}z/ifs/0p25/oper/{stamp}-{step}h-oper-fc.grib2"


def gfs_url(root: str, run: datetime, step: int) -> str:
    """A GFS 0.25-degree file in NOAA's layout (its AWS open-data bucket, NOMADS)."""
    return f"{root}/gfs.{run:%Y%m%d}/{run:%H}/atmos/gfs.t{run:%H}z.pgrb2.0p25.f{step:03d}"


SOURCES = {"ecmwf": "https://data.ecmwf.int/forecasts", "gfs": "https://noaa-gfs-bdp-pds.s3.amazonaws.com"}


def fetch_forecast(scenario, out: Path, *, source: str = "ecmwf", mirror: str | None = None, force: bool = False,
                   now_unix_s: float | None = None, say=print) -> dict:
    """Fetch, cut and write the forecast for ``scenario`` to ``out``; a record of what was fetched."""
    try:
        import requests
    except ImportError:
        raise InputError("weather fetch needs its extra: pip install 'uavplan[fetch]'") from None
    if out.exists() and not force:
        raise InputError(f"--out {out}: exists; give another name or --force to replace it")
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: no directory {out.parent}")
    need = need_of(scenario)
    now = datetime.now(timezone.utc).timestamp() if now_unix_s is None else now_unix_s
    gfs = source == "gfs"
    runs = _runs(need, now, (lambda hour: GFS_MAX_STEP_H) if gfs else (lambda hour: MAX_STEP_H[hour]))
    if not runs:
        raise InputError(f"the window ({_iso(need.t0_unix_s)} to {_iso(need.t1_unix_s)}) is beyond the forecasts "
                         f"published by now ({'GFS reaches 384 h' if gfs else 'IFS open data reaches 144 h'} ahead)")
    root = (mirror or SOURCES[source]).rstrip("/")
    say(f"weather fetch: needs {need.describe()} ({'NOAA GFS' if gfs else 'ECMWF IFS open data'})")
    fd, tmp_name = tempfile.mkstemp(prefix=".fetch-", suffix=".grib2", dir=out.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    session = requests.Session()
    try:
        for run in runs:
            steps = _steps(run, need, GFS_MAX_STEP_H if gfs else None)
            first = gfs_url(root, run, steps[0]) if gfs else _url_of(root, run, steps[0])
            say(f"  trying the {run:%Y-%m-%d %H}z run, steps {steps[0]}..{steps[-1]} h")
            try:
                got = (_fetch_gfs(session, root, run, steps, need, tmp, say) if gfs else
                       _fetch_ecmwf(mirror, run, steps, need, tmp))
            except (requests.ConnectionError, requests.Timeout) as exc:
                raise LinkError(f"weather fetch: cannot reach {root} ({type(exc).__name__}); offline, fetch {first} "
                                f"(and the steps to {steps[-1]} h, u v t gh on pressure levels) by hand and give it "
                                "as [weather] grib2") from None
            except requests.HTTPError as exc:
                raise LinkError(f"weather fetch: {root}: {exc}") from None
            if not got:
                continue                                     # not (yet) published: an older run
            kept = cut_grib2(tmp, out, need)
            record = {"source": root, "model": "gfs" if gfs else "ifs", "run_utc": run.strftime("%Y-%m-%dT%H:00Z"),
                      "steps_h": steps, "fields": kept, "need": need.describe(), "out": str(out)}
            say(f"  wrote {out}: {kept} fields of the {run:%Y-%m-%d %H}z run, cut to the area")
            return record
        raise LinkError(f"weather fetch: no run of the last {len(runs) * 6} h at {root} covers the window; "
                        f"fetch {gfs_url(root, runs[0], 0) if gfs else _url_of(root, runs[0], 0)} by hand")
    finally:
        session.close()
        tmp.unlink(missing_ok=True)


def _fetch_ecmwf(mirror: str | None, run: datetime, steps: list[int], need: Need, tmp: Path) -> bool:
    """The run's fields through ECMWF's client (each file's index, then the byte ranges); False when the run is not
    published."""
    import requests
    try:
        from ecmwf.opendata import Client
    except ImportError:
        raise InputError("weather fetch needs ECMWF's client: pip install 'uavplan[fetch]' (ecmwf-opendata)") from None
    client = Client(source=mirror or "ecmwf", source_accept_ranges=True if mirror else None,
                    source_accept_multiple_ranges=False if mirror else None,
                    maximum_retries=3, retry_after=2)              # offline: said in seconds, not retried for hours
    try:
        client.retrieve(date=run.strftime("%Y%m%d"), time=run.hour, type="fc", levtype="pl", step=steps,
                        param=list(PARAMS), levelist=list(need.levels_hpa), target=str(tmp))
    except requests.HTTPError as exc:
        if exc.response is not None and exc.response.status_code == 404:
            return False
        raise
    finally:
        client.session.close()
    return True


def _fetch_gfs(session, root: str, run: datetime, steps: list[int], need: Need, tmp: Path, say) -> bool:
    """The run's fields from NOAA's layout: each step's ``.idx`` (wgrib2's inventory: ``n:offset:d=..:VAR:LEVEL:..``)
    read, then the byte range of each field wanted; False when the run is not published."""
    want = {(var, f"{p} mb") for var in GFS_VARIABLES for p in need.levels_hpa}
    with open(tmp, "wb") as fh:
        for step in steps:
            url = gfs_url(root, run, step)
            r = session.get(url + ".idx", timeout=30)
            if r.status_code == 404:
                return False
            r.raise_for_status()
            rows = [line.split(":") for line in r.text.splitlines() if line.count(":") >= 5]
            offsets = [int(row[1]) for row in rows]
            size = 0
            for k, row in enumerate(rows):
                if (row[3], row[4]) not in want:
                    continue
                end = f"{offsets[k + 1] - 1}" if k + 1 < len(rows) else ""
                part = session.get(url, headers={"Range": f"bytes={offsets[k]}-{end}"}, timeout=60)
                part.raise_for_status()
                fh.write(part.content)
                size += len(part.content)
            say(f"    step {step} h: {size / 1e6:.2f} MB")
    return True


def cut_grib2(src: Path, dst: Path, need: Need) -> int:
    """Every message of ``src`` (regular lat/lon grids) cut to the area of ``need``, written to ``dst`` (atomically);
    the number of messages."""
    import eccodes

    fd, part_name = tempfile.mkstemp(prefix=".cut-", suffix=".grib2", dir=dst.parent)
    os.close(fd)
    part = Path(part_name)
    count = 0
    try:
        with open(src, "rb") as fin, open(part, "wb") as fout:
            while True:
                h = eccodes.codes_grib_new_from_file(fin)
                if h is None:
                    break
                try:
                    _cut_one(eccodes, h, need, fout)
                    count += 1
                finally:
                    eccodes.codes_release(h)
        if count == 0:
            raise LinkError(f"weather fetch: the download {src.name} holds no GRIB message")
        os.replace(part, dst)
    finally:
        part.unlink(missing_ok=True)
    return count


def _cut_one(eccodes, h, need: Need, fout) -> None:
    if eccodes.codes_get(h, "gridType") != "regular_ll":
        raise LinkError(f"weather fetch: a {eccodes.codes_get(h, 'gridType')} grid; only regular lat/lon is cut")
    ni, nj = eccodes.codes_get(h, "Ni"), eccodes.codes_get(h, "Nj")
    lat0, lon0 = eccodes.codes_get(h, "latitudeOfFirstGridPointInDegrees"), \
        eccodes.codes_get(h, "longitudeOfFirstGridPointInDegrees")
    dlat = eccodes.codes_get(h, "jDirectionIncrementInDegrees")
    dlon = eccodes.codes_get(h, "iDirectionIncrementInDegrees")
    south_first = bool(eccodes.codes_get(h, "jScansPositively"))
    lats = lat0 + (1 if south_first else -1) * dlat * np.arange(nj)
    lons = lon0 + dlon * np.arange(ni)
    values = np.asarray(eccodes.codes_get_values(h), dtype=float).reshape(nj, ni)
    # the grid points around the area (one beyond each edge: the reader interpolates inside the cut)
    rows = np.nonzero((lats > need.lat_min_deg - dlat) & (lats < need.lat_max_deg + dlat))[0]
    rel = (lons - need.lon_min_deg + dlon - 1e-9) % 360.0   # east of one grid step west of the area's west edge
    cols = np.nonzero(rel < need.lon_max_deg - need.lon_min_deg + 2 * dlon - 1e-9)[0]
    if rows.size < 2 or cols.size < 2:
        raise LinkError("weather fetch: the forecast's grid does not cover the area "
                        f"(lat {lats.min():g}..{lats.max():g}, lon {lons.min():g}..{lons.max():g})")
    cols = cols[np.argsort(rel[cols])]                      # west to east, across the grid's seam if need be
    if np.any(np.diff(rel[cols]) > dlon * 1.5):
        raise LinkError("weather fetch: the area's longitudes are not contiguous on the forecast grid")
    clone = eccodes.codes_clone(h)
    try:
        sub = values[np.ix_(rows, cols)]
        first_lon, last_lon = lons[cols[0]] % 360.0, lons[cols[-1]] % 360.0
        for key, val in (("Ni", int(cols.size)), ("Nj", int(rows.size)),
                         ("latitudeOfFirstGridPointInDegrees", float(lats[rows[0]])),
                         ("latitudeOfLastGridPointInDegrees", float(lats[rows[-1]])),
                         ("longitudeOfFirstGridPointInDegrees", float(first_lon)),
                         ("longitudeOfLastGridPointInDegrees", float(last_lon))):
            eccodes.codes_set(clone, key, val)
        eccodes.codes_set_values(clone, sub.reshape(-1))
        eccodes.codes_write(clone, fout)
    finally:
        eccodes.codes_release(clone)
