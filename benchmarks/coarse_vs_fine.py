"""Study: what the ship gets — planned, guaranteed and flown minimum rates on both flight models.

For the paper preset at several time grids (service 600 s) and for the small-UAV example, plan
on the seed paper's idealised model (``[flight] model = "paper"``, constraints at the slot
samples) and on the ``autopilot`` model (waypoints as ArduPlane flies them, guarantees along the
flown path), export each plan, fly it in the simulator and print side by side: the planned
minimum (the paper model's per-sample value, the autopilot model's guaranteed value; in
brackets the min SNR at the slot samples), the minimum along the flown path, the gap, the worst waypoint
timing error, the check's verdict and the planning time.

    python benchmarks/coarse_vs_fine.py
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavplan.app.bench import plan_and_fly  # noqa: E402
from uavplan.model.scenario import PRESETS, load_scenario  # noqa: E402

CASES = [(f"paper preset, T = {n}", PRESETS["paper"].replace(**{"time.slots": n, "time.slot_s": 600.0 / n}))
         for n in (10, 20, 60)]
CASES.append(("small UAV example", load_scenario(ROOT / "examples" / "small_uav.toml")))

print(f"{'scenario':<24s} {'model':<9s} {'planned':>17s} {'flown':>7s} {'gap':>7s} {'worst timing':>13s} "
      f"{'verdict':>7s} {'plan [s]':>8s}")
for name, sc in CASES:
    for model in ("paper", "autopilot"):
        r = plan_and_fly(sc.replace(**{"flight.model": model}), name)
        planned = f"{r.rate_planned_bps_hz:7.3f} ({r.min_snr_samples_db:5.2f} dB)"
        gap = r.rate_flown_bps_hz - r.rate_planned_bps_hz
        print(f"{name:<24s} {model:<9s} {planned:>17s} {r.rate_flown_bps_hz:7.3f} {gap:+7.3f} "
              f"{r.worst_timing_s:+12.1f}s {r.verdict:>7s} {r.plan_s:8.2f}")
