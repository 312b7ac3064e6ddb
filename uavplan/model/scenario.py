"""Scenario: TOML -> frozen, validated :class:`Scenario` (units at the boundary).

The scenario is the only input of the planner.  Each TOML table maps to one frozen,
keyword-only dataclass; every key carries its unit in its name and is validated when the
dataclass is built (finite, in range, consistent with its neighbours).  Unknown keys are
errors that suggest the closest valid key.

Conventions (stated once, here):

* Positions are in the scenario's **local frame**: x east, y north, z up, metres, on the
  azimuthal-equidistant projection centred at ``[origin]``; z is height above the
  origin's datum, so ``altitude AMSL = origin.alt_amsl_m + z``.
* Powers are in dBm, gains in dBi, ratios in dB, energy in J, times in s — in the file.
  :mod:`uavplan.model.channel` converts them to linear SI once.

The default-constructed :class:`Scenario` *is* the paper preset (the seed paper's Table IV
and the operating point of its trajectory figure, Fig. 7): TBS at (0, 0, 100) m, ship from
(50, 0, 10) km to (68, 0, 10) km sampled at T = 10 points, dt = 60 s, P_max = 40 dBm,
I0 = -55 dBm, E0 = 4000 J, K = 31.3.  The local frame is anchored at Cape Hatteras
Lighthouse, North Carolina (35.2505 N, 75.5288 W, sea level): +x points east across the
open Atlantic, so the ship's 50-68 km route lies over water.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from uavplan.errors import InputError, ScenarioError, read_text_file
from uavplan.frames import LocalFrame
from uavplan.model.forecast import grib2_weather
from uavplan.model.vehicle import check_param_table, load_param_file
from uavplan.model.weather import ISA_TEMPERATURE_C, Air, wind_from_to_en_m_s
from uavplan.voyage.ais import parse_utc
from uavplan.voyage.tracks import resolve_ais, track_local_m

__all__ = [
    "Origin",
    "Tbs",
    "Uav",
    "Ship",
    "SatelliteUsers",
    "Backhaul",
    "Channel",
    "TimeGrid",
    "Solver",
    "Flight",
    "Battery",
    "Scenario",
    "PRESETS",
    "load_scenario",
    "parse_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "scenario_to_toml",
]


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


_RANGED = {"float": lambda where, value, spec: _number(where, value), "int": _check_int,
           "auto_float": _check_auto("auto", "a finite number"),
           "isa_float": _check_auto("isa", "a temperature in degC")}
"""The kinds whose value is then held to the field's range (a word such as "auto" passes as it is)."""
_STRUCTURED = {"bool": _check_bool, "str": _check_str, "params": _check_params, "utc": _check_utc,
               "int_list": _check_mmsis, "track": lambda where, value, spec: _check_track(value, where),
               "tracks": _check_tracks,
               "vec2_opt": lambda where, value, spec: (() if isinstance(value, (list, tuple)) and len(value) == 0
                                                       else _check_wind_vector(value, where)),
               "wind_layers": lambda where, value, spec: _check_wind_layers(value, where),
               "vec3": _check_vec3, "vec3_opt": _check_vec3}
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
                            "wind_speed_m_s = 5, wind_from_deg = 270 }}, {{ alt_amsl_m = 3000, wind_en_m_s = [12, 3] }}]")
    rows = []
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
    rows = []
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

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_field(self.section, f, getattr(self, f.name)))
        self._check()

    def _check(self) -> None:
        """Cross-field checks of one section (override)."""

    def _fail(self, name: str, message: str) -> None:
        raise ScenarioError(f"{_where(self.section, name)} = {getattr(self, name)!r}: {message}")


@dataclass(frozen=True, kw_only=True)
class Origin(_Section):
    section: ClassVar[str] = "origin"
    lat_deg: float = field(default=35.2505, metadata=_spec(
        "latitude of the local frame's origin, WGS84 [deg]", lo=-90.0, hi=90.0))
    lon_deg: float = field(default=-75.5288, metadata=_spec(
        "longitude of the local frame's origin, WGS84 [deg]", lo=-180.0, hi=180.0))
    alt_amsl_m: float = field(default=0.0, metadata=_spec(
        "altitude of the origin above mean sea level; local z is height above it [m]",
        lo=-500.0, hi=9000.0))


@dataclass(frozen=True, kw_only=True)
class Tbs(_Section):
    section: ClassVar[str] = "tbs"
    position_m: tuple = field(default=_vec(0, 0, 100), metadata=_spec(
        "terrestrial base station antenna position, local frame [m]", "vec3"))
    tx_power_dbm: float = field(default=40.0, metadata=_spec(
        "TBS transmit power P_s [dBm]", lo=-30.0, hi=90.0))
    antenna_gain_dbi: float = field(default=12.0, metadata=_spec(
        "TBS antenna gain G_s [dBi]", lo=-30.0, hi=60.0))


@dataclass(frozen=True, kw_only=True)
class Uav(_Section):
    section: ClassVar[str] = "uav"
    antenna_gain_dbi: float = field(default=8.0, metadata=_spec(
        "UAV antenna gain G_a [dBi]", lo=-30.0, hi=60.0))
    max_tx_power_dbm: float = field(default=40.0, metadata=_spec(
        "UAV maximum transmit power P_max [dBm]", lo=-30.0, hi=70.0))
    energy_budget_j: float = field(default=4000.0, metadata=_spec(
        "communication energy budget E0 over the whole service time [J]", lo=0.0, lo_open=True, hi=1e9))
    speed_min_m_s: float = field(default=10.0, metadata=_spec(
        "minimum airspeed v_min [m/s]", lo=0.0, lo_open=True, hi=400.0))
    speed_max_m_s: float = field(default=60.0, metadata=_spec(
        "maximum airspeed v_max [m/s]", lo=0.0, lo_open=True, hi=400.0))
    accel_max_m_s2: float = field(default=10.0, metadata=_spec(
        "maximum acceleration magnitude a_max [m/s^2]", lo=0.0, lo_open=True, hi=100.0))
    altitude_min_m: float = field(default=2600.0, metadata=_spec(
        "minimum flight height z_min, local frame [m]", lo=0.0, lo_open=True, hi=30000.0))
    altitude_max_m: float = field(default=5000.0, metadata=_spec(
        "maximum flight height z_max, local frame [m]", lo=0.0, lo_open=True, hi=30000.0))
    speed_between_slots: bool = field(default=True, metadata=_spec(
        "also hold the speed at each slot's midpoint above speed_min_m_s (= the chord speed of the "
        "leg, so every leg is flyable at a commanded airspeed); false = at the slot samples only, "
        "as the paper", "bool"))

    def _check(self) -> None:
        if self.speed_min_m_s >= self.speed_max_m_s:
            self._fail("speed_min_m_s", f"must be below speed_max_m_s = {self.speed_max_m_s!r}; "
                       "raise speed_max_m_s or lower speed_min_m_s")
        if self.altitude_min_m >= self.altitude_max_m:
            self._fail("altitude_min_m", f"must be below altitude_max_m = {self.altitude_max_m!r}; "
                       "raise altitude_max_m or lower altitude_min_m")


@dataclass(frozen=True, kw_only=True)
class Ship(_Section):
    section: ClassVar[str] = "ship"
    antenna_gain_dbi: float = field(default=8.0, metadata=_spec(
        "served ship's antenna gain G_i [dBi]", lo=-30.0, hi=60.0))
    start_m: tuple = field(default=_vec(50_000, 0, 10), metadata=_spec(
        "ship antenna position at the first slot, local frame [m]", "vec3"))
    end_m: tuple = field(default=_vec(68_000, 0, 10), metadata=_spec(
        "ship antenna position at the last slot, local frame [m] (straight line, constant speed)",
        "vec3"))
    min_snr_db: float = field(default=-5.0, metadata=_spec(
        "lowest average SNR the ship's receiver can use; a plan below it is infeasible (exit 3) [dB]",
        lo=-60.0, hi=80.0))
    ais: str = field(default="", metadata=_spec(
        "AIS file (NMEA !AIVDM with tag-block or leading ISO times, or a MMSI,BaseDateTime,LAT,LON,SOG,COG "
        "CSV), relative to the scenario: the ship's track over time, read at load into track "
        "(needs mmsi and [time] start_utc); start_m/end_m are then unused", "str"))
    mmsi: int = field(default=0, metadata=_spec(
        "the served ship's MMSI in the AIS file", "int", lo=0, hi=999_999_999))
    track: tuple = field(default=(), metadata=_spec(
        "the ship's track: rows [t_unix_s, lat_deg, lon_deg, sog_m_s, cog_deg] in time order (from ais; "
        "empty = the straight line start_m -> end_m); positions at the slot times are interpolated along "
        "geodesics, dead-reckoned past the last row", "track"))
    antenna_height_m: float = field(default=10.0, metadata=_spec(
        "height of the ship's antenna above the origin's datum, for a track [m]", lo=0.0, hi=1000.0))
    extrapolate_max_s: float = field(default=600.0, metadata=_spec(
        "longest dead reckoning past the last AIS report a plan may use [s]", lo=0.0, hi=86400.0))
    track_note: str = field(default="", metadata=_spec(
        "what reading the AIS file kept and dropped (written at load; informational)", "str"))


@dataclass(frozen=True, kw_only=True)
class SatelliteUsers(_Section):
    section: ClassVar[str] = "satellite_users"
    antenna_gain_dbi: float = field(default=30.0, metadata=_spec(
        "antenna gain G_j of the satellite-served ships the UAV must protect [dBi]", lo=-30.0, hi=70.0))
    pattern: str = field(default="alternating", metadata=_spec(
        'placement of the one protected user per slot: "alternating" = ship + (0, (-1)^t*offset, 0) '
        'for t = 1..T (the paper); "constant" = ship + (0, offset, 0); "random" = at horizontal '
        'distance offset in a seeded uniformly random direction per slot (the paper\'s random scenes); '
        '"ais" = each vessel of tracks on its own track (set at load by mmsi / radius_m)',
        "str", choices=("alternating", "constant", "random", "ais")))
    offset_m: float = field(default=8000.0, metadata=_spec(
        "horizontal distance between the served ship and the protected user [m]", lo=0.0, hi=1e6))
    ais: str = field(default="", metadata=_spec(
        "AIS file of the protected vessels, relative to the scenario (default: [ship] ais)", "str"))
    mmsi: tuple = field(default=(), metadata=_spec(
        "MMSIs of the protected satellite-served vessels in the AIS file", "int_list"))
    radius_m: float = field(default=0.0, metadata=_spec(
        "also protect every other vessel of the AIS file that comes within this distance of the served ship "
        "at a slot time (0 = only mmsi) [m]", lo=0.0, hi=1e6))
    tracks: tuple = field(default=(), metadata=_spec(
        "the protected vessels' tracks (pattern \"ais\"): one list of rows [t_unix_s, lat_deg, lon_deg, sog_m_s, "
        "cog_deg] per vessel, set at load", "tracks"))


@dataclass(frozen=True, kw_only=True)
class Backhaul(_Section):
    section: ClassVar[str] = "backhaul"
    kind: str = field(default="tbs", metadata=_spec(
        '"tbs": the access SNR may not exceed the TBS->UAV SNR (eq. 8); '
        '"satellite": it may not exceed the constant satellite_snr_db', "str",
        choices=("tbs", "satellite")))
    satellite_snr_db: float = field(default=18.5, metadata=_spec(
        "SNR of a satellite backhaul at the UAV, used when kind = \"satellite\" (GEO link of the "
        "published paper: about 18.5 dB) [dB]", lo=-30.0, hi=80.0))


@dataclass(frozen=True, kw_only=True)
class Channel(_Section):
    section: ClassVar[str] = "channel"
    pathloss_db_at_ref: float = field(default=116.7, metadata=_spec(
        "path loss A0 at the reference distance [dB]", lo=0.0, hi=300.0))
    ref_distance_m: float = field(default=2600.0, metadata=_spec(
        "reference distance d0 of the path-loss model [m]", lo=0.0, lo_open=True, hi=1e6))
    pathloss_exponent: float = field(default=1.5, metadata=_spec(
        "path-loss exponent varsigma (path loss grows by 10*varsigma dB per decade)", lo=1.0, hi=6.0))
    shadowing_std_db: float = field(default=0.1, metadata=_spec(
        "standard deviation of the log-normal shadowing X, drawn once per link and slot from "
        "[solver] seed and then known to the planner [dB]", lo=0.0, hi=20.0))
    noise_dbm: float = field(default=-107.0, metadata=_spec(
        "receiver noise power sigma^2 [dBm]", lo=-200.0, hi=0.0))
    rician_k: float = field(default=31.3, metadata=_spec(
        "Rician K factor of the small-scale fading (LOS / scattered power, linear)", lo=0.0, hi=1000.0))
    interference_limit_dbm: float = field(default=-55.0, metadata=_spec(
        "interference power limit I0 at each protected satellite user [dBm]", lo=-250.0, hi=60.0))
    carrier_hz: float = field(default=5.0e9, metadata=_spec(
        "carrier frequency [Hz] (informational: the path-loss model is given by A0 and d0)",
        lo=0.0, lo_open=True, hi=1e12))
    bandwidth_hz: float = field(default=5.0e6, metadata=_spec(
        "channel bandwidth, converts spectral efficiency to throughput [Hz]", lo=0.0, lo_open=True, hi=1e12))


@dataclass(frozen=True, kw_only=True)
class TimeGrid(_Section):
    section: ClassVar[str] = "time"
    slots: int = field(default=10, metadata=_spec(
        "number of time slots T; the ship's track is sampled at T points including both ends",
        "int", lo=2, hi=20000))
    slot_s: float = field(default=60.0, metadata=_spec(
        "slot length dt; the service lasts T*dt seconds [s]", lo=0.0, lo_open=True, hi=3600.0))
    start_utc: str = field(default="", metadata=_spec(
        "service start (slot 1), ISO 8601 with its UTC offset, e.g. \"2024-05-01T12:00:00Z\"; needed by AIS "
        "tracks; outputs then carry UTC times beside seconds", "utc"))


@dataclass(frozen=True, kw_only=True)
class Solver(_Section):
    section: ClassVar[str] = "solver"
    method: str = field(default="fast", metadata=_spec(
        '"fast": closed-form power + one SOCP per trajectory step, multi-start; '
        '"paper": the seed paper\'s Tables II/III (power LP + bisection over feasibility SOCPs)',
        "str", choices=("fast", "paper")))
    seed: int = field(default=0, metadata=_spec(
        "seed of every random draw of the scenario (shadowing, random satellite users)", "int",
        lo=0, hi=2**32 - 1))
    max_iterations: int = field(default=50, metadata=_spec(
        "maximum outer iterations L0 of the alternation", "int", lo=1, hi=10000))
    tolerance: float = field(default=1.0e-3, metadata=_spec(
        "relative improvement of the min SNR below which the alternation stops (epsilon)",
        lo=0.0, lo_open=True, hi=1.0, hi_open=True))
    bisection_steps: int = field(default=50, metadata=_spec(
        "maximum bisection steps M0 per trajectory step of the paper method", "int", lo=1, hi=200))
    trajectory_step: str = field(default="joint", metadata=_spec(
        'fast method\'s trajectory step: "joint" = one SOCP over trajectory and SNR target with the '
        'power implicit (no stall when interference or energy couple the slots); "fixed_power" = the '
        'docs/MODEL.md §3 step, one min-max SOCP for the power of the last power step', "str",
        choices=("joint", "fixed_power")))
    starts: int = field(default=2, metadata=_spec(
        "fast method: the SCA runs from this many of its candidate starts (the best by min SNR); "
        "every candidate is kept as a fallback", "int", lo=1, hi=20))
    initial_blend: float = field(default=0.5, metadata=_spec(
        "initial trajectory: fraction of the way from the TBS to the ship, at altitude_min_m "
        "(0.5 = the paper's [x_i/2, y_i, z_min]; 1 = fly-over)", lo=0.0, lo_open=True, hi=2.0))


@dataclass(frozen=True, kw_only=True)
class Launch(_Section):
    section: ClassVar[str] = "launch"
    position_m: tuple = field(default=(), metadata=_spec(
        "launch and recovery site, local frame [m] (or position_geo = { lat_deg, lon_deg, alt_amsl_m }); "
        "empty = the ground below the TBS", "vec3_opt"))
    recovery: str = field(default="rtl", metadata=_spec(
        '"rtl": NAV_RETURN_TO_LAUNCH after the service; "land": a landing sequence at the launch site '
        "(DO_LAND_START, an approach waypoint, NAV_LAND)", "str", choices=("rtl", "land")))


@dataclass(frozen=True, kw_only=True)
class Flight(_Section):
    section: ClassVar[str] = "flight"
    model: str = field(default="autopilot", metadata=_spec(
        'what the plan is made for: "autopilot" = the mission as ArduPlane flies it (waypoints at '
        'the slot boundaries, straight legs at commanded speeds, the speed, turn and climb limits of '
        'the vehicle\'s parameters; the minimum rate holds at every instant, for arrivals up to '
        'timing_margin_s off plan); "paper" = the seed paper\'s idealised double integrator, '
        'constrained at the slot samples only (uavplan reproduce uses it)', "str",
        choices=("autopilot", "paper")))
    params: dict = field(default_factory=dict, metadata=_spec(
        "the vehicle's ArduPilot parameters the plan and the check use, by ArduPilot name, e.g. "
        "{ ROLL_LIMIT_DEG = 45, TECS_CLMB_MAX = 5 } (on top of ArduPlane's defaults and params_file)",
        "params"))
    params_file: str = field(default="", metadata=_spec(
        "an ArduPilot .parm (NAME VALUE) or Mission Planner (NAME,VALUE) file, relative to this "
        "scenario; read when the scenario is loaded (params wins over it)", "str"))
    launch_heading_deg: float = field(default=0.0, metadata=_spec(
        "heading of the aircraft when it is armed; NAV_TAKEOFF climbs out along it (ArduPilot "
        "SITL's default: 0, north) [deg]", lo=-360.0, hi=360.0))
    timing_margin_s: Any = field(default="auto", metadata=_spec(
        'tau: the guarantees hold for waypoint arrivals up to this far off plan; "auto" = the '
        "check's timing tolerance, max(5 s, 10 % of a slot) [s]", "auto_float", lo=0.0, hi=3600.0))
    position_margin_m: Any = field(default="auto", metadata=_spec(
        'eps: how far the flown path may stray from the straight legs; "auto" = measured by flying '
        "a limit-case mission in the simulator [m]", "auto_float", lo=0.0, hi=10000.0))
    turn_max_deg: float = field(default=45.0, metadata=_spec(
        "largest heading change at a waypoint [deg]", lo=1.0, hi=120.0))


@dataclass(frozen=True, kw_only=True)
class Weather(_Section):
    """``[weather]``: the air the plan is made for (default: still air at ISA, as before weather)."""

    section: ClassVar[str] = "weather"
    wind_speed_m_s: float = field(default=0.0, metadata=_spec(
        "a wind that is the same at every altitude: its speed [m/s] (with wind_from_deg)", lo=0.0,
        hi=MAX_WIND_M_S))
    wind_from_deg: float = field(default=0.0, metadata=_spec(
        "where that wind blows from, clockwise from true north (meteorological, as SITL's SIM_WIND_DIR: "
        "270 = a westerly, blowing towards the east) [deg]", lo=-360.0, hi=360.0))
    wind_en_m_s: tuple = field(default=(), metadata=_spec(
        "or that wind as a vector [east, north] [m/s] (where it blows to)", "vec2_opt"))
    layers: tuple = field(default=(), metadata=_spec(
        "or a wind by altitude: [{ alt_amsl_m = 0, wind_speed_m_s = 5, wind_from_deg = 270 }, "
        "{ alt_amsl_m = 3000, wind_en_m_s = [12, 3] }, ...], linear between layers, constant beyond",
        "wind_layers"))
    sea_level_temperature_c: Any = field(default="isa", metadata=_spec(
        'the air temperature at sea level (the ISA lapse, 6.5 K/km, above it); "isa": 15 degC, or the '
        "vehicle's BARO_GND_TEMP when set [degC]", "isa_float", lo=-80.0, hi=60.0))
    isa_deviation_c: float = field(default=0.0, metadata=_spec(
        "or the temperature as a deviation from the ISA at every altitude [degC]", lo=-60.0, hi=60.0))
    wind_uncertainty_m_s: float = field(default=0.0, metadata=_spec(
        "how far the true wind may be from this forecast (any direction) [m/s]: the plan keeps that much "
        "airspeed in hand at both ends of its speed band, for 'uavplan fly --on-time' to use", lo=0.0, hi=50.0))
    grib2: str = field(default="", metadata=_spec(
        "a GRIB2 forecast (u, v and t on pressure levels, as GFS, ECMWF and ICON publish), relative to this "
        "scenario: read when the scenario is loaded, sampled at the service's place and time (uavplan[grib])",
        "str"))
    source: str = field(default="", metadata=_spec(
        "where the weather came from (filled in when it is read from a GRIB2 file or a vehicle)", "str"))

    def _check(self) -> None:
        constant = self.wind_speed_m_s > 0 or bool(self.wind_en_m_s)
        if self.wind_speed_m_s > 0 and self.wind_en_m_s:
            self._fail("wind_en_m_s", "give the wind as wind_speed_m_s + wind_from_deg or as wind_en_m_s, not both")
        if constant and self.layers:
            self._fail("layers", "give a constant wind (wind_speed_m_s / wind_en_m_s) or layers, not both")
        if self.sea_level_temperature_c != "isa" and self.isa_deviation_c != 0.0:
            self._fail("isa_deviation_c", "give sea_level_temperature_c or isa_deviation_c, not both")
        if self.grib2 and (constant or self.layers):
            self._fail("grib2", "the GRIB2 forecast gives the wind; drop wind_speed_m_s / wind_en_m_s / layers")

    @property
    def still_isa(self) -> bool:
        """The default: still air at ISA (a scenario without [weather] plans as before)."""
        return self == Weather()

    def air(self) -> Air:
        """The :class:`~uavplan.model.weather.Air` of this section."""
        if self.layers:
            layers = self.layers
        elif self.wind_en_m_s:
            layers = ((0.0, *self.wind_en_m_s),)
        elif self.wind_speed_m_s > 0:
            layers = ((0.0, *wind_from_to_en_m_s(self.wind_speed_m_s, self.wind_from_deg)),)
        else:
            layers = ()
        if all(e == 0.0 and n == 0.0 for _, e, n in layers):
            layers = ()
        if self.sea_level_temperature_c != "isa":
            t0 = float(self.sea_level_temperature_c)
        elif self.isa_deviation_c != 0.0:
            t0 = ISA_TEMPERATURE_C + self.isa_deviation_c
        else:
            t0 = None
        return Air(layers=layers, sea_level_temperature_c=t0, uncertainty_m_s=self.wind_uncertainty_m_s,
                   source=self.source or ("scenario" if (layers or t0 is not None or self.wind_uncertainty_m_s)
                                          else ""))


@dataclass(frozen=True, kw_only=True)
class Battery(_Section):
    """``[battery]``: the battery the flight draws from, over the vehicle's parameters (docs/guide/endurance.md)."""

    section: ClassVar[str] = "battery"
    capacity_mah: Any = field(default="auto", metadata=_spec(
        'the battery\'s capacity [mAh]; "auto" = the vehicle\'s BATT_CAPACITY (its parameter file, [flight] params; '
        "the default airframe's 60 000 mAh, ArduPilot SITL's 3 300)", "auto_float", lo=1.0, hi=1e7))
    reserve_mah: Any = field(default="auto", metadata=_spec(
        'what the plan must still have when it is home [mAh]; "auto" = the larger of BATT_LOW_MAH and BATT_CRT_MAH '
        "when either is set (the battery failsafe acts there), else PERF_RESERVE_PCT (20 %) of the capacity",
        "auto_float", lo=0.0, hi=1e7))

    def _check(self) -> None:
        if "auto" not in (self.capacity_mah, self.reserve_mah) and self.reserve_mah >= self.capacity_mah:
            self._fail("reserve_mah", f"must be below capacity_mah = {self.capacity_mah!r}")


_SECTIONS: dict[str, type] = {
    "origin": Origin,
    "tbs": Tbs,
    "uav": Uav,
    "ship": Ship,
    "satellite_users": SatelliteUsers,
    "backhaul": Backhaul,
    "channel": Channel,
    "time": TimeGrid,
    "solver": Solver,
    "launch": Launch,
    "flight": Flight,
    "weather": Weather,
    "battery": Battery,
}


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A complete, validated scenario.  ``Scenario()`` is the paper preset."""

    origin: Origin = field(default_factory=Origin)
    tbs: Tbs = field(default_factory=Tbs)
    uav: Uav = field(default_factory=Uav)
    ship: Ship = field(default_factory=Ship)
    satellite_users: SatelliteUsers = field(default_factory=SatelliteUsers)
    backhaul: Backhaul = field(default_factory=Backhaul)
    channel: Channel = field(default_factory=Channel)
    time: TimeGrid = field(default_factory=TimeGrid)
    solver: Solver = field(default_factory=Solver)
    launch: Launch = field(default_factory=Launch)
    flight: Flight = field(default_factory=Flight)
    weather: Weather = field(default_factory=Weather)
    battery: Battery = field(default_factory=Battery)

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ScenarioError(f"[{name}]: expected a {cls.__name__} section")
        z_min = self.uav.altitude_min_m
        for key in ("start_m", "end_m"):
            z_ship = getattr(self.ship, key)[2]
            if z_ship >= z_min:
                raise ScenarioError(
                    f"[ship] {key} = {list(getattr(self.ship, key))!r}: the ship antenna height "
                    f"{z_ship} m must be below [uav] altitude_min_m = {z_min} m")
        if self.ship.ais and not self.ship.track:
            raise ScenarioError(f"[ship] ais = {self.ship.ais!r}: the AIS file is read when a scenario file is loaded "
                                "(uavplan plan FILE.toml), relative to it")
        if self.satellite_users.ais and not self.satellite_users.tracks:
            raise ScenarioError(f"[satellite_users] ais = {self.satellite_users.ais!r}: the AIS file is read when a "
                                "scenario file is loaded")
        users = self.satellite_users
        if (users.pattern == "ais") != bool(users.tracks):
            raise ScenarioError('[satellite_users] pattern = "ais" and tracks go together: give mmsi or radius_m '
                                "with an AIS file (the tracks are read at load)")
        if self.ship.track or users.tracks:
            if not self.time.start_utc:
                raise ScenarioError("[time] start_utc: AIS tracks need the service start in UTC, e.g. "
                                    'start_utc = "2024-05-01T12:00:00Z"')
            if self.ship.antenna_height_m >= z_min:
                raise ScenarioError(f"[ship] antenna_height_m = {self.ship.antenna_height_m!r}: must be below [uav] "
                                    f"altitude_min_m = {z_min} m")
            self.ship_positions_m()      # every slot time has a position on the tracks (else a ScenarioError)
            self.satellite_positions_m()

    @property
    def launch_site_m(self) -> tuple[float, float, float]:
        """Launch and recovery site [m], local frame: ``[launch] position_m``, else the ground below the TBS."""
        if self.launch.position_m:
            return tuple(float(v) for v in self.launch.position_m)
        return (float(self.tbs.position_m[0]), float(self.tbs.position_m[1]), 0.0)

    @property
    def start_unix_s(self) -> float | None:
        """The service start [UNIX s, UTC], or None without ``[time] start_utc``."""
        if not self.time.start_utc:
            return None

        return parse_utc(self.time.start_utc, "[time] start_utc")

    @property
    def duration_s(self) -> float:
        """Service time T*dt [s] (the energy budget is spent over it)."""
        return self.time.slots * self.time.slot_s

    @property
    def frame(self) -> LocalFrame:
        """The scenario's local frame: x east, y north, z up [m], azimuthal-equidistant about ``[origin]``."""
        return LocalFrame(self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_amsl_m)

    def slot_times_unix_s(self) -> np.ndarray:
        """(T,) — the slot start times [UNIX s, UTC] (``[time] start_utc`` + k*dt)."""
        return self.start_unix_s + np.arange(self.time.slots) * self.time.slot_s

    def ship_positions_m(self) -> np.ndarray:
        """(T, 3) float — served ship positions [m], local frame, at the slot start times: on the AIS track
        (``[ship] track``), else on the line start_m -> end_m, T points including both ends."""
        if self.ship.track:
            pos, _ = track_local_m(self.ship.track, self.slot_times_unix_s(), origin=self.origin,
                                   height_m=self.ship.antenna_height_m,
                                   extrapolate_max_s=self.ship.extrapolate_max_s,
                                   what=f"[ship] track (MMSI {self.ship.mmsi})")
            return pos
        frac = np.linspace(0.0, 1.0, self.time.slots)[:, None]
        start = np.asarray(self.ship.start_m)
        end = np.asarray(self.ship.end_m)
        return start + frac * (end - start)

    def satellite_positions_m(self, ship_m: np.ndarray | None = None) -> np.ndarray:
        """(T, M, 3) float — protected satellite-served users [m], local frame: M = 1 placed about the ship
        by ``pattern``, or one per AIS track (pattern ``"ais"``), each on its own track."""
        users = self.satellite_users
        if users.pattern == "ais":
            times = self.slot_times_unix_s()
            return np.stack([track_local_m(tr, times, origin=self.origin, height_m=self.ship.antenna_height_m,
                                           extrapolate_max_s=self.ship.extrapolate_max_s,
                                           what=f"[satellite_users] track {k + 1}")[0]
                             for k, tr in enumerate(users.tracks)], axis=1)
        ship_m = self.ship_positions_m() if ship_m is None else ship_m
        n_slots = ship_m.shape[0]
        offset = np.zeros((n_slots, 3))
        if users.pattern == "alternating":
            t = np.arange(1, n_slots + 1)
            offset[:, 1] = np.where(t % 2 == 0, 1.0, -1.0) * users.offset_m
        elif users.pattern == "constant":
            offset[:, 1] = users.offset_m
        else:  # "random"
            bearing_rad = np.random.default_rng([self.solver.seed, 1]).uniform(0, 2 * np.pi, n_slots)
            offset[:, 0] = users.offset_m * np.cos(bearing_rad)
            offset[:, 1] = users.offset_m * np.sin(bearing_rad)
        return (ship_m + offset)[:, None, :]

    def replace(self, **changes: Any) -> "Scenario":
        """Copy with dotted-key changes, e.g. ``replace(**{"uav.max_tx_power_dbm": 30})``."""
        data = scenario_to_dict(self, all_sections=True)
        for dotted, value in changes.items():
            section, _, key = dotted.partition(".")
            if section not in data or not key:
                raise ScenarioError(f"{dotted}: not a scenario key; use 'section.key', e.g. uav.energy_budget_j")
            data[section][key] = value
        return scenario_from_dict(data)


PRESETS: dict[str, Scenario] = {
    "paper": Scenario(),
    # the seed paper's own idealised model, as `uavplan reproduce` plans it
    "paper-model": Scenario(flight=Flight(model="paper")),
}


def scenario_to_dict(scenario: Scenario, *, all_sections: bool = False) -> dict[str, dict[str, Any]]:
    """The scenario as plain TOML/JSON-compatible nested dicts (vectors as lists).  A ``[weather]`` of still
    air at ISA is left out unless ``all_sections`` (a plan without weather records what it recorded before)."""
    out: dict[str, dict[str, Any]] = {}
    for name in _SECTIONS:
        sec = getattr(scenario, name)
        if name == "weather" and sec.still_isa and not all_sections:
            continue
        out[name] = {f.name: (list(v) if isinstance(v := getattr(sec, f.name), tuple) else
                              dict(v) if isinstance(v, dict) else v)
                     for f in dataclasses.fields(sec)}
    return out


def scenario_from_dict(data: Any, *, source: str = "scenario", base: Scenario | None = None) -> Scenario:
    """Build a scenario from nested dicts, on top of ``base`` (default: the paper preset).

    Raises :class:`ScenarioError` naming the offending key for unknown sections or keys,
    wrong types and out-of-range values.
    """
    base = base or PRESETS["paper"]
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected tables like [uav], got {type(data).__name__}")
    data = _geodetic_to_local(data, base, source)
    sections: dict[str, Any] = {}
    for name, table in data.items():
        if name not in _SECTIONS:
            raise ScenarioError(f"{source}: unknown table [{name}]{_suggest(name, _SECTIONS)}")
        cls = _SECTIONS[name]
        if not isinstance(table, dict):
            raise ScenarioError(f"{source}: [{name}] must be a table of keys, got {table!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        for key in table:
            if key not in known:
                raise ScenarioError(f"{source}: unknown key [{name}] {key}{_suggest(key, known)}")
        try:
            sections[name] = dataclasses.replace(getattr(base, name), **table)
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: {exc}") from None
    try:
        return dataclasses.replace(base, **sections)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


# keys that give a position geodetically, as { lat_deg, lon_deg, alt_amsl_m }, and the local key they set
GEO_KEYS = {("tbs", "position_geo"): "position_m", ("ship", "start_geo"): "start_m", ("ship", "end_geo"): "end_m",
            ("launch", "position_geo"): "position_m"}


def _geodetic_to_local(data: dict, base: "Scenario", source: str) -> dict:
    """Convert every ``*_geo`` position of ``data`` into its local-frame key, once, at load
    (azimuthal-equidistant about [origin]; z = alt_amsl_m - origin altitude)."""
    if not any(isinstance(data.get(sec), dict) and key in data[sec] for sec, key in GEO_KEYS):
        return data
    origin_tab = data.get("origin", {}) if isinstance(data.get("origin"), dict) else {}
    try:
        origin = dataclasses.replace(base.origin, **origin_tab)
    except (TypeError, ScenarioError) as exc:
        raise ScenarioError(f"{source}: {exc}") from None

    frame = LocalFrame(origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for (sec, key), local_key in GEO_KEYS.items():
        table = out.get(sec)
        if not isinstance(table, dict) or key not in table:
            continue
        where = f"[{sec}] {key}"
        if local_key in table:
            raise ScenarioError(f"{source}: {where} and [{sec}] {local_key} both give the position; keep one")
        geo = table.pop(key)
        if not isinstance(geo, dict) or set(geo) - {"lat_deg", "lon_deg", "alt_amsl_m"} or \
                not {"lat_deg", "lon_deg"} <= set(geo):
            raise ScenarioError(f"{source}: {where} = {geo!r}: expected {{ lat_deg = .., lon_deg = .., "
                                "alt_amsl_m = .. }}")
        vals = [geo.get("lat_deg"), geo.get("lon_deg"), geo.get("alt_amsl_m", origin.alt_amsl_m)]
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in vals):
            raise ScenarioError(f"{source}: {where} = {geo!r}: every value must be a finite number")
        lat, lon, alt = (float(v) for v in vals)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise ScenarioError(f"{source}: {where} = {geo!r}: latitude within [-90, 90], longitude within "
                                "[-180, 180]")
        x, y, z = frame.geodetic_to_local(lat, lon, alt)
        table[local_key] = [float(x), float(y), float(z)]
    return out


def _suggest(word: str, candidates) -> str:
    hint = difflib.get_close_matches(word, sorted(candidates), n=1, cutoff=0.5)
    return f" (did you mean '{hint[0]}'?)" if hint else f"; valid: {', '.join(sorted(candidates))}"


def parse_scenario(text: str, *, source: str = "scenario", base_dir: Path | None = None) -> Scenario:
    """Parse TOML text into a :class:`Scenario` (missing keys take the paper preset's values).
    With ``base_dir`` (a scenario file's directory) AIS files are read, relative to it."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        where = f"{source}:{m.group(1)}:{m.group(2)}" if m else source
        reason = re.sub(r" *\(at line.*\)", "", msg)
        raise ScenarioError(f"{where}: malformed TOML: {reason}") from None
    if base_dir is not None:

        try:
            data = resolve_ais(data, Path(base_dir), PRESETS["paper"])
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: {exc}") from None
    return scenario_from_dict(data, source=source)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file; a ``[flight] params_file`` is read here, relative to
    the scenario, and merged under ``[flight] params`` (which then carries every value)."""
    scenario = parse_scenario(read_text_file(path, ScenarioError, "scenario file"), source=str(path),
                              base_dir=Path(path).parent)
    fl = scenario.flight
    if fl.params_file:

        file_path = Path(fl.params_file)
        if not file_path.is_absolute():
            file_path = Path(path).parent / file_path
        try:
            merged = {**load_param_file(file_path), **fl.params}
        except InputError as exc:
            raise ScenarioError(f"{path}: [flight] params_file: {exc}") from None
        scenario = dataclasses.replace(scenario, flight=dataclasses.replace(fl, params=merged, params_file=""))
    if scenario.weather.grib2:
        scenario = _with_grib2_weather(scenario, Path(path).parent)
    return scenario


def _with_grib2_weather(scenario: Scenario, base_dir: Path) -> Scenario:
    """``[weather] grib2`` read (relative to the scenario) at the served ship's mid-service position and
    time, into wind layers and an ISA deviation (:mod:`uavplan.model.forecast`)."""
    w = scenario.weather
    file_path = Path(w.grib2) if Path(w.grib2).is_absolute() else base_dir / w.grib2
    mid = scenario.time.slots // 2
    ship = scenario.ship_positions_m()[mid]
    lat, lon, _ = (float(v) for v in scenario.frame.local_to_geodetic(float(ship[0]), float(ship[1]), 0.0))
    start = scenario.start_unix_s
    datum = scenario.origin.alt_amsl_m
    layers, deviation, note = grib2_weather(
        file_path, lat_deg=lat, lon_deg=lon, t_unix_s=None if start is None else start + 0.5 * scenario.duration_s,
        alt_band_m=(datum + scenario.uav.altitude_min_m, datum + scenario.uav.altitude_max_m))
    temperature = {} if w.sea_level_temperature_c != "isa" else {"isa_deviation_c": deviation}
    return dataclasses.replace(scenario, weather=dataclasses.replace(
        w, layers=layers, grib2="", source=note, **temperature))


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }" if value else "{}"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def scenario_to_toml(scenario: Scenario, *, title: str = "uavplan scenario") -> str:
    """A complete, commented TOML document that :func:`parse_scenario` reads back unchanged."""
    lines = [f"# {title}",
             "# Local frame: x east, y north, z up [m], azimuthal-equidistant about [origin];",
             "# altitude AMSL = origin.alt_amsl_m + z.  Every key is optional (missing keys take",
             "# the paper preset's value); unknown keys are errors.", ""]
    for name, cls in _SECTIONS.items():
        sec = getattr(scenario, name)
        lines.append(f"[{name}]")
        for f in dataclasses.fields(cls):
            lines.append(f"# {f.metadata['doc']}")
            lines.append(f"{f.name} = {_toml_value(getattr(sec, f.name))}")
        lines.append("")
    return "\n".join(lines)
