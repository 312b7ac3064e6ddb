"""``uavplan campaign``: a fleet relieving each other over the scenario's whole window (uavplan.app.campaign)."""

from __future__ import annotations

import sys

from tqdm import tqdm

from uavplan.app.campaign import run_campaign
from uavplan.app.campaign_check import read_campaign
from uavplan.fleet.trade import level_text
from uavplan.model.scenario import load_scenario
from uavplan.model.vehicle import load_param_file


def run(args) -> int:
    scenario = load_scenario(args.scenario, read_grib2=False)     # a GRIB2 forecast: sampled for each sortie
    file_params = load_param_file(args.params) if args.params else None
    cuts = read_campaign(args.cuts_from, "campaign --cuts-from") if args.cuts_from else None
    bar = tqdm(desc="campaign", unit=" sortie", file=sys.stderr, disable=None, leave=False)
    try:
        doc = run_campaign(scenario, args.out, file_params=file_params, workers=args.workers,
                           check=not args.no_check, force=args.force, progress=bar.update,
                           say=lambda text: tqdm.write(text, file=sys.stdout), scheduler=args.scheduler,
                           cuts_from=cuts, plots=args.plots)
    finally:
        bar.close()
    print(format_campaign(doc, args.out, args.plots))
    return 0 if doc["verdict"] in ("PASS", "NOT CHECKED") else 3


def format_campaign(doc: dict, out, plots: str = "wait") -> str:
    bound = doc.get("vehicles_lower_bound")
    n, v = len(doc["sorties"]), doc["vehicles_used"]
    lines = [f"campaign: {n} sortie{'s' if n != 1 else ''} by {v} vehicle{'s' if v != 1 else ''} (the fewest that "
             f"cover the window: {doc['vehicles_min']}" + (f"; no schedule can use fewer than {bound}" if bound else "")
             + f"); one more buys {doc['one_more_vehicle']}",
             f"  window {doc['window']['duration_s']:g} s" + (f" from {doc['window']['start_utc']}"
                                                          if doc['window']['start_utc'] else "")
             + f"; no gap; handovers {len(doc['handovers'])} ({doc['fleet']['handover_s']:g} s on station before each)",
             f"  guaranteed minimum rate {doc['min_rate_bps_hz']:.3f} bit/s/Hz"
             + (f", flown {doc['min_rate_flown_bps_hz']:.3f}" if doc["min_rate_flown_bps_hz"] is not None else "")
             + (f"; interference <= {doc['max_interference_dbm']:.2f} dBm" if doc["max_interference_dbm"] is not None
                else "")]
    trade = doc.get("trade") or {}
    if trade.get("service") not in (None, "for the rate"):
        lines.append(f"  the service flown for the fleet: {trade['service']}"
                     + (f" (rate floor {trade['min_rate_floor_bps_hz']:g} bit/s/Hz)"
                        if trade.get("min_rate_floor_bps_hz") else ""))
    if len(trade.get("table") or []) > 1:
        lines.append("  vehicles  guaranteed min [bit/s/Hz]  sorties  least margin [mAh]  the service")
        for r in trade["table"]:
            how = level_text((r["service_speed_cap_m_s"], r["reach_m"]))
            margin = "" if r["least_margin_mah"] is None else f"{r['least_margin_mah']:.0f}"
            lines.append(f"  {r['vehicles']:8d}  {r['min_rate_bps_hz']:25.3f}  {r['sorties']:7d}  {margin:>18}  {how}"
                         + ("  <- chosen" if r["chosen"] else ""))
    several_sites = len(doc["fleet"].get("sites", [])) > 1
    for s in doc["sorties"]:
        when = s["launch_utc"] or f"{s['launch_s']:.0f} s"
        what = ", ".join([f"system id {s['system_id']}"] + ([s["vehicle_type"]] if s.get("vehicle_type") else [])
                         + ([f"site {s['site']}"] if several_sites else []))
        lines.append(f"  sortie {s['sortie']:2d}: vehicle {s['vehicle']} ({what}) launch {when}, "
                     f"serves {s['serve_from_s']:.0f}-{s['off_station_s']:.0f} s, home {s['home_s']:.0f} s, "
                     f"{s['consumed_mah']:.0f} mAh (margin {s['margin_mah']:.0f}), {s['verdict']}")
    if doc.get("unused_charge"):
        lines.append("  charge unused: " + ", ".join(f"sortie {u['sortie']} home with {u['margin_mah']:.0f} mAh beyond "
                                                     f"its reserve ({u['unused_fraction']:.0%} of its usable)"
                                                     for u in doc["unused_charge"]))
    lines.append(f"  verdict {doc['verdict']}" + (": " + "; ".join(doc["reasons"]) if doc["reasons"] else ""))
    lines.append(f"wrote {out}/campaign.json, campaign.csv, campaign.png and {len(doc['sorties'])} sortie folders "
                 f"in {doc['wall_s']:.0f} s" + (" (their figures follow in the background)"
                                                  if plots == "background" else ""))
    return "\n".join(lines)
