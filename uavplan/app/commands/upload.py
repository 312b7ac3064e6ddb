"""``uavplan upload``: a mission onto an autopilot, verified by read-back."""

from __future__ import annotations

import sys

from tqdm import tqdm

from mission_io.vehicle_io import check_uploadable, read_mission_file, upload_and_verify
from uavplan.app.options import open_link, planned_params, vehicle_check
from uavplan.output import dump_json


def run(args) -> int:
    mission = read_mission_file(args.mission)
    check_uploadable(mission, str(args.mission))
    link, settings, wait_s = open_link(args)
    bar = tqdm(desc="upload", unit=" item", file=sys.stderr, disable=True if args.json else None, leave=False)

    def set_total(n: int) -> None:
        bar.total = n
        bar.refresh()

    try:
        fit = vehicle_check(args, link, wait_s, mission, planned_params(args))
        report = upload_and_verify(mission, link, settings=settings, wait_s=wait_s, target_system=args.target_system,
                                   target_component=args.target_component, progress=bar.update, on_total=set_total)
        report["vehicle_check"] = fit
    finally:
        bar.close()
        link.close()
    if args.json:
        print(dump_json(report), file=args.stdout)
    else:
        t = report["target"]
        print(f"uploaded {report['items']} items to system {t['system']}/{t['component']} ({t['flavour']}) in "
              f"{report['upload_s']:.2f} s ({report['items_per_s']} items/s, {report['resends']} resends, "
              f"{report['restarts']} restarts); "
              + ("the vehicle's final ACK was lost; " if report["final_ack_lost"] else "acknowledged and ")
              + f"verified by read-back (items {report['compared_from_seq']}..{report['items'] - 1})")
    return 0
