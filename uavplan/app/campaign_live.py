"""A campaign flown on the live ship: one AIS source heard for the whole campaign, its lines relayed to every sortie.

``uavplan fly campaign.json --ais SOURCE [--mmsi N] [--replan]`` flies every sortie as ``uavplan fly --ais`` flies one
(the ship against the plan's forecast logged, the departures said, with ``--replan`` the rest of the service
re-planned and uploaded in flight).  A network or serial source can be opened once only — a UDP port has one
listener, a serial port one reader — while two vehicles are in the air at every handover; so the campaign opens it
(:class:`AisRelay`) and forwards every line, as it arrives, to a local UDP port of each sortie in flight (``fly
--ais udp://127.0.0.1:PORT``).  An NMEA file is replayed by each sortie on its own flight's clock, as it is.

Faults: a sortie whose vehicle leaves the mission (RTL at bingo or a failsafe, an operator's mode change: fly says
"left AUTO ... at UTC"), whose vehicle will not arm (fly says "refused to arm for S s, to UTC"), or that never serves
(no link), leaves the ship unserved until the next sortie takes over; :func:`service_gaps` finds those spans from the
flights themselves (each sortie's first arrival and the moment it left), said live and recorded in campaign_fly.json
with why.
"""

from __future__ import annotations

import math
import re
import shutil
import socket
import threading
import time
from datetime import datetime
from pathlib import Path

from uavplan.voyage.live import AisSource, FileReplay, open_ais_source

__all__ = ["AisRelay", "ais_for_sorties", "did_not_arm", "left_service", "service_gaps", "plan_early", "plan_rest"]

POLL_S = 0.02
"""How often the relay reads its source (wall seconds)."""


class AisRelay:
    """The campaign's one AIS source, every line forwarded to each subscribed sortie's UDP port."""

    def __init__(self, source: AisSource) -> None:
        self.source = source
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ports: list[int] = []
        self.lines = 0
        self.notes: list[str] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="uavplan-ais-relay", daemon=True)
        self.thread.start()

    def subscribe(self) -> str:
        """A new local UDP port for one sortie's ``fly --ais`` (free when chosen; lines go to it from now on)."""
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            port = int(probe.getsockname()[1])
        with self._lock:
            self.ports.append(port)
        return f"udp://127.0.0.1:{port}"

    def unsubscribe(self, url: str) -> None:
        port = int(url.rsplit(":", 1)[1])
        with self._lock:
            if port in self.ports:
                self.ports.remove(port)

    def _run(self) -> None:
        while not self._stop.is_set():
            lines = self.source.poll(time.time())
            self.notes += self.source.drain_notes()
            with self._lock:
                ports = list(self.ports)
            for line, _ in lines:
                data = (line + "\r\n").encode("ascii", "replace")
                for port in ports:
                    try:
                        self.sock.sendto(data, ("127.0.0.1", port))
                    except OSError:              # a sortie that ended: its port is gone
                        pass
                self.lines += 1
            self._stop.wait(POLL_S)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(2.0)
        self.source.close()
        self.sock.close()


def ais_for_sorties(spec: str | None) -> tuple[AisRelay | None, str | None]:
    """(the relay, or None) and the ``--ais`` every sortie gets when none is needed (an NMEA file: each sortie
    replays it itself; no ``--ais``: none)."""
    if not spec:
        return None, None
    source = open_ais_source(spec)
    if isinstance(source, FileReplay):
        source.close()
        return None, str(Path(spec).resolve())
    return AisRelay(source), None


# -- faults: the service the ship got, and the gaps ------------------------------------------------------------

LEFT_AUTO = re.compile(r"the vehicle left AUTO \(mode (\d+)\) at (\d{4}-\d\d-\d\dT[\d:.]+Z)")
"""fly's line when its vehicle leaves the mission (RTL at bingo or a failsafe, an operator's mode change)."""

MODE_NAMES = {11: "RTL", 12: "LOITER", 5: "FBWA", 0: "MANUAL", 15: "GUIDED"}


def utc_of(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def left_service(line: str) -> tuple[float, str] | None:
    """(UTC, why) when a sortie's fly line says its vehicle left the mission."""
    m = LEFT_AUTO.search(line)
    if m is None:
        return None
    mode = int(m.group(1))
    return utc_of(m.group(2)), f"the vehicle left AUTO for {MODE_NAMES.get(mode, f'mode {mode}')}"


NOT_ARMED = re.compile(r"the vehicle refused to arm for ([\d.]+) s, to (\d{4}-\d\d-\d\dT[\d:.]+Z)")
"""fly's error when its vehicle would not arm within ``--arm-timeout`` of its clock (ends with the vehicle's UTC)."""


def did_not_arm(line: str, prearm: str | None = None) -> tuple[float, str] | None:
    """(the vehicle's UTC when fly gave up, why) when a sortie's fly line says its vehicle would not arm;
    ``prearm``: the vehicle's last ``PreArm:`` text."""
    m = NOT_ARMED.search(line)
    if m is None:
        return None
    return utc_of(m.group(2)), (f"its vehicle did not arm in {float(m.group(1)):g} s" +
                                (f" ({prearm})" if prearm else ""))


def served_interval(s: dict, flown: dict, left: tuple[float, str] | None, code: int | None):
    """(from UTC, to UTC, why it ended early or None) of the service sortie ``s`` gave, from its fly.json; None when it
    served nothing (not armed, no timed waypoint reached)."""
    wps = flown.get("waypoints") or []
    if not wps:
        return None
    t0 = utc_of(s["on_station_utc"])              # the sortie's mission time 0
    first = t0 + float(wps[0]["arrival_t_s"])
    start = max(first, utc_of(s["serve_from_utc"]))
    end, why = utc_of(s["off_station_utc"]), None
    if left is not None and left[0] < end:
        end, why = left
    elif flown.get("reached", 0) < flown.get("timed_waypoints", 0):
        end = min(end, t0 + float(wps[-1]["arrival_t_s"]))
        why = f"it reached {flown.get('reached')} of its {flown.get('timed_waypoints')} timed waypoints" + (
            f" (fly exited {code})" if code else "")
    return (start, end, why) if end > start else None


def service_gaps(doc: dict, flown: dict[int, dict], left: dict[int, tuple[float, str]],
                 codes: dict[int, int]) -> list[dict]:
    """The spans of the campaign's window in which no sortie served the ship, each with why (the sortie that should
    have, and what happened to it)."""
    from uavplan.voyage.tracks import datetime_text

    sorties = doc["sorties"]
    spans, why_of = [], {}
    for s in sorties:
        got = served_interval(s, flown.get(s["sortie"], {}), left.get(s["sortie"]), codes.get(s["sortie"]))
        if got is None:
            gone = left.get(s["sortie"])
            why_of[s["sortie"]] = f"sortie {s['sortie']} served nothing" + (
                f": {gone[1]} before its service" if gone else
                f" (fly exited {codes.get(s['sortie'])})" if codes.get(s["sortie"]) else "")
            continue
        spans.append(got[:2])
        if got[2]:
            why_of[s["sortie"]] = f"sortie {s['sortie']} ended early: {got[2]}"
    t, end = utc_of(sorties[0]["serve_from_utc"]), utc_of(sorties[-1]["off_station_utc"])
    gaps = []
    for a, b in sorted(spans) + [(end, end)]:
        if a > t + 1.0:
            due = [s for s in sorties if utc_of(s["serve_from_utc"]) - 1.0 <= t < utc_of(s["off_station_utc"])]
            why = "; ".join(why_of.get(s["sortie"], f"sortie {s['sortie']} was not on station") for s in due)
            gaps.append({"from_utc": datetime_text(t, millis=True), "to_utc": datetime_text(a, millis=True),
                         "s": round(a - t, 1), "why": why or "no sortie planned"})
        t = max(t, b)
    return gaps


# -- the next vehicle launched early ------------------------------------------------------------------------------

EARLY_SETUP_S = 60.0
"""Seconds (the vehicle's clock) allowed from the decision to launch a relief early to its launch: the new plan's fly
started, its mission uploaded and verified on the ground, the vehicle armed."""


def plan_early(sortie: dict, root: Path, plan_dir: Path, earliest_on_station_utc: float) -> dict | str:
    """Sortie ``sortie`` planned to come on station as soon as ``earliest_on_station_utc`` allows (whole slots of its
    own grid earlier; the same end, so the handover after it is unchanged), into ``plan_dir``: its campaign record with
    the new times and ``plan_dir`` — or why not (nothing to gain, the battery refuses the longer sortie, ...)."""
    start = utc_of(sortie["on_station_utc"])

    def sooner(dt: float) -> int | str:
        shift = math.floor((start - earliest_on_station_utc) / dt + 1e-9)
        return shift if shift >= 1 else "it could not be on station a slot sooner"

    return _replanned_window(sortie, root, plan_dir, sooner)


def plan_rest(sortie: dict, root: Path, plan_dir: Path, earliest_on_station_utc: float) -> dict | str:
    """What is left of sortie ``sortie``'s window for another vehicle (a spare): on station at its first slot at or
    after ``earliest_on_station_utc``, to the same end (the handover after it unchanged), into ``plan_dir`` — its
    campaign record, or why not (too little of the window left, the battery refuses, ...)."""
    start = utc_of(sortie["on_station_utc"])
    return _replanned_window(sortie, root, plan_dir,
                             lambda dt: -max(math.ceil((earliest_on_station_utc - start) / dt - 1e-9), 0))


def _replanned_window(sortie: dict, root: Path, plan_dir: Path, shift_of) -> dict | str:
    """Sortie ``sortie`` planned again on its own slot grid with its start ``shift_of(slot_s)`` slots earlier
    (negative: later; a text: why not) and the same end."""
    from uavplan.app.pipeline import BatteryRefusal, run_pipeline
    from uavplan.errors import InfeasibleError, ScenarioError
    from uavplan.optimise.result import read_result
    from uavplan.voyage.tracks import datetime_text

    result = read_result(root / sortie["dir"] / "result.json") if not sortie.get("plan_dir") else \
        read_result(Path(sortie["plan_dir"]) / "result.json")
    sc = result.scenario
    dt, n = sc.time.slot_s, sc.time.slots
    shift = shift_of(dt)
    if isinstance(shift, str):
        return shift
    if n + shift < 2:
        return f"only {max(n + shift, 0)} slot(s) of its window are left"
    start = utc_of(sortie["on_station_utc"])
    changes: dict = {"time.start_utc": datetime_text(start - shift * dt, millis=True), "time.slots": n + shift,
                     "fleet.relief_slots": max(sc.fleet.relief_slots + shift, 0) if shift < 0 else 0,
                     "uav.energy_budget_j": sc.uav.energy_budget_j * (n + shift) / n}
    if not sc.ship.track:                          # the straight line, moved along at its speed
        ship = sc.ship_positions_m()
        v = (ship[-1] - ship[0]) / max((n - 1) * dt, 1e-9)
        changes["ship.start_m"] = [float(a) for a in ship[0] - v * shift * dt]
    shutil.rmtree(plan_dir, ignore_errors=True)
    plan_dir.mkdir(parents=True)
    longer = "longer" if shift > 0 else "shorter"
    try:
        run = run_pipeline(sc.replace(**changes), params=result.params, export_options={"speed_policy": "clamp"},
                           check=False, stage=plan_dir, keep_going=True, economy=True)
    except BatteryRefusal as exc:
        return f"its battery cannot fly the {longer} sortie ({exc})"
    except (InfeasibleError, ScenarioError) as exc:
        return f"it cannot be planned {'sooner' if shift > 0 else 'so'} ({exc})"
    if run.export is None or run.failure is not None:
        return f"its plan could not be exported ({run.failure})"
    on = start - shift * dt
    launch = on - run.export.launch_lead_s
    return {**sortie, "plan_dir": str(plan_dir), "launch_utc": datetime_text(launch, millis=True),
            "on_station_utc": datetime_text(on, millis=True), "serve_from_utc": datetime_text(on, millis=True),
            "min_rate_bps_hz": run.outcome.doc["min_rate_bps_hz"], "early_by_s": shift * dt}
