"""``uavplan wind``: the vehicle's own wind estimate (ArduPilot's WIND message), to plan with or to compare."""

from __future__ import annotations

from mission_io.vehicle_wind import describe, read_vehicle_wind
from uavplan.app.vehicle_link import open_link
from uavplan.output import dump_json


def run(args) -> int:
    link, _, wait_s = open_link(args)
    try:
        target = link.wait_autopilot(timeout_s=wait_s, target_system=args.target_system,
                                     target_component=args.target_component)
        wind = read_vehicle_wind(link, target, duration_s=args.duration)
    finally:
        link.close()
    if args.json:
        print(dump_json(wind), file=args.stdout)
    else:
        print(f"system {target.system}: {describe(wind)}")
    return 0
