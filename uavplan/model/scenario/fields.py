"""The scenario's validation framework: one checker per field kind, the field spec (``_spec``: doc, kind, range),
and the section mixin (``_Section``) that checks every field of a section dataclass when it is built."""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Any, ClassVar

from uavplan.errors import InputError, ScenarioError
from uavplan.model.airspace import self_intersection
from uavplan.model.vehicle import check_param_table
from uavplan.model.weather import wind_from_to_en_m_s
from uavplan.voyage.ais import parse_utc

MAX_POSITION_M = 2.0e6  # |x|, |y|, |z| of a position in the local frame


def _spec(doc: str, kind: str = "float", *, lo=None, hi=None, lo_open=False, hi_open=False,
          choices=None) -> dict:
    """Field metadata: documentation, value kind and range (checked by ``_check_field``)."""
    return {"doc": doc, "kind": kind, "lo": lo, "hi": hi, "lo_open": lo_open,
            "hi_open": hi_open, "choices": choices}


def _vec(x: float, y: float, z: float) -> tuple[float, float, float]:
    return (float(x), float(y), float(z))


def _where(section: str, name: str) -> str:
    return f"[{section}] {name}"


def _number(where: str, value: Any, what: str = "a number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where} = {value!r}: expected {what}, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f"{where} = {value!r}: must be a finite number")
    return value


def _check_int(where: str, value: Any, spec) -> Any:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{where} = {value!r}: expected an integer, got {type(value).__name__}")
    return value


def _check_auto(word: str, message: str):
    """A kind that is ``word`` or a finite number (``message`` names what the number is)."""
    def check(where: str, value: Any, spec) -> Any:
        if value == word:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ScenarioError(f'{where} = {value!r}: expected "{word}" or {message}')
        return float(value)
    return check


def _check_bool(where: str, value: Any, spec) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(f"{where} = {value!r}: expected true or false, got {type(value).__name__}")
    return value


def _check_str(where: str, value: Any, spec) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"{where} = {value!r}: expected a string, got {type(value).__name__}")
    if spec["choices"] and value not in spec["choices"]:
        hint = difflib.get_close_matches(value, spec["choices"], n=1)
        opts = ", ".join(f'"{c}"' for c in spec["choices"])
        extra = f' (did you mean "{hint[0]}"?)' if hint else ""
        raise ScenarioError(f"{where} = {value!r}: must be one of {opts}{extra}")
    return value


def _check_params(where: str, value: Any, spec) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError(f"{where} = {value!r}: expected a table of ArduPilot parameters, "
                            "e.g. params = {{ ROLL_LIMIT_DEG = 45, TECS_CLMB_MAX = 5 }}")
    try:
        return check_param_table(value, where)
    except InputError as exc:
        raise ScenarioError(str(exc)) from None


def _check_utc(where: str, value: Any, spec) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"{where} = {value!r}: expected an ISO 8601 time string, e.g. \"2024-05-01T12:00:00Z\"")
    if value:
        parse_utc(value, where)
    return value


def _check_mmsis(where: str, value: Any, spec) -> tuple:
    if not isinstance(value, (list, tuple)) or any(isinstance(v, bool) or not isinstance(v, int) or
                                                   not 0 <= v <= 999_999_999 for v in value):
        raise ScenarioError(f"{where} = {value!r}: expected a list of MMSI numbers (integers up to 9 digits)")
    return tuple(value)


def _check_str_list(where: str, value: Any, spec) -> tuple:
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v.strip() for v in value):
        raise ScenarioError(f"{where} = {value!r}: expected a list of file names, e.g. [\"vessel_a.rtz\"]")
    return tuple(value)


def _check_tracks(where: str, value: Any, spec) -> tuple:
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where} = {value!r}: expected a list of tracks")
    return tuple(_check_track(v, f"{where}[{k}]") for k, v in enumerate(value))


def _check_vec3(where: str, value: Any, spec) -> tuple:
    if spec["kind"] == "vec3_opt" and isinstance(value, (list, tuple)) and len(value) == 0:
        return ()
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ScenarioError(f"{where} = {value!r}: expected an array of 3 numbers [x, y, z] in metres")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ScenarioError(f"{where} = {value!r}: every element must be a finite number")
        if abs(v) > MAX_POSITION_M:
            raise ScenarioError(f"{where} = {value!r}: every element must be within +-{MAX_POSITION_M:g} m of "
                                "the origin (the local frame is a tangent plane; move [origin] instead)")
        out.append(float(v))
    return tuple(out)


def _check_auto_int(where: str, value: Any, spec) -> Any:
    if value == "auto":
        return value
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f'{where} = {value!r}: expected "auto" or an integer')
    return value


def _latlon(where: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2 or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value):
        raise ScenarioError(f"{where} = {value!r}: expected [lat, lon] in degrees, e.g. [36.01, 120.93]")
    lat, lon = float(value[0]), float(value[1])
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ScenarioError(f"{where} = {value!r}: latitude within [-90, 90], longitude within [-180, 180] "
                            "(the order is [lat, lon])")
    return lat, lon


def _check_polygon_geo(where: str, value: Any, spec=None) -> tuple:
    """A polygon ``[[lat, lon], ...]`` (empty: none): at least 3 distinct vertices, not self-intersecting."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where} = {value!r}: expected a polygon [[lat, lon], [lat, lon], [lat, lon], ...]")
    if len(value) == 0 and spec is not None:
        return ()
    pts = [_latlon(f"{where}[{k}]", v) for k, v in enumerate(value)]
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]                          # a closed ring as GeoJSON writes it
    if len(set(pts)) < 3:
        raise ScenarioError(f"{where}: a polygon needs at least 3 distinct vertices, got {len(set(pts))}")
    crossing = self_intersection([(lon, lat) for lat, lon in pts])
    if crossing is not None:
        i, j = crossing
        raise ScenarioError(f"{where}: the polygon crosses itself (edge {i + 1}, from vertex {i + 1}, crosses edge "
                            f"{j + 1}); list the vertices in order around the area")
    return tuple(pts)


def _check_polygons_geo(where: str, value: Any, spec) -> tuple:
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where} = {value!r}: expected a list of polygons [[[lat, lon], ...], ...]")
    return tuple(_check_polygon_geo(f"{where}[{k}]", v) for k, v in enumerate(value))


def _check_circles_geo(where: str, value: Any, spec) -> tuple:
    """Circles ``{ lat_deg, lon_deg, radius_m, inclusion }`` -> (lat, lon, radius, inclusion) rows."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where} = {value!r}: expected a list of tables "
                            "[{{ lat_deg = 36.01, lon_deg = 120.93, radius_m = 500, inclusion = false }}]")
    rows = []
    for k, c in enumerate(value):
        here = f"{where}[{k}]"
        if isinstance(c, (list, tuple)) and len(c) == 4:        # a normalised row (a result.json)
            c = {"lat_deg": c[0], "lon_deg": c[1], "radius_m": c[2], "inclusion": c[3]}
        if not isinstance(c, dict) or set(c) - {"lat_deg", "lon_deg", "radius_m", "inclusion"} or \
                not {"lat_deg", "lon_deg", "radius_m"} <= set(c):
            raise ScenarioError(f"{here} = {c!r}: expected {{ lat_deg = .., lon_deg = .., radius_m = .., inclusion = "
                                "false }} (inclusion optional, default false: keep out)")
        lat, lon = _latlon(here, [c["lat_deg"], c["lon_deg"]])
        radius = _number(f"{here} radius_m", c["radius_m"])
        if not 0.0 < radius <= 1e6:
            raise ScenarioError(f"{here} radius_m = {radius!r}: must be in (0, 1e6] m")
        inclusion = c.get("inclusion", False)
        if not isinstance(inclusion, bool):
            raise ScenarioError(f"{here} inclusion = {inclusion!r}: expected true or false")
        rows.append((lat, lon, radius, inclusion))
    return tuple(rows)


def _points3_geo(where: str, value: Any, alt: str, hint: str, lo: float, hi: float, after: str) -> tuple:
    """``[[lat, lon, <alt>], ...]`` -> (lat, lon, alt) rows, ``alt`` within [lo, hi] m."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where} = {value!r}: expected [[lat, lon, {alt}], ...]")
    rows = []
    for k, v in enumerate(value):
        here = f"{where}[{k}]"
        if not isinstance(v, (list, tuple)) or len(v) != 3:
            raise ScenarioError(f"{here} = {v!r}: expected [lat, lon, {alt}] ({hint})")
        lat, lon = _latlon(here, list(v[:2]))
        height = _number(here, v[2])
        if not lo <= height <= hi:
            raise ScenarioError(f"{here} = {list(v)!r}: {alt} must be within [{lo:g}, {hi:g}] m{after}")
        rows.append((lat, lon, height))
    return tuple(rows)


def _check_points3_geo(where: str, value: Any, spec) -> tuple:
    """Rally points ``[[lat, lon, alt_m], ...]``, alt_m above home."""
    return _points3_geo(where, value, "alt_m", "alt_m above home, as a rally point", 0.0, 10_000.0, " above home")


def _check_sites_geo(where: str, value: Any, spec) -> tuple:
    """Launch and recovery sites ``[[lat, lon, alt_amsl_m], ...]`` -> (lat, lon, alt_amsl_m) rows."""
    return _points3_geo(where, value, "alt_amsl_m", "the airfield's elevation above mean sea level", -500.0, 9000.0,
                        "")


VEHICLE_TYPE_KEYS = ("name", "params_file", "params", "capacity_mah", "count")


def _check_vehicle_types(where: str, value: Any, spec) -> tuple:
    """A fleet's vehicle types ``[{ name, params_file, params, capacity_mah, count }, ...]`` -> a tuple of tables
    (name given, params a table, capacity_mah "auto" or mAh, count "auto" or a count)."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where} = {value!r}: expected a list of tables [{{ name = \"long\", params_file = "
                            "\"big.parm\", capacity_mah = 10000, count = 2 }}, ...]")
    rows, names = [], set()
    for k, t in enumerate(value):
        here = f"{where}[{k}]"
        if not isinstance(t, dict) or set(t) - set(VEHICLE_TYPE_KEYS):
            extra = sorted(set(t) - set(VEHICLE_TYPE_KEYS)) if isinstance(t, dict) else None
            raise ScenarioError(f"{here} = {t!r}: expected a table of {', '.join(VEHICLE_TYPE_KEYS)}"
                                + (f" (unknown: {', '.join(extra)})" if extra else ""))
        name = t.get("name", f"type {k + 1}")
        if not isinstance(name, str) or not name.strip() or name in names:
            raise ScenarioError(f"{here} name = {name!r}: give each type its own name")
        names.add(name)
        params_file = t.get("params_file", "")
        if not isinstance(params_file, str):
            raise ScenarioError(f"{here} params_file = {params_file!r}: expected the path of a parameter file")
        capacity = t.get("capacity_mah", "auto")
        if capacity != "auto":
            capacity = _number(f"{here} capacity_mah", capacity)
            if not 0.0 < capacity <= 1e6:
                raise ScenarioError(f"{here} capacity_mah = {capacity!r}: must be in (0, 1e6] mAh")
        count = t.get("count", "auto")
        if count != "auto" and (isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 250):
            raise ScenarioError(f"{here} count = {count!r}: a whole number of vehicles in [1, 250], or \"auto\" "
                                "(as many as needed)")
        rows.append({"name": name, "params_file": params_file,
                     "params": _check_params(f"{here} params", t.get("params", {}), spec),
                     "capacity_mah": capacity, "count": count})
    return tuple(rows)


_RANGED = {"float": lambda where, value, spec: _number(where, value), "int": _check_int,
           "auto_float": _check_auto("auto", "a finite number"), "auto_int": _check_auto_int,
           "isa_float": _check_auto("isa", "a temperature in degC")}
"""The kinds whose value is then held to the field's range (a word such as "auto" passes as it is)."""
_STRUCTURED = {"bool": _check_bool, "str": _check_str, "params": _check_params, "utc": _check_utc,
               "int_list": _check_mmsis, "str_list": _check_str_list,
               "track": lambda where, value, spec: _check_track(value, where),
               "tracks": _check_tracks,
               "vec2_opt": lambda where, value, spec: (() if isinstance(value, (list, tuple)) and len(value) == 0
                                                       else _check_wind_vector(value, where)),
               "wind_layers": lambda where, value, spec: _check_wind_layers(value, where),
               "vec3": _check_vec3, "vec3_opt": _check_vec3, "polygon_geo": _check_polygon_geo,
               "polygons_geo": _check_polygons_geo, "circles_geo": _check_circles_geo,
               "points3_geo": _check_points3_geo, "sites_geo": _check_sites_geo,
               "vehicle_types": _check_vehicle_types}
"""The kinds checked whole (their own shape and contents)."""


def _check_field(section: str, f: dataclasses.Field, value: Any) -> Any:
    """Validate and normalise one value against its field spec; returns the clean value."""
    spec = f.metadata
    kind = spec["kind"]
    where = _where(section, f.name)
    if kind in _STRUCTURED:
        return _STRUCTURED[kind](where, value, spec)
    if kind not in _RANGED:  # pragma: no cover - programming error
        raise AssertionError(kind)
    value = _RANGED[kind](where, value, spec)
    if isinstance(value, str):
        return value
    lo, hi = spec["lo"], spec["hi"]
    if lo is not None and (value < lo or (spec["lo_open"] and value == lo)):
        rel = ">" if spec["lo_open"] else ">="
        raise ScenarioError(f"{where} = {value!r}: must be {rel} {lo}")
    if hi is not None and (value > hi or (spec["hi_open"] and value == hi)):
        rel = "<" if spec["hi_open"] else "<="
        raise ScenarioError(f"{where} = {value!r}: must be {rel} {hi}")
    return value


MAX_WIND_M_S = 100.0


def _check_wind_vector(value: Any, where: str) -> tuple[float, float]:
    """A wind ``[east, north]`` [m/s]: two finite numbers, at most MAX_WIND_M_S."""
    if not isinstance(value, (list, tuple)) or len(value) != 2 or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value):
        raise ScenarioError(f"{where} = {value!r}: expected [east, north] in m/s, e.g. [3.0, -2.0]")
    if math.hypot(*value) > MAX_WIND_M_S:
        raise ScenarioError(f"{where} = {value!r}: more than {MAX_WIND_M_S:g} m/s")
    return (float(value[0]), float(value[1]))


def _check_wind_layers(value: Any, where: str) -> tuple:
    """Wind layers: tables ``{ alt_amsl_m, wind_speed_m_s, wind_from_deg }`` or ``{ alt_amsl_m, wind_en_m_s }``,
    altitudes strictly increasing; normalised to ``(alt_amsl_m, east_m_s, north_m_s)`` rows."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where} = {value!r}: expected a list of tables, e.g. [{{ alt_amsl_m = 0, "
                            "wind_speed_m_s = 5, wind_from_deg = 270 }}, "
                            "{{ alt_amsl_m = 3000, wind_en_m_s = [12, 3] }}]")
    rows: list[tuple[float, float, float]] = []
    for k, layer in enumerate(value):
        here = f"{where}[{k}]"
        if isinstance(layer, (list, tuple)) and len(layer) == 3:   # a normalised row (a result.json)
            layer = {"alt_amsl_m": layer[0], "wind_en_m_s": list(layer[1:])}
        if not isinstance(layer, dict):
            raise ScenarioError(f"{here} = {layer!r}: expected a table {{ alt_amsl_m = .., wind_speed_m_s = .., "
                                "wind_from_deg = .. }}")
        extra = set(layer) - {"alt_amsl_m", "wind_speed_m_s", "wind_from_deg", "wind_en_m_s"}
        if extra:
            raise ScenarioError(f"{here}: unknown key {sorted(extra)[0]!r}; a layer has alt_amsl_m and "
                                "wind_speed_m_s + wind_from_deg, or wind_en_m_s")
        nums = {k2: v for k2, v in layer.items() if k2 != "wind_en_m_s"}
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in nums.values()):
            raise ScenarioError(f"{here} = {layer!r}: every value must be a finite number")
        if "alt_amsl_m" not in layer:
            raise ScenarioError(f"{here} = {layer!r}: give its altitude, alt_amsl_m")
        if "wind_en_m_s" in layer:
            if "wind_speed_m_s" in layer or "wind_from_deg" in layer:
                raise ScenarioError(f"{here}: give the wind as wind_en_m_s or as wind_speed_m_s + wind_from_deg, "
                                    "not both")
            east, north = _check_wind_vector(layer["wind_en_m_s"], f"{here} wind_en_m_s")
        else:
            speed, frm = float(layer.get("wind_speed_m_s", 0.0)), float(layer.get("wind_from_deg", 0.0))
            if speed < 0:
                raise ScenarioError(f"{here} wind_speed_m_s = {speed!r}: must be >= 0 (turn wind_from_deg instead)")
            east, north = wind_from_to_en_m_s(speed, frm)
        if math.hypot(east, north) > MAX_WIND_M_S:
            raise ScenarioError(f"{here}: a wind of {math.hypot(east, north):.1f} m/s is more than "
                                f"{MAX_WIND_M_S:g} m/s")
        alt = float(layer["alt_amsl_m"])
        if not -500.0 <= alt <= 30000.0:
            raise ScenarioError(f"{here} alt_amsl_m = {alt!r}: must be within [-500, 30000] m")
        if rows and alt <= rows[-1][0]:
            raise ScenarioError(f"{here} alt_amsl_m = {alt!r}: the layers' altitudes must increase "
                                f"(the one before is at {rows[-1][0]:g} m)")
        rows.append((alt, east, north))
    return tuple(rows)


def _check_track(value: Any, where: str) -> tuple:
    """A vessel track: rows (t_unix_s, lat_deg, lon_deg, sog_m_s, cog_deg), strictly increasing in time."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where}: expected rows [t_unix_s, lat_deg, lon_deg, sog_m_s, cog_deg]")
    rows: list[tuple[float, float, float, float, float]] = []
    for k, row in enumerate(value):
        if (not isinstance(row, (list, tuple)) or len(row) != 5 or
                any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in row)):
            raise ScenarioError(f"{where} row {k + 1} = {row!r}: expected 5 finite numbers "
                                "[t_unix_s, lat_deg, lon_deg, sog_m_s, cog_deg]")
        t, lat, lon, sog, cog = (float(v) for v in row)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and 0 <= sog <= 100 and 0 <= cog <= 360):
            raise ScenarioError(f"{where} row {k + 1} = {row!r}: latitude, longitude, speed (0-100 m/s) or course "
                                "out of range")
        if rows and t <= rows[-1][0]:
            raise ScenarioError(f"{where} row {k + 1}: times must increase")
        rows.append((t, lat, lon, sog, cog))
    return tuple(rows)


class _Section:
    """Mixin: validates every field of a section dataclass in ``__post_init__``."""

    section: ClassVar[str] = ""
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]    # (every section is a dataclass)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_field(self.section, f, getattr(self, f.name)))
        self._check()

    def _check(self) -> None:
        """Cross-field checks of one section (override)."""

    def _fail(self, name: str, message: str) -> None:
        raise ScenarioError(f"{_where(self.section, name)} = {getattr(self, name)!r}: {message}")
