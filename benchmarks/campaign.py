"""How long a campaign takes to plan, and how many vehicles it asks for: ``uavplan campaign`` of
benchmarks/campaign_12h.toml (12 hours, 4320 slots of 10 s, SITL's plane) as a whole process, and of
benchmarks/campaign_survey_2h.toml (a survey vessel along a coast for two hours, a 10-minute turnaround).

    python benchmarks/campaign.py                 # the 12-hour campaign, all cores
    python benchmarks/campaign.py --hours 3 --workers 1 2    # a shorter one, 1 and 2 workers side by side
    python benchmarks/campaign.py --survey        # the 2-hour survey
    python benchmarks/campaign.py --survey --workers 1 2 --dask 2    # local pools of 1 and 2, a Dask cluster of 2

Every run is cold (its own sortie cache). Prints one row per run: wall time, sorties, vehicles beside the fewest
any schedule could use (campaign.json's ``vehicles_lower_bound``), the sorties home with charge unused, the mean wall
time of one sortie, and the ratio to the first row.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
if sys.path and Path(sys.path[0]).resolve() == HERE:
    sys.path.pop(0)                  # benchmarks/sim.py is not the sim package (a Dask scheduler here unpickles it)


def _run(hours: float, workers: int | None, tmp: Path, survey: bool = False, scheduler: str | None = None) -> dict:
    if survey:
        text = (HERE / "campaign_survey_2h.toml").read_text(encoding="utf-8")
        hours = 2.0
    else:
        text = (HERE / "campaign_12h.toml").read_text(encoding="utf-8")
        slots = int(round(hours * 360))
        text = text.replace("slots = 4320", f"slots = {slots}")
        text = text.replace("energy_budget_j = 16720.0", f"energy_budget_j = {16720.0 * slots / 4320:.1f}")
    text = text.replace('params_file = "../examples/', f'params_file = "{HERE.parent / "examples"}/')
    tag = f"{workers}" + ("-dask" if scheduler else "") + f"-{len(list(tmp.glob('out_*')))}"   # a row each
    scenario = tmp / f"c{hours:g}h_{tag}.toml"
    scenario.write_text(text, encoding="utf-8")
    out = tmp / f"out_{hours:g}h_{tag}"
    argv = [sys.executable, "-m", "uavplan", "campaign", str(scenario), "--out", str(out)]
    if workers and not scheduler:
        argv += ["--workers", str(workers)]
    if scheduler:
        argv += ["--scheduler", scheduler]
    # every run cold: its own sortie cache (a second run would find every sortie the first planned)
    env = {**os.environ, "UAVPLAN_CACHE_DIR": str(tmp / f"cache_{tag}")}
    t0 = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, env=env)
    wall_s = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    doc = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    label = f"dask {workers}" if scheduler else workers or "all"
    return {"hours": hours, "workers": label, "wall_s": wall_s, "sorties": len(doc["sorties"]),
            "vehicles": doc["vehicles_used"], "bound": doc.get("vehicles_lower_bound"),
            "unused": len(doc.get("unused_charge", [])), "verdict": doc["verdict"], "min_rate": doc["min_rate_bps_hz"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=12.0)
    ap.add_argument("--workers", type=int, nargs="*", default=[0])
    ap.add_argument("--survey", action="store_true", help="the 2-hour survey scene instead")
    ap.add_argument("--dask", type=int, nargs="*", default=[], metavar="N",
                    help="also on a local Dask cluster of N single-threaded worker processes (uavplan[dask])")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for w in args.workers:
            rows.append(_run(args.hours, w or None, Path(tmp), args.survey))
        for n in args.dask:
            import distributed

            with distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                          dashboard_address=":0") as cluster:
                rows.append(_run(args.hours, n, Path(tmp), args.survey, scheduler=cluster.scheduler_address))
    base = rows[0]["wall_s"]
    print(f"{'window':>7} {'workers':>7} {'wall':>9} {'sorties':>7} {'vehicles':>8} {'bound':>5} {'unused':>6} "
          f"{'s/sortie':>8} {'ratio':>6}  verdict, min rate")
    for r in rows:
        print(f"{r['hours']:>6g}h {r['workers']!s:>7} {r['wall_s']:>8.1f}s {r['sorties']:>7} {r['vehicles']:>8} "
              f"{r['bound']!s:>5} {r['unused']:>6} {r['wall_s'] / r['sorties']:>8.2f} {r['wall_s'] / base:>6.2f}  "
              f"{r['verdict']}, {r['min_rate']:.3f} bit/s/Hz")


if __name__ == "__main__":
    main()
