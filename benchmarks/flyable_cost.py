"""Benchmark: the cost of the guarantee — the paper model's min SNR vs the autopilot model's guaranteed one.

The default scenario and ten seeded random scenes of the paper's Fig. 8 kind, each planned on
both flight models in the same run; prints both minima, the cost in dB, both planning times
and (unless ``--no-fly``) what the simulator flies of each exported mission.

    python benchmarks/flyable_cost.py [--no-fly]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavplan.app.bench import bench_flyable, format_flyable_bench  # noqa: E402

print(format_flyable_bench(bench_flyable(10, fly="--no-fly" not in sys.argv,
                                         progress=lambda s: print(s, file=sys.stderr))))
