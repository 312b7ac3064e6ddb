"""``uavplan fly DIR/campaign.json``: a campaign flown, every sortie by its own ``uavplan fly`` on its vehicle at the
launch campaign.json gives it (its UTC, the vehicle's clock), the handovers reported as the reliefs reach their
station.

Vehicle k (1-based ``vehicle`` of campaign.json) is on the k-th URL of ``--connect URL1,URL2,...``, or on
``--connect``'s port + k - 1 (as ``sim-vehicle --count`` serves a fleet).  A vehicle's sorties are flown in turn:
all but its last followed until it disarms (landed: the campaign's ``[launch] recovery = "land"``), then the next
uploaded on the ground and armed at its launch.  Each sortie's output is ``OUT/sortie_NN/`` (fly.csv, fly.json, ...),
the whole in ``OUT/campaign_fly.json``.

With ``--ais SOURCE`` (and ``--mmsi``, ``--replan``) every sortie follows the live ship as a single ``fly --ais``
does, the source heard once for the whole campaign and relayed to each sortie in flight
(:mod:`uavplan.app.campaign_live`).  With ``--shared-link`` every vehicle is on the one ``--connect udpin:HOST:PORT``,
told apart by system id and routed to the sortie that flies it (:class:`mission_io.router.FleetRouter`).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

from mission_io.router import FleetRouter
from uavplan.app.campaign_check import read_campaign
from uavplan.app.campaign_live import ais_for_sorties, left_service, service_gaps, utc_of
from uavplan.app.options import fleet_url
from uavplan.errors import InputError
from uavplan.output import check_output_dir, dump_json, staged_output
from uavplan.voyage.tracks import datetime_text

__all__ = ["fly_campaign", "vehicle_urls"]

PASSED_FLAGS = ("arm", "on_time", "bingo_rtl", "force", "replan")
PASSED_VALUES = ("link_lost", "max_time", "arm_timeout", "params", "timeout", "retries", "wait", "mmsi")


def vehicle_urls(connect: str, vehicles: int) -> list[str]:
    """One URL per vehicle: a comma-separated list (one each), or one URL whose port counts up."""
    urls = [u.strip() for u in connect.split(",") if u.strip()]
    if len(urls) > 1:
        if len(urls) != vehicles:
            raise InputError(f"--connect: {len(urls)} URLs for a campaign of {vehicles} vehicles; give one each, "
                             "or one URL whose port counts up (vehicle k on its port + k - 1)")
        return urls
    return [fleet_url(urls[0], k) for k in range(vehicles)]


def _command(args, s: dict, root: Path, url: str, out: Path, last: bool, ais: str | None = None) -> list[str]:
    d = root / s["dir"]
    cmd = [sys.executable, "-m", "uavplan", "fly", str(d / "mission.plan"), "--scenario", str(d / "result.json"),
           "--connect", url, "--launch-utc", s["launch_utc"], "--until", "service" if last else "disarm",
           "--out", str(out / s["dir"])]
    for flag in PASSED_FLAGS:
        if getattr(args, flag, False):
            cmd.append("--" + flag.replace("_", "-"))
    for name in PASSED_VALUES:
        value = getattr(args, name, None)
        if value is not None:
            cmd += ["--" + name.replace("_", "-"), str(value)]
    for p in getattr(args, "param", []) or []:
        cmd += ["--param", p]
    if ais:
        cmd += ["--ais", ais]
    return cmd


def _check_flyable(doc: dict, root: Path) -> dict[int, list[dict]]:
    lanes: dict[int, list[dict]] = {}
    for s in doc["sorties"]:
        if not s.get("launch_utc"):
            raise InputError("fly campaign.json: the campaign has no UTC ([time] start_utc): its sorties cannot be "
                             "armed at their planned launches")
        lanes.setdefault(s["vehicle"], []).append(s)
    for v, sorties in lanes.items():
        if len(sorties) > 1:
            result = json.loads((root / sorties[0]["dir"] / "result.json").read_text(encoding="utf-8"))
            if result["scenario"].get("launch", {}).get("recovery") != "land":
                raise InputError(f"fly campaign.json: vehicle {v} flies sorties "
                                 f"{', '.join(str(s['sortie']) for s in sorties)}, and an RTL recovery circles home "
                                 'without landing: plan the campaign with [launch] recovery = "land"')
    return lanes


def fly_campaign(args) -> int:
    path = args.mission
    doc = read_campaign(path, "fly")
    root = path.parent
    lanes = _check_flyable(doc, root)
    urls = vehicle_urls(args.connect, doc["vehicles_used"]) if not getattr(args, "shared_link", False) else []
    check_output_dir(args.out, force=args.force)
    codes: dict[int, int] = {}
    left: dict[int, tuple[float, str]] = {}
    handovers = {h["to_sortie"]: h for h in doc["handovers"]}
    lock = threading.Lock()

    def say(text: str) -> None:
        with lock:
            print(text, flush=True)

    if getattr(args, "replan", False) and not getattr(args, "ais", None):
        raise InputError("fly campaign.json --replan: re-planning follows the live ship; give --ais SOURCE")
    relay, ais_file = ais_for_sorties(getattr(args, "ais", None))
    router = FleetRouter(args.connect) if getattr(args, "shared_link", False) else None
    with staged_output(args.out, force=args.force, command="fly", inputs=[path]) as stage:
        def lane(v: int) -> None:
            sorties = lanes[v]
            for k, s in enumerate(sorties):
                ais = relay.subscribe() if relay is not None else ais_file
                url = router.endpoint(int(s["system_id"])) if router is not None else urls[v - 1]
                cmd = _command(args, s, root, url, stage, last=k == len(sorties) - 1, ais=ais)
                if router is not None:
                    cmd += ["--target-system", str(s["system_id"])]
                say(f"[sortie {s['sortie']:02d}] vehicle {v} (system id {s['system_id']}) on "
                    f"{args.connect + ' (shared)' if router is not None else url}, launch {s['launch_utc']}")
                proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                assert proc.stdout is not None      # (a pipe)
                for line in proc.stdout:
                    say(f"[sortie {s['sortie']:02d}] {line.rstrip()}")
                    h = handovers.get(s["sortie"])
                    told = _handover_line(h, line) if h is not None else None
                    if told is not None:
                        say(told)
                    gone = left_service(line)
                    if gone is not None and s["sortie"] not in left \
                            and gone[0] < utc_of(s["off_station_utc"]) - 1.0:
                        left[s["sortie"]] = gone
                        say(_gap_line(doc, s, gone[0], gone[1]))
                codes[s["sortie"]] = proc.wait()
                if codes[s["sortie"]] != 0 and not (stage / s["dir"] / "fly.json").is_file():
                    say(_gap_line(doc, s, utc_of(s["serve_from_utc"]), f"fly exited {codes[s['sortie']]}"))
                if relay is not None and ais is not None:
                    relay.unsubscribe(ais)
                if router is not None:
                    router.release(int(s["system_id"]))

        threads = [threading.Thread(target=lane, args=(v,)) for v in lanes]
        for t in threads:
            t.start()
        try:
            for t in threads:
                t.join()
        finally:
            if relay is not None:
                relay.close()
            if router is not None:
                router.close()
        report = _report(doc, stage, codes, left)
        if relay is not None:
            report["ais"] = {"source": args.ais, "lines_relayed": relay.lines, "notes": relay.notes}
        (stage / "campaign_fly.json").write_text(dump_json(report, indent=1) + "\n", encoding="utf-8")
    say(f"uavplan fly {path}: {report['verdict']}" + (": " + "; ".join(report["reasons"]) if report["reasons"] else ""))
    return 0 if report["verdict"] == "PASS" else max(3, max(codes.values(), default=3))


ARRIVAL = re.compile(r"\(timed waypoint 1/\d+\): ([\d.]+) s (late|early)")


def _handover_line(h: dict, line: str) -> str | None:
    m = ARRIVAL.search(line)
    if m is None:
        return None
    err = float(m.group(1)) * (1.0 if m.group(2) == "late" else -1.0)
    before = h["relief_on_station_s"] - err
    state = "on station" if before > 0 else "LATE"
    return (f"handover to sortie {h['to_sortie']:02d} at {h['at_utc']}: the relief is {state}, "
            f"{abs(before):.1f} s {'before' if before > 0 else 'after'} it takes over")


def _gap_line(doc: dict, s: dict, from_utc: float, why: str) -> str:
    """Said live: from when the ship is unserved, why, and until which sortie takes over (as planned)."""
    from_utc = max(from_utc, utc_of(s["serve_from_utc"]))          # (it may leave before its service begins)
    nxt = next((o for o in doc["sorties"] if o is not s and utc_of(o["serve_from_utc"]) > from_utc - 1.0), None)
    until = (f"until sortie {nxt['sortie']:02d} takes over at {nxt['serve_from_utc']} (as planned)" if nxt else
             "to the end of the window")
    return (f"GAP: sortie {s['sortie']:02d} (vehicle {s['vehicle']}) stopped serving at "
            f"{datetime_text(from_utc, millis=True)}: {why}; the ship is unserved {until}")


def _report(doc: dict, stage: Path, codes: dict[int, int], left: dict[int, tuple[float, str]]) -> dict[str, Any]:
    sorties, reasons = [], []
    flights: dict[int, dict] = {}
    for s in doc["sorties"]:
        fly_json = stage / s["dir"] / "fly.json"
        flown = json.loads(fly_json.read_text(encoding="utf-8")) if fly_json.is_file() else {}
        flights[s["sortie"]] = flown
        timed = flown.get("waypoints", [])
        sorties.append({"sortie": s["sortie"], "vehicle": s["vehicle"], "system_id": flown.get("system_id"),
                        "exit_code": codes.get(s["sortie"]), "reached": flown.get("reached"),
                        "timed_waypoints": flown.get("timed_waypoints"),
                        "max_abs_error_from_4th_s": flown.get("max_abs_error_from_4th_s"),
                        "first_waypoint_error_s": timed[0]["error_s"] if timed else None})
        if codes.get(s["sortie"]) != 0:
            reasons.append(f"sortie {s['sortie']}: fly exited {codes.get(s['sortie'])}")
    handovers = []
    for h in doc["handovers"]:
        err = sorties[h["to_sortie"] - 1]["first_waypoint_error_s"]
        ok = err is not None and err < h["relief_on_station_s"]
        handovers.append({**h, "relief_error_s": err, "relief_on_station_before": ok})
        if not ok:
            reasons.append(f"handover to sortie {h['to_sortie']}: the relief was not on station before it")
    gaps = service_gaps(doc, flights, left, codes)
    reasons += [f"the ship was unserved from {g['from_utc']} to {g['to_utc']} ({g['s']:g} s): {g['why']}" for g in gaps]
    return {"schema": "uavplan.campaign_fly/1", "verdict": "FAIL" if reasons else "PASS", "reasons": reasons,
            "sorties": sorties, "handovers": handovers, "gaps": gaps,
            "left_service": {str(k): {"utc": datetime_text(v[0], millis=True), "why": v[1]} for k, v in left.items()}}
