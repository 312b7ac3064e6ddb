"""``uavplan sim-vehicle``: the simulator served as an ArduPlane-like MAVLink vehicle."""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable

from sim.vehicle import SITL_HOME, SimVehicle
from uavplan.app.campaign_check import read_campaign
from uavplan.app.options import fleet_url, parse_home, scenario_or_result, vehicle_params, wind
from uavplan.errors import InputError
from uavplan.fleet.sortie import launch_sites_m
from uavplan.model.vehicle import AutopilotParams, load_param_file, parse_param_overrides
from uavplan.model.weather import STILL_AIR


def _campaign_fleet(path: Path, args):
    """``--scenario DIR/campaign.json``: the campaign's scenario (its first sortie's), and each of its vehicles'
    home (the launch site it is based at), system id and parameters (its type's: its first sortie's)."""
    doc = read_campaign(path, "--scenario")
    sc = scenario_or_result(path.parent / doc["sorties"][0]["dir"] / "result.json")
    sites = {s["site"]: (s["lat_deg"], s["lon_deg"], s["alt_amsl_m"]) for s in doc["fleet"].get("sites", [])}
    default = tuple(float(v) for v in sc.frame.local_to_geodetic(*launch_sites_m(sc)[0]))
    fleet = {}
    for s in doc["sorties"]:
        if s["vehicle"] not in fleet:
            own = scenario_or_result(path.parent / s["dir"] / "result.json")
            fleet[s["vehicle"]] = (sites.get(s.get("site", 1), default), s["system_id"], vehicle_params(own, args))
    return sc, [fleet[v] for v in sorted(fleet)]


def run(args) -> int:
    home = SITL_HOME
    air = STILL_AIR
    fleet = None
    if args.scenario is not None and Path(args.scenario).name.endswith("campaign.json"):
        sc, fleet = _campaign_fleet(Path(args.scenario), args)
        params = vehicle_params(sc, args)
        home = fleet[0][0]
        air = sc.weather.air()
    elif args.scenario is not None:
        sc = scenario_or_result(args.scenario)
        params = vehicle_params(sc, args)
        lat, lon, alt = sc.frame.local_to_geodetic(*sc.launch_site_m)
        home = (float(lat), float(lon), float(alt))
        air = sc.weather.air()          # the scenario's weather is the true air, unless --wind
    else:
        merged = {**(load_param_file(args.params) if args.params else {}), **parse_param_overrides(args.param)}
        params = replace(AutopilotParams(), **merged) if merged else AutopilotParams()
    if args.home:
        home = parse_home(args.home)
    heading = args.launch_heading if args.launch_heading is not None else 0.0
    say: Callable[[str], None] = ((lambda text: None) if args.quiet
                                  else (lambda text: print(f"sim-vehicle: {text}", flush=True)))
    air = air.with_wind_error(*(wind(args, "wind_error") or (0.0, 0.0)))
    count = int(getattr(args, "count", 1))
    if fleet is not None and count == 1:
        count = len(fleet)                # the campaign's vehicles, each at its site with its system id
    urls = [fleet_url(args.connect, k) for k in range(count)]
    if args.system_id + count - 1 > 255:
        raise InputError(f"--count {count}: with --system-id {args.system_id} the last system id passes 255")
    pace = f"at most x{args.speedup:g}, in lock-step with the ground station" if args.lockstep else f"x{args.speedup:g}"
    vehicles = []
    for k, url in enumerate(urls):
        system_id = args.system_id + k
        own = params
        if fleet is not None and k < len(fleet):
            home = fleet[k][0] if not args.home else home
            system_id, own = (fleet[k][1] if args.system_id == 1 else system_id), fleet[k][2]
        tell = say if count == 1 else (lambda text, system_id=system_id: say(f"[{system_id}] {text}"))
        vehicle = SimVehicle(url, own, home=home, speedup=args.speedup, wind_en_m_s=wind(args), air=air,
                             launch_heading_deg=heading, system_id=system_id, telemetry_hz=args.telemetry_hz, log=tell,
                             lockstep=args.lockstep, lockstep_patience_s=args.lockstep_patience,
                             battery_drain=args.battery_drain)
        vehicle.core.prearm_failure = getattr(args, "prearm_fail", None)
        vehicles.append(vehicle)
        say(f"ArduPlane-like vehicle {system_id} on {vehicle.endpoint.url}, home {home[0]:.6f},{home[1]:.6f} "
            f"{home[2]:.1f} m AMSL, {pace}; battery {own.BATT_CAPACITY:.0f} mAh"
            + (f" draining x{args.battery_drain:g} the model's current" if args.battery_drain != 1.0 else "")
            + ("; Ctrl-C stops" if k == count - 1 else ""))
    if not args.quiet:
        def status() -> None:
            while not vehicles[0]._stop:
                time.sleep(5.0)
                for v in vehicles:
                    print(f"sim-vehicle: {'' if count == 1 else f'[{v.mav.srcSystem}] '}{v.state_text()}", flush=True)

        threading.Thread(target=status, daemon=True).start()
    threads = [threading.Thread(target=v.run, kwargs={"duration_s": args.duration}, daemon=True) for v in vehicles[1:]]
    for t in threads:
        t.start()
    try:
        vehicles[0].run(duration_s=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        for v in vehicles:
            v.stop()
        for t in threads:
            t.join(5.0)
    return 0
