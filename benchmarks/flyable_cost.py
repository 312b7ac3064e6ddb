"""Benchmark: the cost of the guarantee — the paper model's min SNR vs the autopilot model's guaranteed one.

The default scenario and ten seeded random scenes of the paper's Fig. 8 kind, each planned on
both flight models in the same run; prints both minima, the cost in dB, both planning times
and (unless ``--no-fly``) what the simulator flies of each exported mission.  With ``--study``
also the examples (small UAV, AIS voyage) and ten seeded small-UAV scenes (slow ships, short
slots, close protected users; the generator of ``benchmarks/plan_quality.py``): docs/results/plan-quality.md's study
of guaranteed vs idealised vs flown.  Planning times are cold (no envelope cache).

    python benchmarks/flyable_cost.py [--no-fly] [--study]
"""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["UAVPLAN_CACHE_DIR"] = "off"   # every plan pays for its envelope probe: the times compare

from uavplan.app.bench import bench_flyable, format_flyable_bench, small_uav_scenes  # noqa: E402
from uavplan.model.scenario import load_scenario  # noqa: E402

extra = []
if "--study" in sys.argv:
    small = load_scenario(ROOT / "examples" / "small_uav.toml")
    extra = [("small_uav", small), ("ais_voyage", load_scenario(ROOT / "examples" / "ais_voyage.toml"))]
    extra += small_uav_scenes(10, small)
print(format_flyable_bench(bench_flyable(10, fly="--no-fly" not in sys.argv, extra=extra,
                                         progress=lambda s: print(s, file=sys.stderr))))
# Convergence over seeded random scenes (the paper's Fig. 8 setting, 20 scenes per point), with the
# simulator check of every plan: `uavplan sweep examples/random_scenes.toml --out scenes`.  The fast method
# plans for the autopilot (the default [flight] model), the paper method on the paper's idealised model.
