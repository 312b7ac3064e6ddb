"""The planner's flight envelope, from the autopilot model (:mod:`uavplan.arduplane`).

:func:`flight_envelope` turns the vehicle's ArduPilot parameters and the scenario into the
limits of the ``autopilot`` flight model (:class:`FlightEnvelope`):

* **speeds** — leg speeds are true airspeeds, commands are equivalent airspeeds: a leg at
  altitude z needs ``EAS = TAS / EAS2TAS(z)`` inside [AIRSPEED_MIN * 1.05, AIRSPEED_MAX]
  (5 % above the minimum: TECS raises its floor by ``sqrt(load factor)`` in a bank) — with ``[flight]
  clean_airspeed_floor`` (a comfort floor, off by default) at least the airframe's clean airspeed
  PERF_CLEAN_AIRSPEED (below it SITL's plane porpoises gently) times CLEAN_TURN_FACTOR —, for any
  planned altitude, with the largest speed change to spare at both ends (the exporter
  over-commands to compensate TECS's ramp) — and inside the scenario's [speed_min_m_s,
  speed_max_m_s]; in a forecast wind the floor is at least HEADWAY_FACTOR times the strongest
  wind of the altitude band (with its uncertainty), so a leg into it still moves over the ground;
* **speed change** per waypoint — what TECS's demand ramp (the slower of
  ``0.5 g TECS_CLMB_MAX / V`` and ``0.5 g TECS_SINK_MIN / V`` at the top speed) completes in
  SPEED_CHANGE_FRACTION of a slot;
* **turn** per waypoint — ``[flight] turn_max_deg``, and no more than the bank limit allows in
  half a slot at the top speed (turn rate ``g n sin(ROLL_LIMIT_DEG) / V``, ``n`` the load factor
  the airframe pulls, :mod:`uavplan.arduplane.aircraft`);
* **climb / sink** per leg — CLIMB_FRACTION of TECS_CLMB_MAX / TECS_SINK_MAX;
* **timing margin** tau — ``[flight] timing_margin_s`` (default: the check's waypoint timing
  tolerance, ``max(5 s, 10 % of a slot)``);
* **position margin** eps — *measured*: the simulator flies a probe mission at the slowest and
  the fastest leg speed, every waypoint turning by the most the limits allow with the largest
  speed change and climb, with the exporter's own speed commands, and eps is the largest
  distance between the flown position and the nearest point the plan puts the UAV at within
  +-tau (corner cutting, overshoot and altitude lag together), plus 1 m.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from uavplan.arduplane.aircraft import load_factor
from uavplan.arduplane.flight import fly_mission
from uavplan.arduplane.l1 import l1_distance_m
from uavplan.arduplane.mission import MAV_CMD, MAV_FRAME, Mission, MissionItem, home_item
from uavplan.arduplane.tecs import G_M_S2, eas2tas, speed_rate_limits_m_s2, tas_of_command_m_s
from uavplan.arduplane.timing import leg_speed_commands, settled_tas_m_s
from uavplan.model.scenario import Scenario
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air
from uavplan.parallel import fork_map

__all__ = ["FlightEnvelope", "flight_envelope", "envelope_key", "cache_dir", "default_timing_margin_s",
           "command_band_m_s", "probe_deviation_m", "SPEED_CHANGE_FRACTION", "CLIMB_FRACTION", "EAS_FLOOR_FACTOR"]

SPEED_CHANGE_FRACTION = 0.5
CLIMB_FRACTION = 0.5
EAS_FLOOR_FACTOR = 1.05
CLEAN_TURN_FACTOR = 1.0 / math.sqrt(math.cos(math.radians(35.0)))
"""With ``[flight] clean_airspeed_floor`` the floor keeps the airframe's clean airspeed PERF_CLEAN_AIRSPEED times the
square root of the load factor at 35 deg of bank (the weave's 45 deg turns peak at 37 deg): SITL's plane, which
porpoises gently below 16 m/s level, flies the weave's turns at 17.7 m/s cleanly (0.4 m/s rms of climb rate in the
turns at 17.6 m/s, against 1.3 at 14.2).  A comfort, not a limit: the porpoise costs neither the rate, the timing
nor the aircraft (AIRSPEED_MIN is far below), and the flight model predicts the flight at the floor."""
HEADWAY_FACTOR = 1.25
"""In a forecast wind the slowest leg flies at least this many times the strongest wind of the altitude band
(with its uncertainty), so that it still makes a fifth of its airspeed over the ground into it."""
PROBE_LEGS = 8


@dataclass(frozen=True, kw_only=True)
class FlightEnvelope:
    """What the autopilot flies, as limits on the waypoint representation (true airspeeds).

    speed_min_m_s, speed_max_m_s : float — leg speed range: every commanded airspeed (EAS) stays
        inside [AIRSPEED_MIN, AIRSPEED_MAX] at any planned altitude
    speed_change_m_s : float — largest speed change from one leg to the next that the speed loop
        completes within a fraction of a slot
    turn_max_deg : float — largest heading change at a waypoint
    climb_max_m_s, sink_max_m_s : float — per-leg climb and sink rate limits
    timing_margin_s : float — tau: guarantees hold for arrivals up to tau off plan
    position_margin_m : float — eps: the flown path stays this close to the representation
    altitude_margin_m : float — kept from the altitude limits
    command_min_m_s : float — the slowest true airspeed a timed leg may be *commanded* at to keep its timing: the
        floor less the corner the autopilot cuts at a turn (a leg at the floor flies a shorter path than its
        chord), never below the vehicle's AIRSPEED_MIN with its margin (0: the scenario's speed_min_m_s)
    """

    speed_min_m_s: float
    speed_max_m_s: float
    speed_change_m_s: float
    turn_max_deg: float
    climb_max_m_s: float
    sink_max_m_s: float
    timing_margin_s: float
    position_margin_m: float
    altitude_margin_m: float = 0.0
    command_min_m_s: float = 0.0
    air: Air | None = field(default=None, compare=False)   # the forecast the limits are for (None: still air)
    datum_amsl_m: float = field(default=0.0, compare=False)  # the local frame's z = 0, for the air's altitudes

    def __post_init__(self) -> None:
        if not 0 < self.speed_min_m_s < self.speed_max_m_s:
            raise ValueError(f"flight envelope: speed range [{self.speed_min_m_s}, {self.speed_max_m_s}] m/s is empty")
        for name in ("speed_change_m_s", "turn_max_deg", "climb_max_m_s", "sink_max_m_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"flight envelope: {name} = {getattr(self, name)} must be > 0")
        for name in ("timing_margin_s", "position_margin_m", "altitude_margin_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"flight envelope: {name} = {getattr(self, name)} must be >= 0")

    def as_dict(self) -> dict[str, float]:
        """The limits (the air is recorded with the scenario's weather)."""
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__ if k not in ("air", "datum_amsl_m")}

    def wind_en_m_s(self, alt_amsl_m: float) -> tuple[float, float]:
        """The forecast wind (east, north) [m/s] at an altitude AMSL."""
        return (0.0, 0.0) if self.air is None else self.air.wind_en_m_s(alt_amsl_m)

    @property
    def windy(self) -> bool:
        return self.air is not None and not self.air.calm

    def leg_winds_m(self, pos_m: np.ndarray, slot_s: float) -> np.ndarray:
        """(K, 3) — how far the air moves over the ground during each leg between waypoints ``pos_m``
        (K+1, 3) [m, local frame]: the forecast wind at the leg's middle altitude times the slot.  A leg's
        air displacement — what the airspeed, speed-change and turn limits bound — is the ground
        displacement minus this."""
        pos_m = np.asarray(pos_m, dtype=float)
        out = np.zeros((len(pos_m) - 1, 3))
        air = self.air
        if air is None or air.calm:         # (not windy)
            return out
        mid_z = 0.5 * (pos_m[1:, 2] + pos_m[:-1, 2]) + self.datum_amsl_m
        for k, z in enumerate(mid_z):
            out[k, 0], out[k, 1] = air.wind_en_m_s(float(z))
        return out * slot_s

    def leg_wind_gradients(self, pos_m: np.ndarray, slot_s: float) -> np.ndarray | None:
        """(K, 3) — how much more the air moves over each leg per metre its middle altitude rises: the slot
        times the wind's vertical gradient at the leg's middle altitude [dimensionless]; None where the wind
        is the same at every altitude (still air or one layer).  The SCA step's first-order term of
        :meth:`leg_winds_m` in the altitude."""
        air = self.air
        if air is None or air.calm or len(air.layers) < 2:     # (not windy, or one layer)
            return None
        pos_m = np.asarray(pos_m, dtype=float)
        out = np.zeros((len(pos_m) - 1, 3))
        h = 0.5                                             # m: inside one layer the wind is linear in altitude
        for k, z in enumerate(0.5 * (pos_m[1:, 2] + pos_m[:-1, 2]) + self.datum_amsl_m):
            (e0, n0), (e1, n1) = air.wind_en_m_s(float(z) - h), air.wind_en_m_s(float(z) + h)
            out[k, 0], out[k, 1] = (e1 - e0) / (2 * h), (n1 - n0) / (2 * h)
        return out * slot_s


ON_TIME_HEADROOM_M_S = 0.3
"""Airspeed [m/s] the slowest planned leg keeps above the scenario's floor (besides the corner cut) for the
on-time controller: a weave at the floor recovered from a 20 s late launch to 2.2 s early and stayed there."""


def corner_cut_m(scenario: Scenario, params: AutopilotParams, speed_m_s: float, turn_deg: float) -> float:
    """Path [m] the autopilot saves at a waypoint turning by ``turn_deg`` at ``speed_m_s`` (true airspeed), against
    the two legs' chords: the simulator flies a straight lead-in, a leg (one slot, or 8 L1 distances if
    shorter), the turn and a second such leg at a constant command, and the second leg's end arrives early by
    the cut over the speed (still air, the middle of the altitude band).  About 1.4 m at 45 deg and 14 m/s for
    SITL's plane."""
    dt = scenario.time.slot_s
    if turn_deg <= 0.0:
        return 0.0
    datum = scenario.origin.alt_amsl_m
    z0 = 0.5 * (scenario.uav.altitude_min_m + scenario.uav.altitude_max_m)
    frame = scenario.frame
    # legs of a few L1 distances are enough for the turn to settle (a long slot's leg only costs time); the
    # flight starts at the speed on the lead-in's line
    leg = min(speed_m_s * dt, max(8.0 * l1_distance_m(params.NAVL1_PERIOD, params.NAVL1_DAMPING, speed_m_s), 400.0))
    lead = 2.0 * leg
    th = math.radians(turn_deg)
    pts = [np.array([0.0, -lead, z0]), np.array([0.0, 0.0, z0]), np.array([0.0, leg, z0]),
           np.array([leg * math.sin(th), leg * (1.0 + math.cos(th)), z0])]
    pts.append(pts[-1] + np.array([leg * math.sin(th), leg * math.cos(th), 0.0]))
    u = speed_m_s / eas2tas(params, datum + z0)
    mission, p = _probe_mission(frame, params, pts, np.array([0.0, -lead - leg, z0]), datum + z0, u)
    track = fly_mission(mission, frame, p, record_every=50, stop_after_seq=3)
    ev = {w.seq: w for w in track.waypoints}
    t1 = ev[1].arrival_t_s if 1 in ev else None
    t3 = ev[3].arrival_t_s if 3 in ev else None
    if t1 is None or t3 is None:
        return 0.0
    return max(0.0, 2.0 * leg - speed_m_s * (t3 - t1))


def _probe_mission(frame, params: AutopilotParams, points_local, home_local, home_amsl_m: float, cruise_eas_m_s: float,
                   commands=None) -> tuple[Mission, AutopilotParams]:
    """A probe flight: NAV_WAYPOINTs at ``points_local`` (local east, north, up [m]), a DO_CHANGE_SPEED of
    ``commands[i]`` [m/s EAS] before point i where given, home at ``home_local``; and the parameters with
    AIRSPEED_CRUISE at ``cruise_eas_m_s`` (inside the airspeed range), the speed a mission without a takeoff
    starts at."""
    items = []
    for i, pt in enumerate(points_local):
        if commands is not None and commands[i] is not None:
            items.append(MissionItem(command=MAV_CMD["DO_CHANGE_SPEED"], frame=MAV_FRAME["MISSION"], param1=0.0,
                                     param2=float(commands[i]), param3=-1.0))
        lat, lon, alt = frame.local_to_geodetic(*pt)
        items.append(MissionItem(command=MAV_CMD["NAV_WAYPOINT"], frame=MAV_FRAME["GLOBAL"], latitude_deg=float(lat),
                                 longitude_deg=float(lon), altitude_m=float(alt)))
    home_lat, home_lon, _ = frame.local_to_geodetic(*home_local)
    mission = Mission(items=tuple(items), home=home_item(float(home_lat), float(home_lon), home_amsl_m), flavour="px4")
    cruise = min(max(cruise_eas_m_s, params.AIRSPEED_MIN), params.AIRSPEED_MAX)
    return mission, AutopilotParams(**{**params.as_dict(), "AIRSPEED_CRUISE": cruise})


def command_band_m_s(scenario: Scenario, env: FlightEnvelope | dict | None) -> tuple[float, float]:
    """The true airspeeds a timed leg's command may ask for: from the scenario's speed_min_m_s, or lower where the
    envelope's ``command_min_m_s`` is (the floor less the corner the autopilot cuts at a turn), to the scenario's
    speed_max_m_s — the exporter, its re-timing on the flight model and the envelope's probe share it (the
    vehicle's AIRSPEED_MIN and AIRSPEED_MAX clamp every command besides)."""
    lo = env.get("command_min_m_s", 0.0) if isinstance(env, dict) else (env.command_min_m_s if env else 0.0)
    speed_min = scenario.uav.speed_min_m_s
    return (min(float(lo), speed_min) if lo else speed_min), scenario.uav.speed_max_m_s


def default_timing_margin_s(slot_s: float) -> float:
    """tau [s] by default, and the check's waypoint timing tolerance: max(5 s, 10 % of a slot).

    The one owner of this number: the planner's guarantee holds for arrivals this far off plan,
    the check fails a waypoint farther off, the exporter's lead-out flies twice it straight."""
    return max(5.0, 0.1 * slot_s)


def _speeds(scenario: Scenario, p: AutopilotParams, headroom_m_s: float, air: Air) -> tuple[float, float]:
    datum = scenario.origin.alt_amsl_m
    z_lo, z_hi = scenario.uav.altitude_min_m, scenario.uav.altitude_max_m
    floor_eas = EAS_FLOOR_FACTOR * p.AIRSPEED_MIN
    if scenario.flight.clean_airspeed_floor:          # the comfort floor, asked for
        floor_eas = max(floor_eas, CLEAN_TURN_FACTOR * p.PERF_CLEAN_AIRSPEED)
    v_lo = max(scenario.uav.speed_min_m_s,
               tas_of_command_m_s(p, floor_eas, eas2tas(p, datum + z_hi, air)) + headroom_m_s)
    v_hi = min(scenario.uav.speed_max_m_s,
               tas_of_command_m_s(p, p.AIRSPEED_MAX, eas2tas(p, datum + z_lo, air)) - headroom_m_s)
    return v_lo, v_hi


_ENVELOPES: dict[str, FlightEnvelope] = {}
_ENVELOPES_KEPT = 16


def flight_envelope(scenario: Scenario, params: AutopilotParams) -> FlightEnvelope:
    """The autopilot model's limits for this scenario and vehicle (see the module docstring).

    Computed once per (scenario, parameters) — the probe flights are most of the cost, and the planner and
    the check of the same plan, in one process or in two, ask for the same envelope: kept in this process
    and in the envelope cache on disk (:func:`cache_dir`), keyed by everything the envelope is made of —
    the vehicle's parameters, the scenario's flight, time-step, weather, speed and altitude limits and
    origin, and the source of the flight model itself (a changed model never reads an old envelope)."""
    key = envelope_key(scenario, params)
    if key not in _ENVELOPES:
        if len(_ENVELOPES) >= _ENVELOPES_KEPT:
            _ENVELOPES.pop(next(iter(_ENVELOPES)))
        env = _read_cached(scenario, key)
        if env is None:
            env = _flight_envelope(scenario, params)
            _write_cached(key, env)
        _ENVELOPES[key] = env
    return _ENVELOPES[key]


def _model_fingerprint() -> str:
    """sha256 of the flight model's source (uavplan.arduplane, the vehicle, weather, scenario, frames and units
    modules) and the geodesy library's version: what the probe flights' numbers depend on."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        import pyproj

        root = Path(__file__).resolve().parents[1]
        files = sorted((root / "arduplane").glob("*.py")) + [root / "model" / name for name in (
            "vehicle.py", "weather.py")] + sorted((root / "model" / "scenario").glob("*.py")) + [
            root / "frames.py", root / "units.py"]
        h = hashlib.sha256(f"pyproj {pyproj.__version__} proj {pyproj.proj_version_str}".encode())
        for f in files:
            h.update(f.name.encode() + b"\0" + f.read_bytes())
        _FINGERPRINT = h.hexdigest()
    return _FINGERPRINT


_FINGERPRINT: str | None = None


def envelope_key(scenario: Scenario, params: AutopilotParams) -> str:
    """Everything :func:`flight_envelope` reads, as one string."""
    uav = scenario.uav
    return repr((_model_fingerprint(), params.as_dict(), scenario.flight, scenario.time.slot_s, scenario.weather.air(),
                 scenario.origin, (uav.speed_min_m_s, uav.speed_max_m_s, uav.altitude_min_m, uav.altitude_max_m)))


def cache_dir() -> Path | None:
    """Where envelopes are kept between runs: ``UAVPLAN_CACHE_DIR`` (``off`` keeps none), else
    ``$XDG_CACHE_HOME/uavplan`` or ``~/.cache/uavplan``.  Deleting it only costs the probe flights again."""
    value = os.environ.get("UAVPLAN_CACHE_DIR", "").strip()
    if value.lower() in ("off", "0", "none", "no"):
        return None
    if value:
        return Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(base) if base else Path.home() / ".cache") / "uavplan"


CACHE_MAX_ENTRIES = 256
"""The envelope cache keeps at most this many entries (each a few hundred bytes), the least recently used dropped
first: a new code version or parameter file adds entries, and none is ever needed again once it is old."""
CACHE_MAX_AGE_S = 30 * 86400.0
"""An entry not used for this long (30 days) is dropped whatever the count."""


def prune_cache(directory: Path, *, max_entries: int = CACHE_MAX_ENTRIES, max_age_s: float = CACHE_MAX_AGE_S,
                now_s: float | None = None) -> int:
    """Drop the envelope cache's entries in ``directory`` unused for ``max_age_s`` and, past ``max_entries``, the
    least recently used (an entry's modification time is its last use); how many were dropped."""
    now_s = time.time() if now_s is None else now_s
    try:
        entries = sorted(((p.stat().st_mtime, p) for p in directory.glob("*.json")), reverse=True)
    except OSError:
        return 0
    dropped = 0
    for k, (mtime, path) in enumerate(entries):
        if k >= max_entries or now_s - mtime > max_age_s:
            try:
                path.unlink()
                dropped += 1
            except OSError:
                pass
    return dropped


def _cache_file(key: str) -> Path | None:
    d = cache_dir()
    return None if d is None else d / "envelopes" / (hashlib.sha256(key.encode()).hexdigest() + ".json")


def _read_cached(scenario: Scenario, key: str) -> FlightEnvelope | None:
    path = _cache_file(key)
    try:
        doc = json.loads(path.read_text(encoding="utf-8")) if path is not None and path.is_file() else None
        if not doc or doc.get("key") != key:
            return None
        assert path is not None        # (the document was read from it)
        os.utime(path)                 # used now: the last to be pruned
        air = scenario.weather.air()
        return FlightEnvelope(**{k: float(v) for k, v in doc["envelope"].items()}, air=None if air.still_isa else air,
                              datum_amsl_m=scenario.origin.alt_amsl_m)
    except (OSError, ValueError, TypeError, KeyError):    # an unreadable entry is recomputed (and rewritten)
        return None


def _write_cached(key: str, env: FlightEnvelope) -> None:
    path = _cache_file(key)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        try:
            tmp.write_text(json.dumps({"key": key, "envelope": env.as_dict()}), encoding="utf-8")
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        prune_cache(path.parent)
    except OSError:      # a read-only home or a full disk: the cache is only a shortcut
        pass


def _flight_envelope(scenario: Scenario, params: AutopilotParams) -> FlightEnvelope:
    fl = scenario.flight
    dt = scenario.time.slot_s
    air = scenario.weather.air()
    sigma = air.uncertainty_m_s      # airspeed kept in hand at both ends for fly --on-time
    v_lo, v_hi = _speeds(scenario, params, sigma, air)
    change = 0.0
    for _ in range(50):
        # a speed change is compensated by over-commanding (uavplan.arduplane.timing): leave that much headroom
        # inside the airspeed range (a fixed point: the change allowed grows as the top speed drops)
        up, down = speed_rate_limits_m_s2(params, max(v_hi, 1.0))
        new_change = SPEED_CHANGE_FRACTION * dt * min(up, down)
        v_lo, v_hi = _speeds(scenario, params, new_change + sigma, air)
        if abs(new_change - change) < 1e-9:
            break
        change = new_change
    if not v_lo < v_hi:
        keep = f", with {sigma:g} m/s kept for the forecast's wind uncertainty" if sigma else ""
        raise ValueError(f"no leg speed fits both the scenario's speed limits and the autopilot's airspeed range "
                         f"(true airspeeds {v_lo:.1f} > {v_hi:.1f} m/s{keep})")
    # a fixed wing cannot stand still in the air: a leg at the floor into the strongest wind of the band must
    # still move over the ground (the limit-case probe flies every direction), so the floor rises with the wind
    datum = scenario.origin.alt_amsl_m
    w_band = air.max_wind_m_s(datum + scenario.uav.altitude_min_m, datum + scenario.uav.altitude_max_m) + sigma
    if v_lo < HEADWAY_FACTOR * w_band:
        if HEADWAY_FACTOR * w_band >= v_hi:
            raise ValueError(f"in the forecast wind ({air.describe()}) the slowest leg would have to fly "
                             f"{HEADWAY_FACTOR * w_band:.1f} m/s true airspeed to make headway into "
                             f"{w_band:.1f} m/s, at or above the fastest the vehicle and the scenario allow "
                             f"({v_hi:.1f} m/s): the wind is stronger than this aircraft can serve in")
        v_lo = HEADWAY_FACTOR * w_band
    tau = default_timing_margin_s(dt) if fl.timing_margin_s == "auto" else float(fl.timing_margin_s)
    # the heading change the bank limit allows in half a slot at the top speed (turn rate g n sin(bank)/V)
    bank = math.radians(params.ROLL_LIMIT_DEG)
    load = load_factor(params, bank)
    turn_deg = min(fl.turn_max_deg, math.degrees(G_M_S2 * load * math.sin(bank) / v_hi * 0.5 * dt))
    # the autopilot cuts every corner, so a leg flown at the floor arrives early by the path the turn saved (a
    # weave at the floor: 0.1-0.2 s per waypoint, seconds over a service): its command may go that much below
    # the floor (the path it flies is shorter than its chord), measured on the flight model, never below the
    # vehicle's own floor; the plan's legs keep ON_TIME_HEADROOM_M_S above the floor, so that `fly --on-time` can
    # still slow a floor leg to win back an early arrival
    cut_m = corner_cut_m(scenario, params, v_lo, turn_deg)
    vehicle_floor = tas_of_command_m_s(params, EAS_FLOOR_FACTOR * params.AIRSPEED_MIN,
                                       eas2tas(params, scenario.origin.alt_amsl_m + scenario.uav.altitude_max_m, air))
    command_min = max(vehicle_floor, v_lo - cut_m / dt)
    if v_lo + ON_TIME_HEADROOM_M_S < v_hi:
        v_lo += ON_TIME_HEADROOM_M_S
    base = FlightEnvelope(speed_min_m_s=v_lo, speed_max_m_s=v_hi, command_min_m_s=min(command_min, v_lo),
                          speed_change_m_s=change,
                          turn_max_deg=turn_deg, climb_max_m_s=CLIMB_FRACTION * params.TECS_CLMB_MAX,
                          sink_max_m_s=CLIMB_FRACTION * params.TECS_SINK_MAX, timing_margin_s=min(tau, 10 * dt),
                          position_margin_m=0.0, air=None if air.still_isa else air,
                          datum_amsl_m=scenario.origin.alt_amsl_m)
    if fl.position_margin_m == "auto":
        # the probe flights are independent: side by side in forked workers (the same numbers)
        jobs = [(v, wind) for v in (v_lo, v_hi) for wind in _probe_winds(scenario, air)]
        eps = max(fork_map(lambda job: probe_deviation_m(scenario, params, base, *job), jobs)) + 1.0
        if not math.isfinite(eps):
            raise ValueError(f"in the forecast wind ({air.describe()}) the autopilot cannot fly the limit-case "
                             f"pattern at the slowest leg speed, {v_lo:.1f} m/s true airspeed: into a wind that strong "
                             "(with its uncertainty) it barely moves over the ground; raise the speed floor (the "
                             "vehicle's AIRSPEED_MIN, [uav] speed_min_m_s) or plan for a lighter wind")
    else:
        eps = float(fl.position_margin_m)
    return replace(base, position_margin_m=eps)


def _probe_winds(scenario: Scenario, air: Air) -> list[tuple[float, float]]:
    """The winds the limit-case probe flies in: calm air; in a forecast wind, the strongest wind of the
    altitude band plus the uncertainty, from four directions relative to the zig-zag (a downwind turn
    cuts the corner wider than an upwind one)."""
    datum = scenario.origin.alt_amsl_m
    w = air.max_wind_m_s(datum + scenario.uav.altitude_min_m, datum + scenario.uav.altitude_max_m)
    if w == 0.0 and air.uncertainty_m_s == 0.0:
        return [(0.0, 0.0)]
    w += air.uncertainty_m_s
    return [(w * math.sin(a), w * math.cos(a)) for a in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)]


def _probe_waypoints(env: FlightEnvelope, speed_m_s: float, slot_s: float, z0_m: float,
                     alt_slope_min_m: float = 0.0) -> np.ndarray:
    """A zig-zag at the limits: every waypoint turns by the most allowed, the speed alternates by the
    largest change; over the first half the altitude climbs and sinks at the limits, over the second
    by steps just below ALT_SLOPE_MIN, which ArduPlane does not slope along the leg but climbs at
    once (local east, north, up [m])."""
    chord = 2.0 * env.speed_min_m_s * slot_s * math.sin(math.radians(env.turn_max_deg) / 2.0)
    pts = [np.array([0.0, 0.0, z0_m])]
    heading = 0.0
    speeds = [speed_m_s, max(env.speed_min_m_s, min(env.speed_max_m_s, speed_m_s + env.speed_change_m_s
                                                    * (1 if speed_m_s < env.speed_max_m_s else -1)))]
    for k in range(PROBE_LEGS):
        v = speeds[k % 2]
        turn = 2.0 * math.asin(min(1.0, chord / (2.0 * v * slot_s)))
        heading += turn if k % 2 else -turn
        up = (k // 2) % 2 == 0
        dz = (env.climb_max_m_s if up else -env.sink_max_m_s) * slot_s
        if k >= PROBE_LEGS // 2 and alt_slope_min_m > 0:
            dz = math.copysign(min(abs(dz), 0.9 * alt_slope_min_m), dz)
        horiz = math.sqrt(max((v * slot_s) ** 2 - dz ** 2, 1.0))
        prev = pts[-1]
        pts.append(prev + np.array([horiz * math.sin(heading), horiz * math.cos(heading), dz]))
    return np.array(pts)


def probe_deviation_m(scenario: Scenario, params: AutopilotParams, env: FlightEnvelope, speed_m_s: float,
                      wind_en_m_s: tuple[float, float] = (0.0, 0.0)) -> float:
    """Largest distance [m] between the simulated flight of a limit-case mission and the plan's
    positions within +-tau of the same instant (see the module docstring), in a constant wind: the
    zig-zag is laid out in the air mass at ``speed_m_s`` and drifts with the wind over the ground."""
    dt = scenario.time.slot_s
    datum = scenario.origin.alt_amsl_m
    z0 = 0.5 * (scenario.uav.altitude_min_m + scenario.uav.altitude_max_m)
    air = scenario.weather.air()
    wps = _probe_waypoints(env, speed_m_s, dt, z0, params.ALT_SLOPE_MIN)
    d0 = wps[1] - wps[0]
    # the flight starts on the lead-in's line at the probe's speed and height (a mission without a takeoff starts
    # in flight at cruise speed): one slot, at least 1 km, settles what is left (eps within 0.2 m of a 4-slot lead,
    # the probe's own 10 Hz sampling noise, at half the cost)
    lead = wps[0] - d0 / np.linalg.norm(d0) * max(speed_m_s * dt, 1000.0)
    allpts = np.vstack([lead, wps])
    lengths = np.linalg.norm(np.diff(allpts, axis=0), axis=1)
    times = np.concatenate([[lengths[0] / speed_m_s], np.full(PROBE_LEGS, dt)])
    wind = np.array([wind_en_m_s[0], wind_en_m_s[1], 0.0])
    w_along = w_cross = None
    if np.any(wind != 0.0):
        # the same air-mass zig-zag, over the ground: each point moved by the wind until its planned time
        t_pts = np.concatenate([[0.0], np.cumsum(times)]) - times[0]
        allpts = allpts + t_pts[:, None] * wind
        wps = allpts[1:]
        d0 = wps[1] - wps[0]
        legs = np.diff(allpts, axis=0)
        lengths = np.linalg.norm(legs, axis=1)
        u = legs[:, :2] / np.maximum(np.linalg.norm(legs[:, :2], axis=1), 1e-9)[:, None]
        w_along = u @ wind[:2]
        w_cross = u[:, 0] * wind[1] - u[:, 1] * wind[0]
    frame = scenario.frame
    u0 = speed_m_s / eas2tas(params, datum + z0, air)
    cmds, _ = leg_speed_commands(params, lengths, times, datum + allpts[:, 2],
                                 start_tas_m_s=settled_tas_m_s(params, u0, datum + z0, air),
                                 max_overcommand_m_s=env.speed_change_m_s, wind_along_m_s=w_along,
                                 wind_cross_m_s=w_cross, air=air,
                                 tas_band_m_s=command_band_m_s(scenario, env))
    back = d0 / np.linalg.norm(d0) * speed_m_s           # one second of the first leg
    mission, p = _probe_mission(frame, params, [lead - 2.0 * back, *allpts], lead - 3.0 * back, datum + z0, u0,
                                commands=[None, None, *cmds])
    track = fly_mission(mission, frame, p, record_every=1, air=air.with_constant_wind(*wind_en_m_s))
    seq_c0 = 3  # items: start wp (0), lead-in wp (1), speed (2), c_0 (3)
    ev = {w.seq: w for w in track.waypoints}
    t0 = ev[seq_c0].arrival_t_s if seq_c0 in ev else None
    if t0 is None:
        return float("inf")
    plan_t = t0 + np.arange(PROBE_LEGS + 1) * dt
    tau = env.timing_margin_s
    fine_t = np.arange(t0 - tau, plan_t[-1] + tau, 0.1)
    fine = np.column_stack([np.interp(fine_t, plan_t, wps[:, i], left=np.nan, right=np.nan) for i in range(3)])
    # outside [t_0, t_K] the plan continues on the first / last leg's line
    before, after = fine_t < plan_t[0], fine_t > plan_t[-1]
    fine[before] = wps[0] + (fine_t[before] - plan_t[0])[:, None] * (wps[1] - wps[0]) / dt
    fine[after] = wps[-1] + (fine_t[after] - plan_t[-1])[:, None] * (wps[-1] - wps[-2]) / dt
    sel = (track.t_s >= t0) & (track.t_s <= plan_t[-1])
    flown = track.pos_local_m[sel]
    ft = track.t_s[sel]
    # every fifth flown sample against the plan's points within +-tau of it (one offset at a time: a long slot's
    # window holds a thousand points)
    flown, ft = flown[::5], ft[::5]
    half = int(round(tau / 0.1))
    centre = np.rint((ft - fine_t[0]) / 0.1).astype(int)
    nearest = np.full(len(ft), np.inf)
    for offset in range(-half, half + 1):
        k = centre + offset
        inside = (k >= 0) & (k < len(fine))
        d = np.linalg.norm(fine[np.clip(k, 0, len(fine) - 1)] - flown, axis=1)
        nearest = np.minimum(nearest, np.where(inside, d, np.inf))
    # a sample whose window holds a NaN is skipped, as max(worst, nan) did one sample at a time
    return float(np.max(nearest, initial=0.0, where=~np.isnan(nearest)))
