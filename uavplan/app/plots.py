"""The figures people look at: ``plan.png`` (trajectory, SNR/rate and power per slot, convergence),
and ``check.png`` (the simulator's flight against the plan); the helpers every figure shares (a flight's pictures:
:mod:`uavplan.app.fly_plots`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import ScalarFormatter  # noqa: E402

from sim.check import CheckResult  # noqa: E402
from uavplan.model.scenario import Scenario, scenario_from_dict  # noqa: E402

__all__ = ["plot_plan", "plan_figure", "plot_check", "label_axes", "fixed_layout", "baseline_label"]


def label_axes(ax, xlabel: str, ylabel: str, title: str | None = None, *, legend: bool = True,
               fontsize: int = 8) -> None:
    """Labels, title, legend and grid: the finishing touches every panel gets."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(title)
    if legend:
        ax.legend(fontsize=fontsize)
    ax.grid(alpha=0.3)
    for axis in (ax.xaxis, ax.yaxis):   # the values themselves (-55.0 dBm), never an offset (-6e1 and 0.000...)
        fmt = axis.get_major_formatter()
        if isinstance(fmt, ScalarFormatter):
            fmt.set_useOffset(False)


def baseline_label(name: str, baseline: dict | None = None) -> str:
    """A baseline's name as the summary gives it, "(not flyable)" included where the plan says so."""
    label = BASELINE_NAMES.get(name, name)
    return label + (" (not flyable)" if baseline is not None and baseline.get("flyable") is False else "")


def fixed_layout(fig, *, left_in: float = 0.85, right_in: float = 0.35, top_in: float = 0.75, bottom_in: float = 0.6,
                 wspace_in: float = 0.95, hspace_in: float = 0.85) -> None:
    """Place a figure's grid of panels with margins and gaps in inches: room for a suptitle and the panels'
    titles above, tick labels and axis labels beside and below each panel (``right_in`` for a twin axis on the
    last column).  What tight_layout does, without measuring every tick label first — a third of a plot's
    time (1.7 s -> 1.15 s for check.png)."""
    width_in, height_in = fig.get_size_inches()
    gs = fig.axes[0].get_subplotspec().get_gridspec()
    nrows, ncols = gs.get_geometry()
    ax_w = (width_in - left_in - right_in - (ncols - 1) * wspace_in) / ncols
    ax_h = (height_in - top_in - bottom_in - (nrows - 1) * hspace_in) / nrows
    fig.subplots_adjust(left=left_in / width_in, right=1.0 - right_in / width_in, bottom=bottom_in / height_in,
                        top=1.0 - top_in / height_in, wspace=wspace_in / ax_w, hspace=hspace_in / ax_h)


BASELINE_NAMES = {"flyover": "baseline: fly-over (above the ship)",
                  "power_only": "baseline: power only (initial path)",
                  "trajectory_only": "baseline: trajectory only (constant power)",
                  "operator_loop": "baseline: operator's loop"}
BASELINE_STYLES = {"flyover": dict(color="tab:orange", ls=":", marker="s"),
                   "power_only": dict(color="tab:purple", ls="-.", marker="^"),
                   "trajectory_only": dict(color="tab:brown", ls="--", marker="v"),
                   "operator_loop": dict(color="tab:cyan", ls="-", marker="o")}


def _zoom(ax, points_km: np.ndarray, pad: float = 0.15, min_span_km: float = 2.0) -> None:
    """Axis limits around ``points_km`` (N, 2) with a margin, equal scale."""
    lo, hi = points_km.min(axis=0), points_km.max(axis=0)
    span = max(float(np.max(hi - lo)), min_span_km) * (1 + 2 * pad)
    mid = (lo + hi) / 2
    ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_aspect("equal", adjustable="box")


@dataclass(frozen=True)
class _PlanSeries:
    """The series of a ``result.json`` document that plan.png draws (positions in km, local frame)."""

    doc: dict
    sc: dict
    flyable: bool
    dt_s: float
    uav_km: np.ndarray            # waypoints (T, or T + 1 with the end waypoint)
    t_uav_s: np.ndarray
    ship_km: np.ndarray
    sat_km: np.ndarray            # (T, M, 3)
    tbs_km: np.ndarray
    launch_km: np.ndarray
    t_s: np.ndarray
    t_edges_s: np.ndarray

    @classmethod
    def of(cls, doc: dict[str, Any]) -> "_PlanSeries":
        slots, sc = doc["slots"], doc["scenario"]
        flyable = doc.get("flight", {}).get("model") == "autopilot"
        dt = doc["slot_s"]
        uav = np.array([s["uav_m"] for s in slots] + ([doc["end_waypoint_m"]] if flyable else [])) / 1000.0
        tbs = np.array(sc["tbs"]["position_m"]) / 1000.0
        launch = np.array(sc.get("launch", {}).get("position_m") or [tbs[0] * 1000, tbs[1] * 1000, 0.0]) / 1000.0
        t_s = np.array([s["t_s"] for s in slots])
        return cls(doc=doc, sc=sc, flyable=flyable, dt_s=dt, uav_km=uav, t_uav_s=np.arange(len(uav)) * dt,
                   ship_km=np.array([s["ship_m"] for s in slots]) / 1000.0,
                   sat_km=np.array([s["satellite_users_m"] for s in slots]) / 1000.0, tbs_km=tbs, launch_km=launch,
                   t_s=t_s, t_edges_s=np.append(t_s, t_s[-1] + dt))

    def slot_values(self, key: str) -> np.ndarray:
        return np.array([s[key] for s in self.doc["slots"]])

    def post(self, key: str) -> np.ndarray:
        """A per-slot value held to the end of the last slot (for ``step(where="post")``)."""
        values = self.slot_values(key)
        return np.append(values, values[-1])

    @property
    def users_label(self) -> str:
        return "protected satellite-served ship" + ("s" if self.sat_km.shape[1] > 1 else "")

    @property
    def service_area_km(self) -> np.ndarray:
        return np.vstack([self.uav_km[:, :2], self.ship_km[:, :2]])


def _panel_service_area(ax, d: _PlanSeries, baselines) -> None:
    ship, sat, uav = d.ship_km, d.sat_km, d.uav_km
    uav_label = ("UAV: planned waypoints, flown as straight legs" if d.flyable
                 else f"UAV: planned positions ({d.doc['method']})")
    ax.plot(ship[:, 0], ship[:, 1], "b.-", label="served ship (slot starts)")
    ax.annotate("", xy=ship[-1, :2], xytext=ship[-2, :2], arrowprops=dict(arrowstyle="->", color="b"))
    for j in range(sat.shape[1]):
        ax.plot(sat[:, j, 0], sat[:, j, 1], "rx" if d.sc["satellite_users"]["pattern"] != "ais" else "rx-", ms=5,
                lw=0.8, label=d.users_label if j == 0 else None)
    for name, pos in (baselines or {}).items():
        style = BASELINE_STYLES.get(name, dict(ls=":"))
        ax.plot(pos[:, 0] / 1000.0, pos[:, 1] / 1000.0, lw=1, ms=3,
                label=baseline_label(name, d.doc.get("baselines", {}).get(name)), **style)
    ax.plot(uav[:, 0], uav[:, 1], "go-", ms=4, lw=1.6, label=uav_label)
    ax.plot(uav[0, 0], uav[0, 1], "g>", ms=9, label="UAV at service start")
    _zoom(ax, d.service_area_km)
    _wind_arrow(ax, d.doc.get("weather"))
    label_axes(ax, "x east [km]", "y north [km]", "service area (local frame)", fontsize=7)


def _wind_arrow(ax, weather: dict | None) -> None:
    """The forecast wind as an arrow (where it blows to) in the panel's upper left corner, with its speed."""
    if not weather or not weather.get("wind_layers"):
        return
    layers = weather["wind_layers"]
    e, n = (sum(layer["wind_en_m_s"][i] for layer in layers) / len(layers) for i in (0, 1))
    speed = math.hypot(e, n)
    if speed == 0.0:
        return
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    size = 0.12 * min(x1 - x0, y1 - y0)
    cx, cy = x0 + 0.15 * (x1 - x0), y1 - 0.15 * (y1 - y0)
    ax.annotate("", xy=(cx + size * e / speed, cy + size * n / speed), xytext=(cx, cy),
                arrowprops=dict(arrowstyle="-|>", color="tab:cyan", lw=2))
    what = "wind" if len(layers) == 1 else f"wind (mean of {len(layers)} layers)"
    ax.text(cx, cy - 0.06 * (y1 - y0), f"{what} {speed:.1f} m/s", color="tab:cyan", fontsize=7, ha="center")


def _panel_route(ax, d: _PlanSeries) -> None:
    tbs, launch, uav, ship, sat = d.tbs_km, d.launch_km, d.uav_km, d.ship_km, d.sat_km
    ax.plot(tbs[0], tbs[1], "k^", ms=10, label="TBS (backhaul)")
    ax.plot(launch[0], launch[1], "ks", ms=7, mfc="none", label="launch and recovery")
    ax.plot([launch[0], uav[0, 0]], [launch[1], uav[0, 1]], "g:", lw=1, label="transit (not timed)")
    ax.plot(uav[:, 0], uav[:, 1], "g-", lw=2, label="service")
    ax.plot(ship[:, 0], ship[:, 1], "b-", lw=2, label="served ship")
    for j in range(sat.shape[1]):
        ax.plot(sat[:, j, 0], sat[:, j, 1], "r.", ms=3, label=d.users_label if j == 0 else None)
    everything = np.vstack([d.service_area_km, [tbs[:2], launch[:2]], sat.reshape(-1, 3)[:, :2]])
    _zoom(ax, everything, pad=0.08)
    label_axes(ax, "x east [km]", "y north [km]", "whole route", fontsize=7)


def _panel_altitude(ax, d: _PlanSeries) -> None:
    ax.plot(d.t_uav_s, d.uav_km[:, 2], "go-", ms=3, label="UAV waypoint altitude")
    ax.axhline(d.sc["uav"]["altitude_min_m"] / 1000.0, color="gray", ls="--", lw=1, label="altitude limits")
    ax.axhline(d.sc["uav"]["altitude_max_m"] / 1000.0, color="gray", ls="--", lw=1)
    label_axes(ax, "t [s] after service start", "z up [km]", "altitude")


def _panel_rate(ax, d: _PlanSeries) -> None:
    doc = d.doc
    if d.flyable:
        ax.step(d.t_edges_s, d.post("snr_db"), where="post", color="g",
                label="access SNR guaranteed (worst of the slot)")
        ax.plot(d.t_s, d.slot_values("snr_at_waypoint_db"), "g.", ms=5, label="access SNR at the waypoint")
    else:
        ax.plot(d.t_s, d.slot_values("snr_db"), "go-", ms=3, label="access SNR")
    ax.plot(d.t_s, d.slot_values("backhaul_snr_db"), "k--", lw=1, label="backhaul SNR")
    ax.set_xlabel("t [s] after service start")
    ax.set_ylabel("SNR [dB]")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.step(d.t_edges_s, d.post("rate_bps_hz"), where="post", color="m", lw=1,
             label="ergodic rate (worst of the slot)")
    ax2.set_ylabel("rate [bit/s/Hz]")
    lines, lines2 = ax.get_legend_handles_labels(), ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7)
    what = "guaranteed on the flown path" if d.flyable else "per slot"
    ax.set_title(f"{what}: min {doc['min_snr_db']:.2f} dB, {doc['min_rate_bps_hz']:.3f} bit/s/Hz", fontsize=10)


def _panel_power(ax, d: _PlanSeries) -> None:
    ax.step(d.t_edges_s, d.post("power_dbm"), where="post", color="g", label="UAV transmit power")
    ax.axhline(d.sc["uav"]["max_tx_power_dbm"], color="gray", ls="--", lw=1, label="P_max")
    label_axes(ax, "t [s] after service start", "power [dBm]", f"power per slot (energy {d.doc['energy_used_j']:.1f} "
               f"of {d.sc['uav']['energy_budget_j']:g} J)")


def _panel_interference(ax, d: _PlanSeries) -> None:
    ax.step(d.t_edges_s, d.post("interference_dbm"), where="post", color="r",
            label="interference at the most exposed protected ship" + (" (worst of the slot)" if d.flyable else ""))
    ax.axhline(d.sc["channel"]["interference_limit_dbm"], color="k", ls="--", lw=1, label="limit I0")
    label_axes(ax, "t [s] after service start", "interference [dBm]", "interference per slot")


def _panel_convergence(ax, d: _PlanSeries) -> None:
    doc = d.doc
    hist = doc["history_min_snr_db"]
    ax.plot(range(len(hist)), hist, "go-", ms=3, label=f"{doc['method']} ({doc['start']})")
    for name, b in doc["baselines"].items():
        if b["min_snr_db"] is not None:
            style = BASELINE_STYLES.get(name, {})
            ax.axhline(b["min_snr_db"], ls=style.get("ls", ":"), color=style.get("color"), lw=1,
                       label=f"{baseline_label(name, b)}: {b['min_snr_db']:.2f} dB")
    label_axes(ax, "outer iteration", "min SNR [dB]", "convergence", fontsize=7)


def _panel_summary(ax, d: _PlanSeries) -> None:
    doc, sc = d.doc, d.sc
    ax.axis("off")
    text = [f"method {doc['method']}, flight model {doc.get('flight', {}).get('model', 'paper')}",
            f"{len(doc['slots'])} slots x {d.dt_s:g} s"
            + (f", from {doc['start_utc']}" if doc.get("start_utc") else ""),
            f"min rate {doc['min_rate_bps_hz']:.3f} bit/s/Hz ({doc['min_throughput_mbit_s']:.1f} Mbit/s)",
            f"energy {doc['energy_used_j']:.0f} / {sc['uav']['energy_budget_j']:g} J",
            f"P_max {sc['uav']['max_tx_power_dbm']:g} dBm, I0 {sc['channel']['interference_limit_dbm']:g} dBm, "
            f"K {sc['channel']['rician_k']:g}"]
    if sc.get("ship", {}).get("track_note"):
        text.append("ship track: AIS MMSI " + str(sc["ship"].get("mmsi")))
    if doc.get("weather"):
        text.append("weather: " + doc["weather"]["description"][:60])
    ax.text(0.0, 1.0, "\n".join(text), va="top", fontsize=10, family="monospace", transform=ax.transAxes)


def plot_plan(doc: dict[str, Any], path: Path, *, baselines: dict[str, np.ndarray] | None = None) -> None:
    """Draw the plan of a ``result.json`` document into ``path`` (PNG).

    Panels: the service area (zoomed: the UAV's legs, the ship's and the protected vessels' tracks,
    the baselines), the whole route (TBS, launch site, transit), altitude, SNR and rate, power
    (every slot, the last included), interference, convergence. ``baselines`` optionally maps a
    name to (T, 3) baseline positions [m] to draw.
    """
    fig = plan_figure(doc, baselines=baselines)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plan_figure(doc: dict[str, Any], *, baselines: dict[str, np.ndarray] | None = None):
    """The figure :func:`plot_plan` saves (for a caller that reads its panels)."""
    d = _PlanSeries.of(doc)
    fig, axes = plt.subplots(2, 4, figsize=(21, 9.5))
    _panel_service_area(axes[0, 0], d, baselines)
    if doc.get("airspace"):
        draw_zones(axes[0, 0], scenario_from_dict(doc["scenario"]), scale=1e-3)
        _zoom(axes[0, 0], d.service_area_km)
    _panel_route(axes[0, 1], d)
    _panel_altitude(axes[0, 2], d)
    _panel_rate(axes[0, 3], d)
    _panel_power(axes[1, 0], d)
    _panel_interference(axes[1, 1], d)
    _panel_convergence(axes[1, 2], d)
    _panel_summary(axes[1, 3], d)
    fig.suptitle(f"uavplan plan — {len(doc['slots'])} slots x {d.dt_s:g} s, method {doc['method']}, "
                 f"flight model {doc.get('flight', {}).get('model', 'paper')}")
    fixed_layout(fig, right_in=0.85, wspace_in=1.05)   # the rate panel's own axis on the right
    return fig


def draw_zones(ax, scenario: Scenario, *, scale: float = 1.0) -> None:
    """The ``[airspace]`` fence on a map of the local frame: the operating area's edge (green), the keep-out zones
    (red, shaded), drawn in metres x ``scale``."""
    from matplotlib.patches import Circle, Patch, Polygon

    for z in scenario.zones():
        colour = "tab:green" if z.inclusion else "tab:red"
        patch: Patch = (Circle(tuple(z.center_m * scale), z.radius_m * scale) if z.is_circle
                        else Polygon(z.vertices_m * scale, closed=True))
        patch.set(facecolor="none" if z.inclusion else colour, alpha=0.9 if z.inclusion else 0.25,
                  edgecolor=colour, lw=1.2, label=z.name)
        ax.add_patch(patch)


def plot_check(result: CheckResult, scenario: Scenario, path: Path) -> None:
    """``check.png``: flown vs planned track, altitude, rate and interference over time, speed and bank, the
    battery."""
    fig = check_figure(result, scenario)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _battery_panel(ax, result: CheckResult) -> None:
    """The charge left [mAh] along the flight (mission time), the reserve and what each timed waypoint had left."""
    b, doc = result.endurance, result.doc
    ax.set_title("battery")
    if b is None:
        ax.text(0.5, 0.5, "no battery budget", ha="center", va="center", transform=ax.transAxes)
        return
    lead = doc["launch_lead_s"]
    ax.plot(b.t_s - lead, b.capacity_mah - b.consumed_t_mah, "g-", lw=1, label="left (energy model, flown path)")
    ax.axhline(b.reserve_mah, color="r", ls="--", lw=1, label=f"reserve {b.reserve_mah:.0f} mAh")
    timed = [(w["arrival_t_s"], w["remaining_mah"]) for w in doc["waypoints"]
             if w.get("remaining_mah") is not None and w["planned_t_s"] is not None and w["arrival_t_s"] is not None]
    if timed:
        ax.plot(*zip(*timed), "k.", ms=4, label="at the timed waypoints")
    ax.set_ylim(0.0, b.capacity_mah * 1.05)
    e = doc["endurance"]
    label_axes(ax, "mission time [s]", "charge left [mAh]",
               f"battery: {e['consumed_mah']:.0f} of {e['capacity_mah']:.0f} mAh, margin {e['margin_mah']:.0f} mAh")


def check_figure(result: CheckResult, scenario: Scenario):
    """The figure of ``check.png`` (the caller saves and closes it)."""
    tr, cm, doc = result.track, result.comms, result.doc
    mt = result.mission_t_s
    fig, axes = plt.subplots(2, 4, figsize=(22, 9))
    ax = axes[0, 0]
    ax.plot(tr.pos_local_m[:, 0] / 1e3, tr.pos_local_m[:, 1] / 1e3, "g-", lw=1, label="flown")
    if result.planned_local_m.size:
        ax.plot(result.planned_local_m[:, 0] / 1e3, result.planned_local_m[:, 1] / 1e3, "ko--", ms=3, lw=0.8,
                label="planned waypoints")
    ship = np.array([scenario.ship.start_m, scenario.ship.end_m]) / 1e3
    ax.plot(ship[:, 0], ship[:, 1], "b-", lw=2, label="ship track")
    ax.plot(tr.home_local_m[0] / 1e3, tr.home_local_m[1] / 1e3, "k^", label="home")
    draw_zones(ax, scenario, scale=1e-3)
    label_axes(ax, "x east [km]", "y north [km]", "track, local frame")
    ax = axes[0, 1]
    ax.plot(mt, tr.pos_local_m[:, 2], "g-", lw=1, label="flown")
    ax.axhline(scenario.uav.altitude_min_m, color="gray", ls="--", lw=1, label="z limits")
    ax.axhline(scenario.uav.altitude_max_m, color="gray", ls="--", lw=1)
    ax.axvspan(0, scenario.duration_s, color="y", alpha=0.1, label="service")
    label_axes(ax, "mission time [s] (0 = service start)", "z up [m]", "altitude")
    ax = axes[0, 2]
    ax.plot(mt, tr.airspeed_m_s, "g-", lw=1, label="airspeed")
    ax.axhline(scenario.uav.speed_min_m_s, color="gray", ls="--", lw=1)
    ax.axhline(scenario.uav.speed_max_m_s, color="gray", ls="--", lw=1)
    ax.set_xlabel("mission time [s]")
    ax.set_ylabel("airspeed [m/s]")
    ax2 = ax.twinx()
    ax2.plot(mt, tr.bank_deg, "m-", lw=0.6, alpha=0.7, label="bank")
    ax2.set_ylabel("bank [deg]")
    ax.set_title("speed and bank")
    ax.grid(alpha=0.3)
    ax = axes[1, 0]
    ax.plot(cm.t_s, cm.rate_bps_hz, "g-", lw=1, label="flown (end-to-end)")
    if doc["min_rate_planned_bps_hz"] is not None:
        ax.axhline(doc["min_rate_planned_bps_hz"], color="k", ls="--", lw=1, label="planned minimum")
    label_axes(ax, "mission time [s]", "ergodic rate [bit/s/Hz]",
               f"rate: flown min {doc['min_rate_flown_bps_hz']} vs planned {doc['min_rate_planned_bps_hz']}")
    ax = axes[1, 1]
    ax.plot(cm.t_s, cm.interference_dbm, "r-", lw=1, label="interference")
    ax.axhline(scenario.channel.interference_limit_dbm, color="k", ls="--", lw=1, label="I0")
    label_axes(ax, "mission time [s]", "interference [dBm]", "interference at the protected user")
    ax = axes[1, 2]
    errs = [(w["seq"], w["error_s"]) for w in doc["waypoints"] if w["error_s"] is not None]
    if errs:
        ax.bar([str(s) for s, _ in errs], [e for _, e in errs], color="c")
    ax.set_xlabel("waypoint seq")
    ax.set_ylabel("arrival - plan [s]")
    ax.set_title("waypoint timing")
    ax.grid(alpha=0.3)
    _battery_panel(axes[0, 3], result)
    axes[1, 3].axis("off")
    e = doc.get("endurance") or {}
    if e:
        lines = [f"capacity {e['capacity_mah']:.0f} mAh, reserve {e['reserve_mah']:.0f} mAh",
                 f"drawn launch to home {e['consumed_mah']:.0f} mAh ({e['flight']} flight)",
                 *(f"  {k.replace('_', ' ')}: {v:.0f} mAh" for k, v in e["phases_mah"].items() if v >= 0.5),
                 f"left at the service start {e['remaining_at_service_start_mah']:.0f} mAh",
                 f"left at the return's start {e['remaining_at_return_start_mah']:.0f} mAh",
                 f"left at home {e['remaining_at_home_mah']:.0f} mAh (margin {e['margin_mah']:.0f})"]
        axes[1, 3].text(0.0, 1.0, "\n".join(lines), va="top", ha="left", family="monospace", fontsize=9,
                        transform=axes[1, 3].transAxes)
        axes[1, 3].set_title("battery budget (check.json endurance)")
    fig.suptitle(f"uavplan check — {doc['verdict']}" + (f": {doc['reasons'][0][:110]}" if doc["reasons"] else ""))
    fixed_layout(fig, right_in=0.35, wspace_in=1.6)    # the bank's axis on the right of speed and bank
    return fig


