"""A campaign's outputs: campaign.json's document (the schedule, each sortie's numbers, the handovers, the
verdict), the gap message of a fleet too small, the tidy table (campaign.csv, one row per sortie) and its picture
(campaign.png): the fleet's Gantt chart above the ship's rate over the whole window, the handovers marked."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from uavplan.fleet.schedule import SortieTimes, SortieWindow
from uavplan.fleet.sortie import LENGTHEN_FRACTION, launch_sites_m, unused_fraction
from uavplan.model.scenario import Scenario
from uavplan.voyage.tracks import datetime_text

__all__ = ["campaign_document", "sites_doc", "gap_message", "campaign_csv", "plot_campaign", "CSV_COLUMNS",
           "write_campaign"]

CSV_COLUMNS = ("sortie", "vehicle", "system_id", "site", "dir", "first_slot", "last_slot", "serve_from_slot",
               "launch_s", "on_station_s", "serve_from_s", "off_station_s", "home_s",
               "launch_utc", "on_station_utc", "serve_from_utc", "off_station_utc", "home_utc",
               "min_rate_bps_hz", "min_rate_flown_bps_hz", "max_interference_dbm", "consumed_mah", "margin_mah",
               "remaining_at_home_mah", "verdict")


def campaign_csv(doc: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for s in doc["sorties"]:
        w.writerow(["" if s.get(c) is None else s.get(c) for c in CSV_COLUMNS])
    return buf.getvalue()


def plot_campaign(doc: dict, results: list[dict], path: Path) -> None:
    """Top: one row per vehicle — transit (launch to on station), handover (on station, radio silent), serving,
    return, turnaround.  Bottom: the ship's planned rate per slot from the serving sortie, each sortie's guarantee
    and flown minimum, the handovers as vertical lines.  Times in minutes of the window."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sorties = doc["sorties"]
    turnaround_s = doc["fleet"]["turnaround_s"]
    fig, (gantt, rate) = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True, gridspec_kw={"height_ratios": [1, 1.3]})
    colours = {"transit": "#bbbbbb", "handover": "#9ecae1", "serving": "#3182bd", "return": "#d9d9d9",
               "turnaround": "#fdd0a2"}
    for s in sorties:
        y = s["vehicle"]
        spans = [("transit", s["launch_s"], s["on_station_s"]), ("handover", s["on_station_s"], s["serve_from_s"]),
                 ("serving", s["serve_from_s"], s["off_station_s"]), ("return", s["off_station_s"], s["home_s"]),
                 ("turnaround", s["home_s"], s["home_s"] + turnaround_s)]
        for name, a, b in spans:
            if b > a:
                gantt.barh(y, (b - a) / 60.0, left=a / 60.0, height=0.6, color=colours[name], edgecolor="white",
                           hatch="//" if name == "turnaround" else None)
        gantt.text((s["serve_from_s"] + s["off_station_s"]) / 120.0, y, f"{s['sortie']}", ha="center", va="center",
                   color="white", fontsize=8)
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=c, edgecolor="white", hatch="//" if name == "turnaround" else None, label=name)
               for name, c in colours.items()]
    gantt.set_yticks(range(1, doc["vehicles_used"] + 1))
    site_of = {s["vehicle"]: s.get("site", 1) for s in sorties}
    several = len(doc["fleet"].get("sites", [])) > 1
    gantt.set_yticklabels([f"vehicle {v} (system id {doc['fleet']['system_id_first'] + v - 1}"
                           + (f", site {site_of.get(v, 1)})" if several else ")")
                           for v in range(1, doc["vehicles_used"] + 1)])
    gantt.set_ylim(doc["vehicles_used"] + 0.6, 0.4)
    gantt.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.02), fontsize=7, ncol=5, frameon=False)
    gantt.set_title(f"campaign: {len(sorties)} sorties, {doc['vehicles_used']} vehicles "
                    f"(minimum {doc['vehicles_min']}), verdict {doc['verdict']}")
    dt = doc["window"]["slot_s"]
    for s, res in zip(sorties, results):
        served = [sl for sl in res["slots"] if s["first_slot"] + sl["index"] >= s["serve_from_slot"]]
        t_min = [(s["first_slot"] + sl["index"]) * dt / 60.0 for sl in served]
        r = [sl["rate_bps_hz"] for sl in served]
        if t_min:
            rate.step(t_min + [t_min[-1] + dt / 60.0], r + [r[-1]], where="post", color="C0", lw=1.2,
                      label="planned rate (serving sortie)" if s["sortie"] == 1 else None)
            rate.hlines(s["min_rate_bps_hz"], s["serve_from_s"] / 60.0, s["off_station_s"] / 60.0, color="C2",
                        ls="--", lw=1, label="guaranteed minimum" if s["sortie"] == 1 else None)
            if s["min_rate_flown_bps_hz"] is not None:
                rate.hlines(s["min_rate_flown_bps_hz"], s["serve_from_s"] / 60.0, s["off_station_s"] / 60.0,
                            color="C3", lw=1, label="flown minimum (check)" if s["sortie"] == 1 else None)
    for h in doc["handovers"]:
        for ax in (gantt, rate):
            ax.axvline(h["at_s"] / 60.0, color="k", lw=0.6, ls=":")
    rate.set_xlabel("time from the window's start [min]")
    rate.set_ylabel("ship's rate [bit/s/Hz]")
    rate.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=8, ncol=3, frameon=False)
    rate.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sites_doc(scenario: Scenario, per_site: list[int]) -> list[dict[str, Any]]:
    """campaign.json's launch sites: where each is and how many vehicles are based there."""
    frame = scenario.frame
    out = []
    for k, (x, y, z) in enumerate(launch_sites_m(scenario)):
        lat, lon, alt = frame.local_to_geodetic(x, y, z)
        out.append({"site": k + 1, "position_m": [round(x, 3), round(y, 3), round(z, 3)],
                    "lat_deg": round(float(lat), 7), "lon_deg": round(float(lon), 7),
                    "alt_amsl_m": round(float(alt), 2), "vehicles": per_site[k] if k < len(per_site) else 0})
    return out


def window_utc(scenario: Scenario, t_s: float) -> str | None:
    return None if scenario.start_unix_s is None else datetime_text(scenario.start_unix_s + t_s, millis=True)


def gap_message(scenario: Scenario, times: list[SortieTimes], a, given: int | None, fewest: int, stage: Path) -> str:
    k = a.gap_sortie
    where = (f"unserved from {a.gap_s[0]:.0f} s to {a.gap_s[1]:.0f} s of the window"
             + (f" ({window_utc(scenario, a.gap_s[0])} for {a.gap_s[1] - a.gap_s[0]:.0f} s)"
                if scenario.start_unix_s else "")
             if a.gap_s else "its relief ready only after the handover")
    ready = ("none is left for its launch site" if math.isinf(a.gap_late_s)
             else f"the first is ready {a.gap_late_s:.0f} s later")
    fleet = "the fleet's vehicles" if given is None else f"{given} vehicle{'s' if given != 1 else ''}"
    if scenario.fleet.vehicle_types:
        need = "more vehicles of its type (a larger count in [fleet] vehicle_types, or count = \"auto\")"
    else:
        need = f"{fewest} vehicles ([fleet] vehicles = {fewest}, or \"auto\")"
    return (f"infeasible: a gap in the coverage: with {fleet} sortie {k + 1} has "
            f"no vehicle ready at its launch ({times[k].launch_s:.0f} s; {ready}): the ship is {where}; the window "
            f"needs {need}; the sorties' plans are kept in {stage} for the rerun")


def sortie_row(scenario: Scenario, k: int, w: SortieWindow, rec: dict, t: SortieTimes, vehicle: int) -> dict:
    end = rec["endurance"] or {}
    row: dict[str, Any] = {"sortie": k + 1, "vehicle": vehicle + 1,
                           "system_id": scenario.fleet.system_id_first + vehicle,
                           "dir": f"sortie_{k + 1:02d}", "first_slot": w.first, "last_slot": w.last,
                           "serve_from_slot": w.serve_from, "site": w.site + 1}
    if scenario.fleet.vehicle_types:
        row["vehicle_type"] = scenario.fleet.vehicle_types[w.vehicle_type]["name"]
    for name in ("launch", "on_station", "serve_from", "off_station", "home"):
        value = getattr(t, f"{name}_s")
        row[f"{name}_s"] = round(value, 2)
        row[f"{name}_utc"] = window_utc(scenario, value)
    row.update(min_rate_bps_hz=rec.get("min_rate_bps_hz"), min_rate_flown_bps_hz=rec.get("min_rate_flown_bps_hz"),
               max_interference_dbm=rec.get("max_interference_dbm"), verdict=rec.get("verdict", "NOT CHECKED"),
               consumed_mah=end.get("consumed_mah"), margin_mah=end.get("margin_mah"),
               remaining_at_home_mah=end.get("remaining_at_home_mah"), reserve_mah=end.get("reserve_mah"),
               reasons=rec.get("reasons", []))
    return row


def campaign_document(scenario: Scenario, windows, records, times, assignment, fewest: int, overlap: int,
                      sizing: str, lower_bound: int | None = None) -> dict[str, Any]:
    """campaign.json: the schedule, each sortie's numbers, the handovers, the fleet against the fewest vehicles any
    schedule could use (``lower_bound``), the charge the sorties left unused, and the verdict."""
    dt = scenario.time.slot_s
    sorties = [sortie_row(scenario, k, w, rec, t, v)
               for k, (w, rec, t, v) in enumerate(zip(windows, records, times, assignment.vehicles))]
    handovers = [{"at_s": s["serve_from_s"], "at_utc": s["serve_from_utc"], "from_sortie": s["sortie"] - 1,
                  "to_sortie": s["sortie"], "relief_on_station_s": round(s["serve_from_s"] - s["on_station_s"], 2)}
                 for s in sorties[1:]]
    reasons = [f"sortie {s['sortie']}: {s['verdict']}" + (f" ({'; '.join(s['reasons'])})" if s["reasons"] else "")
               for s in sorties if s["verdict"] not in ("PASS", "NOT CHECKED")]
    reasons += [f"sortie {s['sortie']}: home {-s['margin_mah']:.0f} mAh into its reserve" for s in sorties
                if s["margin_mah"] is not None and s["margin_mah"] < 0]
    flown = [s["min_rate_flown_bps_hz"] for s in sorties if s["min_rate_flown_bps_hz"] is not None]
    used = assignment.vehicles_used
    limit = "the battery allows" if scenario.fleet.sortie_service_s == "auto" else "sortie_service_s"
    unused = [{"sortie": s["sortie"], "margin_mah": s["margin_mah"],
               "unused_fraction": round(unused_fraction(rec.get("check_endurance") or rec["endurance"]), 4)}
              for s, rec in zip(sorties[:-1], records[:-1])
              if (rec.get("check_endurance") or rec.get("endurance"))
              and unused_fraction(rec.get("check_endurance") or rec["endurance"]) > LENGTHEN_FRACTION]
    if lower_bound is not None and used <= lower_bound:
        more = f"nothing: {used} vehicle{'s' if used != 1 else ''} is the fewest any schedule could use"
    else:
        more = (f"nothing for the rate: each sortie's plan is its own, as long as {limit}; the {used} vehicles "
                f"are {used - (lower_bound or used)} above the fewest any schedule could use ({lower_bound})")
    return {
        "schema": "uavplan.campaign/1",
        "window": {"slots": scenario.time.slots, "slot_s": dt, "duration_s": scenario.duration_s,
                   "start_utc": scenario.time.start_utc or None, "end_utc": window_utc(scenario, scenario.duration_s)},
        "fleet": {"vehicles": scenario.fleet.vehicles, "turnaround_s": scenario.fleet.turnaround_s,
                  "handover_s": overlap * dt, "sortie_service_s": max(w.slots for w in windows) * dt,
                  "sizing": sizing, "system_id_first": scenario.fleet.system_id_first},
        "vehicles_used": used, "vehicles_min": fewest, "vehicles_lower_bound": lower_bound,
        "one_more_vehicle": more, "unused_charge": unused,
        "sorties": sorties, "handovers": handovers,
        "min_rate_bps_hz": min(s["min_rate_bps_hz"] for s in sorties),
        "min_rate_flown_bps_hz": min(flown) if len(flown) == len(sorties) else None,
        "max_interference_dbm": max((s["max_interference_dbm"] for s in sorties
                                     if s["max_interference_dbm"] is not None), default=None),
        "coverage_gaps_s": [], "transmitting_at_once_max": 1,
        "verdict": "PASS" if not reasons and flown and len(flown) == len(sorties) else
        ("FAIL" if reasons else "NOT CHECKED"),
        "reasons": reasons,
    }


def write_campaign(out: Path, stage: Path, folders: list[Path], doc: dict, force: bool) -> None:
    """The sorties' ``folders`` (in order) as ``sortie_NN``, campaign.csv and campaign.png into ``out`` (earlier
    campaign files replaced with ``force``); the staging folder removed.  The sorties' own figures, put off while
    they were planned, are the caller's to draw (:func:`uavplan.app.drawing.draw_put_off`)."""
    import json
    import shutil

    out.mkdir(exist_ok=True)
    if force:
        for old in [*out.glob("sortie_*"), *[out / f for f in ("campaign.json", "campaign.csv", "campaign.png")]]:
            shutil.rmtree(old) if old.is_dir() else old.unlink(missing_ok=True)
    for k, folder in enumerate(folders):
        shutil.copytree(folder, out / f"sortie_{k + 1:02d}")
    (out / "campaign.csv").write_text(campaign_csv(doc), encoding="utf-8")
    plot_campaign(doc, [json.loads((out / f"sortie_{k + 1:02d}" / "result.json").read_text(encoding="utf-8"))
                        for k in range(len(folders))], out / "campaign.png")
    shutil.rmtree(stage, ignore_errors=True)
