"""A campaign's tidy table (campaign.csv, one row per sortie) and its picture (campaign.png): the fleet's Gantt
chart above the ship's rate over the whole window, the handovers marked."""

from __future__ import annotations

import csv
import io
from pathlib import Path

__all__ = ["campaign_csv", "plot_campaign", "CSV_COLUMNS"]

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
    gantt.set_yticklabels([f"vehicle {v} (sysid {doc['fleet']['system_id_first'] + v - 1}"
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
