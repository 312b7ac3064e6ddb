"""The pictures of a flight followed by ``uavplan fly``: ``fly.png`` (arrival errors, the rate now against the plan,
the airspeed and its commands) and, with ``--ais``, ``fly_ais.png`` (the ship as it sailed and each re-plan)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sim.monitor import FlightMonitor  # noqa: E402
from uavplan.app.plots import label_axes  # noqa: E402

__all__ = ["plot_fly", "plot_live_ship"]


def plot_fly(path: Path, monitor: FlightMonitor) -> None:
    """fly.png: arrival error per timed waypoint; the rate now vs planned; the airspeed commands."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    arr = sorted(monitor.arrivals.values(), key=lambda a: a["index"])
    ax = axes[0]
    if arr:
        ax.bar([a["index"] + 1 for a in arr], [a["error_s"] for a in arr], color="tab:blue")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("timed waypoint")
    ax.set_ylabel("arrival - planned [s]")
    ax.set_title("Arrival error (positive = late)")
    rows = [r for r in monitor.rows if r.get("rate_bps_hz") is not None]
    ax = axes[1]
    if rows:
        t = [r["t_s"] for r in rows]
        ax.plot(t, [r["rate_bps_hz"] for r in rows], label="flown (telemetry)")
        ax.plot(t, [r["rate_planned_bps_hz"] for r in rows], "--", label="planned (flown representation)")
        ax.legend(loc="lower right")
    ax.set_xlabel("mission time [s] (0 = service start)")
    ax.set_ylabel("rate to the ship [bit/s/Hz]")
    ax.set_title("Rate now vs planned")
    ax = axes[2]
    rows = [r for r in monitor.rows if r.get("t_s") is not None and r.get("eas_m_s") is not None]
    if rows:
        ax.plot([r["t_s"] for r in rows], [r["eas_m_s"] for r in rows], label="EAS flown")
        leg = [(r["t_s"], monitor.leg_eas.get(r["seq"])) for r in rows if r.get("seq") in monitor.leg_eas]
        if leg:
            ax.step([a for a, _ in leg], [b for _, b in leg], where="post", ls="--", lw=1.0, color="grey",
                    label="the mission's own leg commands")
    if monitor.commands and monitor.t_launch_s is not None:
        ct = [c["t_vehicle_s"] - monitor.t_launch_s - monitor.lead_s for c in monitor.commands]
        ax.plot(ct, [c["eas_m_s"] for c in monitor.commands], "v", color="tab:orange", ms=5,
                label="DO_CHANGE_SPEED sent (--on-time)")
    ax.axhline(monitor.params.AIRSPEED_MIN, color="grey", ls=":", lw=0.8)
    ax.axhline(monitor.params.AIRSPEED_MAX, color="grey", ls=":", lw=0.8, label="AIRSPEED_MIN/MAX")
    ax.set_xlabel("mission time [s]")
    ax.set_ylabel("airspeed [m/s]")
    ax.set_title("Airspeed")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_live_ship(path: Path, monitor: FlightMonitor) -> None:
    """fly_ais.png (fly --ais): the ship's forecast and live tracks, the plan and each re-plan, the path flown (map);
    the rate along the flown path against the live ship with the guarantee of the plan in force."""
    live = monitor.live
    assert live is not None             # (fly --ais)
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.6))
    ax = axes[0]
    ship = live.first_model.ship_m
    ax.plot(ship[:, 0], ship[:, 1], "--", color="grey", lw=1.5, label="ship: the plan's forecast")
    track = [r for r in live.track if r.get("t_s") is not None]
    if track:
        ax.plot([r["east_m"] for r in track], [r["north_m"] for r in track], ".", color="tab:blue", ms=3,
                label="ship: live AIS")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, (k, wp, g) in enumerate(live.plans):
        what = "plan" if n == 0 else f"re-plan {n} (from waypoint {k})"
        ax.plot(wp[:, 0], wp[:, 1], "-", marker="o", ms=2, lw=0.9, color=colours[(n + 1) % len(colours)],
                alpha=0.9 if n == len(live.plans) - 1 else 0.5,
                label=f"{what}: {g:.2f} bit/s/Hz" if g is not None else what)
    flown = [r for r in monitor.rows if r.get("t_s") is not None and r["t_s"] >= -30.0]
    if flown:
        ax.plot([r["east_m"] for r in flown], [r["north_m"] for r in flown], color="k", lw=0.8, label="flown")
    for r in live.replans:
        if r.get("uploaded"):
            k = r["from_slot"]
            wp = next(w for kk, w, _ in live.plans if kk == k)
            ax.plot(wp[0, 0], wp[0, 1], "*", color="tab:red", ms=11)
    ax.set_aspect("equal", adjustable="datalim")
    label_axes(ax, "east [m]", "north [m]", "The ship as it sails, and the plans (* = a re-plan's first waypoint)",
               fontsize=7)
    ax = axes[1]
    rows = [r for r in monitor.rows if r.get("rate_bps_hz") is not None]
    if rows:
        ax.plot([r["t_s"] for r in rows], [r["rate_bps_hz"] for r in rows], color="k", lw=1.0,
                label="flown, against the live ship")
    dt = monitor.scenario.time.slot_s
    end = monitor.scenario.time.slots * dt
    for n, (k, _, g) in enumerate(live.plans):
        if g is None:
            continue
        until = live.plans[n + 1][0] * dt if n + 1 < len(live.plans) else end
        ax.hlines(g, k * dt, until, colors=colours[(n + 1) % len(colours)], linestyles="--",
                  label="guarantee of the plan" if n == 0 else f"guarantee of re-plan {n}")
    for r in live.replans:
        ax.axvline(r["detected_t_s"], color="tab:red", lw=0.7, ls=":" if not r.get("uploaded") else "-")
    label_axes(ax, "mission time [s] (0 = service start)", "rate to the ship [bit/s/Hz]",
               "Rate flown; red lines: departures detected (solid: re-planned and uploaded)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
