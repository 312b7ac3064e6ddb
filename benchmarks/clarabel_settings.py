"""Benchmark: the autopilot model's SCA step with and without Clarabel's iterative refinement, one run, side by side.

    python benchmarks/clarabel_settings.py [--repeat N] [--scenes NAME ...] [--compare refinement|tangent-lead]

``--compare tangent-lead``: the SCA as shipped against the same without its second, led try of a slow step
(``uavplan.optimise.flyable.SLOW_GAIN``; the settings as shipped in both).

Per scene, the whole plan (``plan_scenario``, one worker, the envelope cached) with the direct assembly's settings as
shipped (``uavplan.optimise.legstep.DIRECT_SETTINGS``: no iterative refinement) and with Clarabel's defaults (the
refinement on), alternately, best of N: wall time, the time inside Clarabel, its interior-point iterations, the SCA
steps and the guaranteed min SNR of each, and the ratio.  Scenes: the default (T = 10), the default at T = 100 and
T = 600, the small-UAV example, a slow-ship scene like the founders' held-out one, and one 279-slot sortie of the
12-hour campaign (benchmarks/campaign_12h.toml, the sortie that takes most of its planning time).
"""

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
try:
    import uavplan  # noqa: F401 — the installed package, as a user runs it
except ImportError:
    sys.path.insert(0, str(ROOT))

import clarabel  # noqa: E402

import uavplan.optimise.flyable as flyable  # noqa: E402
import uavplan.optimise.legstep as legstep  # noqa: E402
from uavplan.model.scenario import PRESETS, load_scenario  # noqa: E402
from uavplan.optimise.planner import plan_scenario  # noqa: E402
from uavplan.parallel import one_worker  # noqa: E402

SHIPPED_SLOW_GAIN = flyable.SLOW_GAIN


def _scenes() -> dict:
    base = PRESETS["paper"]
    small = load_scenario(ROOT / "examples" / "small_uav.toml")
    text = (ROOT / "benchmarks" / "campaign_12h.toml").read_text(encoding="utf-8")
    text = text.replace("slots = 4320", "slots = 279").replace("energy_budget_j = 16720.0", "energy_budget_j = 1080.0")
    text = text.replace('params_file = "../examples/', f'params_file = "{ROOT / "examples"}/')
    text = text.split("[fleet]")[0]
    with tempfile.TemporaryDirectory() as tmp:
        sortie = Path(tmp) / "sortie_279.toml"
        sortie.write_text(text, encoding="utf-8")
        long = load_scenario(sortie)
    return {"default": base,
            "default T=100": base.replace(**{"time.slots": 100, "time.slot_s": 6.0}),
            "default T=600": base.replace(**{"time.slots": 600, "time.slot_s": 1.0}),
            "small_uav": small,
            "held-out-like": small.replace(**{"time.slots": 21, "time.slot_s": 15.0,
                                              "satellite_users.offset_m": 1200.0, "ship.start_m": [3000.0, 500.0, 5.0],
                                              "ship.end_m": [6000.0, 500.0, 5.0]}),
            "12 h campaign's sortie (279 slots)": long}


class _Meter:
    """Time and interior-point iterations inside Clarabel (wraps ``legstep._Program.solve``)."""

    def __init__(self) -> None:
        self.seconds, self.iterations = 0.0, 0
        self._orig = legstep._Program.solve
        meter = self

        def solve(prog, objective, settings):
            t0 = time.perf_counter()
            out = meter._orig(prog, objective, settings)
            meter.seconds += time.perf_counter() - t0
            return out

        legstep._Program.solve = solve
        orig_solver = clarabel.DefaultSolver

        class Counted:
            def __init__(self, *args):
                self._s = orig_solver(*args)

            def solve(self):
                sol = self._s.solve()
                meter.iterations += sol.iterations
                return sol

        legstep.clarabel.DefaultSolver = Counted     # legstep's module reference only


def _plan(scene, settings: dict, meter: _Meter) -> dict:
    legstep.DIRECT_SETTINGS = {k: v for k, v in settings.items() if k != "slow_gain"}
    flyable.SLOW_GAIN = settings.get("slow_gain", SHIPPED_SLOW_GAIN)
    meter.seconds, meter.iterations = 0.0, 0
    with one_worker():
        t0 = time.perf_counter()
        out = plan_scenario(scene)
        wall = time.perf_counter() - t0
    return {"wall": wall, "clarabel": meter.seconds, "ipm": meter.iterations, "steps": out.doc["iterations"],
            "snr": out.doc["min_snr_db"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3, help="best of N per cell (default: %(default)s)")
    ap.add_argument("--scenes", nargs="*", help="the scenes to run (default: all)")
    ap.add_argument("--compare", choices=("refinement", "tangent-lead"), default="refinement")
    args = ap.parse_args()
    shipped = dict(legstep.DIRECT_SETTINGS)
    if args.compare == "refinement":
        variants = {"shipped (no refinement)": shipped, "Clarabel defaults": {}}
    else:
        variants = {"shipped (led 2nd try)": shipped, "without the 2nd try": {**shipped, "slow_gain": -math.inf}}
    ref_label = list(variants)[1]
    meter = _Meter()
    scenes = _scenes()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, clarabel {clarabel.__version__}")
    print(f"{'scene':36s} {'settings':24s} {'wall [s]':>9} {'clarabel [s]':>12} {'IPM iters':>9} {'steps':>5} "
          f"{'min SNR [dB]':>12} {'other/this':>13}")
    for name, scene in scenes.items():
        if args.scenes and name not in args.scenes:
            continue
        _plan(scene, shipped, meter)                     # the envelope and the first compilations, once
        best: dict[str, dict] = {}
        for _ in range(args.repeat):
            for label, settings in variants.items():     # alternately: the machine's drift shared
                r = _plan(scene, settings, meter)
                if label not in best or r["wall"] < best[label]["wall"]:
                    best[label] = r
        ref = best[ref_label]["wall"]
        for label, r in best.items():
            print(f"{name:36s} {label:24s} {r['wall']:>9.2f} {r['clarabel']:>12.2f} {r['ipm']:>9d} {r['steps']:>5d} "
                  f"{r['snr']:>12.3f} {ref / r['wall']:>12.2f}x")
    legstep.DIRECT_SETTINGS = shipped
    flyable.SLOW_GAIN = SHIPPED_SLOW_GAIN


if __name__ == "__main__":
    main()
