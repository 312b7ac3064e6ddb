"""``uavplan sim-vehicle``: the simulator served as an ArduPlane-like MAVLink vehicle."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

from sim.vehicle import SITL_HOME, SimVehicle
from uavplan.app.options import parse_home, scenario_or_result, vehicle_params, wind
from uavplan.model.vehicle import AutopilotParams, load_param_file, parse_param_overrides
from uavplan.model.weather import STILL_AIR


def run(args) -> int:
    home = SITL_HOME
    air = STILL_AIR
    if args.scenario is not None:
        sc = scenario_or_result(args.scenario)
        params = vehicle_params(sc, args)
        home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
        air = sc.weather.air()          # the scenario's weather is the true air, unless --wind
    else:
        merged = {**(load_param_file(args.params) if args.params else {}), **parse_param_overrides(args.param)}
        params = replace(AutopilotParams(), **merged) if merged else AutopilotParams()
    if args.home:
        home = parse_home(args.home)
    heading = args.launch_heading if args.launch_heading is not None else 0.0
    say = (lambda text: None) if args.quiet else (lambda text: print(f"sim-vehicle: {text}", flush=True))
    air = air.with_wind_error(*(wind(args, "wind_error") or (0.0, 0.0)))
    vehicle = SimVehicle(args.connect, params, home=home, speedup=args.speedup, wind_en_m_s=wind(args), air=air,
                         launch_heading_deg=heading, system_id=args.system_id, telemetry_hz=args.telemetry_hz, log=say,
                         lockstep=args.lockstep, battery_drain=args.battery_drain)
    pace = f"at most x{args.speedup:g}, in lock-step with the ground station" if args.lockstep else f"x{args.speedup:g}"
    say(f"ArduPlane-like vehicle {args.system_id} on {vehicle.endpoint.url}, home {home[0]:.6f},{home[1]:.6f} "
        f"{home[2]:.1f} m AMSL, {pace}; battery {params.BATT_CAPACITY:.0f} mAh"
        + (f" draining x{args.battery_drain:g} the model's current" if args.battery_drain != 1.0 else "")
        + "; Ctrl-C stops")

    if not args.quiet:
        def status() -> None:
            while not vehicle._stop:
                time.sleep(5.0)
                print(f"sim-vehicle: {vehicle.state_text()}", flush=True)

        threading.Thread(target=status, daemon=True).start()
    try:
        vehicle.run(duration_s=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        vehicle.stop()
    return 0
