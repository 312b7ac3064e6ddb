"""Benchmark: the flyable plan's guaranteed minimum with and without the weave start, side by side, one run.

    python benchmarks/plan_quality.py [--scenes N] [--no-check]

Scenes: the default, the examples (small UAV, AIS voyage), and N seeded small-UAV scenes of slow ships
(6-12 m/s, below the 14 m/s speed floor), short slots (10-20 s) and close protected users (0.8-2 km,
alternating sides), the SITL plane's parameters.  Per scene: the guaranteed min SNR of the plan made
from today's starts without the weave (before) and with it (now), the operator's loop (the flyable
baseline an operator would fly), the fly-over (an upper reference, not flyable for a slow ship), and
the check of the new plan's exported mission (verdict, worst arrival error, flown minimum rate); and
each plan's wall time (the envelope probe included in both).
"""

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["UAVPLAN_CACHE_DIR"] = "off"   # every plan pays for its envelope probe: the times compare

import numpy as np  # noqa: E402

import uavplan.arduplane.envelope as envelope  # noqa: E402
import uavplan.optimise.flyable as flyable  # noqa: E402
from uavplan.app.bench import small_uav_scenes  # noqa: E402
from uavplan.app.pipeline import run_pipeline  # noqa: E402
from uavplan.model.scenario import PRESETS, load_scenario  # noqa: E402
from uavplan.optimise.planner import plan_scenario  # noqa: E402


def _scenes(n: int):
    yield "default", PRESETS["paper"]
    yield "small_uav", load_scenario(ROOT / "examples" / "small_uav.toml")
    yield "ais_voyage", load_scenario(ROOT / "examples" / "ais_voyage.toml")
    yield from small_uav_scenes(n, load_scenario(ROOT / "examples" / "small_uav.toml"))


def _without_weave(model, envelope, fractions):
    return [(name, pos) for name, pos in _all_starts(model, envelope, fractions) if not name.startswith("weave")]


_all_starts = flyable.waypoint_starts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--no-check", action="store_true")
    args = ap.parse_args()
    print(f"{'scene':<11s} {'before [dB]':>11s} {'now [dB]':>9s} {'gain':>6s} {'operator':>9s} {'fly-over':>9s} "
          f"{'t before':>8s} {'t now':>6s}  check of the new plan")
    gains = []
    for name, sc in _scenes(args.scenes):
        flyable.waypoint_starts = _without_weave
        envelope._ENVELOPES.clear()            # each plan pays for its envelope probe: the times compare
        t0 = time.perf_counter()
        before = plan_scenario(sc).doc
        t1 = time.perf_counter()
        flyable.waypoint_starts = _all_starts
        envelope._ENVELOPES.clear()
        now = plan_scenario(sc).doc
        t2 = time.perf_counter()
        check = ""
        if not args.no_check:
            res = run_pipeline(sc, check=True)
            doc = res.check.doc if res.check is not None else None
            if doc is not None:
                errs = [abs(w["error_s"]) for w in doc["waypoints"] if w.get("error_s") is not None]
                check = (f"{doc['verdict']}, worst arrival {max(errs):.1f} s, flown {doc['min_rate_flown_bps_hz']:.2f} "
                         f"vs {doc['min_rate_planned_bps_hz']:.2f} bit/s/Hz" + (f" ({doc['reasons'][0]})"
                                                                             if doc["reasons"] else ""))
        b = now["baselines"]
        gain = now["min_snr_db"] - before["min_snr_db"]
        gains.append(gain)
        op = b.get("operator_loop", {}).get("min_snr_db")
        print(f"{name:<11s} {before['min_snr_db']:11.2f} {now['min_snr_db']:9.2f} {gain:+6.2f} "
              f"{op if op is None else f'{op:.2f}':>9s} {b['flyover']['min_snr_db']:9.2f} "
              f"{t1 - t0:8.2f} {t2 - t1:6.2f}  {check}")
    print(f"gain: min {min(gains):+.2f} dB, median {float(np.median(gains)):+.2f} dB, max {max(gains):+.2f} dB")


if __name__ == "__main__":
    main()
