"""``uavplan check DIR/campaign.json``: every sortie of a campaign flown again in the simulator (the options of
``check``: ``--wind``, ``--wind-error``, ``--launch-late`` ...) and the handovers judged: PASS when every sortie
PASSes its check and each relief reaches its first service waypoint before the handover instant."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mission_io.schedule import read_schedule
from mission_io.vehicle_io import read_mission_file
from sim.check import run_check
from uavplan.app.options import check_options, scenario_or_result, vehicle_params
from uavplan.app.pipeline import write_check_outputs
from uavplan.errors import InputError
from uavplan.output import check_output_dir, dump_json, staged_output

__all__ = ["check_campaign", "campaign_check_document", "read_campaign"]


def read_campaign(path, where: str = "check") -> dict:
    """A campaign.json, or an error naming ``where`` it was given.  Every sortie's ``dir`` must be a folder inside
    the campaign's own (a campaign handed over by someone else reaches nothing outside it: no absolute path, no
    ``..`` out of it, no symbolic link pointing out)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{where} {path}: file not found" if not path.exists() else
                         f"{where} {path}: not a file; give the campaign's campaign.json")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{where} {path}: not a campaign.json ({type(exc).__name__}: {exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != "uavplan.campaign/1":
        raise InputError(f"{where} {path}: not a campaign.json (schema uavplan.campaign/1); a mission is a .plan or "
                         ".waypoints file")
    sorties = doc.get("sorties")
    if not isinstance(sorties, list) or not all(isinstance(x, dict) for x in sorties):
        raise InputError(f"{where} {path}: its sorties are missing or not a list of sorties; plan it again with "
                         "uavplan campaign")
    root = path.parent.resolve()
    for k, s in enumerate(sorties):
        d = s.get("dir")
        if not isinstance(d, str) or not d.strip() or Path(d).is_absolute() or \
                not (root / d).resolve().is_relative_to(root) or (root / d).resolve() == root:
            raise InputError(f"{where} {path}: sortie {k + 1}'s dir {d!r} is not a folder inside the campaign's "
                             f"folder {root}; a campaign.json names its sorties' folders beside it (sortie_01, ...)")
    return doc


def campaign_check_document(doc: dict, checks: list[dict]) -> dict[str, Any]:
    """The campaign's verdict from its sorties' check documents (in the sorties' order)."""
    sorties, reasons = [], []
    for s, chk in zip(doc["sorties"], checks):
        timed = [w for w in chk["waypoints"] if w["planned_t_s"] is not None and w["planned_t_s"] >= 0]
        first_error_s = timed[0]["error_s"] if timed else None
        sorties.append({"sortie": s["sortie"], "dir": s["dir"], "verdict": chk["verdict"],
                        "min_rate_flown_bps_hz": chk["min_rate_flown_bps_hz"],
                        "guarantee_min_rate_bps_hz": chk["guarantee"]["min_rate_bps_hz"],
                        "first_waypoint_error_s": first_error_s, "reasons": chk["reasons"]})
        if chk["verdict"] != "PASS":
            reasons.append(f"sortie {s['sortie']}: {'; '.join(chk['reasons'])}")
    handovers = []
    for h in doc["handovers"]:
        relief = sorties[h["to_sortie"] - 1]
        err = relief["first_waypoint_error_s"]
        ok = err is not None and err < h["relief_on_station_s"]
        handovers.append({**h, "relief_late_s": err, "relief_on_station_before": ok})
        if not ok:
            reasons.append(f"handover to sortie {h['to_sortie']}: the relief reached its station "
                           f"{'never' if err is None else f'{err:+.1f} s off plan'}, "
                           f"not {h['relief_on_station_s']:g} s before the handover")
    flown = [s["min_rate_flown_bps_hz"] for s in sorties]
    return {"schema": "uavplan.campaign_check/1", "verdict": "FAIL" if reasons else "PASS", "reasons": reasons,
            "min_rate_flown_bps_hz": None if None in flown else min(flown),
            "min_rate_guaranteed_bps_hz": doc["min_rate_bps_hz"], "sorties": sorties, "handovers": handovers}


def check_campaign(args) -> int:
    path = args.mission
    doc = read_campaign(path)
    for option in ("flown", "scenario", "power_schedule"):
        if getattr(args, option, None) is not None:
            raise InputError(f"check {path}: --{option.replace('_', '-')} is for one mission; a campaign's sorties are "
                             "read from their folders")
    check_output_dir(args.out, force=args.force)
    root = path.parent
    checks = []
    with staged_output(args.out, force=args.force, command="check", inputs=[path]) as stage:
        for s in doc["sorties"]:
            d = root / s["dir"]
            scenario = scenario_or_result(d / "result.json")
            result = run_check(read_mission_file(d / "mission.plan"), scenario, vehicle_params(scenario, args),
                               schedule=read_schedule(d / "power_schedule.csv"),
                               options=check_options(scenario, args))
            (stage / s["dir"]).mkdir()
            write_check_outputs(stage / s["dir"], result, scenario)
            checks.append(result.doc)
            print(f"  sortie {s['sortie']:2d}: {result.doc['verdict']}, rate flown "
                  f"{result.doc['min_rate_flown_bps_hz']} bit/s/Hz "
                  f"(guarantee {result.doc['guarantee']['min_rate_bps_hz']})")
        report = campaign_check_document(doc, checks)
        (stage / "campaign_check.json").write_text(dump_json(report, indent=1) + "\n", encoding="utf-8")
    print(f"uavplan check {path}: {report['verdict']}" + (": " + "; ".join(report["reasons"]) if report["reasons"]
                                                          else ""))
    print(f"  wrote {args.out / 'campaign_check.json'} and each sortie's check in {args.out}/sortie_NN/")
    return 0 if report["verdict"] == "PASS" else 3
