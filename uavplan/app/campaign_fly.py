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

A sortie that fails (its vehicle home early, or not armed) leaves a gap, said at once; with ``--spares N`` a spare
vehicle (after the campaign's own) flies the rest of that sortie's window, else the next sortie is launched early
when its vehicle waits on the ground for it (:func:`uavplan.app.campaign_live.plan_rest`, ``plan_early``).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mission_io.router import FleetRouter
from uavplan.app.campaign_check import read_campaign
from uavplan.app.campaign_live import (
    EARLY_SETUP_S,
    ais_for_sorties,
    did_not_arm,
    left_service,
    plan_early,
    plan_rest,
    service_gaps,
    utc_of,
)
from uavplan.app.options import fleet_url
from uavplan.errors import InputError
from uavplan.output import check_output_dir, dump_json, staged_output
from uavplan.voyage.tracks import datetime_text

__all__ = ["fly_campaign", "vehicle_urls"]

PASSED_FLAGS = ("arm", "on_time", "bingo_rtl", "force", "replan")
PASSED_VALUES = ("link_lost", "max_time", "arm_timeout", "params", "timeout", "retries", "wait", "mmsi")


def vehicle_urls(connect: str, vehicles: int, spares: int = 0) -> list[str]:
    """One URL per vehicle (its spares after them): a comma-separated list (one each), or one URL whose port counts
    up."""
    urls = [u.strip() for u in connect.split(",") if u.strip()]
    vehicles += spares
    if len(urls) > 1:
        if len(urls) != vehicles:
            raise InputError(f"--connect: {len(urls)} URLs for a campaign of {vehicles} vehicles"
                             f"{f' (with {spares} spare(s))' if spares else ''}; give one each, or one URL whose "
                             "port counts up (vehicle k on its port + k - 1)")
        return urls
    return [fleet_url(urls[0], k) for k in range(vehicles)]


def _command(args, s: dict, root: Path, url: str, out: Path, last: bool, ais: str | None = None) -> list[str]:
    d = Path(s["plan_dir"]) if s.get("plan_dir") else root / s["dir"]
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
    lanes = _check_flyable(doc, path.parent)
    spares = int(getattr(args, "spares", 0) or 0)
    urls = vehicle_urls(args.connect, doc["vehicles_used"], spares) if not getattr(args, "shared_link", False) else []
    check_output_dir(args.out, force=args.force)
    if getattr(args, "replan", False) and not getattr(args, "ais", None):
        raise InputError("fly campaign.json --replan: re-planning follows the live ship; give --ais SOURCE")
    relay, ais_file = ais_for_sorties(getattr(args, "ais", None))
    router = FleetRouter(args.connect) if getattr(args, "shared_link", False) else None
    with staged_output(args.out, force=args.force, command="fly", inputs=[path]) as stage:
        flight = _Flight(args, doc, path.parent, stage, urls, relay, ais_file, router)
        flight.spares = _spares(doc, spares)
        for v in lanes:
            flight.start(flight.lane, v, lanes[v])
        try:
            flight.join()
        finally:
            if relay is not None:
                relay.close()
            if router is not None:
                router.close()
        report = _report(doc, stage, flight.codes, flight.left)
        report["early_reliefs"] = flight.reliefs
        if flight.spares:
            report["spares"] = flight.spares
        if relay is not None:
            report["ais"] = {"source": args.ais, "lines_relayed": relay.lines, "notes": relay.notes}
        (stage / "campaign_fly.json").write_text(dump_json(report, indent=1) + "\n", encoding="utf-8")
    flight.say(f"uavplan fly {path}: {report['verdict']}" + (": " + "; ".join(report["reasons"])
                                                             if report["reasons"] else ""))
    return 0 if report["verdict"] == "PASS" else max(3, max(flight.codes.values(), default=3))


def _spares(doc: dict, count: int) -> list[dict]:
    """The campaign's spare vehicles: numbered after its own, their system ids after the fleet's highest."""
    top = max(int(s["system_id"]) for s in doc["sorties"])
    return [{"vehicle": doc["vehicles_used"] + 1 + j, "system_id": top + 1 + j, "flew": None} for j in range(count)]


LAUNCHED = "on the plan's clock; service starts"
"""fly's line once its vehicle armed (the launch)."""


@dataclass
class _Pending:
    """A sortie being launched early: its lane waits for the re-plan (``sortie``: the early one, or the planned one
    when it could not be)."""

    sortie: dict
    done: threading.Event = field(default_factory=threading.Event)


class _Flight:
    """The campaign in the air: a lane per vehicle flying its sorties in turn; a sortie that leaves its service
    early said as a gap, and the next sortie launched early to close it when its vehicle is on the ground waiting."""

    def __init__(self, args, doc: dict, root: Path, stage: Path, urls: list[str], relay, ais_file, router) -> None:
        self.args, self.doc, self.root, self.stage, self.urls = args, doc, root, stage, urls
        self.relay, self.ais_file, self.router = relay, ais_file, router
        self.codes: dict[int, int] = {}
        self.left: dict[int, tuple[float, str]] = {}
        self.handovers = {h["to_sortie"]: h for h in doc["handovers"]}
        self.waiting: dict[int, tuple[subprocess.Popen, dict]] = {}     # vehicle -> its fly waiting to arm
        self.pending: dict[int, _Pending] = {}
        self.reliefs: list[dict] = []
        self.spares: list[dict] = []
        self.lock = threading.Lock()
        self.threads: list[threading.Thread] = []       # every lane and relief, joined at the end

    def start(self, target, *args) -> None:
        t = threading.Thread(target=target, args=args)
        with self.lock:
            self.threads.append(t)
        t.start()

    def join(self) -> None:
        """Until every lane has flown and every relief decided (a relief may start a spare's lane)."""
        while True:
            with self.lock:
                alive = [t for t in self.threads if t.is_alive()]
            if not alive:
                return
            for t in alive:
                t.join()

    def say(self, text: str) -> None:
        with self.lock:
            print(text, flush=True)

    def lane(self, v: int, sorties: list[dict]) -> None:
        for k, s in enumerate(sorties):
            current: dict | None = s
            while current is not None:
                code = self._fly(v, current, last=k == len(sorties) - 1)
                with self.lock:
                    self.waiting.pop(v, None)
                    pending = self.pending.pop(current["sortie"], None)
                if pending is not None:             # terminated to launch it early: fly the re-plan (or the plan)
                    pending.done.wait()
                    shutil.rmtree(self.stage / current["dir"], ignore_errors=True)
                    current = pending.sortie
                    continue
                self.codes[current["sortie"]] = code
                if code != 0 and not (self.stage / current["dir"] / "fly.json").is_file() and \
                        current["sortie"] not in self.left:
                    self.say(_gap_line(self.doc, current, utc_of(current["serve_from_utc"]), f"fly exited {code}"))
                current = None

    def _fly(self, v: int, s: dict, *, last: bool) -> int:
        args, router = self.args, self.router
        ais = self.relay.subscribe() if self.relay is not None else self.ais_file
        url = router.endpoint(int(s["system_id"])) if router is not None else self.urls[v - 1]
        cmd = _command(args, s, self.root, url, self.stage, last=last, ais=ais)
        if router is not None:
            cmd += ["--target-system", str(s["system_id"])]
        self.say(f"[sortie {s['sortie']:02d}] vehicle {v} (system id {s['system_id']}) on "
                 f"{args.connect + ' (shared)' if router is not None else url}, launch {s['launch_utc']}")
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        with self.lock:
            self.waiting[v] = (proc, s)
        assert proc.stdout is not None      # (a pipe)
        prearm = None
        for line in proc.stdout:
            self.say(f"[sortie {s['sortie']:02d}] {line.rstrip()}")
            if "PreArm: " in line:
                prearm = line[line.index("PreArm: "):].rstrip()
            if LAUNCHED in line:
                with self.lock:
                    self.waiting.pop(v, None)
            h = self.handovers.get(s["sortie"])
            told = _handover_line(h, line) if h is not None else None
            if told is not None:
                self.say(told)
            gone = left_service(line) or did_not_arm(line, prearm)
            if gone is not None and s["sortie"] not in self.left and gone[0] < utc_of(s["off_station_utc"]) - 1.0:
                self.left[s["sortie"]] = gone
                self.say(_gap_line(self.doc, s, gone[0], gone[1]))
                self.start(self._relieve, s, gone[0])
        code = proc.wait()
        if self.relay is not None and ais is not None:
            self.relay.unsubscribe(ais)
        if router is not None:
            router.release(int(s["system_id"]))
        return code

    def _relieve(self, gone: dict, t_gap: float) -> None:
        """A spare, when the fleet has one free, flies the rest of ``gone``'s window; else the next sortie is
        launched early when its vehicle is on the ground waiting for it."""
        if not self._call_spare(gone, t_gap):
            self._relieve_early(gone, t_gap)

    def _call_spare(self, gone: dict, t_gap: float) -> bool:
        with self.lock:
            spare = next((sp for sp in self.spares if sp["flew"] is None), None)
            if spare is None:
                return False
            spare["flew"] = "deciding"
        lead_s = utc_of(gone["on_station_utc"]) - utc_of(gone["launch_utc"])     # its transit: the same site and type
        entry: dict[str, Any] = {"sortie": gone["sortie"], "vehicle": spare["vehicle"], "spare": True,
                                 "because": f"sortie {gone['sortie']} stopped serving at {datetime_text(t_gap)}"}
        self.reliefs.append(entry)
        t0 = time.perf_counter()
        try:
            got = plan_rest(gone, self.root, self.stage / f"{gone['dir']}_spare", t_gap + EARLY_SETUP_S + lead_s)
        except Exception as exc:           # whatever went wrong, the next sortie may still be launched early
            got = f"the re-plan failed ({type(exc).__name__}: {exc})"
        entry["replan_s"] = round(time.perf_counter() - t0, 2)
        if isinstance(got, str):
            entry["outcome"] = f"no spare launched: {got}"
            self.say(f"SPARE: vehicle {spare['vehicle']} not launched for sortie {gone['sortie']:02d}: {got}")
            spare["flew"] = None
            return False
        with self.lock:
            number = max(o["sortie"] for o in self.doc["sorties"]) + 1
            rec = {**got, "sortie": number, "vehicle": spare["vehicle"], "system_id": spare["system_id"],
                   "dir": f"sortie_{number:02d}", "spare_for": gone["sortie"]}
            self.doc["sorties"].append(rec)
        spare["flew"] = number
        entry.update(outcome="spare launched", flown_as_sortie=number, launch_utc=rec["launch_utc"],
                     serve_from_utc=rec["serve_from_utc"], min_rate_bps_hz=rec["min_rate_bps_hz"])
        self.say(f"SPARE: vehicle {spare['vehicle']} (system id {spare['system_id']}) re-planned in "
                 f"{entry['replan_s']:.1f} s to fly the rest of sortie {gone['sortie']:02d} as sortie {number:02d}: "
                 f"on station at {rec['serve_from_utc']} to {rec['off_station_utc']}, launch {rec['launch_utc']}; "
                 f"guarantee {rec['min_rate_bps_hz']:.3f} bit/s/Hz")
        self.start(self.lane, spare["vehicle"], [rec])
        return True

    def _relieve_early(self, gone: dict, t_gap: float) -> None:
        """The sortie after ``gone`` re-planned to come on station as soon as it can, when its vehicle is on the
        ground waiting for it: its waiting fly stopped (a lock-stepped vehicle's clock holds meanwhile), the sortie
        planned sooner (the same end), flown instead — or, when it cannot be, flown as planned."""
        nxt = next((o for o in self.doc["sorties"] if o["sortie"] != gone["sortie"]
                    and utc_of(o["serve_from_utc"]) > max(t_gap, utc_of(gone["serve_from_utc"])) - 1.0), None)
        if nxt is None:
            return
        entry: dict[str, Any] = {"sortie": nxt["sortie"], "vehicle": nxt["vehicle"],
                                 "because": f"sortie {gone['sortie']} stopped serving at {datetime_text(t_gap)}",
                                 "launch_utc_planned": nxt["launch_utc"],
                                 "serve_from_utc_planned": nxt["serve_from_utc"]}
        self.reliefs.append(entry)
        with self.lock:
            w = self.waiting.get(nxt["vehicle"])
            ready = w is not None and w[1]["sortie"] == nxt["sortie"]
            if ready:
                pending = self.pending[nxt["sortie"]] = _Pending(sortie=nxt)
                assert w is not None
                w[0].terminate()
        if not ready:
            entry["outcome"] = "not launched early: its vehicle is not on the ground waiting for it"
            self.say(f"EARLY: sortie {nxt['sortie']:02d} {entry['outcome']}")
            return
        lead_s = utc_of(nxt["on_station_utc"]) - utc_of(nxt["launch_utc"])
        t0 = time.perf_counter()
        try:
            got = plan_early(nxt, self.root, self.stage / f"{nxt['dir']}_early", t_gap + EARLY_SETUP_S + lead_s)
        except Exception as exc:           # its lane waits for this answer: whatever went wrong, it flies as planned
            got = f"the re-plan failed ({type(exc).__name__}: {exc})"
        entry["replan_s"] = round(time.perf_counter() - t0, 2)
        if isinstance(got, str):
            entry["outcome"] = f"not launched early: {got}"
            self.say(f"EARLY: sortie {nxt['sortie']:02d} {entry['outcome']}; it flies as planned")
        else:
            self.doc["sorties"][[o["sortie"] for o in self.doc["sorties"]].index(nxt["sortie"])] = got
            pending.sortie = got
            entry.update(outcome="launched early", launch_utc=got["launch_utc"], serve_from_utc=got["serve_from_utc"],
                         early_by_s=got["early_by_s"], min_rate_bps_hz=got["min_rate_bps_hz"])
            self.say(f"EARLY: sortie {nxt['sortie']:02d} (vehicle {nxt['vehicle']}) re-planned in "
                     f"{entry['replan_s']:.1f} s to take over at {got['serve_from_utc']} ({got['early_by_s']:g} s "
                     f"before its plan), launch {got['launch_utc']}; guarantee {got['min_rate_bps_hz']:.3f} bit/s/Hz")
        pending.done.set()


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
    before = from_utc < utc_of(s["serve_from_utc"])                # it left (or never left) before its service
    from_utc = max(from_utc, utc_of(s["serve_from_utc"]))
    nxt = next((o for o in doc["sorties"] if o is not s and utc_of(o["serve_from_utc"]) > from_utc - 1.0), None)
    until = (f"until sortie {nxt['sortie']:02d} takes over at {nxt['serve_from_utc']} (as planned)" if nxt else
             "to the end of the window")
    return (f"GAP: sortie {s['sortie']:02d} (vehicle {s['vehicle']}) "
            f"{'will not serve from' if before else 'stopped serving at'} {datetime_text(from_utc, millis=True)}: "
            f"{why}; the ship is unserved {until}")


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
        elif flown and flown.get("reached", 0) < flown.get("timed_waypoints", 0) and s["sortie"] not in left:
            reasons.append(f"sortie {s['sortie']}: it reached {flown.get('reached')} of its "
                           f"{flown.get('timed_waypoints')} timed waypoints")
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
