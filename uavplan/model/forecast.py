"""Winds aloft and temperature from a GRIB2 forecast on pressure levels (GFS, ECMWF, ICON publish these).

Read with the field's own libraries — ecCodes through cfgrib and xarray (``pip install
'uavplan[grib]'``) — and sampled where and when the service is: the forecast time nearest to
the service's middle (``valid_time``), bilinear in latitude and longitude at the served ship's
mid-service position, every isobaric level.  Each level becomes a wind layer at its altitude:
the geopotential height ``gh`` when the file has it, else the ISA pressure altitude
``44330.8 (1 - (p / 1013.25)^0.190263)`` m.  The temperature ``t`` becomes the mean ISA deviation
over the levels inside the plan's altitude band (all levels when none is).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from uavplan.errors import ScenarioError
from uavplan.model.weather import ISA_LAPSE_K_M, ISA_TEMPERATURE_C

__all__ = ["grib2_weather", "isa_pressure_altitude_m"]


def isa_pressure_altitude_m(pressure_hpa: float) -> float:
    """The ISA altitude [m] of a pressure [hPa] (troposphere)."""
    return 44330.8 * (1.0 - (pressure_hpa / 1013.25) ** 0.190263)


def _open(path: Path):
    try:
        import cfgrib  # noqa: F401  (the engine)
        import xarray as xr
    except ImportError:
        raise ScenarioError(f"[weather] grib2 = {str(path)!r}: reading GRIB2 needs ecCodes, cfgrib and xarray: "
                            "pip install 'uavplan[grib]'") from None
    if not path.is_file():
        raise ScenarioError(f"[weather] grib2 = {str(path)!r}: file not found")
    try:
        return xr.open_dataset(path, engine="cfgrib", backend_kwargs={
            "indexpath": "", "filter_by_keys": {"typeOfLevel": "isobaricInhPa"}})
    except Exception as exc:  # noqa: BLE001 - cfgrib raises many kinds; the user needs the file and the reason
        raise ScenarioError(f"[weather] grib2 = {str(path)!r}: not a readable GRIB2 forecast on pressure levels "
                            f"({type(exc).__name__}: {exc})") from None


def grib2_weather(path: str | Path, *, lat_deg: float, lon_deg: float, t_unix_s: float | None,
                  alt_band_m: tuple[float, float]) -> tuple[tuple, float, str]:
    """(wind layers ``(alt_amsl_m, east, north)``, ISA deviation [degC], a note of what was sampled)."""
    path = Path(path)
    ds = _open(path)
    missing = [name for name in ("u", "v") if name not in ds]
    if missing:
        raise ScenarioError(f"[weather] grib2 = {str(path)!r}: no {' and '.join(missing)} wind on isobaric levels "
                            f"(has {', '.join(sorted(ds.data_vars)) or 'nothing'})")
    if "isobaricInhPa" not in ds.dims:
        raise ScenarioError(f"[weather] grib2 = {str(path)!r}: one isobaric level only; winds aloft need several")
    note_t = ""
    for dim in ("step", "time", "valid_time"):
        if dim in ds.dims and ds.sizes[dim] > 1:
            valid = ds["valid_time"].values.astype("datetime64[s]").astype(np.int64).reshape(-1)
            if t_unix_s is None:
                raise ScenarioError(f"[weather] grib2 = {str(path)!r}: the forecast has several times; give "
                                    "[time] start_utc to choose one")
            k = int(np.argmin(np.abs(valid - t_unix_s)))
            ds = ds.isel({dim: k})
            note_t = f", valid {np.datetime_as_string(np.datetime64(int(valid[k]), 's'))}Z"
    lats, lons = ds["latitude"].values, ds["longitude"].values
    lon = lon_deg % 360.0 if float(np.max(lons)) > 180.0 else lon_deg
    if not (min(lats) <= lat_deg <= max(lats) and min(lons) <= lon <= max(lons)):
        raise ScenarioError(f"[weather] grib2 = {str(path)!r}: the service at {lat_deg:.3f}, {lon_deg:.3f} deg is "
                            f"outside the forecast's area (lat {min(lats):g}..{max(lats):g}, lon {min(lons):g}.."
                            f"{max(lons):g})")
    at = ds.interp(latitude=lat_deg, longitude=lon)
    levels = [float(p) for p in at["isobaricInhPa"].values]
    rows, devs = [], []
    lo_m, hi_m = alt_band_m
    for p in levels:
        lev = at.sel(isobaricInhPa=p)
        alt = float(lev["gh"]) if "gh" in lev else isa_pressure_altitude_m(p)
        u, v = float(lev["u"]), float(lev["v"])
        if not all(map(math.isfinite, (alt, u, v))):
            continue
        rows.append((alt, u, v))
        if "t" in lev and math.isfinite(float(lev["t"])):
            devs.append((alt, float(lev["t"]) - 273.15 - (ISA_TEMPERATURE_C - ISA_LAPSE_K_M * alt)))
    if len(rows) < 1:
        raise ScenarioError(f"[weather] grib2 = {str(path)!r}: no finite wind at the service's place")
    rows.sort()
    band = [d for a, d in devs if lo_m <= a <= hi_m] or [d for _, d in devs]
    deviation = float(np.mean(band)) if band else 0.0
    note = (f"{path.name}: {len(rows)} isobaric levels ({min(levels):g}-{max(levels):g} hPa) at {lat_deg:.3f}, "
            f"{lon_deg:.3f} deg{note_t}")
    return tuple(rows), round(deviation, 3), note
