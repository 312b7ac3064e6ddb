"""The scenario's schema: one frozen, keyword-only dataclass per TOML table (``[origin]`` ... ``[battery]``), every
key with its unit in its name, its documentation and its range."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from uavplan.model.scenario.fields import MAX_WIND_M_S, _Section, _spec, _vec
from uavplan.model.weather import ISA_TEMPERATURE_C, Air, wind_from_to_en_m_s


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
    route: str = field(default="", metadata=_spec(
        "the ship's voyage plan: an RTZ route file (IEC 61174, versions 1.0-1.2, or its .rtzp container) "
        "relative to the scenario, read at load into track at its schedule (with ais: shifted by the ship's "
        "lateness against it); needs [time] start_utc", "str"))
    route_schedule: str = field(default="", metadata=_spec(
        'which schedule of the route times it: its id or name ("" = the first; its calculated ETAs, else '
        "the manual ones)", "str"))
    route_speed_m_s: float = field(default=0.0, metadata=_spec(
        "the ship's speed on the route's legs the schedule does not time [m/s] (0 = the legs' speedMax)",
        lo=0.0, hi=30.0))
    route_departure_utc: str = field(default="", metadata=_spec(
        "a route without a schedule: when the ship leaves its first waypoint (ISO 8601 UTC; or give ais)",
        "str"))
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
    track_from_route: bool = field(default=False, metadata=_spec(
        "the track is the ship's voyage plan (route, written at load): in flight the live reports re-time it "
        "(the ship followed along its route, late or early) instead of dead-reckoning it", "bool"))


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
    routes: tuple = field(default=(), metadata=_spec(
        "protected vessels' voyage plans: RTZ (or RTZP) files relative to the scenario, each read at load into "
        "tracks at its schedule (shifted by the vessel's lateness where the AIS file has its vesselMMSI); with "
        "mmsi / radius_m or alone", "str_list"))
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
class FlightSettings(_Section):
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
    clean_airspeed_floor: bool = field(default=False, metadata=_spec(
        "a comfort floor: keep every leg above the airframe's clean airspeed in a bank (PERF_CLEAN_AIRSPEED, "
        "below which SITL's plane porpoises gently; x 1.22, the load factor at 35 deg of bank); off (the default) "
        "the legs go down to [uav] speed_min_m_s and the vehicle's AIRSPEED_MIN with its margin, where the rate "
        "is, and the flight model predicts the flight there; on, the summary says what it costs", "bool"))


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


@dataclass(frozen=True, kw_only=True)
class Fleet(_Section):
    """``[fleet]``: the vehicles of a campaign (``uavplan campaign``), relieving each other so that the whole ``[time]``
    window is served (docs/guide/fleet.md).  Every vehicle flies the scenario's parameters and battery."""

    section: ClassVar[str] = "fleet"
    vehicles: Any = field(default="auto", metadata=_spec(
        'how many vehicles the campaign may use; "auto" = as few as cover the window with the service flown for '
        "the rate (or, with min_rate_bps_hz, as few as hold that floor); a number N = the best rate N vehicles "
        "hold (the service flown slower and nearer the launch site, so longer sorties, where the rate-optimal "
        "campaign needs more); too few even so: exit 3 naming the gap", "auto_int", lo=1, hi=250))
    min_rate_bps_hz: float = field(default=0.0, metadata=_spec(
        "a floor on the campaign's guaranteed minimum rate [bit/s/Hz]: the fewest vehicles whose campaign holds "
        "it (the service flown slower and nearer the launch site where that saves vehicles); above what the "
        "campaign can guarantee: exit 3 "
        "(0 = none: the service flown for the rate)", lo=0.0, hi=100.0))
    turnaround_s: float = field(default=900.0, metadata=_spec(
        "time from a vehicle's landing to its next launch: battery swap, inspection, pre-flight [s]",
        lo=0.0, hi=86400.0))
    handover_s: float = field(default=30.0, metadata=_spec(
        "how long before the handover the relief is on station (its radio silent, the outgoing vehicle serving); "
        "rounded up to whole slots, at least one [s]", lo=0.0, hi=3600.0))
    sortie_service_s: Any = field(default="auto", metadata=_spec(
        'the longest time on station of one sortie [s]; "auto" = what the battery allows (measured on the first '
        "sortie's plan and each sortie's distance to its station, with 5 % to spare)", "auto_float", lo=0.0,
        lo_open=True, hi=86400.0))
    system_id_first: int = field(default=1, metadata=_spec(
        "MAVLink system id of the first vehicle; vehicle k has system_id_first + k", "int", lo=1, hi=250))
    sites_geo: tuple = field(default=(), metadata=_spec(
        "more launch and recovery sites [[lat, lon, alt_amsl_m], ...] beside [launch]'s: each sortie flies from "
        "and back to the site that gives it the longest time on station, and each vehicle is based at one site",
        "sites_geo"))
    vehicle_types: tuple = field(default=(), metadata=_spec(
        "a fleet of different vehicles: [{ name, params_file, params, capacity_mah, count }, ...] — each type's "
        "ArduPilot parameters (params_file read at load, relative to the scenario; params on top; both on top of "
        "[flight]'s), its battery (capacity_mah; \"auto\": BATT_CAPACITY) and how many there are (count; \"auto\": as "
        "many as needed); each sortie flies the type that stays longest on station of those ready; empty = the "
        "scenario's own vehicle, `vehicles` of them", "vehicle_types"))
    relief_slots: int = field(default=0, metadata=_spec(
        "set by `uavplan campaign` in a relief sortie's scenario: its first slots are the handover — on station, "
        "its radio silent (power 0 in its power schedule) while the vehicle it relieves serves; its rate is judged "
        "from the slot after them", "int", lo=0, hi=20000))

    @property
    def is_default(self) -> bool:
        return self == Fleet()

    def _check(self) -> None:
        if self.vehicles != "auto" and self.system_id_first + self.vehicles - 1 > 250:
            self._fail("system_id_first", f"with vehicles = {self.vehicles} the last system id passes 250")
        if self.vehicle_types and self.vehicles != "auto":
            self._fail("vehicles", "with vehicle_types give each type's count there (vehicles = \"auto\")")


@dataclass(frozen=True, kw_only=True)
class Airspace(_Section):
    """``[airspace]``: where the UAV may fly (docs/guide/airspace.md) — the plan keeps its flown path inside the
    inclusion and outside every exclusion, the mission files carry the fence and the rally points, ``upload`` sends
    them, ``check`` measures the flown path against them."""

    section: ClassVar[str] = "airspace"
    inclusion_geo: tuple = field(default=(), metadata=_spec(
        "the operating area: a polygon [[lat, lon], ...] (convex, to be planned for; empty = none)", "polygon_geo"))
    exclusions_geo: tuple = field(default=(), metadata=_spec(
        "keep-out areas: a list of polygons [[[lat, lon], ...], ...] (restricted areas, a coast)", "polygons_geo"))
    circles_geo: tuple = field(default=(), metadata=_spec(
        "circles { lat_deg, lon_deg, radius_m, inclusion } (inclusion = true: stay inside; default false: keep out)",
        "circles_geo"))
    standoff_m: float = field(default=0.0, metadata=_spec(
        "keep this far (horizontally) from every protected vessel, moving with it (0 = no stand-off) [m]",
        lo=0.0, hi=1e5))
    margin_m: float = field(default=10.0, metadata=_spec(
        "clearance kept from every boundary beyond the flown path's own margin ([flight] position_margin_m) [m]",
        lo=0.0, hi=1e4))
    ceiling_m: float = field(default=0.0, metadata=_spec(
        "the fence's ceiling, local frame (0 = none; also lowers [uav] altitude_max_m for the plan) [m]",
        lo=0.0, hi=30000.0))
    floor_m: float = field(default=0.0, metadata=_spec(
        "the fence's floor over the service, local frame (0 = none; also raises [uav] altitude_min_m) [m]",
        lo=0.0, hi=30000.0))
    rally_geo: tuple = field(default=(), metadata=_spec(
        "rally points [[lat, lon, alt_m], ...] (alternative homes for RTL; alt_m above home)", "points3_geo"))

    @property
    def is_default(self) -> bool:
        return self == Airspace()

    @property
    def fenced(self) -> bool:
        return bool(self.inclusion_geo or self.exclusions_geo or self.circles_geo or self.standoff_m > 0)

    def _check(self) -> None:
        if self.ceiling_m and self.floor_m and self.floor_m >= self.ceiling_m:
            self._fail("floor_m", f"must be below ceiling_m = {self.ceiling_m!r}")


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
    "flight": FlightSettings,
    "weather": Weather,
    "battery": Battery,
    "fleet": Fleet,
    "airspace": Airspace,
}
