"""``uavplan reproduce``: the seed paper's Figs. 3-8 as PNG + CSV, with both methods and the baselines.

Figures (numbering of the seed paper's text; the published version numbers them one higher):

* fig3 — min ergodic rate vs P_max (22..36 dBm), K = 30, I0 = -40 dBm, E0 = 500 J
* fig4 — the same with K = 10
* fig5 — vs P_max (30..40 dBm) for I0 in {-55, -40} dBm, E0 = 3e4 J, K = 31.3
* fig6 — vs E0 (100..10 000 J) for I0 in {-60, -55, -50} dBm, P_max = 40 dBm, with the paper's
  initial trajectory per I0 ([x, y, z_min], [3x/4, ...], [x/2, ...])
* fig7 — the optimised x-y trajectory at P_max = 40 dBm, I0 = -55 dBm, E0 = 4000 J, K = 31.3
* fig8 — the maximum number of outer iterations over 100 seeded random scenes (protected user
  8 km from the ship in a random direction per slot), P_max 22..38 dBm, I0 in {-55, -40} dBm,
  E0 in {500, 4000} J, for both methods

Rates are exact (the series of :mod:`uavplan.model.rate`); ``monte_carlo_rounds`` adds the paper's
Monte Carlo estimate.  Every figure is a sweep (:mod:`uavplan.app.sweep`): parallel over the cores
and resumable — a re-run with the same ``--out`` reuses every finished point.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from uavplan.app.paper_figures import figure_points
from uavplan.app.sweep import SweepSpec, run_sweep
from uavplan.errors import InputError
from uavplan.model.scenario import PRESETS
from uavplan.optimise.planner import plan_scenario
from uavplan.output import dump_json

__all__ = ["FIGURES", "figure_spec", "reproduce"]

FIGURES = ("fig3", "fig4", "fig5", "fig6", "fig7", "fig8")
BASELINES = (("flyover", "fly-over", ":"), ("power_only", "power only", "-."),
             ("trajectory_only", "trajectory only", "--"))


def figure_spec(name: str, *, quick: bool = False, monte_carlo_rounds: int = 0, scenes: int | None = None) -> SweepSpec:
    """The sweep behind one figure; ``scenes``: fig8's random scenes per point (default 100, ``quick`` 10)."""
    base = PRESETS["paper-model"]
    if name in ("fig3", "fig4", "fig5", "fig6"):
        points = figure_points(name)
        rounds = monte_carlo_rounds
    elif name == "fig7":
        points = [{}]
        rounds = 0
    elif name == "fig8":
        p_values = [22.0, 30.0, 38.0] if quick else [22.0, 26.0, 30.0, 34.0, 38.0]
        scenes = scenes if scenes is not None else 10 if quick else 100
        points = [{"uav.max_tx_power_dbm": p, "channel.interference_limit_dbm": i0, "uav.energy_budget_j": e0,
                   "satellite_users.pattern": "random", "solver.seed": k}
                  for p in p_values for i0 in (-55.0, -40.0) for e0 in (500.0, 4000.0) for k in range(scenes)]
        rounds = 0
    else:
        raise KeyError(name)
    keys = tuple(sorted({k for pt in points for k in pt}))
    return SweepSpec(name=name, base=base, points=points, methods=("fast", "paper"), monte_carlo_rounds=rounds,
                     keys=keys)


def _read_rows(path: Path) -> list[dict[str, Any]]:
    with open(path, encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in list(r.items()):
            try:
                r[k] = float(v) if v not in ("", None) and k not in ("point_id", "method", "status", "message",
                                                                     "satellite_users.pattern") else v
            except ValueError:
                pass
    return rows


def _plot_rate_figure(name: str, rows: list[dict], path: Path, *, x_key: str, group_key: str | None, title: str,
                      logx: bool = False) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5))
    groups = sorted({r[group_key] for r in rows}) if group_key else [None]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for gi, g in enumerate(groups):
        sel = [r for r in rows if group_key is None or r[group_key] == g]
        label_g = "" if g is None else f", I0 = {g:g} dBm"
        for method, style, marker in (("fast", "-", "o"), ("paper", "-", "s")):
            pts = sorted((r[x_key], r["min_rate_bps_hz"]) for r in sel if r["method"] == method and r["status"] == "ok")
            if pts:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, style, marker=marker, ms=4, color=colors[(2 * gi + (method == "paper")) % len(colors)],
                        label=f"{method}{label_g}")
            mc = sorted((r[x_key], r.get("min_rate_mc_bps_hz")) for r in sel if r["method"] == method
                        and isinstance(r.get("min_rate_mc_bps_hz"), float))
            if mc and method == "fast":
                xs, ys = zip(*mc)
                ax.plot(xs, ys, "x", color="k", ms=5, label=f"fast, Monte Carlo{label_g}" if gi == 0 else None)
        for key, label, ls in BASELINES:
            pts = sorted((r[x_key], r[f"{key}_min_rate_bps_hz"]) for r in sel
                         if r["method"] == "fast" and r["status"] == "ok")
            if pts:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, ls, color="gray", lw=1, label=f"{label}{label_g}" if gi == 0 or group_key else None)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel({"uav.max_tx_power_dbm": "P_max [dBm]", "uav.energy_budget_j": "E0 [J]"}[x_key])
    ax.set_ylabel("minimum ergodic rate [bit/s/Hz]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig7(out: Path, cache: Path) -> dict[str, Any]:
    """Plan the default scenario with both methods and draw the x-y trajectories."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    docs = {}
    for method in ("fast", "paper"):
        f = cache / f"fig7_{method}.json"
        if f.exists():
            docs[method] = json.loads(f.read_text(encoding="utf-8"))
        else:
            docs[method] = plan_scenario(PRESETS["paper-model"], method=method).doc
            f.write_text(dump_json(docs[method]), encoding="utf-8")
    fig, ax = plt.subplots(figsize=(8, 5.5))
    d = docs["fast"]
    ship = np.array([s["ship_m"] for s in d["slots"]]) / 1e3
    sat = np.array([s["satellite_users_m"][0] for s in d["slots"]]) / 1e3
    ax.plot(0, 0, "k^", ms=9, label="TBS")
    ax.plot(ship[:, 0], ship[:, 1], "b.-", label="ship")
    ax.plot(sat[:, 0], sat[:, 1], "rx", label="satellite users")
    rows = []
    for method, style in (("fast", "go-"), ("paper", "ms--")):
        uav = np.array([s["uav_m"] for s in docs[method]["slots"]]) / 1e3
        ax.plot(uav[:, 0], uav[:, 1], style, ms=4,
                label=f"UAV, {method} ({docs[method]['min_rate_bps_hz']:.3f} bit/s/Hz)")
        for s in docs[method]["slots"]:
            rows.append([method, s["index"], *s["uav_m"], s["power_dbm"], s["snr_db"], s["rate_bps_hz"]])
    ax.set_xlabel("x [km]")
    ax.set_ylabel("y [km]")
    ax.set_title("Fig. 7: optimised trajectory, P_max = 40 dBm, I0 = -55 dBm, E0 = 4000 J, K = 31.3", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig7.png", dpi=110)
    plt.close(fig)
    with open(out / "fig7.csv", "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["method", "slot", "x_m", "y_m", "z_m", "power_dbm", "snr_db", "rate_bps_hz"])
        w.writerows(rows)
    return {m: docs[m]["min_rate_bps_hz"] for m in docs}


def _fig8(rows: list[dict], out: Path) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    combos = sorted({(r["channel.interference_limit_dbm"], r["uav.energy_budget_j"]) for r in rows})
    ps = sorted({r["uav.max_tx_power_dbm"] for r in rows})
    table = []
    fig, ax = plt.subplots(figsize=(8, 5.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ci, (i0, e0) in enumerate(combos):
        for method, ls in (("fast", "-"), ("paper", "--")):
            maxima, means = [], []
            for p in ps:
                its = [r["iterations"] for r in rows if r["method"] == method and r["uav.max_tx_power_dbm"] == p
                       and r["channel.interference_limit_dbm"] == i0 and r["uav.energy_budget_j"] == e0
                       and r["status"] == "ok"]
                maxima.append(max(its) if its else np.nan)
                means.append(float(np.mean(its)) if its else np.nan)
                table.append([method, i0, e0, p, len(its), maxima[-1], means[-1]])
            ax.plot(ps, maxima, ls, marker="o" if method == "fast" else "s", ms=4, color=colors[ci % len(colors)],
                    label=f"{method}, I0 = {i0:g} dBm, E0 = {e0:g} J")
    ax.set_xlabel("P_max [dBm]")
    ax.set_ylabel("maximum outer iterations over the scenes")
    scenes = max(t[4] for t in table) if table else 0
    ax.set_title(f"Fig. 8: convergence, {scenes} seeded random scenes per point", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig8.png", dpi=110)
    plt.close(fig)
    with open(out / "fig8.csv", "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["method", "interference_limit_dbm", "energy_budget_j", "max_tx_power_dbm", "scenes",
                    "max_iterations", "mean_iterations"])
        w.writerows(table)
    return {m: int(np.nanmax([t[5] for t in table if t[0] == m])) for m in ("fast", "paper")}


def reproduce(out_dir: str | Path, *, figures=FIGURES, quick: bool = False, monte_carlo_rounds: int = 0,
              workers: int | None = None, scheduler=None, progress: Callable[[str, int, int], None] | None = None,
              scenes: int | None = None) -> dict[str, Any]:
    """Regenerate the figures into ``out_dir``; returns a summary per figure (``scenes``: see :func:`figure_spec`)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a directory; give a directory (re-running reuses it)")
    if not out.resolve().parent.is_dir():
        raise InputError(f"--out {out}: parent directory {out.resolve().parent} does not exist")
    cache = out / ".sweeps"
    if cache.exists() and not cache.is_dir():
        raise InputError(f"--out {out}: {cache} is not a directory; this is not a reproduce directory")
    cache.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {}
    titles = {
        "fig3": "Fig. 3: K = 30, I0 = -40 dBm, E0 = 500 J",
        "fig4": "Fig. 4: K = 10, I0 = -40 dBm, E0 = 500 J",
        "fig5": "Fig. 5: E0 = 3e4 J, K = 31.3",
        "fig6": "Fig. 6: P_max = 40 dBm, K = 31.3 (initial trajectory per I0 as the paper)",
    }
    for name in figures:
        if name not in FIGURES:
            raise KeyError(name)
        if name == "fig7":
            summary[name] = _fig7(out, cache)
            continue
        spec = figure_spec(name, quick=quick, monte_carlo_rounds=monte_carlo_rounds, scenes=scenes)
        state = {"done": 0, "total": 0}

        def on_total(n, _name=name, _state=state):
            _state["total"] = n
            if progress:
                progress(_name, 0, n)

        def tick(k, _name=name, _state=state):
            _state["done"] += k
            if progress:
                progress(_name, _state["done"], _state["total"])

        res = run_sweep(spec, cache / name, workers=workers, scheduler=scheduler, progress=tick, on_total=on_total)
        rows = _read_rows(Path(res["results"]))
        (out / f"{name}.csv").write_text(Path(res["results"]).read_text(encoding="utf-8"), encoding="utf-8")
        if name == "fig8":
            summary[name] = _fig8(rows, out)
        else:
            x_key = "uav.energy_budget_j" if name == "fig6" else "uav.max_tx_power_dbm"
            group = "channel.interference_limit_dbm" if name in ("fig5", "fig6") else None
            _plot_rate_figure(name, rows, out / f"{name}.png", x_key=x_key, group_key=group, title=titles[name],
                              logx=name == "fig6")
            summary[name] = {m: [r["min_rate_bps_hz"] for r in rows if r["method"] == m and r["status"] == "ok"]
                             for m in ("fast", "paper")}
        summary[name + "_sweep"] = {"computed": res["computed"], "reused": res["reused"], "wall_s": res["wall_s"]}
    return summary
