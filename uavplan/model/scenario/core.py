"""The scenario: :class:`Scenario`, the aggregate of the sections (cross-section checks, the ships' tracks
interpolated on the slot grid), the presets, and its plain-data form (nested dicts, with the geodetic keys
rewritten to the local frame)."""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavplan.errors import ScenarioError
from uavplan.frames import LocalFrame
from uavplan.model import airspace as air
from uavplan.model.scenario.sections import (
    _SECTIONS,
    Airspace,
    Backhaul,
    Battery,
    Channel,
    Fleet,
    FlightSettings,
    Launch,
    Origin,
    SatelliteUsers,
    Ship,
    Solver,
    Tbs,
    TimeGrid,
    Uav,
    Weather,
)
from uavplan.voyage.ais import parse_utc
from uavplan.voyage.tracks import WINDOW_KEYS, track_local_m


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
    flight: FlightSettings = field(default_factory=FlightSettings)
    weather: Weather = field(default_factory=Weather)
    battery: Battery = field(default_factory=Battery)
    fleet: Fleet = field(default_factory=Fleet)
    airspace: Airspace = field(default_factory=Airspace)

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
        if self.fleet.relief_slots >= self.time.slots:
            raise ScenarioError(f"[fleet] relief_slots = {self.fleet.relief_slots}: a relief must serve at least "
                                f"one of its [time] slots = {self.time.slots} "
                                "(relief_slots is set by uavplan campaign)")
        if self.ship.ais and not self.ship.track:
            raise ScenarioError(f"[ship] ais = {self.ship.ais!r}: the AIS file is read when a scenario file is loaded "
                                "(uavplan plan FILE.toml), relative to it")
        if self.ship.route and not self.ship.track:
            raise ScenarioError(f"[ship] route = {self.ship.route!r}: the route file is read when a scenario file is "
                                "loaded (uavplan plan FILE.toml), relative to it")
        if self.satellite_users.ais and not self.satellite_users.tracks:
            raise ScenarioError(f"[satellite_users] ais = {self.satellite_users.ais!r}: the AIS file is read when a "
                                "scenario file is loaded")
        users = self.satellite_users
        if (users.pattern == "ais") != bool(users.tracks):
            raise ScenarioError('[satellite_users] pattern = "ais" and tracks go together: give mmsi or radius_m '
                                "with an AIS file (the tracks are read at load)")
        if self.airspace.fenced:
            self._check_launch_in_airspace()
        if self.ship.track or users.tracks:
            if not self.time.start_utc:
                raise ScenarioError("[time] start_utc: AIS tracks need the service start in UTC, e.g. "
                                    'start_utc = "2024-05-01T12:00:00Z"')
            if self.ship.antenna_height_m >= z_min:
                raise ScenarioError(f"[ship] antenna_height_m = {self.ship.antenna_height_m!r}: must be below [uav] "
                                    f"altitude_min_m = {z_min} m")
            self.ship_positions_m()      # every slot time has a position on the tracks (else a ScenarioError)
            self.satellite_positions_m()

    def _check_launch_in_airspace(self) -> None:
        site = np.asarray(self.launch_site_m[:2], dtype=float)
        for z in self.zones():
            if float(air.clearance_m(z, site[None])[0]) < 0.0:
                side = "outside the operating area" if z.inclusion else f"inside {z.name}"
                raise ScenarioError(f"[airspace] {z.name}: the launch site {tuple(round(v) for v in site)} m "
                                    f"(local) is {side}; move the fence or [launch] position_geo")

    def zones(self) -> list:
        """The ``[airspace]`` fence as :class:`uavplan.model.airspace.Zone` s in the local frame (the stand-off around
        the protected vessels is not among them: it moves with them)."""
        a = self.airspace
        polygons = ([("inclusion", a.inclusion_geo, True)] if a.inclusion_geo else []) + \
            [(f"exclusion {k}", poly, False) for k, poly in enumerate(a.exclusions_geo, start=1)]
        circles = [(f"circle {k}", *c) for k, c in enumerate(a.circles_geo, start=1)]
        return air.zones_of(self.frame, polygons, circles)

    @property
    def launch_site_m(self) -> tuple[float, float, float]:
        """Launch and recovery site [m], local frame: ``[launch] position_m``, else the ground below the TBS."""
        if self.launch.position_m:
            x, y, z = self.launch.position_m                # (a 3-vector, or empty)
            return float(x), float(y), float(z)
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
        start = self.start_unix_s
        assert start is not None            # asked for with a track, which needs [time] start_utc
        return start + np.arange(self.time.slots) * self.time.slot_s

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
    "paper-model": Scenario(flight=FlightSettings(model="paper")),
}


def scenario_to_dict(scenario: Scenario, *, all_sections: bool = False) -> dict[str, dict[str, Any]]:
    """The scenario as plain TOML/JSON-compatible nested dicts (vectors as lists).  A ``[weather]`` of still
    air at ISA and a default ``[fleet]`` are left out unless ``all_sections`` (a plan without weather records what it
    recorded before)."""
    out: dict[str, dict[str, Any]] = {}
    for name in _SECTIONS:
        sec = getattr(scenario, name)
        if (name == "weather" and sec.still_isa or name in ("fleet", "airspace") and sec.is_default) \
                and not all_sections:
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
    check_tables(data, source)
    data = _geodetic_to_local(data, base, source)
    sections: dict[str, Any] = {}
    for name, table in data.items():
        try:
            sections[name] = dataclasses.replace(getattr(base, name), **table)
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: {exc}") from None
    try:
        return dataclasses.replace(base, **sections)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def check_tables(data: Any, source: str = "scenario") -> None:
    """Every table of ``data`` (a parsed scenario TOML) is a known table of known keys, else a ScenarioError naming
    the first unknown one and what would be valid — checked before anything reads a key (an AIS file, a position
    given geodetically), so a typo is answered as a typo on every path."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected tables like [uav], got {type(data).__name__}")
    for name, table in data.items():
        if name not in _SECTIONS:
            raise ScenarioError(f"{source}: unknown table [{name}]{_suggest(name, _SECTIONS)}")
        if not isinstance(table, dict):
            raise ScenarioError(f"{source}: [{name}] must be a table of keys, got {table!r}")
        known = {f.name for f in dataclasses.fields(_SECTIONS[name])} | {k for sec, k in GEO_KEYS if sec == name} \
            | ({*WINDOW_KEYS} if name == "time" else set())      # read at load into other keys
        for key in table:
            if key not in known:
                raise ScenarioError(f"{source}: unknown key [{name}] {key}{_suggest(key, known)}")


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
        vals: list[Any] = [geo.get("lat_deg"), geo.get("lon_deg"), geo.get("alt_amsl_m", origin.alt_amsl_m)]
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
