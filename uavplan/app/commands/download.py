"""``uavplan download``: an autopilot's mission into a ``.plan`` or ``.waypoints`` file."""

from __future__ import annotations

from mission_io.qgc_plan import write_qgc_plan
from mission_io.vehicle_io import download_to_mission
from mission_io.wpl import write_wpl
from uavplan.app.options import check_output_file
from uavplan.app.vehicle_link import open_link
from uavplan.output import dump_json, write_file_atomically


def run(args) -> int:
    check_output_file(args.output, args.force)
    fmt = args.format or ("plan" if args.output.suffix.lower() == ".plan" else "wpl")
    link, settings, wait_s = open_link(args)
    try:
        mission, info = download_to_mission(link, settings=settings, wait_s=wait_s, target_system=args.target_system,
                                            target_component=args.target_component)
    finally:
        link.close()
    text = write_qgc_plan(mission) if fmt == "plan" else write_wpl(mission)
    write_file_atomically(args.output, text, force=args.force)
    info["output"] = str(args.output)
    if args.json:
        print(dump_json(info), file=args.stdout)
    else:
        print(f"downloaded {info['items']} items from system {info['target']['system']} ({info['target']['flavour']}) "
              f"into {args.output} ({fmt})")
    return 0
