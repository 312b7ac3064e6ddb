"""Benchmark: every scene's guaranteed minimum today, beside the best this project ever reported for it, one run.

    python benchmarks/plan_quality.py [--scenes N] [--check] [--record] [--weave-ablation]

Scenes: the default, the examples (small UAV, AIS voyage), and N seeded small-UAV scenes of slow ships (6-12 m/s,
at or below the 14 m/s speed floor), short slots (10-20 s) and close protected users (0.8-2 km, alternating
sides), the SITL plane's parameters (:func:`uavplan.app.bench.small_uav_scenes`).  Per scene: the guaranteed min
SNR of today's plan, the best ever recorded in ``benchmarks/plan_quality_history.json`` (with its date and commit),
the difference, and ``LOWER`` where today's is more than 0.1 dB below the best — a change that does that says why
in its commit and in docs/results/plan-quality.md.  ``--check`` flies each plan's mission in the simulator too
(verdict, worst arrival, flown minimum rate).  ``--record`` adds today's values to the history (the date, the
commit, the machine) and keeps each scene's best.  ``--weave-ablation`` also plans each scene without the weave
start (the gain the weave brings).  ``tests/uavplan/optimise/test_plan_quality.py`` holds three small-UAV scenes to
their best in CI.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["UAVPLAN_CACHE_DIR"] = "off"   # every plan pays for its envelope probe: the times compare

import uavplan.arduplane.envelope as envelope  # noqa: E402
import uavplan.optimise.flyable as flyable  # noqa: E402
from uavplan.app.bench import small_uav_scenes  # noqa: E402
from uavplan.app.pipeline import run_pipeline  # noqa: E402
from uavplan.model.scenario import PRESETS, load_scenario  # noqa: E402
from uavplan.optimise.planner import plan_scenario  # noqa: E402

HISTORY = ROOT / "benchmarks" / "plan_quality_history.json"
REGRESSION_DB = 0.1


def scenes(n: int):
    """(name, scenario) of every scene the benchmark holds (the names are the history's keys)."""
    yield "default", PRESETS["paper"]
    yield "small_uav", load_scenario(ROOT / "examples" / "small_uav.toml")
    yield "ais_voyage", load_scenario(ROOT / "examples" / "ais_voyage.toml")
    yield from ((name.replace(" ", "_"), sc) for name, sc in
                small_uav_scenes(n, load_scenario(ROOT / "examples" / "small_uav.toml")))


def load_history(path: Path = HISTORY) -> dict:
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {"scenes": {}}


def _commit() -> str:
    out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def _without_weave(model, env, fractions):
    return [(name, pos) for name, pos in _all_starts(model, env, fractions) if not name.startswith("weave")]


_all_starts = flyable.waypoint_starts


def _check_text(sc) -> str:
    res = run_pipeline(sc, check=True)
    doc = res.check.doc if res.check is not None else None
    if doc is None:
        return ""
    errs = [abs(w["error_s"]) for w in doc["waypoints"] if w.get("error_s") is not None]
    return (f"{doc['verdict']}, worst arrival {max(errs):.1f} s, flown {doc['min_rate_flown_bps_hz']:.2f} vs "
            f"{doc['min_rate_planned_bps_hz']:.2f} bit/s/Hz" + (f" ({doc['reasons'][0]})" if doc["reasons"] else ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=14)
    ap.add_argument("--check", action="store_true", help="fly each plan's mission in the simulator too")
    ap.add_argument("--record", action="store_true", help="add today's values to the history")
    ap.add_argument("--weave-ablation", action="store_true", help="also plan without the weave start")
    args = ap.parse_args()
    history = load_history()
    date, commit = time.strftime("%Y-%m-%d"), _commit()
    machine = f"{platform.machine()}, {os.cpu_count()} CPUs"
    print(f"{'scene':<12s} {'today [dB]':>10s} {'best [dB]':>10s} {'best when':>20s} {'diff':>6s}  "
          + ("no weave  " if args.weave_ablation else "") + "check")
    lower = []
    for name, sc in scenes(args.scenes):
        envelope._ENVELOPES.clear()
        now = plan_scenario(sc).doc["min_snr_db"]
        ablation = ""
        if args.weave_ablation:
            flyable.waypoint_starts = _without_weave
            envelope._ENVELOPES.clear()
            ablation = f"{plan_scenario(sc).doc['min_snr_db']:8.2f}  "
            flyable.waypoint_starts = _all_starts
        entry = history["scenes"].get(name)
        best = entry["best"] if entry else None
        diff = now - best["min_snr_db"] if best else 0.0
        flag = "  LOWER" if best and diff < -REGRESSION_DB else ""
        if flag:
            lower.append(name)
        when = f"{best['date']} {best['commit']}" if best else "-"
        print(f"{name:<12s} {now:10.3f} {best['min_snr_db'] if best else float('nan'):10.3f} {when:>20s} "
              f"{diff:+6.2f}{flag}  {ablation}{_check_text(sc) if args.check else ''}", flush=True)
        if args.record:
            e = history["scenes"].setdefault(name, {"history": []})
            e["history"].append({"date": date, "commit": commit, "machine": machine, "min_snr_db": round(now, 4)})
            if best is None or now > best["min_snr_db"]:
                e["best"] = {"date": date, "commit": commit, "min_snr_db": round(now, 4)}
    if args.record:
        HISTORY.write_text(json.dumps(history, indent=1) + "\n", encoding="utf-8")
        print(f"recorded in {HISTORY.relative_to(ROOT)}")
    print(f"{len(lower)} scene(s) more than {REGRESSION_DB} dB below their best" + (f": {', '.join(lower)}"
                                                                                  if lower else ""))


if __name__ == "__main__":
    main()
