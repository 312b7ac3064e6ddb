"""Write GRIB2 forecasts on pressure levels with ecCodes itself, for the tests and the wind study."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_isobaric_grib2(path: Path, lats_deg: np.ndarray, lons_deg: np.ndarray, levels: dict[int, dict]) -> None:
    """One message per field and level: ``levels`` maps a pressure level [hPa] to ``{"u": grid, "v": grid, "t":
    grid}`` (Nj x Ni arrays [m/s, m/s, K], row 0 at ``lats_deg[0]``, the southernmost) on the regular grid
    ``lats_deg`` x ``lons_deg`` [deg] (ascending, equal steps), for 2026-06-01 12:00 UTC."""
    import eccodes

    lats, lons = np.asarray(lats_deg, dtype=float), np.asarray(lons_deg, dtype=float)
    with open(path, "wb") as fh:
        for p_hpa, fields in levels.items():
            for name, grid in fields.items():
                h = eccodes.codes_grib_new_from_samples("regular_ll_pl_grib2")
                for key, val in (("Ni", len(lons)), ("Nj", len(lats)), ("latitudeOfFirstGridPointInDegrees", lats[-1]),
                                 ("latitudeOfLastGridPointInDegrees", lats[0]),
                                 ("longitudeOfFirstGridPointInDegrees", lons[0] % 360.0),
                                 ("longitudeOfLastGridPointInDegrees", lons[-1] % 360.0),
                                 ("iDirectionIncrementInDegrees", float(lons[1] - lons[0])),
                                 ("jDirectionIncrementInDegrees", float(lats[1] - lats[0])),
                                 ("dataDate", 20260601), ("dataTime", 1200), ("typeOfLevel", "isobaricInhPa"),
                                 ("level", int(p_hpa)), ("shortName", name)):
                    eccodes.codes_set(h, key, val)
                eccodes.codes_set_values(h, np.asarray(grid, dtype=float)[::-1].reshape(-1))   # north to south
                eccodes.codes_write(h, fh)
                eccodes.codes_release(h)
