"""What the commands print: the plan's summary table, the mission's and the check's lines."""

from __future__ import annotations

from typing import Any

from uavplan.optimise.result import utc_text

__all__ = ["format_summary", "export_summary", "check_summary"]


def check_summary(doc) -> list[str]:
    lines = [f"  check: {doc['verdict']} — min rate flown {doc['min_rate_flown_bps_hz']} vs planned "
             f"{doc['min_rate_planned_bps_hz']} bit/s/Hz; bank max {doc['feasibility']['bank_max_deg']:.1f} deg, "
             f"airspeed {doc['feasibility']['airspeed_min_m_s']:.1f}-{doc['feasibility']['airspeed_max_m_s']:.1f} m/s"]
    lines += [f"    - {r}" for r in doc["reasons"][:12]]
    if len(doc["reasons"]) > 12:
        lines.append(f"    ... {len(doc['reasons']) - 12} more in check.json")
    lines += [f"    note: {n}" for n in doc.get("notes", [])]
    return lines


def endurance_summary(e: dict | None) -> list[str]:
    """The plan's battery budget (``result.json``'s ``endurance``) in two lines."""
    if not e:
        return []
    labels = {"takeoff_and_climb": "takeoff and climb", "return": "return"}
    phases = ", ".join(f"{labels.get(k, k)} {v:.0f}" for k, v in e["phases_mah"].items() if v >= 0.5)
    return [f"  battery: the flight draws {e['consumed_mah']:.0f} of {e['capacity_mah']:.0f} mAh in the forecast wind "
            f"({phases}; the radio {e['radio_mah']:.1f}), {e['remaining_at_home_mah']:.0f} mAh left at home, "
            f"margin {e['margin_mah']:.0f} mAh over the {e['reserve_mah']:.0f} mAh reserve",
            f"    reserve: {e['reserve_source']}"] + (
                [f"  {e['fit']['description']}" + (f" — {e['fit']['unconstrained_consumed_mah']:.0f} mAh as optimised "
                 "for the rate alone" if e["fit"].get("unconstrained_consumed_mah") is not None else "")]
                if e.get("fit") else [])


def export_summary(exp, scenario=None) -> list[str]:
    lines = [f"  mission: {len(exp.mission.wire_items())} items ({exp.mission.flavour}, "
             f"altitudes {exp.altitude_mode}); "
             f"{len(exp.waypoints_geo)} slot waypoints, leg speeds {exp.leg_speeds_m_s.min():.1f}-"
             f"{exp.leg_speeds_m_s.max():.1f} m/s; launch {exp.launch_lead_s:.0f} s before service "
             f"({exp.transit_distance_m / 1000:.1f} km transit)"]
    if scenario is not None and scenario.start_unix_s is not None:

        lines.append(f"  launch at {utc_text(scenario, -exp.launch_lead_s)} (UTC) for the service starting "
                     f"{scenario.time.start_utc}; ArduPlane cannot hold for a clock in flight, so launch on time "
                     f"(arrivals stay within the plan's timing margin for a launch a few seconds off)")
    if exp.reduce_tolerance_m is not None:
        lines.append(f"  waypoint reduction: tolerance {exp.reduce_tolerance_m:g} m, largest timed-position "
                     f"error {exp.max_sync_error_m:.2f} m")
    fe = exp.flat_earth
    if fe:
        lines.append(f"  flat-earth error: backhaul distance up to {fe['backhaul']['max_distance_error_m']:.0f} m "
                     f"({fe['backhaul']['max_pathloss_error_db']:.3f} dB), access "
                     f"{fe['access']['max_distance_error_m']:.1f} m; Earth bulge under the backhaul up to "
                     f"{fe['backhaul']['max_bulge_m']:.0f} m, line-of-sight clearance "
                     f"{fe['backhaul']['min_line_of_sight_clearance_m']:.0f} m")
    lines += [f"  warning: {w}" for w in exp.warnings]
    return lines


def _fmt_row(label: str, snr_db: float, rate: float) -> str:
    return f"  {label:<28s} {snr_db:>12.3f} {rate:>20.4f}"


def format_summary(doc: dict[str, Any]) -> str:
    """The short table printed by ``uavplan plan``."""
    sc = doc["scenario"]
    lines = [f"uavplan plan — method {doc['method']}, T = {len(doc['slots'])} slots x {doc['slot_s']:g} s, "
             f"K = {sc['channel']['rician_k']:g}, P_max = {sc['uav']['max_tx_power_dbm']:g} dBm, "
             f"I0 = {sc['channel']['interference_limit_dbm']:g} dBm, E0 = {sc['uav']['energy_budget_j']:g} J",
             f"  {'':<28s} {'min SNR [dB]':>12s} {'min rate [bit/s/Hz]':>20s}",
             _fmt_row(f"optimised ({doc['method']})", doc["min_snr_db"], doc["min_rate_bps_hz"])]
    labels = {"flyover": "fly-over", "power_only": "power only", "trajectory_only": "trajectory only",
              "operator_loop": "operator's loop"}
    for name, b in doc["baselines"].items():
        if b["min_snr_db"] is not None:
            label = labels.get(name, name) + (" (not flyable)" if b.get("flyable") is False else "")
            lines.append(_fmt_row(label, b["min_snr_db"], b["min_rate_bps_hz"]))
    if doc.get("weather"):
        lines.append(f"  weather: {doc['weather']['description']}: planned over the ground in this wind, every limit "
                     "in the air")
    fl = doc.get("flight", {})
    if fl.get("model") == "autopilot":
        env = fl["envelope"]
        lines.append(f"  flight model autopilot: the minimum above is guaranteed at every instant along the flown "
                     f"path (arrivals up to {env['timing_margin_s']:g} s off plan, path within "
                     f"{env['position_margin_m']:.1f} m of the legs); at the slot waypoints "
                     f"{doc['min_snr_at_samples_db']:.3f} dB, {doc['min_rate_at_samples_bps_hz']:.4f} bit/s/Hz")
        lines.append(f"  legs {env['speed_min_m_s']:.1f}-{env['speed_max_m_s']:.1f} m/s (true airspeed), speed change "
                     f"<= {env['speed_change_m_s']:.2f} m/s and turn <= {env['turn_max_deg']:g} deg per waypoint, "
                     f"climb <= {env['climb_max_m_s']:g} m/s, sink <= {env['sink_max_m_s']:g} m/s")
        floor = fl.get("clean_airspeed_floor")
        if floor:
            lines.append("  comfort floor ([flight] clean_airspeed_floor): the legs kept above the airframe's clean "
                         "airspeed in a bank " + (f"cost {floor['cost_db']:.2f} dB of the guarantee (without it "
                         f"{floor['min_snr_db_without']:.3f} dB, legs from {floor['speed_min_m_s_without']:.1f} m/s)"
                         if floor["cost_db"] is not None else f"(without it: {floor['without']})"))
        if fl.get("airspeed_sensor"):
            lines.append(f"  airspeed sensor: {fl['airspeed_sensor']['description']}")
    else:
        lines.append("  flight model paper: the seed paper's idealised double integrator, constrained at the slot "
                     "samples only (not what an autopilot flies; see 'uavplan check')")
    a = doc.get("airspace")
    if a:
        text = (f"  airspace: {', '.join(a['zones'])}; the flown path keeps {a['clearance_kept_m']:.0f} m from every "
                f"boundary (least {a['least_clearance_m']:.0f} m, {a['nearest_zone']})")
        if a["bound"]:
            text += (f"; the fence bound the plan: it cost {a['cost_db']:.2f} dB (without it "
                     f"{a['unfenced_min_snr_db']:.3f} dB)")
        else:
            text += "; the fence did not bind the plan"
        lines.append(text)
    bind: dict[str, int] = {}
    for s in doc["slots"]:
        bind[s["binding"]] = bind.get(s["binding"], 0) + 1
    cons = doc["constraints"]
    worst = max(v for k, v in cons.items() if k not in ("tolerance", "satisfied"))
    lines += [
        f"  iterations {doc['iterations']} (best start: {doc['start']}; {len(doc['starts'])} start(s)), "
        f"solver calls {doc['solver_calls']}, solve time {doc['solve_time_s']:.3f} s "
        f"(+ baselines {doc['baselines_time_s']:.3f} s)",
        f"  throughput at the min rate: {doc['min_throughput_mbit_s']:.2f} Mbit/s; "
        f"energy used {doc['energy_used_j']:.1f} of {sc['uav']['energy_budget_j']:g} J",
        "  power limited by: " + ", ".join(f"{k} {v}/{len(doc['slots'])}" for k, v in sorted(bind.items())),
        f"  constraints: max relative violation {worst:.1e} (tolerance {cons['tolerance']:g}) — "
        + ("satisfied" if cons["satisfied"] else "VIOLATED"),
    ]
    return "\n".join(lines)
