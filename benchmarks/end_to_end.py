"""Benchmark: ``uavplan plan`` of the default end to end, and a warm re-plan in flight, with where the time goes.

    python benchmarks/end_to_end.py [--repeat N]

1. ``uavplan plan --out DIR`` (check included: the README's main command) in a fresh process, for the default (the
   autopilot model) and the paper-model preset (``[flight] model = "paper"``) in the same run, median of N, with
   the envelope cache warm (a user's second plan: the first probes the airframe once, cold column) — whole-process
   wall time, as a user waits for it.
2. Where the default's time goes, in one fresh process: the imports of the command, the envelope (probe flights or
   the disk cache), the solve, the export, the check and the two pictures.
3. A warm re-plan of a 20-slot remainder (examples/small_uav.toml from waypoint 11, its ship turned 60 deg): what
   ``fly --ais --replan`` computes between the departure and the upload — the re-plan, the export of its mission and
   the join — in a process that has planned before (the flight's own).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
try:
    import uavplan  # noqa: F401 — the installed package (compiled by `pip install .`), as a user runs it
except ImportError:
    sys.path.insert(0, str(ROOT))

STAGES = r'''
import json, sys, time
t0 = time.perf_counter()
from uavplan.app.cli import main  # noqa: F401 (what `uavplan plan` imports before it reads its input)
from uavplan.app import pipeline
from uavplan.app.commands import plan  # noqa: F401
t_import = time.perf_counter() - t0
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import params_for
import uavplan.arduplane.envelope as envelope
from uavplan.app.plots import plot_plan, plot_check
t_plots_import = time.perf_counter() - t0 - t_import
sc = PRESETS["paper"]
t1 = time.perf_counter(); envelope.flight_envelope(sc, params_for(sc)); t_env = time.perf_counter() - t1
run = pipeline.run_pipeline(sc, check=True)
out = sys.argv[1]
t2 = time.perf_counter()
plot_plan(run.outcome.doc, f"{out}/plan.png")
plot_check(run.check, sc, f"{out}/check.png")
t_plots = time.perf_counter() - t2
w = run.wall_s
print(json.dumps({"imports": t_import, "envelope": t_env, "solve": w["plan"], "export": w["export"],
                  "check": w["check"], "plots": t_plots, "matplotlib import": t_plots_import}))
'''


def _fresh(cmd: list[str], env: dict) -> float:
    """Whole-process wall time, run outside the checkout (inside it ``python -m uavplan`` would import the source
    tree — the plain-Python flight model — instead of the installed, compiled package)."""
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=tempfile.gettempdir())
    return time.perf_counter() - t0


def _plan_cmd(out: Path, scenario: Path | None, *extra: str) -> list[str]:
    return [sys.executable, "-m", "uavplan", "plan", *([str(scenario)] if scenario else []), "--out", str(out), *extra]


def end_to_end(repeat: int) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="uavplan-e2e-"))
    paper = tmp / "paper_model.toml"
    paper.write_text('[flight]\nmodel = "paper"\n', encoding="utf-8")
    env = {**os.environ, "UAVPLAN_CACHE_DIR": str(tmp / "cache")}
    cold = _fresh(_plan_cmd(tmp / "cold", None), env)          # probes the airframe, fills the cache
    times: dict[str, list[float]] = {"paper": [], "default": [], "wait": []}
    for n in range(repeat):
        times["paper"].append(_fresh(_plan_cmd(tmp / f"p{n}", paper), env))
        times["default"].append(_fresh(_plan_cmd(tmp / f"d{n}", None), env))
        times["wait"].append(_fresh(_plan_cmd(tmp / f"w{n}", None, "--plots", "wait"), env))
    p, d = statistics.median(times["paper"]), statistics.median(times["default"])
    w = statistics.median(times["wait"])
    print(f"uavplan plan --out DIR (check included), fresh process, median of {repeat}:")
    print(f"  {'scenario':<34}{'wall [s]':>9}{'vs paper model':>16}")
    print(f"  {'paper-model preset':<34}{p:>9.2f}{1.0:>15.2f}x")
    print(f"  {'default (autopilot model)':<34}{d:>9.2f}{d / p:>15.2f}x")
    print(f"  {'default, first plan (cold cache)':<34}{cold:>9.2f}{cold / p:>15.2f}x")
    print(f"  {'default, --plots wait (drawn first)':<34}{w:>9.2f}{w / p:>15.2f}x")
    print("  (the figures are drawn in the background after the exit, but with --plots wait)")
    out = tmp / "stages"
    out.mkdir()
    got = subprocess.run([sys.executable, "-c", STAGES, str(out)], check=True, capture_output=True, text=True, env=env,
                         cwd=tempfile.gettempdir())
    stages = json.loads(got.stdout.strip().splitlines()[-1])
    print("\nwhere the default's time goes (one fresh process, envelope cache warm):")
    for name in ("imports", "matplotlib import", "envelope", "solve", "export", "check", "plots"):
        print(f"  {name:<20}{stages[name]:>7.3f} s")


def warm_replan(repeat: int) -> None:
    import numpy as np

    sys.path.append(str(ROOT))          # tests/live_ais.py (the installed package stays first on the path)
    from mission_io.export import make_export
    from mission_io.remainder import join_remainder
    from tests.live_ais import turning_ship
    from uavplan.arduplane.envelope import flight_envelope
    from uavplan.model.scenario import load_scenario
    from uavplan.model.vehicle import params_for
    from uavplan.optimise.planner import plan_scenario
    from uavplan.optimise.replan import live_scenario, replan_remainder
    from uavplan.optimise.result import read_result
    from uavplan.voyage.ais import AisReport

    sc = load_scenario(ROOT / "examples" / "small_uav.toml")
    params = params_for(sc)
    plan = plan_scenario(sc, params=params)
    old = make_export(read_result(plan.doc), params=params)
    wp = read_result(plan.doc).waypoints_m
    t0_unix = 1_780_000_000
    _, rows = turning_ship(sc, start_unix_s=t0_unix, turn_at_s=80.0, turn_deg=60.0, slow_to=0.6, mmsi=1)
    heard = [AisReport(mmsi=1, t_unix_s=r[0], lat_deg=r[1], lon_deg=r[2], sog_m_s=r[3], cog_deg=r[4], where="")
             for r in rows if r[0] <= t0_unix + 104]
    k = 11
    env = flight_envelope(sc, params)
    used = float(sum(s["power_w"] for s in plan.doc["slots"][:k]) * sc.time.slot_s)
    parts = {"live track": [], "re-plan (solve)": [], "export": [], "join": [], "total": []}
    for _ in range(repeat + 1):
        t0 = time.perf_counter()
        live = live_scenario(sc, heard, start_unix_s=t0_unix)
        t1 = time.perf_counter()
        rp = replan_remainder(sc, live, params, wp, k, sc.uav.energy_budget_j - used, envelope=env,
                              old_model=plan.model)
        t2 = time.perf_counter()
        exp = make_export(read_result(rp.doc), params=params, speed_policy="clamp")
        t3 = time.perf_counter()
        join_remainder(old.mission, old.schedule, int(old.waypoint_seqs[k]), exp, k * sc.time.slot_s)
        t4 = time.perf_counter()
        for name, v in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0)):
            parts[name].append(v)
    print(f"\nwarm re-plan of a {sc.time.slots - k}-slot remainder (small_uav from waypoint {k}; ship turned 60 deg), "
          f"median of {repeat} after one warm-up:")
    for name, v in parts.items():
        print(f"  {name:<20}{statistics.median(v[1:]):>7.3f} s")
    print(f"  guarantee {rp.guarantee_bps_hz:.3f} bit/s/Hz (the rest of the old plan against the live track: "
          f"{rp.old_guarantee_bps_hz:.3f}); slot {sc.time.slot_s:g} s")
    assert np.isfinite(rp.guarantee_bps_hz)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    end_to_end(args.repeat)
    warm_replan(args.repeat)


if __name__ == "__main__":
    main()
