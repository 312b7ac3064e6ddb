"""``uavplan upload``: a mission onto an autopilot, verified by read-back."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from mission_io.airspace import fence_breaches
from mission_io.link import Target
from mission_io.router import FleetRouter
from mission_io.vehicle_io import check_uploadable, read_mission_file, upload_and_verify
from mission_io.vehicle_params import read_vehicle_params
from uavplan.app.campaign_check import read_campaign
from uavplan.app.campaign_fly import vehicle_urls
from uavplan.app.options import planned_params
from uavplan.app.vehicle_link import open_link, vehicle_check
from uavplan.errors import InputError, MissionValidationError
from uavplan.output import dump_json


def run(args) -> int:
    if Path(args.mission).name.endswith("campaign.json"):
        return upload_campaign(args)
    if args.sortie is not None:
        raise InputError(f"--sortie {args.sortie}: for a campaign.json; {args.mission} is one mission")
    if args.shared_link:
        raise InputError(f"--shared-link: for a campaign.json; one mission on a link several vehicles share takes "
                         f"--target-system ID ({args.mission} is one mission)")
    report = upload_one(args)
    if args.json:
        print(dump_json(report), file=args.stdout)
    else:
        print(_uploaded_text(report))
    _warn_fence(report)
    return 0


def upload_campaign(args) -> int:
    """``upload DIR/campaign.json``: each vehicle's next sortie (its first; ``--sortie N``: that one, to its vehicle)
    onto the vehicle, addressed by its system id on its link (``--connect URL1,URL2,…``, or one URL whose port
    counts up), each verified by read-back before the next; a vehicle that fails stops the rest (those before it
    are said uploaded)."""
    path = Path(args.mission)
    doc = read_campaign(path, "upload")
    router = FleetRouter(args.connect) if args.shared_link else None    # every vehicle on one port, by system id
    urls = vehicle_urls(args.connect, doc["vehicles_used"]) if router is None else []
    firsts: dict[int, dict] = {}
    for s in doc["sorties"]:
        firsts.setdefault(s["vehicle"], s)
    if args.sortie is not None:
        chosen = [s for s in doc["sorties"] if s["sortie"] == args.sortie]
        if not chosen:
            raise InputError(f"--sortie {args.sortie}: the campaign has sorties 1..{len(doc['sorties'])}")
    else:
        chosen = [firsts[v] for v in sorted(firsts)]
    reports = []
    try:
        for s in chosen:
            reports.append(_upload_sortie(args, path, s, urls, router))
    finally:
        if router is not None:
            router.close()
    if args.json:
        print(dump_json({"campaign": str(path), "uploads": reports}), file=args.stdout)
    return 0


def _upload_sortie(args, path: Path, s: dict, urls: list[str], router) -> dict:
    url = router.endpoint(int(s["system_id"])) if router is not None else urls[s["vehicle"] - 1]
    one = argparse.Namespace(**{**vars(args), "mission": path.parent / s["dir"] / "mission.plan",
                                "scenario": None, "connect": url, "target_system": s["system_id"]})
    try:
        report = upload_one(one)
    finally:
        if router is not None:
            router.release(int(s["system_id"]))
    report["sortie"], report["vehicle"] = s["sortie"], s["vehicle"]
    if not args.json:
        shown = f"{args.connect} (shared)" if router is not None else url
        print(f"sortie {s['sortie']:02d} -> vehicle {s['vehicle']} on {shown}: {_uploaded_text(report)}", flush=True)
    _warn_fence(report)
    return report


def upload_one(args) -> dict:
    """Upload ``args.mission`` on ``args.connect`` (fence and rally with it), verified by read-back; the report."""
    mission = read_mission_file(args.mission)
    check_uploadable(mission, str(args.mission))
    refuse_fence_breach(mission, args.mission, force=args.force)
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
        if "fence" in report:
            report["fence"]["fence_enable"] = fence_enabled(link, report, settings)
    finally:
        bar.close()
        link.close()
    return report


def _uploaded_text(report: dict) -> str:
    t = report["target"]
    text = (f"uploaded {report['items']} items to system {t['system']}/{t['component']} ({t['flavour']}) in "
            f"{report['upload_s']:.2f} s ({report['items_per_s']} items/s, {report['resends']} resends, "
            f"{report['restarts']} restarts); "
            + ("the vehicle's final ACK was lost; " if report["final_ack_lost"] else "acknowledged and ")
            + f"verified by read-back (items {report['compared_from_seq']}..{report['items'] - 1})")
    for key, what in (("fence", "fence items (mission type 1)"), ("rally", "rally points (mission type 2)")):
        if key in report:
            text += f"\n  and {report[key]['items']} {what}, verified by read-back"
    return text


def _warn_fence(report: dict) -> None:
    fence = report.get("fence")
    if fence is not None and fence.get("fence_enable") == 0:
        print("warning: the plan relies on its fence, but the vehicle's FENCE_ENABLE is 0: ArduPilot stores the fence "
              "and does not enforce it; set FENCE_ENABLE = 1 (uavplan leaves it to you)", file=sys.stderr)


def fence_enabled(link, report: dict, settings) -> float | None:
    """The vehicle's FENCE_ENABLE after a fence upload (None: not read)."""
    t = report["target"]
    target = Target(t["system"], t["component"], t["autopilot"], t["vehicle_type"])
    reading = read_vehicle_params(link, target, (), optional=("FENCE_ENABLE",), list_for_optional=False,
                                  settings=settings)
    value = reading.values.get("FENCE_ENABLE") if reading.answered else None
    return None if value is None else float(value)


def refuse_fence_breach(mission, source, *, force: bool) -> None:
    """A mission whose own legs cross its fence would breach it on a vehicle enforcing it: refused (``--force``:
    warned), before anything is sent."""
    breaches = fence_breaches(mission)
    if not breaches:
        return
    more = f" (and {len(breaches) - 1} more)" if len(breaches) > 1 else ""
    if not force:
        raise MissionValidationError(f"{source}: the mission would breach its own fence: {breaches[0]}{more}; plan it "
                                     "with the [airspace] (uavplan plan keeps it clear), or --force to upload anyway")
    print(f"warning (--force): {source}: the mission would breach its own fence: {breaches[0]}{more}", file=sys.stderr)
