"""``plan.png``: trajectory (x-y, x-z), SNR/rate and power per slot, convergence."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_plan", "label_axes"]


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


def plot_plan(doc: dict[str, Any], path: Path, *, baselines: dict[str, np.ndarray] | None = None) -> None:
    """Draw the plan of a ``result.json`` document into ``path`` (PNG).

    ``baselines`` optionally maps a name to (T, 3) baseline positions [m] to draw in x-y.
    """
    slots = doc["slots"]
    flyable = doc.get("flight", {}).get("model") == "autopilot"
    uav = np.array([s["uav_m"] for s in slots] + ([doc["end_waypoint_m"]] if flyable else [])) / 1000.0
    ship = np.array([s["ship_m"] for s in slots]) / 1000.0
    sat = np.array([s["satellite_users_m"] for s in slots]) / 1000.0
    tbs = np.array(doc["scenario"]["tbs"]["position_m"]) / 1000.0
    t_s = np.array([s["t_s"] for s in slots])
    snr_db = np.array([s["snr_db"] for s in slots])
    rate = np.array([s["rate_bps_hz"] for s in slots])
    power_dbm = np.array([s["power_dbm"] for s in slots])
    backhaul_db = np.array([s["backhaul_snr_db"] for s in slots])
    interf_dbm = np.array([s["interference_dbm"] for s in slots])
    limit_dbm = doc["scenario"]["channel"]["interference_limit_dbm"]
    pmax_dbm = doc["scenario"]["uav"]["max_tx_power_dbm"]

    fig, axes = plt.subplots(2, 3, figsize=(16, 9))
    ax = axes[0, 0]
    ax.plot(tbs[0], tbs[1], "k^", ms=10, label="TBS")
    ax.plot(ship[:, 0], ship[:, 1], "b.-", label="ship")
    for j in range(sat.shape[1]):
        ax.plot(sat[:, j, 0], sat[:, j, 1], "rx", label="satellite users" if j == 0 else None)
    for name, pos in (baselines or {}).items():
        ax.plot(pos[:, 0] / 1000.0, pos[:, 1] / 1000.0, ":", lw=1, label=name)
    ax.plot(uav[:, 0], uav[:, 1], "go-", ms=3,
            label="UAV waypoints (flown as straight legs)" if flyable else f"UAV ({doc['method']})")
    label_axes(ax, "x east [km]", "y north [km]", "trajectory, x-y (local frame)")

    ax = axes[0, 1]
    ax.plot(uav[:, 0], uav[:, 2], "go-", ms=3, label="UAV")
    ax.plot(ship[:, 0], ship[:, 2], "b.-", label="ship")
    ax.axhline(doc["scenario"]["uav"]["altitude_min_m"] / 1000.0, color="gray", ls="--", lw=1, label="z limits")
    ax.axhline(doc["scenario"]["uav"]["altitude_max_m"] / 1000.0, color="gray", ls="--", lw=1)
    label_axes(ax, "x east [km]", "z up [km]", "trajectory, x-z")

    ax = axes[0, 2]
    if flyable:
        ax.step(np.append(t_s, t_s[-1] + doc["slot_s"]), np.append(snr_db, snr_db[-1]), where="post", color="g",
                label="access SNR guaranteed (worst of the slot)")
        ax.plot(t_s, [s["snr_at_waypoint_db"] for s in slots], "g.", ms=5, label="access SNR at the waypoint")
    else:
        ax.plot(t_s, snr_db, "go-", ms=3, label="access SNR")
    ax.plot(t_s, backhaul_db, "k--", lw=1, label="backhaul SNR")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("SNR [dB]")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(t_s, rate, "m.-", ms=3, label="ergodic rate")
    ax2.set_ylabel("rate [bit/s/Hz]")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=8)
    what = "guaranteed on the flown path" if flyable else "per slot"
    ax.set_title(f"{what}: min SNR {doc['min_snr_db']:.2f} dB, min rate {doc['min_rate_bps_hz']:.3f} bit/s/Hz",
                 fontsize=10)

    ax = axes[1, 0]
    ax.step(t_s, power_dbm, where="post", color="g", label="UAV power")
    ax.axhline(pmax_dbm, color="gray", ls="--", lw=1, label="P_max")
    label_axes(ax, "t [s]", "power [dBm]", f"power per slot (energy used {doc['energy_used_j']:.1f} J)")

    ax = axes[1, 1]
    ax.plot(t_s, interf_dbm, "r.-", label="interference at the protected user" + (" (worst of the slot)" if flyable
                                                                                   else ""))
    ax.axhline(limit_dbm, color="k", ls="--", lw=1, label="I0")
    label_axes(ax, "t [s]", "interference [dBm]", "interference per slot")

    ax = axes[1, 2]
    hist = doc["history_min_snr_db"]
    ax.plot(range(len(hist)), hist, "go-", ms=3, label=f"{doc['method']} ({doc['start']})")
    for name, b in doc["baselines"].items():
        if b["min_snr_db"] is not None:
            ax.axhline(b["min_snr_db"], ls=":", lw=1, label=f"{name} {b['min_snr_db']:.2f} dB")
    label_axes(ax, "outer iteration", "min SNR [dB]", "convergence")

    model = doc.get("flight", {}).get("model", "paper")
    fig.suptitle(f"uavplan plan — {len(slots)} slots x {doc['slot_s']:g} s, method {doc['method']}, "
                 f"flight model {model}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
